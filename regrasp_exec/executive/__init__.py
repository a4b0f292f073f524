"""The executive: the only module that wires the pipeline stages together.

``run_plan`` takes a plan skeleton through every stage of DESIGN.md section 2:
plan -> screws -> point cloud -> grasp metric -> regions -> grasp poses ->
(ScLERP + IK + collision + retiming) -> report. Heavy stages (the robot model,
coal, ruckig, matplotlib, meshcat) are imported only when the run needs them.
"""

from .pipeline import (
    METRIC_SOLVERS,
    RunOptions,
    RunResult,
    Stages,
    check_plan,
    dump_metric,
    plan_motion,
    run_plan,
    write_outputs,
)
from .pipeline import _MotionPlanner as _MotionPlanner  # the tests patch its methods

__all__ = ["RunOptions", "RunResult", "Stages", "METRIC_SOLVERS", "run_plan", "check_plan",
           "write_outputs", "dump_metric", "plan_motion"]
