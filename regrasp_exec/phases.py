"""The robot motion as phases: their types, their time laws and the 1 kHz trajectory.

A grasp group's motion is ``transit -> approach -> close -> carry -> open -> retreat``
(DESIGN.md, the executive). This module holds what a planned phase is
(:class:`Phase`), what the whole motion is (:class:`MotionResult`), and how a
geometric joint path becomes a phase sampled at 1 kHz (:func:`retiming.retime_path`,
time-optimal and jerk-limited along the path, a smooth finger motion while the arm
rests). The executive decides which phases to plan; this module only builds them.

The robot stops only where the task needs it: before the fingers close or open, where
the carried object's screw changes (a contact change, or a corner of its path), and
at the end of a retreat. The transit does not stop at its via points nor at the
pre-grasp: :func:`retimed_transit` times transit and approach as one motion along a
smooth path through the via points that enters the approach along its tangent,
collision-checks that path itself, and falls back to stopping at the via points when
no rounding of the corners is free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "OPEN_MARGIN_M",
    "MotionResult",
    "Phase",
    "concat_phases",
    "failure_dict",
    "fk_tcp",
    "make_phase",
    "path_error",
    "retimed_p2p",
    "retimed_path",
    "retimed_transit",
    "screw_breaks",
    "static_phase",
]

OPEN_MARGIN_M = 0.02  # fingers open this much wider than the grasp width (when possible)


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

    def to_report(self) -> dict:
        return {
            "merges": list(self.merges),
            "inserted_segments": list(self.inserted),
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
                {"segments": list(g), "cand_index": int(c.cand_index), "width": r_(c.width)}
                for g, c in zip(self.groups, self.chosen_grasps)
            ],
        }



def make_phase(robot, name, gi, group, traj_t, q, gripper, obj, clearance, path_err=None,
               **extra):
    """A feasible :class:`Phase` with its smallest joint margin (``extra``: the other fields)."""
    r = robot
    margin = float(np.min(np.minimum(q - r.q_min, r.q_max - q)))
    return Phase(name, gi, tuple(group), True, traj_t, q, gripper, obj, margin, clearance,
                 path_err, **extra)


def _reports(clearance) -> tuple[float | None, tuple]:
    """``clearance`` as (smallest clearance, collision reports): a number, a report or several."""
    if clearance is None:
        return None, ()
    if isinstance(clearance, (int, float, np.floating)):
        return float(clearance), ()
    reps = tuple(clearance) if isinstance(clearance, (list, tuple)) else (clearance,)
    return (min(float(c.min_clearance) for c in reps) if reps else None), reps


def _coverage(reports, deviation) -> str:
    """The phase's collision coverage from its reports and the executed path's deviation."""
    if not reports:
        return ""
    if all(rep.covers(deviation) for rep in reports):
        return reports[0].coverage
    return f"{reports[0].coverage}, deviation not covered"


def _fractions(r, q, qd, qdd, qddd, dt: float = 0.001) -> tuple[float, float, float]:
    """Peak fractions of the joint limits: the larger of the exact derivatives at the samples
    and the samples' finite differences (which average the derivative between samples)."""
    out = []
    for order, d, lim in ((1, qd, r.v_max), (2, qdd, r.a_max), (3, qddd, r.j_max)):
        peak = float((np.abs(d) / lim).max()) if len(d) else 0.0
        if len(q) > order:
            peak = max(peak, float((np.abs(np.diff(q, n=order, axis=0)) / dt**order / lim).max()))
        out.append(peak)
    return tuple(out)


def _stops(tr) -> int:
    return (len(tr.stops) + 1) if tr.duration > 0 else 0


def retimed_p2p(robot, name, gi, group, qs, opening, oMobj, clearance):
    """A joint-space move through waypoints ``qs``, stopping at each (ruckig per leg)."""
    from .retiming import retime_point_to_point

    r = robot
    ts, qq = [], []
    t_off = 0.0
    ratios = np.zeros(3)
    legs = 0
    for qa, qb in zip(qs[:-1], qs[1:]):
        tr = retime_point_to_point(qa, qb, r.v_max, r.a_max, r.j_max)
        ts.append(tr.t + t_off if not ts else (tr.t + t_off)[1:])
        qq.append(tr.q if len(qq) == 0 else tr.q[1:])
        t_off = float(ts[-1][-1])
        ratios = np.maximum(ratios, tr.ratios)
        legs += tr.duration > 0
    t = np.concatenate(ts)
    q = np.concatenate(qq)
    c, reps = _reports(clearance)
    return make_phase(robot, name, gi, group, t, q, np.full(len(t), opening),
                      np.broadcast_to(oMobj, (len(t), 4, 4)), c, stops=int(legs),
                      limit_fractions=tuple(ratios), coverage=_coverage(reps, 0.0),
                      path_deviation=0.0)


def static_phase(robot, name, gi, group, q, w0, w1, oMobj, grip):
    """The arm at rest while the fingers move from ``w0`` to ``w1`` (m) at ``grip.speed``
    and then rest ``grip.settle_s`` (a :class:`plan.GripperSpec`)."""
    dt = 0.001
    n = int(round(grip.move_time(w0, w1) / dt)) + 1
    t = np.arange(n) * dt
    moving = max(abs(w1 - w0) / grip.speed, dt)
    s = np.minimum(t / moving, 1.0)
    s = s * s * (3 - 2 * s)  # smooth finger motion, then at rest
    return make_phase(robot, name, gi, group, t, np.tile(q, (n, 1)), w0 + (w1 - w0) * s,
                      np.broadcast_to(oMobj, (n, 4, 4)), None, stops=0,
                      limit_fractions=(0.0, 0.0, 0.0), coverage="static", path_deviation=0.0)


def screw_breaks(oMtcp: np.ndarray, tol: float = 1e-3) -> tuple[int, ...]:
    """Sample indices where a TCP path's screw changes (the path is one screw between them).

    Consecutive poses of a constant screw differ by the same spatial twist direction
    (``log(M_{k+1} M_k^-1)`` normalized by its rotation, or its translation when it has
    none); a change of direction by more than ``tol`` is a new screw: the held object's
    contact or its direction of motion changes there, so the robot stops.
    """
    import pinocchio as pin

    M = np.asarray(oMtcp, dtype=float)
    if len(M) < 3:
        return ()
    xi = np.empty((len(M) - 1, 6))
    for k in range(len(M) - 1):
        xi[k] = pin.log6(pin.SE3(M[k + 1] @ np.linalg.inv(M[k]))).vector
    w = np.linalg.norm(xi[:, 3:], axis=1)
    v = np.linalg.norm(xi[:, :3], axis=1)
    scale = np.where(w > 1e-7, w, v)
    moving = scale > 1e-12
    u = np.where(moving[:, None], xi / np.where(moving, scale, 1.0)[:, None], 0.0)
    out = []
    last = None
    for k in range(len(u)):
        if not moving[k]:
            continue
        if last is not None and np.linalg.norm(u[k] - u[last]) > tol:
            out.append(k)  # sample k is where chord k-1 ends and chord k begins
        last = k
    return tuple(out)


def retimed_path(robot, name, gi, group, q_path, opening, oMobj, clearance, tcp_ref, objMtcp):
    """A joint path retimed along itself; the object follows the TCP when ``objMtcp`` is given.

    The robot stops where the reference TCP path ``tcp_ref`` changes screw
    (:func:`screw_breaks`; when it has one pose per sample of ``q_path``). ``clearance`` is
    the smallest clearance (m) or the collision report(s) of the path.
    """
    from .retiming import CORNER_RAD, retime_path

    r = robot
    aligned = tcp_ref is not None and len(tcp_ref) == len(q_path)
    breaks = screw_breaks(tcp_ref) if aligned else ()
    # with the screws known, a kink of the joint path inside one screw is not a stop
    tr = retime_path(q_path, r.v_max, r.a_max, r.j_max, breaks=breaks,
                     corner=None if aligned else CORNER_RAD, q_limits=(r.q_min, r.q_max))
    tcp = fk_tcp(r, tr.q)
    err = path_error(tcp, tcp_ref)
    if objMtcp is None:
        obj = np.broadcast_to(oMobj, (len(tr.t), 4, 4))
    else:
        obj = tcp @ np.linalg.inv(objMtcp)
    c, reps = _reports(clearance)
    return make_phase(robot, name, gi, group, tr.t, tr.q, np.full(len(tr.t), opening), obj,
                      c, err, stops=_stops(tr),
                      limit_fractions=_fractions(r, tr.q, tr.qd, tr.qdd, tr.qddd),
                      coverage=_coverage(reps, tr.deviation),
                      path_deviation=float(tr.deviation.max()))


BLEND_TOLERANCES = (np.inf, 0.1, 0.03)
"""How far (rad) a transit may cut its via-point corners, tried in this order."""
ENTRY_RAD = 0.15
"""The transit enters the approach along the approach's tangent over at most this (rad)."""


def _rounded(W: np.ndarray, tangent: np.ndarray | None, tol: float, q_min, q_max,
             step: float = 0.02):
    """Samples of the polyline ``W`` with its corners rounded within ``tol`` (rad), entering
    its last point along ``tangent`` (an extra vertex behind it, within the joint limits),
    every ``step`` rad or closer."""
    from .retiming import PathGeometry

    W = np.asarray(W, dtype=float)
    if tangent is not None:
        last = np.linalg.norm(W[-1] - W[-2])
        d = W[-1] - W[-2]
        if last > 1e-9 and np.dot(d, tangent) < last * np.cos(0.01):
            # how far back along the tangent before a joint limit (the extra vertex stays inside)
            with np.errstate(divide="ignore", invalid="ignore"):
                room = np.where(tangent > 0, (W[-1] - q_min) / tangent,
                                np.where(tangent < 0, (W[-1] - q_max) / tangent, np.inf))
            delta = max(0.0, min(ENTRY_RAD, 0.5 * last, 0.9 * float(np.min(room))))
            W = np.vstack([W[:-1], W[-1] - delta * tangent, W[-1:]])
    keep = np.concatenate([[True], np.linalg.norm(np.diff(W, axis=0), axis=1) > 1e-9])
    W = W[keep]
    if len(W) < 2:
        return W
    g = PathGeometry.build(W, tol)
    b = g.b[g.b > 0]
    h = min(step, float(b.min()) / 3.0) if len(b) else step
    n = max(2, int(np.ceil(g.length / h)) + 1)
    q = g.evaluate(np.linspace(0.0, g.length, n))[0]
    q[0], q[-1] = W[0], W[-1]
    return q


def retimed_transit(robot, gi, group, qs, opening, oMobj, check, transit_clearance,
                    approach_q, approach_ref, approach_clearance):
    """Transit through the via points ``qs`` and approach ``approach_q``, one motion.

    The robot does not stop at the via points nor at the pre-grasp (``qs[-1] ==
    approach_q[0]``): the transit's corners are rounded (as far as ``BLEND_TOLERANCES``
    allows, first the widest), it enters the approach along the approach's tangent, and
    the spline through transit and approach samples is timed as one path. ``check(qs,
    deviation=...)`` (collision.check_path of this scene, opening and object) checks that
    spline itself (its knots, and the distance of the spline from its chords as the
    deviation). When every rounding collides, the transit stops at each via point and at
    the pre-grasp, on the checked polyline ``qs`` (``transit_clearance`` its report).

    Returns:
        ``[transit phase, approach phase]``.
    """
    from .retiming import retime_path
    from .topp import CubicPath

    r = robot
    W = np.asarray(qs, dtype=float)
    A = np.asarray(approach_q, dtype=float)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(A, axis=0), axis=1) > 1e-12])
    tangent = None
    if keep.sum() >= 2:
        d1 = CubicPath.through(A[keep]).evaluate(np.zeros(1))[1][0]
        tangent = d1 / np.linalg.norm(d1)
    attempts = []
    for tol in BLEND_TOLERANCES if len(W) >= 2 and np.linalg.norm(W[-1] - W[0]) > 1e-9 else ():
        pts = _rounded(W, tangent, tol, r.q_min, r.q_max)
        path = np.vstack([pts, A[1:]])
        tr = retime_path(path, r.v_max, r.a_max, r.j_max, corner=None,
                         q_limits=(r.q_min, r.q_max))
        if np.any(tr.q < r.q_min) or np.any(tr.q > r.q_max):
            attempts.append(f"rounded {tol:.3g} rad: leaves the joint limits")
            continue
        rep = check(path, deviation=tr.deviation)
        attempts.append(f"rounded {tol:.3g} rad: {'free' if rep.ok else rep.failure.detail}")
        if rep.ok:
            # checked with the deviation in its requirement: the spline itself is covered
            return _split_transit(r, gi, group, tr, len(pts) - 1, opening, oMobj, rep, rep,
                                  approach_ref, stops_transit=0, deviation=tr.deviation,
                                  uncovered=np.zeros_like(tr.deviation))
    # Stop at every via point and at the pre-grasp, on the checked polyline.
    path = np.vstack([W, A[1:]])
    tr = retime_path(path, r.v_max, r.a_max, r.j_max, breaks=range(1, len(W)), corner=None,
                     q_limits=(r.q_min, r.q_max))
    import logging

    logging.getLogger(__name__).debug("transit stops at its via points (%s)", "; ".join(attempts))
    return _split_transit(r, gi, group, tr, len(W) - 1, opening, oMobj, transit_clearance,
                          approach_clearance, approach_ref,
                          stops_transit=len(tr.stops), deviation=tr.deviation,
                          uncovered=tr.deviation)


REST_VELOCITY = 5e-3  # rad/s: slower than this on every joint, the arm is at rest


def _rests(q: np.ndarray, dt: float) -> int:
    """How often the arm comes to rest along samples ``q`` (T,7), its start not counted."""
    if len(q) < 2 or np.ptp(q, axis=0).max() <= 1e-9:
        return 0
    qp = np.concatenate([np.repeat(q[:1], 3, axis=0), q, np.repeat(q[-1:], 3, axis=0)])
    rest = (np.abs(qp[2:] - qp[:-2]).max(axis=1) / (2 * dt) < REST_VELOCITY)[2:-2]
    runs = np.flatnonzero(np.diff(np.r_[0, rest.astype(int)]) == 1)
    return int(len(runs) - (1 if rest[0] else 0))


def _split_transit(r, gi, group, tr, k_pre, opening, oMobj, rep_t, rep_a, approach_ref,
                   stops_transit, deviation, uncovered):
    """The transit and approach phases of one trajectory, split where it reaches the pre-grasp."""
    s_pre = float(tr.knots[k_pre])
    k = int(np.clip(np.searchsorted(tr.s, s_pre - 1e-12), 0, len(tr.t) - 1))
    obj = np.broadcast_to(oMobj, (len(tr.t), 4, 4))
    grip = np.full(len(tr.t), opening)
    out = []
    for name, sl, rep, stops in (("transit", slice(0, k + 1), rep_t, stops_transit),
                                 ("approach", slice(k, None), rep_a, 1)):
        t = tr.t[sl] - tr.t[sl][0]
        q = tr.q[sl]
        # a time-optimal law may all but stop in a tight rounded corner, and the via points'
        # stops may fall on either side of the split: count the rests from the samples
        stops = _rests(q, float(tr.t[1] - tr.t[0]) if len(tr.t) > 1 else 1e-3)
        c, reps = _reports(rep)
        err = path_error(fk_tcp(r, q), approach_ref) if name == "approach" else None
        lf = _fractions(r, q, tr.qd[sl], tr.qdd[sl], tr.qddd[sl])
        out.append(make_phase(r, name, gi, group, t, q, grip[sl], obj[sl], c, err, stops=stops,
                              limit_fractions=lf, coverage=_coverage(reps, uncovered),
                              path_deviation=float(np.max(deviation))))
    return out


def fk_tcp(robot, q: np.ndarray) -> np.ndarray:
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


def path_error(tcp: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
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
    # rotation error against the closest segment's rotation, interpolated on SO(3)
    kk = k
    lm = lam[np.arange(len(p)), k]
    Ra = ref[kk, :3, :3]
    Rb = ref[np.minimum(kk + 1, len(ref) - 1), :3, :3]
    R = Ra @ _exp3(lm[:, None] * _log3(np.swapaxes(Ra, 1, 2) @ Rb))
    rot_err = float(np.max(np.linalg.norm(_log3(np.swapaxes(R, 1, 2) @ tcp[:, :3, :3]), axis=1)))
    return pos_err, rot_err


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


