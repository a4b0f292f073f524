"""The physics stage: a run's motion replayed in MuJoCo.

Takes: a run's output directory (plan, trajectory) and ``SimParams``. Gives: the MuJoCo model of
robot, table and object (``sim_model``) and the ``simulation`` verdict with its plot
(``simulate``).
"""

from .._lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "sim_model": ("ContactParams", "SimModel", "SimParams", "build_model", "contact_params"),
    "sensitivity": ("VARIATIONS", "Variation", "sensitivity", "sensitivity_dir"),
    "simulate": (
        "CAUSES", "SimulationResult", "grasp_commands", "plot_simulation", "read_run",
        "sim_params_record",
        "simulate", "simulate_dir",
        "write_simulation"
    ),
})
