"""The robot motion as phases: their types, their time laws and the 1 kHz trajectory.

A grasp group's motion is ``transit -> approach -> close -> carry -> open -> retreat``
(DESIGN.md, the executive). This module holds what a planned phase is
(:class:`Phase`), what the whole motion is (:class:`MotionResult`) and how phases
join into the 1 kHz trajectory; :mod:`.phase_timing` builds a phase from a geometric
joint path (:func:`retiming.retime_path`, time-optimal and jerk-limited along the path)
or from the fingers' move while the arm rests. The executive decides which phases to
plan; these modules only build them.

The robot stops only where the task needs it: before the fingers close or open, and
where the carried object's screw changes (a contact change, or a corner of its path).
The motion from one grasp to the next (retreat, transit, approach) is timed as one
in :mod:`transit_timing`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .memo import by_value

__all__ = [
    "CLOSE_FROM_M",
    "OPEN_MARGIN_M",
    "clearance_reports",
    "coverage_label",
    "limit_fraction_peaks",
    "MotionResult",
    "Phase",
    "concat_phases",
    "failure_dict",
    "fk_tcp",
    "make_phase",
    "path_error",
]

NOT_COVERED = "deviation not covered"  # the label's tail when the spline is not covered
OPEN_MARGIN_M = 0.02  # fingers open this much wider than the grasp width (when possible)
CLOSE_FROM_M = 0.002  # the fingers close to this much wider than the grasp while approaching
MEMO_SIZE = 24  # results of fk_tcp, path_error (and the phases' screw_breaks, fractions) kept


def r_(x, nd: int = 6):
    """Round floats (and nested lists) for the report; inf/nan become None."""
    if isinstance(x, np.ndarray):
        x = x.tolist()
    if isinstance(x, (list, tuple)):
        return [r_(v, nd) for v in x]
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return round(x, nd) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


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
        stops: How often the arm comes to rest in the phase, its end included (its
            start is the previous phase's end); 0 for a phase where it never moves.
        limit_fractions: Peak fraction of the joint velocity, acceleration and jerk limits.
        coverage: How the motion between collision-checked configurations is covered:
            ``swept-bound`` (collision.check_path's bound, the executed path included),
            ``swept-bound, deviation not covered`` (the executed spline may stray further
            from the checked path than the clearance guarantees), ``static`` (the arm does
            not move; its configuration is checked with the neighbouring phases).
        path_deviation: Largest distance of the executed joint path from the checked one (rad).
        torque_fraction: Peak planned (inverse-dynamics) |tau| / effort limit over its
            joints, as the time law bounded it (:mod:`.torque`); None when not computed.
        grip_fraction: Carrying: peak planned torque about the closing line (the held
            object's gravity and inertia) / the pads' torsional capacity; else None.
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
    stops: int = 0
    limit_fractions: tuple[float, float, float] | None = None
    coverage: str = ""
    path_deviation: float | None = None
    torque_fraction: float | None = None
    grip_fraction: float | None = None

    @property
    def duration(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0

    @property
    def covered(self) -> bool:
        """Whether the collision check covers the executed motion (:func:`coverage_label`)."""
        return not self.coverage.endswith(NOT_COVERED)

    def to_report(self) -> dict:
        d = {
            "name": self.name,
            "group": self.group,
            "segments": list(self.segments),
            "ok": self.ok,
            "duration_s": round(self.duration, 4),
            "min_joint_margin": r_(self.min_joint_margin, 5),
            "min_clearance": r_(self.min_clearance, 5),
            "max_path_error": r_(self.max_path_error[0], 7) if self.max_path_error else None,
            "max_path_error_rad": r_(self.max_path_error[1], 7) if self.max_path_error else None,
            "stops": int(self.stops),
            "peak_velocity_fraction": r_(lf[0], 4) if (lf := self.limit_fractions) else None,
            "peak_acceleration_fraction": r_(lf[1], 4) if lf else None,
            "peak_jerk_fraction": r_(lf[2], 4) if lf else None,
            "collision_coverage": self.coverage,
            "path_deviation_rad": r_(self.path_deviation, 7),
            "peak_torque_fraction": r_(self.torque_fraction, 4),
            "peak_grip_torsion_fraction": r_(self.grip_fraction, 4),
        }
        if self.failure is not None:
            d["failure"] = failure_dict(self.failure)
        return d


def failure_dict(f) -> dict:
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
        compared: Per executed group, the feasible grasps compared and their robot time
            (``(cand_index, seconds)``; the fastest was kept).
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
    merges: tuple[dict, ...] = ()
    inserted: tuple[dict, ...] = ()
    #: groups whose regions' intersection has no holdable cell, grasped on a common cell of
    #: positive metric instead: {"group", "cells", "reason"}
    weak_grasps: tuple[dict, ...] = ()
    compared: tuple = ()
    #: grasps that worked only on another way in or out than the screen's, or a shorter one:
    #: {"group", "candidate", "failed", "way_in", "way_out", "distance_in_m", "distance_out_m"}
    other_ways: tuple[dict, ...] = ()

    def to_report(self) -> dict:
        return {
            "merges": list(self.merges),
            "inserted_segments": list(self.inserted),
            "weak_grasps": list(self.weak_grasps),
            "other_ways": list(self.other_ways),
            "feasible": self.feasible,
            "reason": self.reason,
            "failure": failure_dict(self.failure) if self.failure is not None else None,
            "holds_object_at_end": self.holds_at_end,
            "duration_s": round(float(self.trajectory["t"][-1]), 4) if self.trajectory else None,
            "groups_executed": [list(g) for g in self.groups],
            "regrasps_executed": max(len(self.groups) - 1, 0),
            "splits": list(self.splits),
            "failed_attempts": len(self.attempts),
            "attempts": list(self.attempts[:20]),
            "phases": [p.to_report() for p in self.phases],
            "grasps_executed": [
                {"segments": list(g), "cand_index": int(c.cand_index), "width": r_(c.width),
                 "compared": [{"cand_index": int(i), "robot_time_s": round(float(t), 4)}
                              for i, t in (self.compared[k] if k < len(self.compared) else ())]}
                for k, (g, c) in enumerate(zip(self.groups, self.chosen_grasps))
            ],
        }



def make_phase(robot, name, gi, group, traj_t, q, gripper, obj, clearance, path_err=None,
               **extra):
    """A feasible :class:`Phase` with its smallest joint margin (``extra``: the other fields)."""
    r = robot
    margin = float(np.min(np.minimum(q - r.q_min, r.q_max - q)))
    return Phase(name, gi, tuple(group), True, traj_t, q, gripper, obj, margin, clearance,
                 path_err, **extra)


def clearance_reports(clearance) -> tuple[float | None, tuple]:
    """``clearance`` as (smallest clearance, collision reports): a number, a report or several."""
    if clearance is None:
        return None, ()
    if isinstance(clearance, (int, float, np.floating)):
        return float(clearance), ()
    reps = tuple(clearance) if isinstance(clearance, (list, tuple)) else (clearance,)
    return (min(float(c.min_clearance) for c in reps) if reps else None), reps


def coverage_label(reports, deviation) -> str:
    """The phase's collision coverage from its reports and the executed path's deviation."""
    if not reports:
        return ""
    if all(rep.covers(deviation) for rep in reports):
        return reports[0].coverage
    return f"{reports[0].coverage}, {NOT_COVERED}"


def limit_fraction_peaks(r, q, qd, qdd, qddd, dt: float = 0.001) -> tuple[float, float, float]:
    """Peak fractions of the joint limits: the larger of the exact derivatives at the samples
    and the samples' finite differences (which average the derivative between samples)."""
    out = []
    for order, d, lim in ((1, qd, r.v_max), (2, qdd, r.a_max), (3, qddd, r.j_max)):
        peak = float((np.abs(d) / lim).max()) if len(d) else 0.0
        if len(q) > order:
            peak = max(peak, float((np.abs(np.diff(q, n=order, axis=0)) / dt**order / lim).max()))
        out.append(peak)
    return tuple(out)


@by_value(MEMO_SIZE, owner=True)
def fk_tcp(robot, q: np.ndarray) -> np.ndarray:
    """TCP poses (T,4,4) for arm configurations (T,7)."""
    import pinocchio as pin

    model, data = robot.model, robot.model.createData()
    full = np.tile(pin.neutral(model), (len(q), 1))
    full[:, robot.arm_q_idx] = q
    out = np.empty((len(q), 4, 4))
    fid = robot.tcp_frame_id
    fk, place = pin.forwardKinematics, pin.updateFramePlacement
    for k, qk in enumerate(full):
        fk(model, data, qk)
        out[k] = place(model, data, fid).homogeneous
    return out


PATH_ERROR_BLOCK = 8  # polyline segments per bounding sphere in :func:`path_error`
PATH_ERROR_ROWS = 64  # TCP samples per chunk in :func:`path_error`
PATH_ERROR_EPS = 1e-9  # m: a sphere's distance bounds widened by this (their rounding)


@by_value(MEMO_SIZE)
def path_error(tcp: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """Largest distance (m, rad) of the TCP poses from the reference polyline of poses.

    Each sample's nearest segment (the first of the nearest) and its point there are those
    of the distance to every segment; they are computed only for the segments that may be
    nearest: a run of :data:`PATH_ERROR_BLOCK` segments lies in a sphere, whose centre's
    distance less and plus its radius bound the distance to any of them, and a run whose
    lower bound exceeds a sample's least upper bound holds none of its nearest segments.
    The distances computed are those of :func:`_segment_distances` on every segment, the
    same numbers (``tests/timing/test_path_error.py``)."""
    p = tcp[:, :3, 3]
    a, b = ref[:-1, :3, 3], ref[1:, :3, 3]
    if len(ref) == 1:
        a, b = ref[:, :3, 3], ref[:, :3, 3]
    ab = b - a
    L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    K = len(a)
    k = np.empty(len(p), dtype=int)
    dk = np.empty(len(p))
    lm = np.empty(len(p))
    if K <= 2 * PATH_ERROR_BLOCK:
        cols = None
    else:
        centre, radius, cols = _runs(a, b)
    for r0 in range(0, len(p), PATH_ERROR_ROWS):
        rows = slice(r0, min(r0 + PATH_ERROR_ROWS, len(p)))
        pr = p[rows]
        if cols is None:
            sel = np.arange(K)
        else:
            dc = np.linalg.norm(pr[:, None, :] - centre[None], axis=2)  # (n, runs)
            upper = (dc + radius).min(axis=1)
            maybe = ((dc - radius) <= (upper + PATH_ERROR_EPS)[:, None]).any(axis=0)
            sel = np.concatenate([cols[j] for j in np.flatnonzero(maybe)])
        d, lam = _segment_distances(pr, a[sel], ab[sel], L2[sel])
        kk = np.argmin(d, axis=1)
        n = np.arange(len(pr))
        k[rows], dk[rows], lm[rows] = sel[kk], d[n, kk], lam[n, kk]
    pos_err = float(np.max(dk))
    # rotation error against the closest segment's rotation, interpolated on SO(3)
    Ra = ref[k, :3, :3]
    Rb = ref[np.minimum(k + 1, len(ref) - 1), :3, :3]
    R = Ra @ _exp3(lm[:, None] * _log3(np.swapaxes(Ra, 1, 2) @ Rb))
    rot_err = float(np.max(np.linalg.norm(_log3(np.swapaxes(R, 1, 2) @ tcp[:, :3, :3]), axis=1)))
    return pos_err, rot_err


def _runs(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, list]:
    """The runs of :data:`PATH_ERROR_BLOCK` consecutive segments from ``a`` to ``b`` (K,3):
    the centre (R,3) and radius (R,) of a sphere holding each run (every segment end of
    the run within the radius), and each run's segment indices."""
    starts = np.arange(0, len(a), PATH_ERROR_BLOCK)
    ends = np.minimum(starts + PATH_ERROR_BLOCK, len(a))
    pts = np.concatenate([a, b[-1:]])  # segment k runs from pts[k] to pts[k + 1]
    centre = np.array([0.5 * (pts[s:e + 1].min(axis=0) + pts[s:e + 1].max(axis=0))
                       for s, e in zip(starts, ends)])
    radius = np.array([np.linalg.norm(pts[s:e + 1] - c, axis=1).max()
                       for s, e, c in zip(starts, ends, centre)])
    return centre, radius, [np.arange(s, e) for s, e in zip(starts, ends)]


def _segment_distances(p: np.ndarray, a: np.ndarray, ab: np.ndarray, L2: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Distances (T,K) of the points ``p`` (T,3) to the segments from ``a`` (K,3) along
    ``ab`` (K,3) (``L2`` their squared lengths, at least 1e-18), and the fractions (T,K)
    along each segment of the nearest points."""
    ap = p[:, None, :] - a[None, :, :]
    lam = np.clip(np.einsum("tkj,kj->tk", ap, ab) / L2, 0.0, 1.0)
    proj = a[None] + lam[..., None] * ab[None]
    return np.linalg.norm(p[:, None, :] - proj, axis=2), lam


def _log3(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (N,3) of rotations (N,3,3) (angles below pi)."""
    c = np.clip((np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    th = np.arccos(c)
    w = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    sn = np.sin(th)
    f = np.where(sn > 1e-9, th / (2.0 * np.where(sn > 1e-9, sn, 1.0)), 0.5 + th**2 / 12.0)
    return w * f[:, None]


def _exp3(w: np.ndarray) -> np.ndarray:
    """Rotations (N,3,3) of rotation vectors (N,3) (Rodrigues)."""
    th = np.linalg.norm(w, axis=1)
    K = np.zeros((len(w), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    safe = np.where(th > 1e-9, th, 1.0)
    a = np.where(th > 1e-9, np.sin(th) / safe, 1.0 - th**2 / 6.0)
    b = np.where(th > 1e-9, (1.0 - np.cos(th)) / safe**2, 0.5 - th**2 / 24.0)
    return np.eye(3) + a[:, None, None] * K + b[:, None, None] * (K @ K)


def concat_phases(phases: list[Phase]) -> dict:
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


