"""Inverse kinematics of the TCP: single poses, from seeds, with the cause of a failure.

The step (damped least squares with saturated joint limits and null-space joint-limit
avoidance) and :class:`IKSettings` are in :mod:`.ik_step` (re-exported here). When a pose
cannot be reached the cause is named: a joint held at its limit that the task pushes
further out (``joint_limit``, with the joint), a (near) singular Jacobian
(``singularity``), a target beyond the arm's reach or anything else (``unreachable``).
The path trackers built on the step are in :mod:`ik_path` (one branch from a start) and
:mod:`carry` (the layered graph the executive uses).

Everything is deterministic: fixed iteration counts and tolerances, seeded
random restarts, no wall-clock dependence.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..exceptions import MotionFailure
from .ik_step import (
    DEFAULT_SETTINGS,
    ArmKinematics,
    IKSettings,
    as_se3,
    classify_failure,
    joint_margins,
    reach_bound,
)
from .robots import Robot

logger = logging.getLogger(__name__)

__all__ = [
    "DEFAULT_SETTINGS",
    "IKSettings",
    "IKSolution",
    "PathTracking",
    "joint_margins",
    "reach_bound",
    "solve_pose",
    "solve_pose_all",
]


@dataclass(frozen=True, eq=False)
class IKSolution:
    """Result of :func:`solve_pose`.

    Attributes:
        q: Arm configuration (7,) (rad); the best attempt when ``ok`` is False.
        ok: Converged within tolerance.
        pos_error: TCP position error (m).
        rot_error: TCP rotation error (rad).
        iterations: Gauss-Newton iterations of the returned attempt.
        failure: Why no seed converged (``None`` when ``ok``).
        min_joint_margin: Distance of ``q`` to its nearest joint limit (rad).
        seed_index: Which seed produced ``q`` (given seeds first, then the random ones).
        converged_seeds: How many seeds converged.
        time_s: Wall time (s).
    """

    q: np.ndarray
    ok: bool
    pos_error: float
    rot_error: float
    iterations: int
    failure: MotionFailure | None
    min_joint_margin: float = float("nan")
    seed_index: int = -1
    converged_seeds: int = 0
    time_s: float = 0.0


@dataclass(frozen=True, eq=False)
class PathTracking:
    """Result of :func:`track_path`.

    Attributes:
        q: Arm configurations (T,7) (rad), one per path sample; on failure only the
            samples tracked before the failing one (``failed_index`` rows).
        ok: Every sample tracked within tolerance, no limit crossed, no jump.
        max_pos_error: Largest TCP position error over the tracked samples (m).
        max_rot_error: Largest TCP rotation error over the tracked samples (rad).
        min_joint_margin: Smallest distance to a joint limit over the tracked samples (rad).
        failure: The failure with its evidence, ``None`` when ``ok``.
        time_s: Wall time (s).
        pos_errors: Per tracked sample position error (m).
        rot_errors: Per tracked sample rotation error (rad).
        failed_index: Index of the failing sample, ``None`` when ``ok``.
        iterations: Total corrections.
        decided_by: On a failure that follows from the path's first ``decided_by`` samples
            alone (with the same seeds and settings): every path that begins with them
            fails the same way. None when the failure may depend on later samples.
        gap: On a failure where no branch joins two neighbouring layers although both have
            solutions (and no tracking failure removed an edge): the sample of the later
            one. None otherwise.
    """

    q: np.ndarray
    ok: bool
    max_pos_error: float
    max_rot_error: float
    min_joint_margin: float
    failure: MotionFailure | None
    time_s: float
    pos_errors: np.ndarray | None = None
    rot_errors: np.ndarray | None = None
    failed_index: int | None = None
    iterations: int = 0
    decided_by: int | None = None
    gap: int | None = None


def _solve_one(
    kin: ArmKinematics, q0: np.ndarray, oMt: pin.SE3
) -> tuple[np.ndarray, bool, float, float, int, np.ndarray | None, float]:
    """Continuation and Gauss-Newton from one seed, then margin polishing in the null space.

    The target is first approached along the ScLERP path from the seed's own TCP pose
    (a few corrections per intermediate pose, at most ``continuation_step`` apart), so
    that the solution stays on the seed's branch instead of wandering off under large
    Gauss-Newton steps.
    """
    s = kin.s
    q = np.minimum(np.maximum(np.asarray(q0, dtype=float), kin.lo), kin.hi)
    blocked = None
    sigma = 1.0
    it = 0
    err, J, pos, rot = kin.evaluate(q, oMt)
    n_sub = int(np.ceil(max(np.linalg.norm(err[:3]) / s.continuation_step,
                            np.linalg.norm(err[3:]) / (4.0 * s.continuation_step))))
    if n_sub > 1:
        oMc = pin.updateFramePlacement(kin.model, kin.data, kin.fid).copy()
        for i in range(1, n_sub):
            oMi = oMc * pin.exp6(pin.Motion(err * (i / n_sub)))
            e_i, J_i, _, _ = kin.evaluate(q, oMi)
            q, blocked, sigma = kin.step(q, e_i, J_i, kin.null_gradient(q, s.null_gain))
            e_i, J_i, _, _ = kin.evaluate(q, oMi)
            # the second correction toward this pose (its error at the new q is not needed:
            # the next pose's, or the target's, is evaluated there)
            q, blocked, sigma = kin.step(q, e_i, J_i, kin.null_gradient(q, s.null_gain))
            it += 2
        err, J, pos, rot = kin.evaluate(q, oMt)
    best_cost = np.inf
    since = 0
    while it < s.pose_iters and not kin.within(pos, rot, inner=True):
        q, blocked, sigma = kin.step(q, err, J, kin.null_gradient(q, s.null_gain))
        err, J, pos, rot = kin.evaluate(q, oMt)
        it += 1
        cost = pos + 0.1 * rot
        if cost < 0.95 * best_cost:
            best_cost, since = cost, 0
        else:
            since += 1
            if since >= s.stall_iters:
                break
    if not kin.within(pos, rot):
        return q, False, pos, rot, it, blocked, sigma
    # Polish: move along the self-motion manifold, keep the largest margin seen.
    best = (q, pos, rot)
    best_margin = float(np.min(joint_margins(kin.robot, q)))
    since = 0
    for _ in range(s.polish_iters):
        z = kin.null_gradient(q, 5.0 * s.null_gain)
        big = np.abs(z).max()
        if big > s.max_null_step:
            z *= s.max_null_step / big
        q, _, _ = kin.step(q, err, J, z)
        err, J, pos, rot = kin.evaluate(q, oMt)
        for _ in range(3):
            if kin.within(pos, rot, inner=True):
                break
            q, _, _ = kin.step(q, err, J, None)
            err, J, pos, rot = kin.evaluate(q, oMt)
        it += 1
        if not kin.within(pos, rot):
            break
        margin = float(np.min(joint_margins(kin.robot, q)))
        if margin > best_margin + 1e-4:
            best, best_margin, since = (q, pos, rot), margin, 0
        else:
            since += 1
            if since >= 5:
                break
    q, pos, rot = best
    return q, True, pos, rot, it, blocked, sigma


def _random_seeds(robot: Robot, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo = robot.q_min + 0.1 * (robot.q_max - robot.q_min)
    hi = robot.q_max - 0.1 * (robot.q_max - robot.q_min)
    return lo + rng.random((n, lo.shape[0])) * (hi - lo)


def _prepare_seeds(robot: Robot, seeds: np.ndarray | None, settings: IKSettings) -> np.ndarray:
    if seeds is None:
        seeds = np.asarray(robot.spec.q_home, dtype=float)[None, :]
    seeds = np.atleast_2d(np.asarray(seeds, dtype=float))
    if settings.n_random_seeds > 0:
        seeds = np.vstack([seeds, _random_seeds(robot, settings.n_random_seeds, settings.random_seed)])
    return seeds


def solve_pose_all(
    robot: Robot,
    oMtcp: np.ndarray,
    seeds: np.ndarray | None = None,
    opening: float = 0.08,
    phase: str = "",
    segments: tuple[int, ...] = (),
    settings: IKSettings = DEFAULT_SETTINGS,
    distinct: float = 0.05,
) -> tuple[IKSolution, ...]:
    """Every distinct converged solution of :func:`solve_pose`, largest joint margin first.

    Args:
        robot, oMtcp, seeds, opening, phase, segments, settings: As :func:`solve_pose`.
        distinct: Solutions closer than this (rad, any joint) to a better one are dropped.

    Returns:
        The converged solutions (ties in margin keep the seed order); when none
        converged, a single unconverged solution carrying the failure.
    """
    t0 = time.perf_counter()
    kin = ArmKinematics(robot, opening, settings)
    oMt = as_se3(oMtcp)
    seeds = _prepare_seeds(robot, seeds, settings)
    reach = reach_bound(robot)
    point, radius = reach
    if float(np.linalg.norm(oMt.translation - point)) > radius:
        cause, joint, detail = classify_failure(kin, None, seeds[0], 1.0, oMt, reach)
        fail = MotionFailure(phase, cause, segments, joint, detail)
        q = np.clip(seeds[0], robot.q_min, robot.q_max)
        _, _, pos, rot = kin.evaluate(q, oMt)
        return (IKSolution(q, False, pos, rot, 0, fail, float(np.min(joint_margins(robot, q))),
                           0, 0, time.perf_counter() - t0),)
    found = []
    best_fail = None
    for k, q0 in enumerate(seeds):
        q, ok, pos, rot, it, blocked, sigma = _solve_one(kin, q0, oMt)
        if ok:
            found.append((float(np.min(joint_margins(robot, q))), k, q, pos, rot, it))
        elif best_fail is None or pos + 0.1 * rot < best_fail[1] + 0.1 * best_fail[2]:
            best_fail = (q, pos, rot, it, blocked, sigma, k)
    dt = time.perf_counter() - t0
    if found:
        found.sort(key=lambda f: (-f[0], f[1]))
        kept: list[IKSolution] = []
        for margin, k, q, pos, rot, it in found:
            if any(np.abs(q - s.q).max() < distinct for s in kept):
                continue
            kept.append(IKSolution(q, True, pos, rot, it, None, margin, k, len(found), dt))
        logger.debug("solve_pose: %d converged seeds, %d distinct, best margin %.3f rad",
                     len(found), len(kept), kept[0].min_joint_margin)
        return tuple(kept)
    q, pos, rot, it, blocked, sigma, k = best_fail
    cause, joint, detail = classify_failure(kin, blocked, q, sigma, oMt, reach)
    detail = f"{detail}; best error {pos * 1e3:.2f} mm / {rot:.4f} rad over {len(seeds)} seeds"
    fail = MotionFailure(phase, cause, segments, joint, detail)
    return (IKSolution(q, False, pos, rot, it, fail, float(np.min(joint_margins(robot, q))), k, 0,
                       dt),)


def solve_pose(
    robot: Robot,
    oMtcp: np.ndarray,
    seeds: np.ndarray | None = None,
    opening: float = 0.08,
    phase: str = "",
    segments: tuple[int, ...] = (),
    settings: IKSettings = DEFAULT_SETTINGS,
) -> IKSolution:
    """Joint configuration that puts the TCP at ``oMtcp``, with the largest joint margin.

    Damped Gauss-Newton on ``log6`` of the pose error with saturated joint limits and
    a null-space push away from them, from each seed in order and then from
    ``settings.n_random_seeds`` deterministic random seeds; among the converged
    attempts the one with the largest distance to its nearest joint limit wins
    (ties: the earlier seed).

    Args:
        robot: The robot.
        oMtcp: Target TCP pose in the world (4x4).
        seeds: (K,7) or (7,) starting configurations (rad); ``None``: the robot's home.
        opening: Finger opening (m); does not move the TCP.
        phase: Phase name for the failure.
        segments: Segment indices for the failure.
        settings: Tolerances and gains.

    Returns:
        The solution; ``ok`` False with a ``failure`` (``unreachable``, ``joint_limit``
        naming the joint, or ``singularity``) when no seed converged.
    """
    return solve_pose_all(robot, oMtcp, seeds, opening, phase, segments, settings)[0]
