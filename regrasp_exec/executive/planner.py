"""The motion planner: the robot, the collision scene and the limits of one run's motion.

Motion: grasp -> approach -> close -> carry -> open -> retreat, per group. The group loop
(:mod:`.groups`) and one grasp attempt (:mod:`.attempt`) are mixins of
:class:`_MotionPlanner`, whose constructor sets everything they share.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..metric.regions import positive_cells
from .attempt import _Attempts, register
from .groups import _GroupLoop
from .ways import ByGrasp

if TYPE_CHECKING:
    from .options import RunOptions, Stages


class _MotionPlanner(_GroupLoop, _Attempts):
    """Plans the phases of every group; holds the robot, the collision scene and the limits."""

    def __init__(self, stages: Stages, options: RunOptions, leads: dict | None = None,
                 beyond_regions: bool = False, failed_tries: dict | None = None, idle=None):
        from ..collision.check import build_scene
        from ..kinematics.robots import load_robot

        self.stages = stages
        self.options = options
        plan = stages.plan
        self.robot = load_robot(plan.robot, plan.robot_base.matrix())
        from ..plan.screws import box_vertices

        corners_body = box_vertices(np.eye(4), stages.obj.box.extents)
        self.scene = build_scene(self.robot, stages.obj.table_height, corners_body,
                                 obstacles=stages.obstacles)
        self.q_home = np.array(plan.robot.q_home)
        self.grip = plan.robot.gripper
        # Segments, regions, eta_n and the graspable mask as the motion uses them: the plan's,
        # followed by the steps the executive inserts (a put-down and a re-lift, see
        # :meth:`_insert_put_down`), whose indices come after the plan's.
        self.segs = list(stages.segments)
        self.regions = np.array(stages.regions if stages.regions_executed is None
                                else stages.regions_executed, dtype=bool)
        # cells of positive metric (they resist the segment's task, below the region
        # threshold too): a merged group with no common region cell may use them
        self.useful = positive_cells(stages.metric.eta, stages.candidates.supported)
        self.eta_n = np.asarray(stages.eta_n, dtype=float)
        self.mask = np.asarray(stages.graspable, dtype=bool)
        self.inserted: list[dict] = []
        self.put_down_after: set[int] = set()  # plan segments a put-down was tried after
        self.screened: list[dict] = []
        self.hints = ByGrasp()  # grasp -> the screen's key-pose solutions
        self.exits = ByGrasp()  # grasp -> (way in, way out)
        self.backs = ByGrasp()  # grasp -> their lengths (m)
        self.way_checks: list[dict] = []  # grasps whose ways the hand check looked at
        self.no_way: dict[tuple, list] = {}  # group -> hand-check failures of grasps not tried
        # the hand checks of the ways in and out and of the carry, once per grasp and way
        # (ways._Ways._way_hit, _carry_hit), and the object's carry poses per group
        self.hand_hits: dict[tuple, object] = {}
        self.carry_objects: dict[tuple, list] = {}
        self._arm_checkers: dict[float, object] = {}
        self.attempts: list[dict] = []
        # the failed tries by their inputs (attempt._Attempts.try_grasp), shared by the
        # plans of one run
        self.failed_tries: dict = {} if failed_tries is None else failed_tries
        self.other_ways: list[dict] = []  # grasps that worked on another way in or out
        self.transit_methods: list[str] = []
        self.seed_uses = 0  # transits whose plan depended on the seed (len(self.attempts))
        self.forked_tries = [0, 0]  # tries computed in a forked child: used, computed again
        # the next group's screen, started in a child while a try runs alone
        # (tries._Tries._prefetch_screen): what to screen, and the job once started
        self.next_screen = None
        self.prefetched = None
        # work of the run's (an :class:`forked.OnIdle`, e.g. the report's metric figures)
        # started where a try runs alone
        self.idle = idle
        self._token = register(self)  # for the checks a forked try sends back
        self.failure = None  # the evidence of an infeasible motion
        # segment -> grasps that follow it pointwise, found by the certificate check: tried
        # first among the followers of a group holding that segment
        self.leads: dict[int, list] = dict(leads or {})
        self.free_angle_searches: list[dict] = []  # the angle searches of the follower tries
        # the follower tries' angle search also on the cells of positive metric outside the
        # regions (tries._Tries._free_angle_tries): the run's last plan, after the widening
        self.beyond_regions = bool(beyond_regions)
        if options.workers > 1:
            _import_try_modules()


#: What a grasp try imports on first use: with forked tries, imported before the first
#: fork, else the parent and each child would import them (and numpy's lazy submodules)
#: each on its own (about 0.1-0.3 s of CPU on the example).
TRY_MODULES = (
    "numpy.ma", "numpy.random", "regrasp_exec.collision.check", "regrasp_exec.grasps.grasp_screen",
    "regrasp_exec.grasps.hand_check", "regrasp_exec.grasps.grasp_order", "regrasp_exec.grasps.reach",
    "regrasp_exec.kinematics.ik", "regrasp_exec.motion.carry", "regrasp_exec.motion.relax",
    "regrasp_exec.motion.smoothing", "regrasp_exec.motion.transit", "regrasp_exec.plan.sclerp",
    "regrasp_exec.timing.fingers", "regrasp_exec.timing.phase_timing", "regrasp_exec.timing.phases",
    "regrasp_exec.timing.retiming", "regrasp_exec.timing.topp", "regrasp_exec.timing.torque",
    "regrasp_exec.timing.transit_timing",
)


def _import_try_modules() -> None:
    import importlib

    for name in TRY_MODULES:
        importlib.import_module(name)
