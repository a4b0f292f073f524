"""The executive: the only package that wires the pipeline stages together.

``run_plan`` takes a plan skeleton through every stage of DESIGN.md section 2:
plan -> screws -> point cloud -> grasp metric -> regions -> grasp poses ->
(ScLERP + IK + collision + retiming) -> report. Heavy stages (the robot model,
coal, ruckig, matplotlib, meshcat) are imported only when the run needs them.

Modules: :mod:`.options` (what a run computes and produces), :mod:`.grasp_stages`
(geometry, metric, partition, grasp poses), :mod:`.pipeline` (the run and its outputs),
:mod:`.planner` (the motion planner: robot, scene, limits), :mod:`.groups` (the group
loop: merges, put-downs, splits), :mod:`.tries` (which grasps to try, in which order),
:mod:`.ways` (the ways in and out of a grasp and the hand checks along them) and
:mod:`.attempt` (one grasp attempt: tracked approach + carry + retreat, transit,
collision checks, timing).
"""

from .options import METRIC_SOLVERS, RunOptions, RunResult, Stages
from .pipeline import check_plan, dump_metric, plan_motion, run_plan, write_outputs
from .planner import _MotionPlanner as _MotionPlanner  # the tests patch its methods

__all__ = ["RunOptions", "RunResult", "Stages", "METRIC_SOLVERS", "run_plan", "check_plan",
           "write_outputs", "dump_metric", "plan_motion"]
