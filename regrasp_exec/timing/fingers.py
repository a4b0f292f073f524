"""How the fingers move along a motion timed as one: a retreat, a transit and an approach.

The retreat starts at the previous grasp's opening (or a little wider, when the fingers
open on while the arm retreats), the approach needs the next one's, and the close starts
2 mm wider than the grasp when the fingers close most of the way while the arm approaches.
A :class:`FingerSchedule` is the fingers' opening in time along such a motion: each move
on the gripper's trapezoidal profile (:meth:`plan.GripperSpec.opening_at`, its rate at most
the gripper's speed), so the opening never jumps. :func:`finger_plans` lists the ways the
fingers may move, fastest first; :func:`transit_timing.retimed_transit` checks each at the
openings the fingers have when the timed arm passes each sample (the swept bound covers
their motion in between) and keeps the first that is free. When no rounding of the
transit is free, the fingers change their opening with the arm at rest (at the transit's
start, or at its end when the transit was planned at the retreat's opening).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["OPEN_FIRST_M", "FingerSchedule", "finger_plans", "move_seconds", "reachable_opening"]

OPEN_FIRST_M = 0.002
"""The open phase opens the fingers this much wider than the grasp (m) when they can open on
during the retreat (else to the retreat's opening)."""


@dataclass(frozen=True)
class FingerSchedule:
    """The fingers' opening along one timed motion (a retreat, transit and approach).

    Attributes:
        grip: The gripper (:class:`plan.GripperSpec`): each move follows its trapezoidal
            profile (:meth:`plan.GripperSpec.opening_at`).
        w_start: Opening before the first move (m).
        moves: ``(t_start, w0, w1)`` per move, in order (s from the motion's start, m);
            after a move the fingers rest at its ``w1``.
    """

    grip: object
    w_start: float
    moves: tuple = ()

    def at(self, t) -> np.ndarray:
        """Openings (m) at times ``t`` (s from the motion's start)."""
        t = np.asarray(t, dtype=float)
        w = np.full(t.shape, float(self.w_start))
        for t0, w0, w1 in self.moves:
            w = np.where(t >= t0, self.grip.opening_at(w0, w1, t - t0), w)
        return w


def reachable_opening(grip, seconds: float) -> float:
    """How far (m) the fingers' trapezoidal move gets from rest to rest in ``seconds``."""
    v, a = grip.speed, grip.acceleration
    if seconds >= 2.0 * v / a:
        return v * (seconds - v / a)
    return a * seconds * seconds / 4.0


def finger_plans(grip, lead, opening: float, close_to, t_lead: float, t_pre: float,
                 t_end: float, late: bool = False) -> list[tuple[float | None, FingerSchedule]]:
    """The ways the fingers may move along a retreat, transit and approach timed as one
    (times in s from its start: the retreat's end ``t_lead``, the pre-grasp ``t_pre``, the
    end ``t_end``), the fastest first, as ``(open_to, schedule)``: the open phase before
    them ends at ``open_to`` (None without a retreat). ``lead``: the retreat (its grasp's
    ``width`` and its ``opening``, a :class:`transit_timing.Lead`), or None.

    1. The open phase opens the fingers by ``OPEN_FIRST_M`` only and they open on during
       the retreat, to the next grasp's ``opening``; then, with ``close_to``, they close so
       as to reach ``close_to`` when the approach ends (at rest), starting in the approach
       or, when it is too short for the move, at the transit's end.
    2. The open phase opens them to the retreat's opening, they move to ``opening`` from
       the transit's start (when that differs), and close as in 1.
    3. The same, open during the approach.

    ``late``: not 1, and in 2 and 3 the fingers move to ``opening`` at the transit's end
    instead, done at the pre-grasp. A way whose fingers would still move at the pre-grasp
    (or at the end, closing) is left out.
    """

    def with_closing(w_start, moves, done):
        if close_to is None or abs(float(close_to) - opening) <= 1e-9:
            return None
        T = grip.motion_time(opening, close_to)
        t_c = max(done, t_end - T)
        if t_c + T > t_end + 1e-9:
            return None
        return FingerSchedule(grip, w_start, moves + ((t_c, opening, float(close_to)),))

    out = []
    if lead is not None and not late:
        w1 = min(float(lead.width) + OPEN_FIRST_M, float(lead.opening))
        done = grip.motion_time(w1, opening)
        if w1 < float(lead.opening) - 1e-9 and done <= t_pre + 1e-9:
            moves = ((0.0, w1, opening),)
            sched = with_closing(w1, moves, done) or FingerSchedule(grip, w1, moves)
            out.append((w1, sched))
    w_prev = opening if lead is None else float(lead.opening)
    moves, done = (), 0.0
    if abs(w_prev - opening) > 1e-9:
        T = grip.motion_time(w_prev, opening)
        start = t_pre - T if late else t_lead
        done = start + T
        if done > t_pre + 1e-9 or start < t_lead - 1e-9:
            return out
        moves = ((start, w_prev, opening),)
    open_to = None if lead is None else w_prev
    closing = with_closing(w_prev, moves, done)
    if closing is not None:
        out.append((open_to, closing))
    out.append((open_to, FingerSchedule(grip, w_prev, moves)))
    return out


def move_seconds(fingers: FingerSchedule) -> float:
    """Seconds of the schedule's first move."""
    _, w0, w1 = fingers.moves[0]
    return fingers.grip.motion_time(w0, w1)
