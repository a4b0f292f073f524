"""Resolved-rate tracking of a dense TCP path with the IK step of :mod:`ik`.

A path (a dense ScLERP path, consecutive poses at most about 1 cm / 0.02 rad apart) is
tracked sample by sample from a start configuration (:func:`track_path`), or from every
start solution of either end (:func:`plan_path`). When the error cannot be brought back
under the tolerance the cause is named as in :mod:`ik` (``joint_limit`` with the joint,
``singularity``, ``unreachable``); a jump of more than 0.3 rad between consecutive
samples is ``tracking``. The executive's carry uses :mod:`carry` (a layered graph of IK
solutions, then exact tracking); these single-branch trackers are its reference
(``tools/compare_ik.py``) and the tests'.

Everything is deterministic: fixed iteration counts and tolerances, seeded random
restarts, no wall-clock dependence.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from ..exceptions import MotionFailure
from .ik import IKSolution, PathTracking, solve_pose_all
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

__all__ = ["plan_path", "track_path"]


def track_path(
    robot: Robot,
    q0: np.ndarray,
    oMtcp_path: np.ndarray,
    phase: str = "",
    segments: tuple[int, ...] = (),
    opening: float = 0.08,
    settings: IKSettings = DEFAULT_SETTINGS,
) -> PathTracking:
    """Resolved-rate tracking of a dense TCP path.

    At each sample: one null-space step away from the joint limits, then damped
    least-squares corrections (at most ``settings.track_iters``) until the error is
    under the inner tolerance; the sample fails when it stays above
    ``pos_tol``/``rot_tol``.

    Args:
        robot: The robot.
        q0: Start configuration (7,) (rad), normally a solution for ``oMtcp_path[0]``.
        oMtcp_path: (T,4,4) TCP poses in the world, consecutive ones at most about
            1 cm / 0.02 rad apart (a ScLERP path).
        phase: Phase name for the failure.
        segments: Segment indices for the failure.
        opening: Finger opening (m).
        settings: Tolerances and gains.

    Returns:
        The tracking; on failure ``failure`` names the cause (``joint_limit`` with the
        joint, ``singularity``, ``unreachable``, ``tracking`` for a jump) and the sample.
    """
    t0 = time.perf_counter()
    s = settings
    kin = ArmKinematics(robot, opening, settings)
    path = np.asarray(oMtcp_path, dtype=float)
    T = path.shape[0]
    reach = reach_bound(robot)
    point, radius = reach
    out = np.empty((T, len(robot.arm_q_idx)))
    pos_e = np.empty(T)
    rot_e = np.empty(T)
    q = np.clip(np.asarray(q0, dtype=float), kin.lo, kin.hi)
    iters = 0
    failure = None
    failed = None
    for k in range(T):
        oMt = as_se3(path[k])
        if float(np.linalg.norm(oMt.translation - point)) > radius:
            cause, joint, detail = classify_failure(kin, None, q, 1.0, oMt, reach)
            failure, failed = MotionFailure(phase, cause, segments, joint,
                                            f"sample {k} of {T}: {detail}"), k
            break
        q_prev = q
        err, J, pos, rot = kin.evaluate(q, oMt)
        # Null-space push first (task-neutral to first order), then corrections.
        z = kin.null_gradient(q, s.null_gain)
        big = np.max(np.abs(z))
        if big > s.max_null_step:
            z *= s.max_null_step / big
        blocked = None
        sigma = 1.0
        for i in range(s.track_iters):
            q, blocked, sigma = kin.step(q, err, J, z if i == 0 else None)
            err, J, pos, rot = kin.evaluate(q, oMt)
            iters += 1
            if kin.within(pos, rot, inner=True):
                break
        if not kin.within(pos, rot):
            cause, joint, detail = classify_failure(kin, blocked, q, sigma, oMt, reach)
            failure = MotionFailure(
                phase, cause, segments, joint,
                f"sample {k} of {T}: {detail}; error {pos * 1e3:.2f} mm / {rot:.4f} rad",
            )
            failed = k
            break
        jump = np.abs(q - q_prev)
        if k > 0 and jump.max() > s.max_jump:
            j = int(np.argmax(jump))
            failure = MotionFailure(
                phase, "tracking", segments, None,
                f"sample {k} of {T}: {robot.arm_joint_names[j]} jumps {jump[j]:.3f} rad "
                f"(> {s.max_jump} rad)",
            )
            failed = k
            break
        out[k] = q
        pos_e[k] = pos
        rot_e[k] = rot
    n = T if failed is None else failed
    qs = out[:n].copy()
    margin = float(np.min(joint_margins(robot, qs))) if n else float("nan")
    max_p = float(pos_e[:n].max()) if n else float("nan")
    max_r = float(rot_e[:n].max()) if n else float("nan")
    dt = time.perf_counter() - t0
    if failure is not None:
        logger.debug("track_path %s: %s", phase, failure)
    return PathTracking(
        q=qs, ok=failure is None, max_pos_error=max_p, max_rot_error=max_r,
        min_joint_margin=margin, failure=failure, time_s=dt,
        pos_errors=pos_e[:n].copy(), rot_errors=rot_e[:n].copy(), failed_index=failed,
        iterations=iters,
    )


def _reverse(tr: PathTracking, T: int) -> PathTracking:
    """A tracking of the reversed path, expressed along the original path."""
    failed = None if tr.failed_index is None else T - 1 - tr.failed_index
    return PathTracking(
        q=tr.q[::-1].copy(), ok=tr.ok, max_pos_error=tr.max_pos_error,
        max_rot_error=tr.max_rot_error, min_joint_margin=tr.min_joint_margin,
        failure=tr.failure, time_s=tr.time_s,
        pos_errors=None if tr.pos_errors is None else tr.pos_errors[::-1].copy(),
        rot_errors=None if tr.rot_errors is None else tr.rot_errors[::-1].copy(),
        failed_index=failed, iterations=tr.iterations,
    )


def plan_path(
    robot: Robot,
    oMtcp_path: np.ndarray,
    seeds: np.ndarray | None = None,
    phase: str = "",
    segments: tuple[int, ...] = (),
    opening: float = 0.08,
    settings: IKSettings = DEFAULT_SETTINGS,
    both_ends: bool = True,
    max_starts: int = 8,
    good_margin: float | None = 0.3,
) -> PathTracking:
    """Track a path whose start configuration is free (e.g. a carry from a new grasp).

    A local tracker cannot see a joint limit coming; which branch of the inverse
    kinematics the path starts on decides most joint-limit failures. So the path is
    tracked from every distinct :func:`solve_pose_all` solution of its first pose and,
    with ``both_ends``, backward from every solution of its last pose; the successful
    tracking with the largest minimum joint margin wins.

    Args:
        robot: The robot.
        oMtcp_path: (T,4,4) TCP poses, as :func:`track_path`.
        seeds: Seeds for the end-pose solutions (``None``: home), random ones added.
        phase, segments, opening, settings: As :func:`track_path`.
        both_ends: Also track the reversed path from the last pose's solutions.
        max_starts: At most this many solutions per end (largest margin first).
        good_margin: Stop at the first successful tracking whose minimum joint margin is
            at least this (rad); ``None``: try every start and keep the best.

    Returns:
        The best tracking; ``q[0]`` is the start configuration to reach. When every
        attempt fails, the forward attempt that got furthest (or the end pose's IK
        failure, with an empty ``q``).
    """
    t0 = time.perf_counter()
    path = np.asarray(oMtcp_path, dtype=float)
    T = path.shape[0]
    ends = [(path, False)] + ([(path[::-1], True)] if both_ends and T > 1 else [])
    best: PathTracking | None = None
    furthest: PathTracking | None = None
    start_fail: IKSolution | None = None
    for p, backward in ends:
        if best is not None and good_margin is not None and best.min_joint_margin >= good_margin:
            break
        sols = solve_pose_all(robot, p[0], seeds, opening, phase, segments, settings)
        if not sols[0].ok:
            start_fail = start_fail or sols[0]
            continue
        for sol in sols[:max_starts]:
            tr = track_path(robot, sol.q, p, phase, segments, opening, settings)
            if backward:
                tr = _reverse(tr, T)
            if tr.ok:
                if best is None or tr.min_joint_margin > best.min_joint_margin + 1e-9:
                    best = tr
                if good_margin is not None and best.min_joint_margin >= good_margin:
                    break
            elif not backward and (furthest is None or tr.failed_index > furthest.failed_index):
                furthest = tr
    chosen = best or furthest
    dt = time.perf_counter() - t0
    if chosen is None:
        fail = start_fail.failure if start_fail is not None else MotionFailure(
            phase, "unreachable", segments, None, "no inverse kinematics for the path's ends")
        return PathTracking(q=np.empty((0, len(robot.arm_q_idx))), ok=False,
                            max_pos_error=float("nan"), max_rot_error=float("nan"),
                            min_joint_margin=float("nan"), failure=fail, time_s=dt,
                            failed_index=0)
    return PathTracking(
        q=chosen.q, ok=chosen.ok, max_pos_error=chosen.max_pos_error,
        max_rot_error=chosen.max_rot_error, min_joint_margin=chosen.min_joint_margin,
        failure=chosen.failure, time_s=dt, pos_errors=chosen.pos_errors,
        rot_errors=chosen.rot_errors, failed_index=chosen.failed_index,
        iterations=chosen.iterations,
    )
