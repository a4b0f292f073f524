"""The way from one grasp to the next, timed as one motion: retreat, transit, approach.

The robot does not stop between the previous group's retreat and the transit, at the
transit's via points, nor at the pre-grasp: :func:`retimed_transit` rounds the via
points' corners, leaves the retreat along its tangent and enters the approach along its
tangent, times the spline through all the samples as one path
(:func:`retiming.retime_path`), collision-checks that spline itself, and falls back to
stopping at the via points when no rounding of the corners is free. A retreat waits as
a :class:`Lead` until the next transit is known (or is timed alone at the end).

How the fingers move along that motion (they never jump, and they move while the arm
does where its checks allow) is :mod:`.fingers`'s; each way they may move is checked at
the openings they have as the timed arm passes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fingers import OPEN_FIRST_M, FingerSchedule, finger_plans, move_seconds, reachable_opening
from .phase_timing import retimed_duration, retimed_path, static_duration, static_phase
from .phases import (
    Phase,
    clearance_reports,
    coverage_label,
    fk_tcp,
    limit_fraction_peaks,
    make_phase,
    path_error,
)
from .torque import torque_bound

__all__ = ["BLEND_TOLERANCES", "ENTRY_RAD", "Lead", "retimed_transit"]


BLEND_TOLERANCES = (np.inf, 0.1, 0.03)
"""How far (rad) a transit may cut its via-point corners, tried in this order."""
ENTRY_RAD = 0.15
"""The transit enters the approach along the approach's tangent over at most this (rad)."""


def _tangent_vertex(end: np.ndarray, nxt: np.ndarray, tangent: np.ndarray, q_min, q_max):
    """A vertex ``end + delta tangent`` toward the polyline's neighbour ``nxt`` of its end
    point ``end`` (within the joint limits, at most ``ENTRY_RAD`` and half the edge away),
    so that the rounded path leaves or enters ``end`` along ``tangent``; None when the edge
    already runs along it."""
    edge = float(np.linalg.norm(nxt - end))
    if edge <= 1e-9 or np.dot(nxt - end, tangent) >= edge * np.cos(0.01):
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(tangent > 0, (q_max - end) / tangent,
                        np.where(tangent < 0, (q_min - end) / tangent, np.inf))
    delta = max(0.0, min(ENTRY_RAD, 0.5 * edge, 0.9 * float(np.min(room))))
    return end + delta * tangent


def _rounded(W: np.ndarray, tangent: np.ndarray | None, tol: float, q_min, q_max,
             step: float = 0.02, exit_tangent: np.ndarray | None = None):
    """Samples of the polyline ``W`` with its corners rounded within ``tol`` (rad), entering
    its last point along ``tangent`` and leaving its first along ``exit_tangent`` (an extra
    vertex next to each, within the joint limits), every ``step`` rad or closer."""
    from .retiming import PathGeometry

    W = np.asarray(W, dtype=float)
    if tangent is not None and len(W) >= 2:
        v = _tangent_vertex(W[-1], W[-2], -tangent, q_min, q_max)
        if v is not None:
            W = np.vstack([W[:-1], v, W[-1:]])
    if exit_tangent is not None and len(W) >= 2:
        v = _tangent_vertex(W[0], W[1], exit_tangent, q_min, q_max)
        if v is not None:
            W = np.vstack([W[:1], v, W[1:]])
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


@dataclass(frozen=True, eq=False)
class Lead:
    """A retreat not yet timed: it runs into the next transit without stopping.

    Attributes:
        q: Its joint path (R,7), from the opened grasp out; ``q[-1]`` starts the transit.
        ref: Its TCP reference path (R,4,4).
        clearance: Its collision report.
        opening: Finger opening during it (m).
        oMobj: Where the object rests (4,4).
        gi, group: The grasp group it ends.
        check: ``check(qs, deviation=, opening=) -> CollisionReport`` in its own scene (at
            ``opening`` unless given one per sample).
        width: The grasp's width (m): the fingers open from it (the ``open`` phase, timed
            with the retreat), to ``opening``, or to a little wider first
            (``OPEN_FIRST_M``) and then on during the retreat, when its check allows.
    """

    q: np.ndarray
    ref: np.ndarray
    clearance: object
    opening: float
    oMobj: np.ndarray
    gi: int
    group: tuple
    check: object
    width: float

    def open_phase(self, robot, to: float) -> Phase:
        """The fingers open from the grasp's width to ``to`` (m), the arm at rest."""
        return static_phase(robot, "open", self.gi, self.group, self.q[0], self.width, to,
                            self.oMobj, robot.spec.gripper)

    def alone(self, robot, recheck: bool = True) -> list[Phase]:
        """The open and the retreat timed on its own, from rest to rest, checked again with
        the timed spline's deviation (``recheck``; False: for its robot time only, e.g. to
        compare grasps whose retreat runs into a later transit, which checks it joined).

        With ``recheck``, the open phase opens the fingers only so far that they can open on
        to ``opening`` during the retreat (at least by ``OPEN_FIRST_M``), when the retreat's
        check at the openings they then have passes; else it opens them fully first.
        """
        if recheck:
            on = self._opening_on(robot)
            if on is not None:
                return on
        return [self.open_phase(robot, self.opening),
                retimed_path(robot, "retreat", self.gi, self.group, self.q, self.opening,
                             self.oMobj, self.clearance, self.ref, None,
                             recheck=self._recheck if recheck else None)]

    def alone_durations(self, robot) -> tuple[float, float]:
        """The durations (s) of the phases of :meth:`alone` with ``recheck`` False (the open,
        the retreat), without building them: for robot time only."""
        return (static_duration(robot.spec.gripper, self.width, self.opening),
                retimed_duration(robot, self.q, self.ref))

    def _opening_on(self, robot) -> list[Phase] | None:
        """``[open, retreat]`` with the fingers opening on during the retreat, or None."""
        from ..exceptions import MotionFailure

        grip = robot.spec.gripper
        w_open = float(self.opening)
        if w_open - float(self.width) <= OPEN_FIRST_M + 1e-9:
            return None
        # the retreat's time at rest-to-rest limits, known after its time law: time it with
        # the fingers' move as long as it may be, then shorten the move to fit
        first = retimed_duration(robot, self.q, self.ref)
        w1 = max(float(self.width) + OPEN_FIRST_M,
                 w_open - reachable_opening(grip, first))
        if w1 >= w_open - 1e-9:
            return None
        sched = FingerSchedule(grip, w1, ((0.0, w1, w_open),))
        phase = retimed_path(robot, "retreat", self.gi, self.group, self.q, w_open,
                             self.oMobj, self.clearance, self.ref, None,
                             recheck=self._recheck, fingers=sched.at)
        if isinstance(phase, MotionFailure):
            return None
        return [self.open_phase(robot, w1), phase]

    def _recheck(self, deviation, opening=None):
        rep = self.check(self.q, deviation=deviation, opening=opening)
        return [rep] if rep.ok else rep.failure


def _end_tangent(P: np.ndarray, at_end: bool) -> np.ndarray | None:
    """Unit tangent (7,) of the spline through the samples ``P`` at its start or end."""
    from .topp import CubicPath

    keep = np.concatenate([[True], np.linalg.norm(np.diff(P, axis=0), axis=1) > 1e-12])
    if keep.sum() < 2:
        return None
    path = CubicPath.through(P[keep])
    d1 = path.evaluate(np.array([path.S[-1] if at_end else 0.0]))[1][0]
    n = float(np.linalg.norm(d1))
    return d1 / n if n > 0 else None


def retimed_transit(robot, gi, group, qs, opening, oMobj, check, transit_clearance,
                    approach_q, approach_ref, approach_clearance, lead: Lead | None = None,
                    close_to: float | None = None, late: bool = False):
    """Transit through the via points ``qs`` and approach ``approach_q``, one motion
    (``lead``: the previous group's retreat before it, in the same motion).

    The robot does not stop at the via points nor at the pre-grasp (``qs[-1] ==
    approach_q[0]``), nor between the retreat and the transit (``lead.q[-1] == qs[0]``):
    the transit's corners are rounded (as far as ``BLEND_TOLERANCES`` allows, first the
    widest), it leaves the retreat along the retreat's tangent and enters the approach
    along the approach's, and the spline through all samples is timed as one path.
    ``check(qs, deviation=..., opening=...)`` (collision.check_path of this scene and
    object, at ``opening`` unless given one per sample) checks that spline itself (its
    knots, and the distance of the spline from its chords as the deviation), ``lead.check``
    the retreat's part. When the retreat's opening is not ``opening``, the fingers move
    during the transit (the module's docstring). With ``close_to`` (m, between the grasp
    width and ``opening``) the fingers start closing during the approach so as to reach
    ``close_to`` when it ends, if the check passes with them so (else they stay open).
    ``late``: the transit ``qs`` was planned at the retreat's opening (at the next one the
    fingers hit the object where the retreat ends), and the fingers move to ``opening`` at
    its end, done at the pre-grasp.
    When every rounding collides, the open and the retreat are timed alone and the
    transit stops at each via point and at the pre-grasp, on the checked polyline ``qs``
    (``transit_clearance`` its report), the fingers open during the approach.

    Returns:
        ``[open phase, retreat phase (both with a lead), transit phase, approach phase]``
        (the approach's last opening is where the close starts), or the
        :class:`exceptions.MotionFailure` of the fingers' move when they cannot change
        their opening with the arm at rest either.
    """
    from .retiming import retime_path

    r = robot
    bound = torque_bound(r)  # nothing held: the fingers are open from the retreat on
    grip = r.spec.gripper
    opening = float(opening)
    w_prev = opening if lead is None else float(lead.opening)  # the retreat's, fully open
    change = abs(w_prev - opening) > 1e-9  # the fingers move between two grasps
    W = np.asarray(qs, dtype=float)
    A = np.asarray(approach_q, dtype=float)
    tangent = _end_tangent(A, at_end=False)
    head = np.zeros((0, 7)) if lead is None else np.asarray(lead.q, dtype=float)[:-1]
    exit_tangent = None if lead is None else _end_tangent(np.asarray(lead.q, float), True)
    k_lead = len(head)
    attempts = []
    for tol in BLEND_TOLERANCES if len(W) >= 2 and np.linalg.norm(W[-1] - W[0]) > 1e-9 else ():
        pts = _rounded(W, tangent, tol, r.q_min, r.q_max, exit_tangent=exit_tangent)
        path = np.vstack([head, pts, A[1:]])
        k_pre = k_lead + len(pts) - 1
        tr = retime_path(path, r.v_max, r.a_max, r.j_max, corner=None,
                         q_limits=(r.q_min, r.q_max), torque=bound)
        if np.any(tr.q < r.q_min) or np.any(tr.q > r.q_max):
            attempts.append(f"rounded {tol:.3g} rad: leaves the joint limits")
            continue
        # when the timed path passes each input sample
        t_in = np.interp(tr.knots, tr.s, tr.t)
        plans = finger_plans(grip, lead, opening, close_to, t_in[k_lead], t_in[k_pre],
                              float(tr.t[-1]), late)
        if not plans:
            attempts.append(f"rounded {tol:.3g} rad: the fingers would still move at the "
                            f"pre-grasp ({grip.motion_time(w_prev, opening):.3f} s of finger "
                            f"motion, {t_in[k_pre] - t_in[k_lead]:.3f} s of transit)")
            continue
        widths = [f.at(t_in) for _, f in plans]
        found, why = None, ""
        left = list(range(len(plans)))
        while left:
            n = left.pop(0)
            w = widths[n]
            # the spline's deviation from each interval of the samples (the retreat's first)
            rep_lead = None if lead is None else lead.check(
                lead.q, deviation=tr.interval_deviation[:k_lead], opening=w[:k_lead + 1])
            if rep_lead is not None and not rep_lead.ok:
                why, lo = f"retreat: {rep_lead.failure.detail}", rep_lead.first_collision
            else:
                rep = check(path[k_lead:], deviation=tr.interval_deviation[k_lead:],
                            opening=w[k_lead:])
                if rep.ok:
                    found = (plans[n], rep, rep_lead)
                    break
                why, lo = rep.failure.detail, k_lead + (rep.first_collision or 0)
            # a plan whose fingers are where these were at the collision would collide too
            win = slice(max(0, lo - 1), lo + 1)
            left = [m for m in left if not np.allclose(widths[m][win], w[win], atol=1e-9)]
        attempts.append(f"rounded {tol:.3g} rad: {'free' if found else why}")
        if found:
            (open_to, fingers), rep, rep_lead = found
            # checked with the deviation in its requirement: the spline itself is covered
            return ([] if lead is None else [lead.open_phase(r, open_to)]) + _split_transit(
                r, gi, group, tr, k_lead, k_pre, opening, oMobj, rep, rep, approach_ref, lead,
                rep_lead, deviation=tr.deviation, uncovered=np.zeros_like(tr.deviation),
                fingers=fingers)
    # The open and the retreat alone, then a stop at every via point and at the pre-grasp,
    # on the checked polyline, the fingers open while approaching.
    path = np.vstack([W, A[1:]])
    tr = retime_path(path, r.v_max, r.a_max, r.j_max, breaks=range(1, len(W)), corner=None,
                     q_limits=(r.q_min, r.q_max), torque=bound)
    import logging

    logging.getLogger(__name__).debug("transit stops at its via points (%s)", "; ".join(attempts))
    rest = None
    if change:
        # the fingers move with the arm at rest: where the retreat ended, or (``late``)
        # at the pre-grasp
        q_rest = A[0] if late else W[0]
        rest = check(np.array([q_rest, q_rest]), opening=np.array([w_prev, opening]))
        if not rest.ok:
            return rest.failure
        rest = ("approach" if late else "transit", rest)
    return ([] if lead is None else lead.alone(r)) + _split_transit(
        r, gi, group, tr, 0, len(W) - 1, opening, oMobj, transit_clearance, approach_clearance,
        approach_ref, None, None, deviation=tr.deviation, uncovered=tr.deviation,
        fingers=FingerSchedule(grip, w_prev, ((0.0, w_prev, opening),) if change else ()),
        fingers_at_rest=rest)


REST_VELOCITY = 5e-3  # rad/s: slower than this on every joint, the arm is at rest


def _rests(q: np.ndarray, dt: float) -> int:
    """How often the arm comes to rest along samples ``q`` (T,7), its start not counted."""
    if len(q) < 2 or np.ptp(q, axis=0).max() <= 1e-9:
        return 0
    qp = np.concatenate([np.repeat(q[:1], 3, axis=0), q, np.repeat(q[-1:], 3, axis=0)])
    rest = (np.abs(qp[2:] - qp[:-2]).max(axis=1) / (2 * dt) < REST_VELOCITY)[2:-2]
    runs = np.flatnonzero(np.diff(np.r_[0, rest.astype(int)]) == 1)
    return int(len(runs) - (1 if rest[0] else 0))


def _split_transit(r, gi, group, tr, k_lead, k_pre, opening, oMobj, rep_t, rep_a, approach_ref,
                   lead, rep_lead, deviation, uncovered, fingers: FingerSchedule,
                   fingers_at_rest=None):
    """The retreat (with a ``lead``), transit and approach phases of one trajectory, split
    where it reaches the retreat's end (input sample ``k_lead``) and the pre-grasp
    (``k_pre``); the fingers' opening from ``fingers`` (time from the trajectory's start).
    With ``fingers_at_rest`` (``(phase name, collision report of the rest)``) the fingers'
    one move happens with the arm at rest at the start of that phase instead (they are at
    the move's start before it and at its end after it)."""

    def at(k_in: int) -> int:
        s_k = float(tr.knots[k_in])
        return int(np.clip(np.searchsorted(tr.s, s_k - 1e-12), 0, len(tr.t) - 1))

    k0, k = at(k_lead), at(k_pre)
    parts = [("transit", slice(k0, k + 1), rep_t, None, oMobj, gi, group),
             ("approach", slice(k, None), rep_a, approach_ref, oMobj, gi, group)]
    if lead is not None:
        parts.insert(0, ("retreat", slice(0, k0 + 1), rep_lead, lead.ref, lead.oMobj, lead.gi,
                         lead.group))
    dt = float(tr.t[1] - tr.t[0]) if len(tr.t) > 1 else 1e-3
    t_rest, rest_at, order = np.zeros(0), None, [p[0] for p in parts]
    if fingers_at_rest is not None and fingers.moves:
        t_rest = np.arange(int(np.ceil(move_seconds(fingers) / dt)) + 1) * dt
        rest_at, rest_rep = fingers_at_rest
    out = []
    for name, sl, rep, ref, oM, g_i, grp in parts:
        t_abs = tr.t[sl]
        t = t_abs - t_abs[0]
        q, qd, qdd, qddd = tr.q[sl], tr.qd[sl], tr.qdd[sl], tr.qddd[sl]
        if rest_at is None:
            width = fingers.at(t_abs)
        else:  # before the rest at the move's start, from it on at its end
            before = order.index(name) < order.index(rest_at)
            width = np.full(len(t), fingers.w_start if before else fingers.moves[0][2])
        c, reps = clearance_reports(rep)
        if name == rest_at:
            # the fingers' move first, the arm at rest at the phase's start
            width = np.concatenate([fingers.at(t_rest), width[1:]])
            t = np.concatenate([t_rest, t[1:] + t_rest[-1]])
            z = np.zeros((len(t_rest) - 1, q.shape[1]))
            q = np.concatenate([np.repeat(q[:1], len(t_rest) - 1, axis=0), q])
            qd, qdd, qddd = (np.concatenate([z, x]) for x in (qd, qdd, qddd))
            c = float(rest_rep.min_clearance) if c is None else min(
                c, float(rest_rep.min_clearance))
        # a time-optimal law may all but stop in a tight rounded corner, and the via points'
        # stops may fall on either side of the split: count the rests from the samples
        stops = _rests(q, dt)
        err = path_error(fk_tcp(r, q), ref) if ref is not None else None
        lf = limit_fraction_peaks(r, q, qd, qdd, qddd)
        out.append(make_phase(r, name, g_i, grp, t, q, width,
                              np.broadcast_to(oM, (len(t), 4, 4)), c, err, stops=stops,
                              limit_fractions=lf, coverage=coverage_label(reps, uncovered),
                              path_deviation=float(np.max(deviation)),
                              torque_fraction=torque_bound(r).fractions(q, qd, qdd)[0]))
    return out
