"""The time laws of the phases: a geometric joint path (or the fingers' move while the arm
rests) becomes a :class:`phases.Phase` sampled at 1 kHz.

:func:`retimed_path` times a path along itself (:func:`retiming.retime_path`: time-optimal
and jerk-limited), stopping where the reference TCP path changes screw
(:func:`screw_breaks`: the held object's contact or direction changes), and checks the timed
spline again when the collision reports do not cover how far it strays; :func:`retimed_p2p`
stops at each waypoint (ruckig per leg); :func:`static_phase` is the fingers' move with the
arm at rest.
"""

from __future__ import annotations

import numpy as np

from .memo import by_value
from .phases import (
    MEMO_SIZE,
    clearance_reports,
    coverage_label,
    fk_tcp,
    limit_fraction_peaks,
    make_phase,
    path_error,
)

__all__ = ["retimed_duration", "retimed_p2p", "retimed_path", "screw_breaks", "static_duration",
           "static_phase"]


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
    c, reps = clearance_reports(clearance)
    return make_phase(robot, name, gi, group, t, q, np.full(len(t), opening),
                      np.broadcast_to(oMobj, (len(t), 4, 4)), c, stops=int(legs),
                      limit_fractions=tuple(ratios), coverage=coverage_label(reps, 0.0),
                      path_deviation=0.0)


STATIC_DT = 0.001  # s: the samples of a static phase


def _static_samples(grip, w0: float, w1: float) -> int:
    return int(round(grip.move_time(w0, w1) / STATIC_DT)) + 1


def static_duration(grip, w0: float, w1: float) -> float:
    """The duration (s) of :func:`static_phase`'s phase from ``w0`` to ``w1``, without the
    phase (the same float as its ``duration``)."""
    return float((np.arange(_static_samples(grip, w0, w1)) * STATIC_DT)[-1])


def static_phase(robot, name, gi, group, q, w0, w1, oMobj, grip):
    """The arm at rest while the fingers move from ``w0`` to ``w1`` (m), their rate at most
    ``grip.speed`` (a trapezoidal profile, :meth:`plan.GripperSpec.opening_at`), and then
    rest ``grip.settle_s``."""
    dt = STATIC_DT
    n = _static_samples(grip, w0, w1)
    t = np.arange(n) * dt
    return make_phase(robot, name, gi, group, t, np.tile(q, (n, 1)), grip.opening_at(w0, w1, t),
                      np.broadcast_to(oMobj, (n, 4, 4)), None, stops=0,
                      limit_fractions=(0.0, 0.0, 0.0), coverage="static", path_deviation=0.0)


@by_value(MEMO_SIZE)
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
    # (the inverses and products of all samples at once: each the same numbers as alone)
    steps = M[1:] @ np.linalg.inv(M[:-1])
    xi = np.empty((len(M) - 1, 6))
    log6, SE3 = pin.log6, pin.SE3
    for k, step in enumerate(steps):
        xi[k] = log6(SE3(step)).vector
    w = np.linalg.norm(xi[:, 3:], axis=1)
    v = np.linalg.norm(xi[:, :3], axis=1)
    scale = np.where(w > 1e-7, w, v)
    moving = scale > 1e-12
    u = np.where(moving[:, None], xi / np.where(moving, scale, 1.0)[:, None], 0.0)
    # a moving chord that turns by more than ``tol`` from the moving one before it starts a
    # new screw (sample k is where chord k-1 ends and chord k begins): the turns of all at
    # once, each within rounding of np.linalg.norm's; those that near ``tol`` computed
    # again as np.linalg.norm, one by one
    k = np.flatnonzero(moving)
    d_u = u[k[1:]] - u[k[:-1]]
    turn = np.sqrt(np.einsum("ij,ij->i", d_u, d_u))
    near = np.flatnonzero((np.abs(turn - tol) <= 1e-9 * tol) | (turn <= 1e-150))
    turn[near] = [np.linalg.norm(d_u[i]) for i in near]
    return tuple(int(i) for i in k[1:][turn > tol])


def _time_law(robot, q_path, tcp_ref, bound):
    """The time law of :func:`retimed_path` (stops where ``tcp_ref`` changes screw)."""
    from .retiming import CORNER_RAD, retime_path

    r = robot
    aligned = tcp_ref is not None and len(tcp_ref) == len(q_path)
    breaks = screw_breaks(tcp_ref) if aligned else ()
    # with the screws known, a kink of the joint path inside one screw is not a stop
    return retime_path(q_path, r.v_max, r.a_max, r.j_max, breaks=breaks,
                       corner=None if aligned else CORNER_RAD, q_limits=(r.q_min, r.q_max),
                       torque=bound)


def retimed_duration(robot, q_path, tcp_ref, payload=None) -> float:
    """The duration (s) of :func:`retimed_path`'s phase of ``q_path``, without the phase (its
    time law is kept: the phase made after it takes it from :func:`retiming.retime_path`)."""
    from .torque import torque_bound

    t = _time_law(robot, q_path, tcp_ref, torque_bound(robot, payload)).t
    return float(t[-1]) if len(t) else 0.0


def retimed_path(robot, name, gi, group, q_path, opening, oMobj, clearance, tcp_ref, objMtcp,
                 recheck=None, fingers=None, payload=None):
    """A joint path retimed along itself; the object follows the TCP when ``objMtcp`` is given.

    The robot stops where the reference TCP path ``tcp_ref`` changes screw
    (:func:`screw_breaks`; when it has one pose per sample of ``q_path``). ``clearance`` is
    the smallest clearance (m) or the collision report(s) of the path.

    ``recheck(deviation) -> reports | MotionFailure``: when the collision reports do not
    cover how far the timed spline strays from the checked samples (``deviation``, rad per
    joint and interval between two samples, (M-1,7)), the path is checked again with that
    deviation in every requirement. When that check passes, the phase is ``swept-bound``;
    when not (the bound with the deviation is weaker than a clearance of a fraction of a
    millimetre), the phase keeps the first reports and says ``deviation not covered``.

    ``fingers(t) -> openings`` (m at times t, s from the phase's start): the fingers move
    while the arm does; the path is then always checked again, by ``recheck(deviation,
    opening=...)`` at the opening each sample has when the timed arm passes it, and its
    failure is returned instead of a phase when that check fails.

    ``payload`` (:class:`.torque.Payload`): the object held in the hand; the time law keeps
    the inverse-dynamics torques of the arm with it (or without anything held) within
    :data:`.torque.TORQUE_SHARE` of the effort limits.
    """
    from .torque import torque_bound

    r = robot
    bound = torque_bound(r, payload)
    tr = _time_law(r, q_path, tcp_ref, bound)
    tcp = fk_tcp(r, tr.q)
    err = path_error(tcp, tcp_ref)
    if objMtcp is None:
        obj = np.broadcast_to(oMobj, (len(tr.t), 4, 4))
    else:
        obj = tcp @ np.linalg.inv(objMtcp)
    c, reps = clearance_reports(clearance)
    uncovered = tr.deviation  # how far the spline strays beyond what the reports cover
    width = np.full(len(tr.t), opening)
    if fingers is not None:
        t_in = np.interp(tr.knots, tr.s, tr.t)  # when the timed path passes each sample
        again = recheck(tr.interval_deviation if tr.interval_deviation is not None
                        else tr.deviation, opening=fingers(t_in))
        if not isinstance(again, (list, tuple)):
            return again
        c, reps = clearance_reports(list(again))
        uncovered = np.zeros_like(tr.deviation)
        width = fingers(tr.t)
    elif recheck is not None and reps and not all(rep.covers(uncovered) for rep in reps):
        again = recheck(tr.interval_deviation if tr.interval_deviation is not None
                        else tr.deviation)
        if isinstance(again, (list, tuple)):
            # checked with the deviation in every requirement: the spline itself is covered
            c, reps = clearance_reports(list(again))
            uncovered = np.zeros_like(tr.deviation)
        # else: the bound with the deviation is too weak somewhere (a finger sliding out
        # a fraction of a millimetre from the object): the phase says it is not covered
    effort, grip = bound.fractions(tr.q, tr.qd, tr.qdd)
    return make_phase(robot, name, gi, group, tr.t, tr.q, width, obj, c, err, stops=_stops(tr),
                      limit_fractions=limit_fraction_peaks(r, tr.q, tr.qd, tr.qdd, tr.qddd),
                      coverage=coverage_label(reps, uncovered),
                      path_deviation=float(tr.deviation.max()),
                      torque_fraction=effort, grip_fraction=grip)

