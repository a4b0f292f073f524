"""The executive: the only module that wires the pipeline stages together.

``run_plan`` takes a plan skeleton through every stage of DESIGN.md section 2:
plan -> screws -> point cloud -> grasp metric -> regions -> grasp poses ->
(ScLERP + IK + collision + retiming) -> report. Heavy stages (the robot model,
coal, ruckig, matplotlib, meshcat) are imported only when the run needs them.
"""

from __future__ import annotations

import functools
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .exceptions import InputError
from .plan import Plan, load_plan

logger = logging.getLogger(__name__)

__all__ = ["RunOptions", "RunResult", "run_plan", "check_plan", "write_outputs", "dump_metric", "plan_motion"]

METRIC_SOLVERS = ("fast", "ipopt", "cvxpy")


@dataclass(frozen=True)
class RunOptions:
    """What a run computes.

    Attributes:
        motion: Plan the robot motion (IK, collision, timing) after the partition.
        metric_solver: ``fast`` (default), ``ipopt`` (CasADi reference) or ``cvxpy``.
        max_grasp_tries: Grasps tried per group (each candidate and its flipped twin count
            as two) before the group is split.
        ik_starts: Inverse-kinematics branches tried at each end of a carry.
    """

    motion: bool = True
    metric_solver: str = "fast"
    max_grasp_tries: int = 12
    ik_starts: int = 4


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
    partition: object  # regions.Partition
    grasps: tuple  # per group: list[grasp_poses.GraspCandidate]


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
    from .grasp_metric import make_candidates

    make_candidates(
        obj.box.extents, obj.points_body, plan.robot.gripper.max_opening, plan.grid,
        file=str(plan.path), key_path="object",
    )
    return plan


def _geometry(plan: Plan):
    from .point_cloud import build_object
    from .screws import plan_segments

    obj = build_object(plan.object, plan.environment.table_height)
    segments = plan_segments(
        plan.motions, obj.box.oMb, obj.box.extents, obj.table_height, file=str(plan.path)
    )
    return obj, segments


def _grasp_stages(plan: Plan, options: RunOptions, timings: dict) -> Stages:
    from .grasp_metric import MetricParams, evaluate_segments, make_candidates
    from .grasp_poses import grasp_candidates
    from .regions import grasping_regions, minimal_partition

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
    timings["partition"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    grasps = []
    if partition.feasible:
        for group, inter in zip(partition.groups, partition.intersections):
            grasps.append(
                grasp_candidates(
                    cands, inter, eta_n[list(group)], obj.box.extents,
                    segments[group[0]].start_pose, obj.table_height,
                    grip.finger_depth, grip.max_opening,
                )
            )
    timings["grasps"] = time.perf_counter() - t0
    return Stages(plan, obj, tuple(segments), cands, metric, eta_n, regions, partition, tuple(grasps))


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
        from .report import segment_plot_calls

        early_art = _build_artifacts(stages, None)
        early = (pool.submit(early_art, segment_plot_calls(early_art)), early_art.n_segments)

    motion = None
    if options.motion and stages.partition.feasible:
        t0 = time.perf_counter()
        motion = plan_motion(stages, options)
        timings["motion"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_start

    feasible = bool(stages.partition.feasible) and (motion is None or motion.feasible)
    report = _build_report(stages, motion, options, timings, feasible)
    artifacts = _build_artifacts(stages, motion)
    trajectory = motion.trajectory if motion is not None and motion.feasible else None
    return RunResult(plan, report, artifacts, feasible, trajectory, stages, timings, early)


def _r(x, nd: int = 6):
    """Round floats (and nested lists) for the report; inf/nan become None."""
    if isinstance(x, np.ndarray):
        x = x.tolist()
    if isinstance(x, (list, tuple)):
        return [_r(v, nd) for v in x]
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return round(x, nd) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def _screw_dict(s) -> dict:
    return {
        "axis": _r(s.axis),
        "point": _r(s.point),
        "pitch": "inf" if np.isinf(s.pitch) else _r(s.pitch),
        "angle": _r(s.angle),
        "distance": _r(s.distance),
    }


def _build_report(stages: Stages, motion, options: RunOptions, timings: dict, feasible: bool) -> dict:
    plan, part, segs, cands = stages.plan, stages.partition, stages.segments, stages.candidates
    segments = []
    for i, s in enumerate(segs):
        eta = stages.metric.eta[i]
        segments.append(
            {
                "kind": s.kind,
                "key_path": s.key_path,
                "screw": _screw_dict(s.screw),
                "start_pose": _r(s.start_pose),
                "end_pose": _r(s.end_pose),
                "candidates": int(np.count_nonzero(cands.supported)),
                "feasible_candidates": int(np.count_nonzero(np.isfinite(eta))),
                "region_size": int(np.count_nonzero(stages.regions[i])),
                "eta_range": _r([np.nanmax(np.where(np.isfinite(eta), eta, np.nan))
                                 if np.isfinite(eta).any() else None,
                                 np.nanmin(np.where(np.isfinite(eta), eta, np.nan))
                                 if np.isfinite(eta).any() else None][::-1]),
            }
        )
    groups, chosen, executed = _grasp_choice(stages, motion)
    grasps = [_grasp_entry(segs, group, cand, len(opts), executed)
              for group, cand, opts in zip(groups, chosen, stages.grasps)]
    report = {
        "plan": plan.name,
        "plan_file": str(plan.path),
        "feasible": feasible,
        "reason": None if part.feasible else part.reason,
        "alpha": int(part.alpha) if part.feasible else None,
        "regrasps": int(part.alpha) - 1 if part.feasible else None,
        "table_height": _r(stages.obj.table_height),
        "object": {
            "source": stages.obj.source,
            "points": int(len(stages.obj.points_world)),
            "box_extents": _r(stages.obj.box.extents),
            "box_pose": _r(stages.obj.box.oMb),
            "mass": plan.object.mass,
        },
        "thresholds": {"eta": plan.thresholds.eta, "gamma": plan.thresholds.gamma},
        "partition": [list(g) for g in part.groups] if part.feasible else [],
        "gamma": [_r(list(g), 4) for g in part.gammas] if part.feasible else [],
        "partition_choice": (
            "max-min gamma among minimum-alpha partitions (differs from the greedy one "
            f"{[list(g) for g in part.greedy_groups]})" if part.feasible and part.maxmin
            else "greedy (Algorithm 1); it already maximizes the smallest gamma"
        ),
        "segments": segments,
        "grasps": grasps,
        "metric_solver": stages.metric.solver,
        "motion": motion.to_report() if motion is not None else None,
        "timings_s": {k: round(v, 4) for k, v in timings.items()},
    }
    if motion is not None and not motion.feasible and report["reason"] is None:
        report["reason"] = motion.reason
    return report


def _grasp_choice(stages: Stages, motion):
    """Per partition group, the grasp to report: the one the robot used when the motion
    executed the partition as it is, else the best-ranked candidate (and False)."""
    part = stages.partition
    groups = [tuple(g) for g in part.groups] if part.feasible else []
    if motion is not None and motion.feasible and tuple(motion.groups) == tuple(groups):
        return groups, list(motion.chosen_grasps), True
    return groups, [opts[0] if opts else None for opts in stages.grasps], False


def _grasp_entry(segs, group, cand, n_options: int, executed: bool) -> dict:
    if cand is None:
        return {"segments": list(group), "contacts": None, "ee_pose": None, "width": None,
                "options": n_options, "executed": False}
    oMobj = segs[group[0]].start_pose
    contacts = (oMobj[:3, :3] @ cand.contacts_body.T).T + oMobj[:3, 3]
    return {
        "segments": list(group),
        "contacts": _r(contacts),
        "ee_pose": _r(oMobj @ cand.objMtcp),
        "width": _r(cand.width),
        "options": n_options,
        "executed": executed,
    }


def _build_artifacts(stages: Stages, motion):
    from .report import RunArtifacts

    cands, part, segs = stages.candidates, stages.partition, stages.segments
    poses = np.array([s.start_pose for s in segs] + [segs[-1].end_pose])
    groups, chosen, _ = _grasp_choice(stages, motion)
    grasp_poses = [segs[g[0]].start_pose @ c.objMtcp if c is not None else None
                   for g, c in zip(groups, chosen)]
    widths = [c.width if c is not None else None for g, c in zip(groups, chosen)]
    traj = None
    robot_spec = oMbase = None
    if motion is not None:
        robot_spec = stages.plan.robot
        oMbase = stages.plan.robot_base.matrix()
        if motion.trajectory is not None:
            traj = dict(motion.trajectory)
            traj["phase_names"] = [p.name for p in motion.phases]
            traj["q_min"] = np.array(robot_spec.q_min)
            traj["q_max"] = np.array(robot_spec.q_max)
            traj["v_max"] = np.array(robot_spec.v_max)
    n_inter = part.intersections if part.feasible else np.zeros((0, len(cands.supported)), bool)
    return RunArtifacts(
        plan_name=stages.plan.name,
        points_body=stages.obj.points_body,
        extents=np.asarray(stages.obj.box.extents),
        object_poses=poses,
        table_height=float(stages.obj.table_height),
        segment_kinds=tuple(s.kind for s in segs),
        contacts_body=cands.contacts_body,
        axis=cands.axis,
        cell=cands.cell,
        grid_shape=dict(cands.shape),
        supported=cands.supported,
        eta=stages.metric.eta,
        eta_n=stages.eta_n,
        regions=stages.regions,
        groups=tuple(tuple(g) for g in part.groups) if part.feasible else (),
        intersections=np.asarray(n_inter),
        grasp_poses=tuple(grasp_poses),
        grasp_widths=tuple(widths),
        trajectory=traj,
        robot_spec=robot_spec,
        oMbase=oMbase,
    )


def write_outputs(result: RunResult, out_dir: str | Path, pool=None) -> dict[str, Path]:
    """Write report.json, the human report (Markdown, HTML, PNGs) and trajectory.npz into ``out_dir``.

    Args:
        result: The run.
        out_dir: Output folder (created).
        pool: A :class:`report.PlotPool` to draw the plots in parallel (optional).
    """
    from .report import write_reports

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

GRIPPER_TIME_S = 0.5  # closing or opening the Panda gripper
GOOD_MARGIN_RAD = 0.3  # a tracked path this far from every joint limit is not searched further
TRANSIT_LIFT_M = 0.15  # height of the via points of a transit that must go around
TRANSIT_CLEAR_M = 0.10  # ... and at least this far above the top of the object
OPEN_MARGIN_M = 0.02  # fingers open this much wider than the grasp width (when possible)


@dataclass(frozen=True, eq=False)
class Phase:
    """One phase of the robot motion, retimed.

    Attributes:
        name: ``transit``, ``approach``, ``close``, ``carry``, ``open`` or ``retreat``.
        group: Index of the grasp group it belongs to (in execution order).
        segments: Segment indices of that group.
        ok: Whether the phase is feasible.
        t: (T,) local time (s) at 1 kHz, q: (T,7) arm joints, gripper: (T,) opening (m),
        object_pose: (T,4,4) object in the world.
        min_joint_margin: Smallest distance to a joint limit (rad).
        min_clearance: Smallest distance of a pair that is not allowed to touch (m).
        max_path_error: Largest TCP deviation from the ScLERP path (m, rad), carry/approach/retreat.
        failure: The evidence when not ok.
    """

    name: str
    group: int
    segments: tuple[int, ...]
    ok: bool
    t: np.ndarray
    q: np.ndarray
    gripper: np.ndarray
    object_pose: np.ndarray
    min_joint_margin: float | None = None
    min_clearance: float | None = None
    max_path_error: tuple[float, float] | None = None
    failure: object = None

    @property
    def duration(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0

    def to_report(self) -> dict:
        d = {
            "name": self.name,
            "group": self.group,
            "segments": list(self.segments),
            "ok": self.ok,
            "duration_s": round(self.duration, 4),
            "min_joint_margin": _r(self.min_joint_margin, 5),
            "min_clearance": _r(self.min_clearance, 5),
            "max_path_error": _r(self.max_path_error[0], 7) if self.max_path_error else None,
            "max_path_error_rad": _r(self.max_path_error[1], 7) if self.max_path_error else None,
        }
        if self.failure is not None:
            d["failure"] = _failure_dict(self.failure)
        return d


def _failure_dict(f) -> dict:
    return {"phase": f.phase, "cause": f.cause, "segments": list(f.segments), "joint": f.joint,
            "detail": f.detail, "message": str(f)}


@dataclass(frozen=True, eq=False)
class MotionResult:
    """The whole robot motion.

    Attributes:
        feasible: Every group got a grasp and every phase is feasible.
        reason: Why not (names the phase, the cause, the segments and the joint).
        phases: The phases in execution order (only those of executed groups).
        groups: The groups as executed (after splits).
        chosen_grasps: Per executed group, the grasp used.
        splits: Groups that were split because no grasp worked, with the evidence.
        attempts: Every failed grasp attempt with its failure (evidence).
        trajectory: ``t, q, gripper, phase, object_pose`` at 1 kHz, or None.
        failure: The evidence (phase, cause, segments, joint) when infeasible.
        holds_at_end: The robot keeps holding the object at the end (it would not rest
            stably on the table: in the air, or tilted on an edge).
    """

    feasible: bool
    reason: str | None
    phases: tuple[Phase, ...]
    groups: tuple[tuple[int, ...], ...]
    chosen_grasps: tuple
    splits: tuple[dict, ...]
    attempts: tuple[dict, ...]
    trajectory: dict | None
    failure: object = None
    holds_at_end: bool = False

    def to_report(self) -> dict:
        return {
            "feasible": self.feasible,
            "reason": self.reason,
            "failure": _failure_dict(self.failure) if self.failure is not None else None,
            "holds_object_at_end": self.holds_at_end,
            "duration_s": round(float(self.trajectory["t"][-1]), 4) if self.trajectory else None,
            "groups_executed": [list(g) for g in self.groups],
            "regrasps_executed": max(len(self.groups) - 1, 0),
            "splits": list(self.splits),
            "failed_attempts": len(self.attempts),
            "attempts": list(self.attempts[:20]),
            "phases": [p.to_report() for p in self.phases],
            "grasps_executed": [
                {"segments": list(g), "cand_index": int(c.cand_index), "width": _r(c.width)}
                for g, c in zip(self.groups, self.chosen_grasps)
            ],
        }


def _offset(M: np.ndarray, dz: float) -> np.ndarray:
    """``M`` moved by ``dz`` along its own z axis."""
    T = np.eye(4)
    T[2, 3] = dz
    return M @ T


@functools.lru_cache(maxsize=1)
def _seeds_only_settings():
    """IK settings without the random restarts (ik is imported lazily, so built on first use)."""
    from .ik import IKSettings

    return IKSettings(n_random_seeds=0)


class _MotionPlanner:
    """Plans the phases of every group; holds the robot, the collision scene and the limits."""

    def __init__(self, stages: Stages, options: RunOptions):
        from .collision import build_scene
        from .robots import load_robot

        self.stages = stages
        self.options = options
        plan = stages.plan
        self.robot = load_robot(plan.robot, plan.robot_base.matrix())
        from .screws import box_vertices

        corners_body = box_vertices(np.eye(4), stages.obj.box.extents)
        self.scene = build_scene(self.robot, stages.obj.table_height, corners_body)
        self.q_home = np.array(plan.robot.q_home)
        self.grip = plan.robot.gripper
        self.segs = stages.segments
        self.attempts: list[dict] = []
        self.failure = None  # the evidence of an infeasible motion

    def _check(self, q_path, opening, oMobj, **kwargs):
        """:func:`collision.check_path` in this scene, with the robot's safety margin."""
        from .collision import check_path

        return check_path(self.scene, q_path, opening, oMobj,
                          margin=self.stages.plan.robot.clearance_margin, **kwargs)

    # -- one attempt -------------------------------------------------------
    def try_grasp(self, gi: int, group: tuple[int, ...], cand, q_cur: np.ndarray,
                  release: bool = True):
        """Plan every phase of ``group`` with grasp ``cand``.

        The carry is the constrained part (the TCP must follow the object's screws), and
        the inverse-kinematics branch it starts on decides most joint-limit failures, so
        approach, carry and retreat are tracked as one path whose start configuration
        :func:`ik.plan_path` chooses; the transit to the pre-grasp is a joint-space move
        (with via points when the straight line collides). Then every phase is
        collision-checked and retimed. With ``release=False`` the robot keeps holding the
        object at the end (no open, no retreat).

        Returns:
            ``(phases, q_end, oMobj_end)``, or the :class:`MotionFailure` of the attempt.
        """
        from .ik import plan_path
        from .sclerp import sclerp_path

        segs, robot = self.segs, self.robot
        width = float(cand.width)
        open_w = min(self.grip.max_opening, width + OPEN_MARGIN_M)
        oMobj0 = segs[group[0]].start_pose
        oMpre, oMgrasp = oMobj0 @ cand.objMpre, oMobj0 @ cand.objMtcp

        carry_tcp, carry_obj, table_ok = [], [], []
        for s in group:
            seg = segs[s]
            p = _screw_tcp_path(seg, cand.objMtcp)
            if carry_tcp:
                p = p[1:]
            carry_tcp.append(p)
            carry_obj.append(p @ np.linalg.inv(cand.objMtcp))
            table_ok.append(np.full(len(p), seg.kind in ("pivot", "slide", "pickup")))
        carry_tcp = np.concatenate(carry_tcp)
        carry_obj = np.concatenate(carry_obj)
        table_ok = np.concatenate(table_ok)
        approach_path = sclerp_path(oMpre, oMgrasp)
        oMend = carry_tcp[-1]
        back_dist = float(np.linalg.norm(cand.objMpre[:3, 3] - cand.objMtcp[:3, 3]))
        retreat_path = sclerp_path(oMend, _offset(oMend, -back_dist)) if release else oMend[None]
        # One tracked path: approach, carry, retreat, so that the branch chosen for the
        # carry also leaves room to approach and to retreat.
        whole = np.concatenate([approach_path, carry_tcp[1:], retreat_path[1:]])
        na, nc = len(approach_path), len(carry_tcp)
        seeds = np.array([q_cur, self.q_home])
        # First from the current and home configurations only (cheap, and usually enough),
        # then with the seeded random restarts too.
        tracked = plan_path(robot, whole, seeds, phase="carry", segments=group, opening=width,
                            max_starts=self.options.ik_starts, settings=_seeds_only_settings())
        if not tracked.ok or tracked.min_joint_margin < GOOD_MARGIN_RAD:
            full = plan_path(robot, whole, seeds, phase="carry", segments=group, opening=width,
                             max_starts=self.options.ik_starts)
            if full.ok and (not tracked.ok or full.min_joint_margin > tracked.min_joint_margin):
                tracked = full
            elif not tracked.ok:
                tracked = full
        if not tracked.ok:
            f = tracked.failure
            k = -1 if tracked.failed_index is None else int(tracked.failed_index)
            phase = "approach" if 0 <= k < na else ("retreat" if k >= na + nc - 1 else "carry")
            return _rephase(f, phase)
        appr_q = tracked.q[:na]
        carry_q = tracked.q[na - 1 : na - 1 + nc]
        retr_q = tracked.q[na + nc - 2 :]
        pre_q = appr_q[0]
        oMobj_end = carry_obj[-1]

        # Collision checks.
        transit_q, tr = self._transit(q_cur, pre_q, open_w, oMobj0, group)
        if not tr.ok:
            return tr.failure
        ap = self._check(appr_q, open_w, oMobj0, held=False, object_table_allowed=True,
                         phase="approach", segments=group)
        if not ap.ok:
            return ap.failure
        clear_carry = []
        for allowed in (True, False):
            idx = np.flatnonzero(table_ok == allowed)
            if len(idx) == 0:
                continue
            # contiguous chunks of samples with the same object-table rule
            for chunk in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1):
                lo, hi = max(chunk[0] - 1, 0), chunk[-1] + 1
                cr = self._check(carry_q[lo:hi], width, carry_obj[lo:hi], held=True,
                                 object_table_allowed=allowed, phase="carry", segments=group)
                if not cr.ok:
                    return cr.failure
                clear_carry.append(cr.min_clearance)
        if release:
            rt = self._check(retr_q, open_w, oMobj_end, held=False,
                             object_table_allowed=True, phase="retreat", segments=group)
            if not rt.ok:
                return rt.failure

        # Timing.
        phases = [
            self._retimed_p2p("transit", gi, group, transit_q, open_w, oMobj0, tr.min_clearance),
            self._retimed_path("approach", gi, group, appr_q, open_w, oMobj0, ap.min_clearance,
                               approach_path, None),
            self._static("close", gi, group, appr_q[-1], open_w, width, oMobj0),
            self._retimed_path("carry", gi, group, carry_q, width, None,
                               min(clear_carry) if clear_carry else None, carry_tcp, cand.objMtcp),
        ]
        if release:
            phases += [
                self._static("open", gi, group, carry_q[-1], width, open_w, oMobj_end),
                self._retimed_path("retreat", gi, group, retr_q, open_w, oMobj_end,
                                   rt.min_clearance, retreat_path, None),
        ]
        return phases, retr_q[-1], oMobj_end

    def _transit(self, q_cur, pre_q, opening, oMobj, group):
        """A collision-free joint-space transit to the pre-grasp, with via points if needed.

        Tries, in order: the straight joint-space line; via the home configuration; via a
        hover configuration 0.15 m above the pre-grasp (and 0.1 m above the object's top);
        and lifting the hand the same way first, then the hover. Returns the waypoints and the collision report of the first that
        is free (or of the direct line when none is).
        """
        from .ik import solve_pose

        def check(qs):
            return self._check(np.array(qs), opening, oMobj, held=False,
                               object_table_allowed=True, phase="transit", segments=group)

        first = check([q_cur, pre_q])
        if first.ok:
            return np.array([q_cur, pre_q]), first
        candidates = []
        if not np.allclose(q_cur, self.q_home):
            candidates.append(lambda: [q_cur, self.q_home, pre_q])

        from .screws import box_vertices

        top = float(box_vertices(oMobj, self.stages.obj.box.extents)[:, 2].max())

        def lifted(q):
            M = self.robot.tcp_pose(q)
            M[2, 3] = max(M[2, 3] + TRANSIT_LIFT_M, top + TRANSIT_CLEAR_M)
            sol = solve_pose(self.robot, M, np.array([q]), opening=opening, phase="transit",
                             segments=group, settings=_seeds_only_settings())
            return sol.q if sol.ok else None

        hover = {}

        def via_hover():
            hover.setdefault("q", lifted(pre_q))
            return None if hover["q"] is None else [q_cur, hover["q"], pre_q]

        def via_lift_and_hover():
            up = lifted(q_cur)
            hover.setdefault("q", lifted(pre_q))
            if up is None or hover["q"] is None:
                return None
            return [q_cur, up, hover["q"], pre_q]

        candidates += [via_hover, via_lift_and_hover]
        for make in candidates:
            qs = make()
            if qs is None:
                continue
            rep = check(qs)
            if rep.ok:
                return np.array(qs), rep
        return np.array([q_cur, pre_q]), first

    # -- retiming helpers --------------------------------------------------
    def _phase(self, name, gi, group, traj_t, q, gripper, obj, clearance, path_err=None):
        r = self.robot
        margin = float(np.min(np.minimum(q - r.q_min, r.q_max - q)))
        return Phase(name, gi, tuple(group), True, traj_t, q, gripper, obj, margin, clearance,
                     path_err)

    def _retimed_p2p(self, name, gi, group, qs, opening, oMobj, clearance):
        from .retiming import retime_point_to_point

        r = self.robot
        ts, qq = [], []
        t_off = 0.0
        for qa, qb in zip(qs[:-1], qs[1:]):
            tr = retime_point_to_point(qa, qb, r.v_max, r.a_max, r.j_max)
            ts.append(tr.t + t_off if not ts else (tr.t + t_off)[1:])
            qq.append(tr.q if len(qq) == 0 else tr.q[1:])
            t_off = float(ts[-1][-1])
        t = np.concatenate(ts)
        q = np.concatenate(qq)
        return self._phase(name, gi, group, t, q, np.full(len(t), opening),
                           np.broadcast_to(oMobj, (len(t), 4, 4)), clearance)

    def _static(self, name, gi, group, q, w0, w1, oMobj):
        n = int(round(GRIPPER_TIME_S / 0.001)) + 1
        t = np.arange(n) * 0.001
        s = t / t[-1]
        s = s * s * (3 - 2 * s)  # smooth finger motion
        return self._phase(name, gi, group, t, np.tile(q, (n, 1)), w0 + (w1 - w0) * s,
                           np.broadcast_to(oMobj, (n, 4, 4)), None)

    def _retimed_path(self, name, gi, group, q_path, opening, oMobj, clearance, tcp_ref, objMtcp):
        from .retiming import retime_path

        r = self.robot
        tr = retime_path(q_path, r.v_max, r.a_max, r.j_max)
        tcp = _fk_tcp(r, tr.q)
        err = _path_error(tcp, tcp_ref)
        if objMtcp is None:
            obj = np.broadcast_to(oMobj, (len(tr.t), 4, 4))
        else:
            obj = tcp @ np.linalg.inv(objMtcp)
        return self._phase(name, gi, group, tr.t, tr.q, np.full(len(tr.t), opening), obj,
                           clearance, err)

    # -- the whole plan ----------------------------------------------------
    def run(self) -> MotionResult:
        from .exceptions import MotionFailure
        from .grasp_poses import grasp_candidates
        from .regions import group_gammas

        st = self.stages
        part = st.partition
        queue = [tuple(g) for g in part.groups]
        options_cache = {tuple(g): opts for g, opts in zip(part.groups, st.grasps)}
        q_cur = self.q_home.copy()
        phases: list[Phase] = []
        chosen, executed, splits = [], [], []
        reason = None
        gi = 0
        while queue:
            group = queue.pop(0)
            if group not in options_cache:
                inter = np.logical_and.reduce(st.regions[list(group)], axis=0)
                options_cache[group] = grasp_candidates(
                    st.candidates, inter, st.eta_n[list(group)], st.obj.box.extents,
                    self.segs[group[0]].start_pose, st.obj.table_height,
                    self.grip.finger_depth, self.grip.max_opening,
                )
            opts = options_cache[group]
            if executed:
                why = _resting(self.segs[group[0]].start_pose, st.obj.box.extents,
                               st.obj.table_height)
                if why is not None:
                    reason = (f"regrasp before segment {group[0]} is impossible: the object must "
                              f"rest on the table to be regrasped, but {why}")
                    self.failure = MotionFailure("transit", "no_grasp", group, detail=reason)
                    break
            last = not queue
            release = not last or _resting(self.segs[group[-1]].end_pose, st.obj.box.extents,
                                           st.obj.table_height) is None
            result = None
            failures = []
            ordered = _order_for_robot(opts, self.segs[group[0]].start_pose, self.robot.oMbase)
            for cand in _with_flips(ordered)[: self.options.max_grasp_tries]:
                out = self.try_grasp(gi, group, cand, q_cur, release=release)
                if isinstance(out, MotionFailure):
                    failures.append(out)
                    self.attempts.append({"group": list(group), "candidate": int(cand.cand_index),
                                          **_failure_dict(out)})
                    continue
                result = out
                break
            if result is not None:
                ph, q_cur, _ = result
                phases.extend(ph)
                chosen.append(cand)
                executed.append(group)
                gi += 1
                continue
            if failures:
                evidence = _summarize(failures)
            else:
                n_cells = int(np.count_nonzero(np.logical_and.reduce(st.regions[list(group)], axis=0)))
                evidence = (f"none of the {n_cells} cells of the group's intersection can be grasped "
                            f"(contacts at most {self.grip.finger_depth * 100:.0f} cm below the face "
                            "the fingers come from, no approach from below the table)")
            if len(group) > 1:
                head, tail = group[:-1], group[-1:]
                splits.append({"group": list(group), "into": [list(head), list(tail)],
                               "reason": evidence,
                               "gamma": [list(group_gammas(st.regions, head)),
                                         list(group_gammas(st.regions, tail))]})
                queue[:0] = [head, tail]
                continue
            reason = f"group {list(group)}: no feasible grasp among {len(opts)} candidates " \
                     f"({min(len(opts), self.options.max_grasp_tries)} tried): {evidence}"
            self.failure = (_most_common(failures) if failures else
                            MotionFailure("grasp", "no_grasp", group, detail=evidence))
            break
        feasible = reason is None
        traj = _concat(phases) if feasible and phases else None
        return MotionResult(feasible, reason, tuple(phases), tuple(executed), tuple(chosen),
                            tuple(splits), tuple(self.attempts), traj,
                            None if feasible else self.failure, holds_at_end=not release)


def _resting(oMobj: np.ndarray, extents, table_height: float, tol_m: float = 0.005,
             tol_rad: float = np.radians(3.0)) -> str | None:
    """None when the box rests stably on a face on the table, else why not."""
    from .screws import box_vertices

    z = box_vertices(oMobj, extents)[:, 2]
    if z.min() > table_height + tol_m:
        return f"it is in the air (lowest corner {100 * (z.min() - table_height):.1f} cm above the table)"
    tilt = float(np.arccos(np.clip(np.max(np.abs(oMobj[2, :3])), -1.0, 1.0)))
    if tilt > tol_rad:
        return f"it is tilted by {np.degrees(tilt):.0f} deg (resting on an edge, it would fall)"
    return None


def _rephase(f, phase: str):
    """The same failure, attributed to the phase whose sample failed."""
    from .exceptions import MotionFailure

    if f is None or f.phase == phase:
        return f
    return MotionFailure(phase, f.cause, f.segments, f.joint, f.detail)


def _order_for_robot(opts: list, oMobj: np.ndarray, oMbase: np.ndarray) -> list:
    """Grasps reordered so the first tries cover different approach directions.

    Neighbouring cells with the same approach direction fail for the same kinematic
    reason, so the candidates are grouped by approach direction (in the world, at
    the group's start pose), the groups ordered by how natural the approach is for
    an arm standing at the base (from above first, then horizontal away from the
    base, then the rest), and the groups interleaved best-first. Within a group the
    grasp ranking (metric margin, distance from the region's border) is kept.
    """
    if not opts:
        return []
    radial = oMobj[:2, 3] - oMbase[:2, 3]
    radial = radial / (np.linalg.norm(radial) or 1.0)
    groups: dict[tuple, list] = {}
    for c in opts:
        a = oMobj[:3, :3] @ c.approach_body
        groups.setdefault(tuple(np.round(a, 1)), []).append(c)

    def natural(key: tuple) -> float:
        a = np.array(key)
        return 2.0 * max(-a[2], 0.0) + float(np.dot(a[:2], radial))

    order = sorted(groups, key=lambda k: (-natural(k), k))
    out = []
    for rank in range(max(len(v) for v in groups.values())):
        out.extend(groups[k][rank] for k in order if rank < len(groups[k]))
    return out


def _with_flips(opts: list) -> list:
    """Each grasp followed by its twin turned by pi about the approach axis.

    The Panda's fingers are symmetric, so both are the same physical grasp, but
    they put the wrist on different inverse-kinematics branches.
    """
    import dataclasses

    Rz = np.diag([-1.0, -1.0, 1.0, 1.0])
    out = []
    for c in opts:
        out.append(c)
        out.append(dataclasses.replace(c, objMtcp=c.objMtcp @ Rz, objMpre=c.objMpre @ Rz))
    return out


def _most_common(failures):
    """The first failure of the most frequent (phase, cause)."""
    from collections import Counter

    (phase, cause), _ = Counter((f.phase, f.cause) for f in failures).most_common(1)[0]
    return next(f for f in failures if (f.phase, f.cause) == (phase, cause))


def _summarize(failures) -> str:
    """The most frequent failure cause with its first evidence."""
    from collections import Counter

    counts = Counter((f.phase, f.cause) for f in failures)
    (phase, cause), n = counts.most_common(1)[0]
    first = next(f for f in failures if (f.phase, f.cause) == (phase, cause))
    others = ", ".join(f"{c} in {p} x{k}" for (p, c), k in counts.items() if (p, c) != (phase, cause))
    return f"{cause} in {phase} x{n} (first: {first})" + (f"; also {others}" if others else "")


def _screw_tcp_path(seg, objMtcp: np.ndarray, max_step_m: float = 0.01,
                    max_step_rad: float = 0.02) -> np.ndarray:
    """TCP poses (T,4,4) of a held object following its segment's constant screw exactly.

    Sampled so that the TCP moves at most ``max_step_m`` / ``max_step_rad`` between
    samples; unlike a ScLERP between the end poses this is also right for angles > pi.
    """
    from .screws import screw_displace

    sc = seg.screw
    p = (seg.start_pose @ objMtcp)[:3, 3]
    if sc.is_translation:
        length, angle = abs(sc.distance), 0.0
    else:
        d = p - sc.point
        radius = np.linalg.norm(d - np.dot(d, sc.axis) * sc.axis)
        angle = abs(sc.angle)
        length = angle * np.hypot(radius, sc.pitch if np.isfinite(sc.pitch) else 0.0)
    n = max(1, int(np.ceil(max(length / max_step_m, angle / max_step_rad))))
    return np.array([screw_displace(sc, seg.start_pose, k / n) @ objMtcp for k in range(n + 1)])


def _fk_tcp(robot, q: np.ndarray) -> np.ndarray:
    """TCP poses (T,4,4) for arm configurations (T,7)."""
    import pinocchio as pin

    model, data = robot.model, robot.model.createData()
    full = np.tile(pin.neutral(model), (len(q), 1))
    full[:, robot.arm_q_idx] = q
    out = np.empty((len(q), 4, 4))
    fid = robot.tcp_frame_id
    for k in range(len(q)):
        pin.forwardKinematics(model, data, full[k])
        out[k] = pin.updateFramePlacement(model, data, fid).homogeneous
    return out


def _path_error(tcp: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """Largest distance (m, rad) of the TCP poses from the reference polyline of poses."""
    p = tcp[:, :3, 3]
    a, b = ref[:-1, :3, 3], ref[1:, :3, 3]
    if len(ref) == 1:
        a, b = ref[:, :3, 3], ref[:, :3, 3]
    ab = b - a
    L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    # distance of every sample to every polyline segment (T x K); K is small (path samples)
    ap = p[:, None, :] - a[None, :, :]
    lam = np.clip(np.einsum("tkj,kj->tk", ap, ab) / L2, 0.0, 1.0)
    proj = a[None] + lam[..., None] * ab[None]
    d = np.linalg.norm(p[:, None, :] - proj, axis=2)
    k = np.argmin(d, axis=1)
    pos_err = float(np.max(d[np.arange(len(p)), k]))
    # rotation error against the nearer end of the closest segment, interpolated on SO(3)
    import pinocchio as pin

    rot_err = 0.0
    for t in range(0, len(p), max(1, len(p) // 400)):
        kk, lm = k[t], lam[t, k[t]]
        Ra = ref[kk, :3, :3]
        Rb = ref[min(kk + 1, len(ref) - 1), :3, :3]
        R = Ra @ pin.exp3(lm * pin.log3(Ra.T @ Rb))
        rot_err = max(rot_err, float(np.linalg.norm(pin.log3(R.T @ tcp[t, :3, :3]))))
    return pos_err, rot_err


def _concat(phases: list[Phase]) -> dict:
    """Concatenate the phases into one 1 kHz trajectory."""
    ts, qs, gs, ph, obj = [], [], [], [], []
    t_off = 0.0
    for i, p in enumerate(phases):
        sl = slice(1, None) if ts else slice(None)
        ts.append(p.t[sl] + t_off)
        qs.append(p.q[sl])
        gs.append(p.gripper[sl])
        ph.append(np.full(len(p.t[sl]), i, dtype=np.int32))
        obj.append(np.asarray(p.object_pose)[sl])
        t_off = float(ts[-1][-1]) if len(ts[-1]) else t_off
    t = np.concatenate(ts)
    # re-grid on exact 1 ms steps (phase durations are whole milliseconds already)
    t = np.round(t, 6)
    return {
        "t": t,
        "q": np.concatenate(qs),
        "gripper": np.concatenate(gs),
        "phase": np.concatenate(ph),
        "object_pose": np.concatenate(obj),
    }


def plan_motion(stages: Stages, options: RunOptions) -> MotionResult:
    """Plan the robot motion of every grasp group (DESIGN.md section 6)."""
    return _MotionPlanner(stages, options).run()


def dump_metric(result: RunResult, path: str | Path) -> Path:
    """Write the metric's inputs and raw eta per segment (DESIGN.md section 7, ``--dump-metric``)."""
    from .grasp_metric import MetricParams
    from .grasp_metric import dump_metric as _dump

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
