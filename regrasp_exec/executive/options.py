"""The data of a run: what it computes (``RunOptions``), its intermediate results (``Stages``)
and everything it produced (``RunResult``)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..plan.parse import Plan

__all__ = ["METRIC_SOLVERS", "RunOptions", "Stages", "RunResult"]

METRIC_SOLVERS = ("fast", "ipopt", "cvxpy")


@dataclass(frozen=True)
class RunOptions:
    """What a run computes.

    Attributes:
        motion: Plan the robot motion (IK, collision, timing) after the partition.
        metric_solver: ``fast`` (default), ``ipopt`` (CasADi reference) or ``cvxpy``.
        max_grasp_tries: Grasps tried per group (each candidate and its flipped twin count
            as two) before the group is split.
        grasp_choices: Feasible grasps compared per group: the one whose motion (transit
            to it, approach, carry and the retreat timed alone) is fastest is kept.
        choice_tries: Most further grasps tried, after the first feasible one, to find
            the other choices.
        last_grasp_choices, last_choice_tries: The same for the last group, whose choice
            no later group depends on (the fastest of more choices is then the fastest).
        workers: Processes that try a group's grasps (1: one after the other; 2: the next
            try is computed in a forked child meanwhile, see :mod:`.forked`; 3 or more: also
            the tries after it that the comparison makes whatever the outcomes). The motion
            is the same for any number.
        relax: Relax each grasp's joint path (approach, carry, retreat) along the arm's
            self-motion toward the shortest one (:mod:`regrasp_exec.motion.relax`) and plan that
            first: faster carries (the 48-trial sweep's median task 5.38 -> 5.18 s), but in
            MuJoCo the faster pivots make more objects slip in the hand (35 of its 48
            motions pass instead of 47), so it is not the default (DESIGN.md).
        hand_metric: Rank and hold the grasps with the Franka Hand's own contact in the
            grasp metric (``e_r`` the pads' torsion lever ``gripper.pad_radius``, 6.9 mm,
            ``f_max`` the hand's ``gripper.grasp_force``) instead of the paper's soft finger
            (``gripper.e_r``, ``f_max``): every motion of the README sweep then holds in the
            physics check, but 2 of its 48 trials find none and the median robot time grows
            by about a quarter, so it is not the default (DESIGN.md).
    """

    motion: bool = True
    metric_solver: str = "fast"
    max_grasp_tries: int = 12
    grasp_choices: int = 2
    choice_tries: int = 2
    last_grasp_choices: int = 3
    last_choice_tries: int = 2
    workers: int = 1
    relax: bool = False
    hand_metric: bool = False


@dataclass(frozen=True, eq=False)
class Stages:
    """Intermediate results of the grasp stages (inputs of the report and the views)."""

    plan: Plan
    obj: object  # point_cloud.ObjectModel
    segments: tuple
    candidates: object  # grasp_metric.Candidates
    metric: object  # grasp_metric.MetricResult
    eta_n: np.ndarray
    regions: np.ndarray
    partition: object  # partition.Partition (the paper's: every candidate of the regions)
    grasps: tuple  # per group of ``executed``: list[grasp_poses.GraspCandidate]
    graspable: np.ndarray  # (S,N) cell graspable at segment s's start pose
    executed: object  # partition.Partition over the graspable cells (what the robot executes)
    partition_difference: str | None = None  # why ``executed`` differs from ``partition``
    from_below: bool = False  # ``executed`` needs approaches from below (physical limits only)
    #: (S,N) the regions ``executed`` uses: the paper's, or for a segment none of whose
    #: region's cells can be held, its best holdable cells (:func:`regions.holdable_regions`)
    regions_executed: np.ndarray | None = None
    #: the cell's obstacles (:class:`perception.obstacles.Obstacle`): the plan's, then the
    #: camera's clutter
    obstacles: tuple = ()
    #: camera obstacles left out, each ``{"source", "reason"}`` (the robot seen by the camera)
    obstacles_removed: tuple = ()


@dataclass(frozen=True, eq=False)
class RunResult:
    """Everything a run produced.

    Attributes:
        plan: The validated plan.
        report: The ``report.json`` content (DESIGN.md section 7).
        artifacts: Arrays for the human report and the 3-D views.
        feasible: Whether the task can be done (partition, and motion when planned).
        trajectory: ``trajectory.npz`` content, or None without a feasible motion.
        stages: Intermediate results.
    """

    plan: Plan
    report: dict
    artifacts: object  # report.RunArtifacts
    feasible: bool
    trajectory: dict | None
    stages: Stages
    timings: dict = field(default_factory=dict)
    #: the report's metric figures drawn during the run (``run_plan(early_figures=True)``):
    #: PNG bytes by file name, or None
    early_figures: dict | None = None

    @property
    def exit_code(self) -> int:
        return 0 if self.feasible else 1
