"""The executive: the only module that wires the pipeline stages together.

``run_plan`` takes a plan skeleton through every stage of DESIGN.md section 2:
plan -> screws -> point cloud -> grasp metric -> regions -> grasp poses ->
(ScLERP + IK + collision + retiming) -> report. Heavy stages (the robot model,
coal, ruckig, matplotlib, meshcat) are imported only when the run needs them.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..exceptions import InputError
from ..plan import Plan, load_plan

logger = logging.getLogger(__name__)

__all__ = ["RunOptions", "RunResult", "run_plan", "check_plan", "write_outputs", "dump_metric", "plan_motion"]

METRIC_SOLVERS = ("fast", "ipopt", "cvxpy")
CARRY_TOL_M, CARRY_TOL_RAD = 1e-3, 0.01  # the carry's Cartesian tolerance about the screws
UNSCREENED_TRIES = 2  # grasps tried that failed the reach screen (a group that cannot be split)
RESCUE_TRIES = 6  # grasps tried that only a strong screen passes, when all the others failed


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
    """

    motion: bool = True
    metric_solver: str = "fast"
    max_grasp_tries: int = 12
    grasp_choices: int = 2
    choice_tries: int = 2
    last_grasp_choices: int = 3
    last_choice_tries: int = 2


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
    partition: object  # regions.Partition (the paper's: every candidate of the regions)
    grasps: tuple  # per group of ``executed``: list[grasp_poses.GraspCandidate]
    graspable: np.ndarray  # (S,N) cell graspable at segment s's start pose
    executed: object  # regions.Partition over the graspable cells (what the robot executes)
    partition_difference: str | None = None  # why ``executed`` differs from ``partition``
    from_below: bool = False  # ``executed`` needs approaches from below (physical limits only)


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
    early_plots: tuple | None = None  # (PlotPool ticket, segments) of plots drawn during the run

    @property
    def exit_code(self) -> int:
        return 0 if self.feasible else 1


def _as_plan(plan: Plan | str | Path) -> Plan:
    return plan if isinstance(plan, Plan) else load_plan(plan)


def check_plan(plan: Plan | str | Path) -> Plan:
    """Validate a plan, including what needs its geometry (object size, motions into the table).

    Raises:
        InputError: With the file, key path and what is expected.
    """
    plan = _as_plan(plan)
    obj, segments = _geometry(plan)
    from ..grasp_metric import make_candidates

    make_candidates(
        obj.box.extents, obj.points_body, plan.robot.gripper.max_opening, plan.grid,
        file=str(plan.path), key_path="object",
    )
    return plan


def _geometry(plan: Plan):
    from ..point_cloud import build_object
    from ..screws import plan_segments

    obj = build_object(plan.object, plan.environment.table_height)
    segments = plan_segments(
        plan.motions, obj.box.oMb, obj.box.extents, obj.table_height, file=str(plan.path)
    )
    return obj, segments


def _grasp_stages(plan: Plan, options: RunOptions, timings: dict) -> Stages:
    from ..grasp_metric import MetricParams, evaluate_segments, make_candidates
    from ..grasp_poses import explain_ungraspable, grasp_candidates, graspable_mask
    from ..regions import (
        GAMMA_ANY,
        explain_partition_difference,
        grasping_regions,
        minimal_partition,
    )

    t0 = time.perf_counter()
    obj, segments = _geometry(plan)
    grip = plan.robot.gripper
    cands = make_candidates(
        obj.box.extents, obj.points_body, grip.max_opening, plan.grid,
        file=str(plan.path), key_path="object",
    )
    timings["geometry"] = time.perf_counter() - t0

    params = MetricParams(
        mass=plan.object.mass,
        mu=plan.environment.friction.gripper,
        e_r=grip.e_r,
        sigma=grip.sigma,
        f_max=grip.f_max,
        mu_env=plan.environment.friction.table,
    )
    t0 = time.perf_counter()
    metric = evaluate_segments(cands, obj, segments, params, solver=options.metric_solver)
    timings["metric"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    eta_n, regions = grasping_regions(metric.eta, cands.supported, plan.thresholds.eta)
    partition = minimal_partition(regions, plan.thresholds.gamma)
    # The same partition over the cells the fingers can grasp at each group's start.
    ext, table = obj.box.extents, obj.table_height
    graspable = graspable_mask(cands, np.stack([s.start_pose for s in segments]), ext, table,
                               grip.finger_depth, grip.max_opening)
    executed = minimal_partition(regions, plan.thresholds.gamma, start_mask=graspable)

    def why(s, cells):
        return explain_ungraspable(cands, cells, segments[s].start_pose, ext, table,
                                   grip.finger_depth, grip.max_opening)

    difference = explain_partition_difference(partition, executed, regions, graspable, why=why)
    from_below = False
    if not executed.feasible:
        # No graspable partition at the plan's gamma: one whose groups share any graspable
        # cell (gamma > 0) is still a way to do the task, with less margin.
        low = minimal_partition(regions, GAMMA_ANY, start_mask=graspable)
        if not low.feasible:
            # ... and failing that, grasps approached from below too, where the fingers
            # can physically be (the collision checks decide whether the hand fits)
            graspable = graspable_mask(cands, np.stack([s.start_pose for s in segments]), ext,
                                       table, grip.finger_depth, grip.max_opening,
                                       physical_only=True)
            low = minimal_partition(regions, GAMMA_ANY, start_mask=graspable)
            from_below = low.feasible
        if low.feasible:
            executed = low
            difference = (f"{difference}; executing instead the graspable partition "
                          f"{[list(g) for g in low.groups]} whose groups share fewer cells "
                          f"(gamma {min(min(g) for g in low.gammas):.2f} < "
                          f"{plan.thresholds.gamma})"
                          + ("; with approaches from below allowed" if from_below else ""))
    timings["partition"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    grasps = []
    if executed.feasible:
        for group, inter in zip(executed.groups, executed.intersections):
            grasps.append(
                grasp_candidates(
                    cands, inter, eta_n[list(group)], ext,
                    segments[group[0]].start_pose, table,
                    grip.finger_depth, grip.max_opening, from_below=from_below,
                )
            )
    timings["grasps"] = time.perf_counter() - t0
    return Stages(plan, obj, tuple(segments), cands, metric, eta_n, regions, partition,
                  tuple(grasps), graspable, executed, difference, from_below)


def run_plan(plan: Plan | str | Path, options: RunOptions | None = None, pool=None) -> RunResult:
    """Run the whole pipeline on a plan.

    Args:
        plan: A :class:`Plan` or the path of a plan YAML file.
        options: What to compute (default: everything, fast metric).
        pool: A :class:`report.PlotPool`: the per-segment metric plots are drawn on it
            while the robot motion is planned (:func:`write_outputs` collects them).

    Returns:
        The run's result; ``result.feasible`` says whether the task can be done.

    Raises:
        InputError: Bad input (exit code 2 at the CLI).
    """
    options = options or RunOptions()
    if options.metric_solver not in METRIC_SOLVERS:
        raise InputError("--metric-solver", "", f"one of {', '.join(METRIC_SOLVERS)}",
                         options.metric_solver)
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    plan = _as_plan(plan)
    timings["load"] = time.perf_counter() - t0
    stages = _grasp_stages(plan, options, timings)
    early = None
    if pool is not None:
        from ..report import segment_plot_calls
        from ..report_data import build_artifacts

        early_art = build_artifacts(stages, None)
        early = (pool.submit(early_art, segment_plot_calls(early_art)), early_art.n_segments)

    motion = None
    if options.motion and stages.partition.feasible:
        t0 = time.perf_counter()
        motion = plan_motion(stages, options)
        timings["motion"] = time.perf_counter() - t0
    certificate = None
    if options.motion and (not stages.partition.feasible or not motion.feasible):
        t0 = time.perf_counter()
        from ..certificates import certify_run

        certificate = certify_run(stages, motion)
        timings["certify"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_start

    from ..report_data import build_artifacts, build_report

    feasible = bool(stages.partition.feasible) and (motion is None or motion.feasible)
    report = build_report(stages, motion, options, timings, feasible, certificate)
    artifacts = build_artifacts(stages, motion)
    trajectory = motion.trajectory if motion is not None and motion.feasible else None
    return RunResult(plan, report, artifacts, feasible, trajectory, stages, timings, early)


def write_outputs(result: RunResult, out_dir: str | Path, pool=None) -> dict[str, Path]:
    """Write report.json, the human report (Markdown, HTML, PNGs) and trajectory.npz into ``out_dir``.

    Args:
        result: The run.
        out_dir: Output folder (created).
        pool: A :class:`report.PlotPool` to draw the plots in parallel (optional).
    """
    from ..report import write_reports

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pre = None
    if pool is not None and result.early_plots is not None:
        ticket, n = result.early_plots
        pre = {f"metric_seg{s}.png": png for s, png in zip(range(n), pool.collect(ticket))}
    paths = write_reports(out, result.report, result.artifacts, pool=pool, prerendered=pre)
    traj_path = out / "trajectory.npz"
    if result.trajectory is not None:
        keys = ("t", "q", "gripper", "phase", "object_pose")
        np.savez_compressed(traj_path, **{k: result.trajectory[k] for k in keys})
        paths["trajectory"] = traj_path
    elif traj_path.exists():
        traj_path.unlink()  # a stale trajectory of an earlier feasible run must not survive
    return paths


# ---------------------------------------------------------------------------
# Motion: grasp -> approach -> close -> carry -> open -> retreat, per group.
# ---------------------------------------------------------------------------

def _offset(M: np.ndarray, dz: float) -> np.ndarray:
    """``M`` moved by ``dz`` along its own z axis."""
    T = np.eye(4)
    T[2, 3] = dz
    return M @ T


class _MotionPlanner:
    """Plans the phases of every group; holds the robot, the collision scene and the limits."""

    def __init__(self, stages: Stages, options: RunOptions):
        from ..collision import build_scene
        from ..robots import load_robot

        self.stages = stages
        self.options = options
        plan = stages.plan
        self.robot = load_robot(plan.robot, plan.robot_base.matrix())
        from ..screws import box_vertices

        corners_body = box_vertices(np.eye(4), stages.obj.box.extents)
        self.scene = build_scene(self.robot, stages.obj.table_height, corners_body)
        self.q_home = np.array(plan.robot.q_home)
        self.grip = plan.robot.gripper
        # Segments, regions, eta_n and the graspable mask as the motion uses them: the plan's,
        # followed by the steps the executive inserts (a put-down and a re-lift, see
        # :meth:`_insert_put_down`), whose indices come after the plan's.
        self.segs = list(stages.segments)
        self.regions = np.asarray(stages.regions, dtype=bool)
        self.eta_n = np.asarray(stages.eta_n, dtype=float)
        self.mask = np.asarray(stages.graspable, dtype=bool)
        self.inserted: list[dict] = []
        self.screened: list[dict] = []
        self.hints: dict[int, np.ndarray] = {}  # id(grasp) -> the screen's key-pose solutions
        self.exits: dict[int, tuple[int, int]] = {}  # id(grasp) -> (way in, way out)
        self._arm_checkers: dict[float, object] = {}
        self.attempts: list[dict] = []
        self.transit_methods: list[str] = []
        self.failure = None  # the evidence of an infeasible motion

    def _check(self, q_path, opening, oMobj, **kwargs):
        """:func:`collision.check_path` in this scene, with the robot's safety margin."""
        from ..collision import check_path

        return check_path(self.scene, q_path, opening, oMobj,
                          margin=self.stages.plan.robot.clearance_margin, **kwargs)

    # -- one attempt -------------------------------------------------------
    def try_grasp(self, gi: int, group: tuple[int, ...], cand, q_cur: np.ndarray,
                  release: bool = True, lead=None):
        """Plan every phase of ``group`` with grasp ``cand``.

        The carry is the constrained part (the TCP must follow the object's screws), and
        the inverse-kinematics branch it starts on decides most joint-limit failures, so
        approach, carry and retreat are tracked as one path whose start configuration
        :func:`carry.plan_carry` chooses; the transit to the pre-grasp is a joint-space move
        (with via points when the straight line collides). Then every phase is
        collision-checked and retimed. With ``release=False`` the robot keeps holding the
        object at the end (no open, no retreat).

        Returns:
            ``(phases, q_end, oMobj_end, lead)``, or the :class:`MotionFailure` of the
            attempt. ``lead`` (a :class:`transit_timing.Lead`, None without release) is the retreat,
            not yet timed: the next group's transit takes it into one motion (``lead`` in,
            the previous group's), so the arm does not stop between the two.
        """
        from ..carry import plan_carry
        from ..exceptions import MotionFailure
        from ..grasp_order import screw_tcp_path
        from ..grasp_screen import exit_pose
        from ..phases import OPEN_MARGIN_M, retimed_path, screw_breaks, static_phase
        from ..sclerp import sclerp_path
        from ..smoothing import relax_self_motion, smooth_self_motion
        from ..transit_timing import Lead, retimed_transit

        segs, robot = self.segs, self.robot
        width = float(cand.width)
        open_w = min(self.grip.max_opening, width + OPEN_MARGIN_M)
        oMobj0 = segs[group[0]].start_pose
        back_dist = float(np.linalg.norm(cand.objMpre[:3, 3] - cand.objMtcp[:3, 3]))
        pre_way, exit_way = self.exits.get(id(cand), (0, 0))
        oMgrasp = oMobj0 @ cand.objMtcp
        oMpre = exit_pose(oMgrasp, back_dist, pre_way)

        carry_tcp, carry_obj, table_ok = [], [], []
        for s in group:
            seg = segs[s]
            p = screw_tcp_path(seg, cand.objMtcp)
            if carry_tcp:
                p = p[1:]
            carry_tcp.append(p)
            carry_obj.append(p @ np.linalg.inv(cand.objMtcp))
            table_ok.append(np.full(len(p), seg.kind in ("pivot", "slide", "pickup", "place")))
        carry_tcp = np.concatenate(carry_tcp)
        carry_obj = np.concatenate(carry_obj)
        table_ok = np.concatenate(table_ok)
        approach_path = sclerp_path(oMpre, oMgrasp)
        oMend = carry_tcp[-1]
        retreat_path = (sclerp_path(oMend, exit_pose(oMend, back_dist, exit_way)) if release
                        else oMend[None])
        # One tracked path: approach, carry, retreat, so that the branch chosen for the
        # carry also leaves room to approach and to retreat.
        whole = np.concatenate([approach_path, carry_tcp[1:], retreat_path[1:]])
        na, nc = len(approach_path), len(carry_tcp)
        seeds = np.array([q_cur, self.q_home])
        tracked = plan_carry(robot, whole, seeds, phase="carry", segments=group, opening=width,
                             hints=self.hints.get(id(cand)), valid=self._arm_free(width))
        if not tracked.ok:
            f = tracked.failure
            k = -1 if tracked.failed_index is None else int(tracked.failed_index)
            phase = "approach" if 0 <= k < na else ("retreat" if k >= na + nc - 1 else "carry")
            return _rephase(f, phase)
        # kinks of the joint path where the TCP path is smooth would make the robot stop
        breaks = screw_breaks(whole)
        q_track, _ = smooth_self_motion(robot, whole, tracked.q, width, keep=breaks,
                                        exact=(na - 1, na + nc - 2))
        # less curvature of the joint path: faster at the same limits
        q_track = relax_self_motion(robot, whole, q_track, width,
                                    fixed=(*breaks, na - 1, na + nc - 2))
        appr_q = q_track[:na]
        carry_q = q_track[na - 1 : na - 1 + nc]
        retr_q = q_track[na + nc - 2 :]
        pre_q = appr_q[0]
        oMobj_end = carry_obj[-1]

        # Collision checks.
        tres = self._transit(q_cur, pre_q, open_w, oMobj0, group)
        if not tres.ok:
            return tres.failure
        transit_q, tr = tres.q, tres.report
        ap = self._check(appr_q, open_w, oMobj0, held=False, object_table_allowed=True,
                         phase="approach", segments=group)
        if not ap.ok:
            return ap.failure
        def check_carry(deviation=0.0):
            """The carry's collision reports, or the failure of its first colliding chunk
            (``deviation``: one bound, or one per interval of ``carry_q``)."""
            reports = []
            for allowed in (True, False):
                idx = np.flatnonzero(table_ok == allowed)
                if len(idx) == 0:
                    continue
                # contiguous chunks of samples with the same object-table rule
                for chunk in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1):
                    lo, hi = max(chunk[0] - 1, 0), chunk[-1] + 1
                    dev = deviation[lo:hi - 1] if np.ndim(deviation) == 2 else deviation
                    cr = self._check(carry_q[lo:hi], width, carry_obj[lo:hi], held=True,
                                     object_table_allowed=allowed, phase="carry",
                                     segments=group, deviation=dev)
                    if not cr.ok:
                        return cr.failure
                    reports.append(cr)
            return reports

        clear_carry = check_carry()
        if isinstance(clear_carry, MotionFailure):
            return clear_carry
        if release:
            rt = self._check(retr_q, open_w, oMobj_end, held=False,
                             object_table_allowed=True, phase="retreat", segments=group)
            if not rt.ok:
                return rt.failure
        # the grasp works: a shorter way there than round the via points?
        tres = self._faster(tres, open_w, oMobj0, group)
        transit_q, tr = tres.q, tres.report

        # Timing.
        way_there = retimed_transit(
            robot, gi, group, transit_q, open_w, oMobj0,
            lambda qs, **kw: self._check(qs, open_w, oMobj0, held=False,
                                         object_table_allowed=True, phase="transit",
                                         segments=group, **kw),
            tr, appr_q, approach_path, ap, lead=lead)
        phases = [
            *way_there,
            static_phase(robot, "close", gi, group, appr_q[-1], open_w, width, oMobj0,
                         self.grip),
            retimed_path(robot, "carry", gi, group, carry_q, width, None,
                         clear_carry or None, carry_tcp, cand.objMtcp, recheck=check_carry),
        ]
        next_lead = None
        if release:
            phases.append(static_phase(robot, "open", gi, group, carry_q[-1], width, open_w,
                                       oMobj_end, self.grip))
            # timed with the next transit (or alone, when nothing follows)
            next_lead = Lead(retr_q, retreat_path, rt, open_w, oMobj_end, gi, group,
                             lambda qs, **kw: self._check(qs, open_w, oMobj_end, held=False,
                                                          object_table_allowed=True,
                                                          phase="retreat", segments=group,
                                                          **kw))
        # The timed carry must still follow the screws (the time law follows a spline
        # through the joint samples, which may leave the TCP path between them).
        for ph in phases:
            if ph.name == "carry" and ph.max_path_error is not None and (
                    ph.max_path_error[0] > CARRY_TOL_M or ph.max_path_error[1] > CARRY_TOL_RAD):
                return MotionFailure("carry", "tracking", group, None,
                                     f"the timed carry leaves the screw by "
                                     f"{ph.max_path_error[0] * 1e3:.2f} mm / "
                                     f"{ph.max_path_error[1]:.4f} rad (tolerance "
                                     f"{CARRY_TOL_M * 1e3:.0f} mm / {CARRY_TOL_RAD} rad)")
        return phases, retr_q[-1], oMobj_end, next_lead

    def _transit_checks(self, opening, oMobj, group):
        """``(check(qs) -> CollisionReport, valid(q) -> bool)`` of a transit in this scene:
        the dense path check and the one-configuration check, the object at rest."""
        from ..collision import config_checker

        def check(qs):
            return self._check(np.asarray(qs), opening, oMobj, held=False,
                               object_table_allowed=True, phase="transit", segments=group)

        valid = config_checker(self.scene, opening, oMobj, held=False,
                               object_table_allowed=True,
                               margin=self.stages.plan.robot.clearance_margin)
        return check, valid

    def _transit(self, q_cur, pre_q, opening, oMobj, group):
        """A collision-free joint-space transit to the pre-grasp (:func:`transit.plan_transit`).

        Returns:
            The :class:`transit.TransitResult`; not ok when nothing was found (its failure
            says why).
        """
        from ..screws import box_vertices
        from ..transit import plan_transit

        check, valid = self._transit_checks(opening, oMobj, group)
        top = float(box_vertices(oMobj, self.stages.obj.box.extents)[:, 2].max())
        res = plan_transit(self.robot, check, q_cur, pre_q, q_home=self.q_home, top_z=top,
                           opening=opening, seed=len(self.attempts), check_config=valid,
                           segments=group)
        self.transit_methods.append(res.method)
        return res

    def _faster(self, found, opening, oMobj, group):
        """:func:`transit.faster_transit` of ``found`` in this scene."""
        from ..transit import faster_transit

        if found.method in ("straight", "rrtconnect"):
            return found
        check, valid = self._transit_checks(opening, oMobj, group)
        out = faster_transit(self.robot, found, check, valid, seed=len(self.attempts))
        if out is not found:
            self.transit_methods[-1] = out.method
        return out

    def _arm_free(self, opening: float):
        """``valid(q)``: the arm clears itself and the table (the object is left out)."""
        from ..collision import config_checker

        key = round(float(opening), 4)
        if key not in self._arm_checkers:
            away = np.eye(4)
            away[2, 3] = -100.0  # the object far below: only the arm's own pairs count
            self._arm_checkers[key] = config_checker(
                self.scene, opening, away, held=False, object_table_allowed=True,
                margin=self.stages.plan.robot.clearance_margin)
        return self._arm_checkers[key]

    # -- which grasps to try first -----------------------------------------
    def _screen(self, group: tuple[int, ...], grasps: list, release: bool = True,
                strong: bool = False) -> list:
        """:func:`grasp_screen.screen_grasps` on this group; keeps the hints and ways."""
        from ..grasp_screen import screen_grasps

        res = screen_grasps(self.robot, self.segs, group, grasps, self.q_home,
                            self.stages.obj.table_height,
                            self.stages.plan.robot.clearance_margin, release=release,
                            strong=strong)
        for g, q, ways in zip(res.passed, res.hints, res.ways):
            self.hints[id(g)] = q
            self.exits[id(g)] = ways
        self.screened.append({"group": list(group), "grasps": len(grasps),
                              "reachable": len(res.passed), "strong": strong})
        return list(res.passed) + list(res.failed)

    # -- regrasp by putting the object down ---------------------------------
    def _insert_put_down(self, after: int, why: str) -> tuple[int, int] | None:
        """Steps that put the object down after segment ``after`` and lift it back.

        For an object held in the air with a face level (e.g. after a pickup): ``place``
        lowers it straight down onto the table (held by the grasp before), ``lift``
        raises it back (held by the grasp after), so the regrasp happens with the object
        at rest. Both are evaluated with the grasp metric like the plan's segments; a
        cell serves them when its metric is feasible and positive (the object is held).

        Returns:
            The indices of the two inserted segments, or None when the object cannot be
            put down this way (tilted: it would not rest on a face).
        """
        from ..grasp_metric import MetricParams, evaluate_segments
        from ..grasp_poses import graspable_mask
        from ..plan import Motion
        from ..regions import normalize
        from ..screws import box_vertices, plan_segments

        st = self.stages
        ext, table = st.obj.box.extents, st.obj.table_height
        oMp = self.segs[after].end_pose
        tilt = float(np.arccos(np.clip(np.max(np.abs(oMp[2, :3])), -1.0, 1.0)))
        drop = float(box_vertices(oMp, ext)[:, 2].min() - table)
        if tilt > np.radians(3.0) or drop <= 0.005:
            return None
        place, lift = plan_segments(
            [Motion("translate", f"inserted.place_after_{after}", direction=(0.0, 0.0, -1.0),
                    distance=drop),
             Motion("pickup", f"inserted.lift_after_{after}", height=drop)],
            oMp, ext, table)
        import dataclasses

        place = dataclasses.replace(place, kind="place")
        plan = st.plan
        grip = plan.robot.gripper
        params = MetricParams(mass=plan.object.mass, mu=plan.environment.friction.gripper,
                              e_r=grip.e_r, sigma=grip.sigma, f_max=grip.f_max,
                              mu_env=plan.environment.friction.table)
        eta = evaluate_segments(st.candidates, st.obj, [place, lift], params,
                                solver=self.options.metric_solver).eta
        held = np.isfinite(eta) & (eta > 0) & np.asarray(st.candidates.supported)[None]
        eta_n = normalize(np.where(held, eta, -np.inf), st.candidates.supported)
        k = len(self.segs)
        for i, seg in enumerate((place, lift)):
            seg = dataclasses.replace(seg, index=k + i)
            self.segs.append(seg)
        self.regions = np.vstack([self.regions, held])
        self.eta_n = np.vstack([self.eta_n, np.where(held, np.nan_to_num(eta_n, nan=0.0), np.nan)])
        starts = np.stack([place.start_pose, lift.start_pose])
        self.mask = np.vstack([self.mask, graspable_mask(
            st.candidates, starts, ext, table, grip.finger_depth, grip.max_opening)])
        from ..report_data import segment_entry

        for i, seg in enumerate(self.segs[k:]):
            self.inserted.append({"index": k + i, "after": after,
                                  "reason": f"no common grasp the robot can use for the segments before and after "
                                            f"the regrasp, and {why}",
                                  **segment_entry(seg)})
        return k, k + 1

    # -- the whole plan ----------------------------------------------------
    def _merge_unrested(self, group, queue: list, unrest, merges: list, merged_from: dict):
        """``group``, with the next groups of ``queue`` merged in while the object cannot
        be let go at its end.

        A regrasp needs the object at rest on the table: where it is not (in the air, or
        tilted on an edge), the next group is merged in, so that one common grasp serves
        both (with a lower gamma); where the two share no cell, the object is put down and
        lifted again between them instead (:meth:`_insert_put_down`). ``merges`` and
        ``merged_from`` (merged group -> (head, tail, why)) record the merges.
        """
        from ..regions import group_cells, group_gammas

        while queue and unrest(group[-1]) is not None:
            nxt = queue.pop(0)
            merged = group + nxt
            why = unrest(group[-1])
            if not group_cells(self.regions, merged, self.mask).any():
                # No common grasp: put the object down, regrasp it there, lift it again.
                down = self._insert_put_down(group[-1], why)
                if down is not None:
                    place, lift = down
                    group, nxt = group + (place,), (lift,) + nxt
                    queue.insert(0, nxt)
                    continue
            merges.append({"groups": [list(group), list(nxt)], "into": list(merged),
                           "reason": f"no regrasp after segment {group[-1]}: {why}",
                           "gamma": [round(g, 4) for g in
                                     group_gammas(self.regions, merged, self.mask)]})
            merged_from[merged] = (group, nxt, why)
            group = merged
        return group

    def _ordered(self, group, opts) -> list:
        """The group's grasps ordered for the robot (:func:`grasp_order.order_for_robot`),
        each followed by its turned twin."""
        from ..grasp_order import order_for_robot, with_flips
        from ..screws import screw_displace

        carry_poses = [self.segs[group[0]].start_pose] + [
            screw_displace(self.segs[s].screw, self.segs[s].start_pose, f)
            for s in group for f in (0.5, 1.0)]
        return with_flips(order_for_robot(opts, self.segs[group[0]].start_pose,
                                          self.robot.oMbase, carry_poses))

    def _grasps_to_try(self, group, opts, release: bool, can_split: bool) -> list:
        """The group's grasps in the order to try them, as many as may be tried
        (:meth:`_ordered`), those the reach screen passed first. Grasps the screen failed
        are tried only a few times (its seeds are few), and not at all in a group that can
        still be split (the parts are easier)."""
        tries = self._screen(group, self._ordered(group, opts), release=release)
        n_pass = self.screened[-1]["reachable"] if self.screened and tries else 0
        budget = min(self.options.max_grasp_tries,
                     n_pass + (0 if can_split else UNSCREENED_TRIES))
        return tries[:budget]

    def _rescue_tries(self, group, opts, release: bool, tried: list) -> list:
        """When every grasp tried failed in a group that cannot be split: the grasps a
        strong screen passes (:func:`grasp_screen.screen_grasps` with ``strong``: many more
        seeds at every key pose and way, so grasps and ways in or out that the quick
        screen's few seeds missed), not tried yet, at most ``RESCUE_TRIES``."""
        done = {_grasp_key(c) for c in tried}
        passed = self._screen(group, self._ordered(group, opts), release=release, strong=True)
        passed = passed[: self.screened[-1]["reachable"]]
        return [c for c in passed if _grasp_key(c) not in done][:RESCUE_TRIES]

    def _compare_grasps(self, gi, group, tries, q_cur, release: bool, lead, last: bool = False):
        """Try the grasps in order until ``grasp_choices`` work (at most ``choice_tries``
        more after the first that does; ``last_grasp_choices`` and ``last_choice_tries``
        for the ``last`` group).

        Returns:
            ``(found, failures)``: ``(robot time, try index, grasp, try_grasp result)`` of
            each grasp that worked, and the :class:`MotionFailure` of each that did not.
        """
        from ..exceptions import MotionFailure
        from ..phases import failure_dict

        o = self.options
        choices, more = ((o.last_grasp_choices, o.last_choice_tries) if last
                         else (o.grasp_choices, o.choice_tries))
        found, failures, first_ok = [], [], None
        for k, cand in enumerate(tries):
            if first_ok is not None and (len(found) >= choices or k - first_ok > more):
                break
            out = self.try_grasp(gi, group, cand, q_cur, release=release, lead=lead)
            if isinstance(out, MotionFailure):
                failures.append(out)
                self.attempts.append({"group": list(group), "candidate": int(cand.cand_index),
                                      **failure_dict(out)})
                continue
            # a retreat runs into the next transit, which checks it joined: timed alone
            # here only to compare (the last one is timed alone at the end)
            alone = out[3].alone(self.robot, recheck=False) if out[3] is not None else None
            found.append((_robot_time(out, alone), k, cand, out))
            first_ok = k if first_ok is None else first_ok
        return found, failures

    def run(self):
        from ..exceptions import MotionFailure
        from ..grasp_poses import grasp_candidates
        from ..phases import MotionResult, concat_phases
        from ..regions import group_cells, group_gammas
        from ..screws import rest_problem

        st = self.stages
        part = st.executed if st.executed.feasible else st.partition
        queue = [tuple(g) for g in part.groups]
        options_cache = ({tuple(g): opts for g, opts in zip(part.groups, st.grasps)}
                         if st.executed.feasible else {})
        q_cur = self.q_home.copy()
        lead = None  # the last retreat, timed with the next transit
        phases: list = []
        chosen, executed, splits, merges, compared = [], [], [], [], []
        merged_from: dict = {}  # merged group -> (head, tail, why the object can't be let go)
        reason = None
        gi = 0
        ext, table = st.obj.box.extents, st.obj.table_height

        def unrest(seg_index: int) -> str | None:
            """Why the object cannot be let go after segment ``seg_index`` (None: it can)."""
            return rest_problem(self.segs[seg_index].end_pose, ext, table)

        while queue:
            group = self._merge_unrested(queue.pop(0), queue, unrest, merges, merged_from)
            if group not in options_cache:
                inter = group_cells(self.regions, group, self.mask)
                options_cache[group] = grasp_candidates(
                    st.candidates, inter, self.eta_n[list(group)], ext,
                    self.segs[group[0]].start_pose, table,
                    self.grip.finger_depth, self.grip.max_opening, from_below=st.from_below,
                )
            opts = options_cache[group]
            last = not queue
            release = not last or unrest(group[-1]) is None
            can_split = any(unrest(group[k]) is None for k in range(len(group) - 1))
            tries = self._grasps_to_try(group, opts, release, can_split)
            found, failures = self._compare_grasps(gi, group, tries, q_cur, release, lead, last)
            if not found and not can_split and opts:
                rescue = self._rescue_tries(group, opts, release, tries)
                found, more = self._compare_grasps(gi, group, rescue, q_cur, release, lead,
                                                   last)
                failures += more
            if found:
                _, _, cand, result = min(found, key=lambda f: f[:2])
                ph, q_cur, _, lead = result
                phases.extend(ph)
                chosen.append(cand)
                compared.append(tuple((int(c.cand_index), t) for t, _, c, _ in found))
                executed.append(group)
                gi += 1
                continue
            if failures:
                evidence = _summarize(failures)
            else:
                n_cells = int(np.count_nonzero(group_cells(self.regions, group)))
                if n_cells == 0:
                    evidence = ("the regions of the group's segments share no cell: no single "
                                "grasp serves all of them")
                else:
                    evidence = (f"none of the {n_cells} cells of the group's intersection can "
                                f"be grasped (contacts at most {self.grip.finger_depth * 100:.0f}"
                                " cm below the face the fingers come from, no approach from "
                                "below the table)")
            # A merged group that no grasp can do: put the object down between its parts.
            if group in merged_from:
                head, tail, why = merged_from.pop(group)
                down = self._insert_put_down(head[-1], why)
                if down is not None:
                    splits.append({"group": list(group), "into": [list(head) + [down[0]],
                                                                  [down[1]] + list(tail)],
                                   "reason": f"{evidence}; the object is put down between "
                                             f"segments {head[-1]} and {tail[0]} instead",
                                   "gamma": []})
                    queue[:0] = [head + (down[0],), (down[1],) + tail]
                    continue
            # Split where the object can be let go: the last such boundary inside the group.
            cut = [k for k in range(len(group) - 1) if unrest(group[k]) is None]
            if cut:
                k = cut[-1] + 1
                head, tail = group[:k], group[k:]
                splits.append({"group": list(group), "into": [list(head), list(tail)],
                               "reason": evidence,
                               "gamma": [list(group_gammas(self.regions, head, self.mask)),
                                         list(group_gammas(self.regions, tail, self.mask))]})
                queue[:0] = [head, tail]
                continue
            reason = f"group {list(group)}: no feasible grasp among {len(opts)} candidates " \
                     f"({len(failures)} tried): {evidence}"
            if any(m["into"] == list(group) for m in merges):
                reason += ("; the object cannot be let go inside this group, so one grasp must "
                           "serve all of it")
            self.failure = (_most_common(failures) if failures else
                            MotionFailure("grasp", "no_grasp", group, detail=evidence))
            break
        feasible = reason is None
        if feasible and lead is not None:
            phases.append(lead.alone(self.robot))  # the last retreat: nothing follows
        traj = concat_phases(phases) if feasible and phases else None
        return MotionResult(feasible, reason, tuple(phases), tuple(executed), tuple(chosen),
                            tuple(splits), tuple(self.attempts), traj,
                            None if feasible else self.failure, holds_at_end=not release,
                            merges=tuple(merges), inserted=tuple(self.inserted),
                            compared=tuple(compared))


def _rephase(f, phase: str):
    """The same failure, attributed to the phase whose sample failed."""
    from ..exceptions import MotionFailure

    if f is None or f.phase == phase:
        return f
    return MotionFailure(phase, f.cause, f.segments, f.joint, f.detail)


def _most_common(failures):
    """The first failure of the most frequent (phase, cause)."""
    from collections import Counter

    (phase, cause), _ = Counter((f.phase, f.cause) for f in failures).most_common(1)[0]
    return next(f for f in failures if (f.phase, f.cause) == (phase, cause))


def _grasp_key(c) -> tuple:
    """A grasp's identity across screens (each screen works on fresh twin objects)."""
    return (int(c.cand_index), tuple(np.round(c.objMtcp, 6).ravel()))


def _robot_time(out, alone) -> float:
    """Seconds of a planned group: its phases and its retreat timed ``alone`` (or None)."""
    return sum(p.duration for p in out[0]) + (alone.duration if alone is not None else 0.0)


def _summarize(failures) -> str:
    """The most frequent failure cause with its first evidence."""
    from collections import Counter

    counts = Counter((f.phase, f.cause) for f in failures)
    (phase, cause), n = counts.most_common(1)[0]
    first = next(f for f in failures if (f.phase, f.cause) == (phase, cause))
    others = ", ".join(f"{c} in {p} x{k}" for (p, c), k in counts.items() if (p, c) != (phase, cause))
    return f"{cause} in {phase} x{n} (first: {first})" + (f"; also {others}" if others else "")


def plan_motion(stages: Stages, options: RunOptions):
    """Plan the robot motion of every grasp group (DESIGN.md section 6)."""
    return _MotionPlanner(stages, options).run()


def dump_metric(result: RunResult, path: str | Path) -> Path:
    """Write the metric's inputs and raw eta per segment (DESIGN.md section 7, ``--dump-metric``)."""
    from ..grasp_metric import MetricParams
    from ..grasp_metric import dump_metric as _dump

    st = result.stages
    plan = st.plan
    grip = plan.robot.gripper
    params = MetricParams(mass=plan.object.mass, mu=plan.environment.friction.gripper,
                          e_r=grip.e_r, sigma=grip.sigma, f_max=grip.f_max,
                          mu_env=plan.environment.friction.table)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _dump(path, st.candidates, st.obj, st.segments, params, st.metric)
    return path
