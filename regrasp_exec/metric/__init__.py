"""The metric stage: the task-dependent grasp metric, the grasping regions and the partition.

Takes: an ``ObjectModel`` and the plan's ``Segment``s. Gives: the antipodal candidates
(``candidates``), eta per candidate and segment (``grasp_metric``, solved by the batched conic
solver of ``metric_fast`` / ``conic_ipm`` / ``cone_algebra`` / ``metric_conic``, or the
reference solvers of ``metric_reference``; the SOCP's data in ``metric_model``), the regions and
gamma (``regions``) and the minimal partition alpha, Z (``partition``).
"""

from .._lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "candidates": ("FACE_TOLERANCE", "Candidates", "make_candidates"),
    "metric_model": (
        "GRAVITY", "MetricParams", "Problem", "contact_frames", "prepare_problem", "screw_parts",
        "task_direction"
    ),
    "metric_conic": ("Cones", "Conic", "build_conic", "stack_conics"),
    "cone_algebra": (
        "Scaling", "apply_scaling", "cone_unit", "identity_scaling", "jdiv", "jprod", "max_step",
        "min_eig", "nt_scaling"
    ),
    "conic_ipm": ("STATUS", "reduce_equalities", "solve_conic"),
    "metric_fast": (
        "BatchSolution", "raise_on_failure", "solve_batch", "solve_batches", "solve_eta_batch",
        "solve_eta_batches"
    ),
    "metric_reference": ("solve_cvxpy", "solve_ipopt"),
    "grasp_metric": ("SOLVERS", "MetricResult", "dump_metric", "evaluate_segments", "solve_eta"),
    "regions": (
        "GAMMA_ANY", "group_cells", "group_gamma", "group_gammas", "grasping_regions",
        "holdable_regions", "positive_cells", "normalize"
    ),
    "partition": (
        "Partition", "explain_partition_difference", "greedy_partition", "group_gamma_min",
        "minimal_partition"
    ),
})
