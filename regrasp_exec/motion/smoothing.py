"""Smoothing a tracked joint path within the arm's self-motion.

The carry planner (:mod:`carry`) tracks the TCP path between IK nodes chosen a few
samples apart, pulling the redundant joint toward the straight line between two
nodes. Where the chosen node lies off the branch's natural continuation, the joint
path turns sharply at the node although the TCP path is smooth: the spline the time
law follows would stray from the samples there, so the robot would stop (a *kink*).

A kink is removed without moving the TCP: each sample near it moves toward the
midpoint of its neighbours, projected on the null space of its Jacobian (the Panda's
seventh degree of freedom), with the damped least-squares correction of the pose error
in the same step (Gauss-Seidel sweeps, then a polish of every moved sample). The result
is kept only when every sample is back within the tracker's own (inner) IK tolerance, inside the joint limits,
no step between samples grew beyond the tracker's bound, and no turn got sharper.
"""

from __future__ import annotations

import numpy as np

__all__ = ["KINK_RAD", "kinks", "polish", "smooth_path", "smooth_self_motion", "turn_angles"]

KINK_RAD = 0.2
"""A joint path that turns by more than this (rad) at a sample has a kink there."""


def turn_angles(q: np.ndarray) -> np.ndarray:
    """Angle (rad) between consecutive steps of the joint polyline at each interior sample
    (T-2,); 0 where a step has no length."""
    d = np.diff(np.asarray(q, dtype=float), axis=0)
    n = np.linalg.norm(d, axis=1)
    ok = (n[1:] > 1e-12) & (n[:-1] > 1e-12)
    c = np.einsum("ij,ij->i", d[1:], d[:-1]) / np.where(ok, n[1:] * n[:-1], 1.0)
    return np.where(ok, np.arccos(np.clip(c, -1.0, 1.0)), 0.0)


def kinks(q: np.ndarray, angle: float = KINK_RAD, keep=()) -> list[int]:
    """Interior samples where the joint path turns by more than ``angle``, except ``keep``
    (e.g. where the TCP path itself changes screw)."""
    skip = set(int(k) for k in keep)
    return [int(k) + 1 for k in np.flatnonzero(turn_angles(q) > angle) if int(k) + 1 not in skip]


def smooth_self_motion(robot, oMtcp_path: np.ndarray, q: np.ndarray, opening: float,
                       keep=(), exact=(), **kw) -> tuple[np.ndarray, int]:
    """:func:`smooth_path` for ``robot`` along the TCP poses ``oMtcp_path`` (T,4,4),
    with the IK tolerances of :mod:`ik`; then the samples ``exact`` (where the fingers
    close or open: the object is let go where the hand is) polished to the tracker's
    inner tolerance (:func:`polish`)."""
    from ..kinematics.ik_step import DEFAULT_SETTINGS, ArmKinematics, as_se3

    kin = ArmKinematics(robot, opening, DEFAULT_SETTINGS)
    targets = [as_se3(M) for M in oMtcp_path]
    out, n = smooth_path(kin, targets, q, keep=keep, **kw)
    out = np.array(out, dtype=float)  # a copy: ``q`` stays as given
    for i in exact:
        out[i] = polish(kin, targets[i], out[i])
    return out, n


def polish(kin, target, q: np.ndarray, iters: int = 50) -> np.ndarray:
    """``q`` moved onto ``target`` to the inner IK tolerance by damped least squares (at
    most ``iters`` steps); ``q`` itself when that does not get closer."""
    err, J, pos, rot = kin.evaluate(q, target)
    best, best_e = q, pos + 0.1 * rot
    x = q.copy()
    for _ in range(iters):
        if kin.within(pos, rot, inner=True):
            break
        x = kin.step(x, err, J, None)[0]
        err, J, pos, rot = kin.evaluate(x, target)
        if pos + 0.1 * rot < best_e:
            best, best_e = x.copy(), pos + 0.1 * rot
    return best


def smooth_path(kin, targets, q: np.ndarray, keep=(), window: int = 10,
                       sweeps: int = 40, gain: float = 0.5, polish_iters: int = 10,
                       max_jump: float = 0.3) -> tuple[np.ndarray, int]:
    """The joint path ``q`` (T,7) with its kinks smoothed in the self-motion.

    Args:
        kin: An :class:`ik_step.ArmKinematics` (evaluate, step, within).
        targets: The TCP pose of every sample (``pin.SE3``, T of them).
        q: The tracked joint path (T,7), each sample within the IK tolerance.
        keep: Sample indices whose turn is the TCP path's own (a screw change): not kinks.
        window: Samples on each side of a kink that move with it.
        sweeps: Gauss-Seidel sweeps over the moving samples.
        gain: Fraction of the offset to the neighbours' midpoint asked per sweep.
        polish_iters: Pose corrections per moved sample after the sweeps.
        max_jump: Largest joint change between consecutive samples (rad).

    Returns:
        ``(q_smoothed, kinks_removed)``; ``q`` itself (and 0) when there is no kink or
        the smoothed path is not better (see the module docstring).
    """
    q0 = np.asarray(q, dtype=float)
    T = len(q0)
    found = kinks(q0, keep=keep)
    if T < 3 or not found:
        return q0, 0
    moving = np.zeros(T, dtype=bool)
    for k in found:
        moving[max(1, k - window): min(T - 1, k + window + 1)] = True
    for k in keep:
        moving[int(k)] = False  # a screw change stays where the TCP path turns
    idx = np.flatnonzero(moving)
    out = q0.copy()
    for _ in range(sweeps):
        for i in idx:
            z = gain * (0.5 * (out[i - 1] + out[i + 1]) - out[i])
            err, J, _, _ = kin.evaluate(out[i], targets[i])
            out[i] = kin.step(out[i], err, J, z)[0]
    for i in idx:
        err, J, pos, rot = kin.evaluate(out[i], targets[i])
        for _ in range(polish_iters):
            if kin.within(pos, rot, inner=True):
                break
            out[i] = kin.step(out[i], err, J, None)[0]
            err, J, pos, rot = kin.evaluate(out[i], targets[i])
        if not kin.within(pos, rot, inner=True):
            return q0, 0  # the tracker's own accuracy, or nothing
    if np.abs(np.diff(out, axis=0)).max() > max(max_jump, np.abs(np.diff(q0, axis=0)).max()):
        return q0, 0
    left = kinks(out, keep=keep)
    before = turn_angles(q0)[idx - 1].max()
    if turn_angles(out)[idx - 1].max() > before:
        return q0, 0
    return out, len(found) - len(left)

