"""Inverse kinematics of the TCP: single poses and resolved-rate path tracking.

Both solvers work on the TCP pose error ``e = log6(oMtcp(q)^-1 * oMtarget)``
(a body twist of the TCP frame, Pinocchio order: linear first) with the frame
Jacobian expressed in the same (LOCAL) frame, so that ``J dq = e`` to first order.

Steps are damped least squares computed from the SVD of the 6x7 Jacobian,
with the damping raised smoothly near singularities (Nakamura/Maciejewski).
Joint limits are enforced by saturation: a joint whose step would leave its
range is moved exactly to the limit and removed from the task (its column
zeroed, its contribution subtracted from the error), and the remaining joints
are re-solved (after Flacco et al., "saturation in the null space"). The
7th degree of freedom is used, in the null space of the task, to keep the joints
away from their limits (gradient of a soft minimum of the joint margins plus
a weak pull to mid-range).

A path is tracked sample by sample (a dense ScLERP path, consecutive poses at
most about 1 cm / 0.02 rad apart). When the error cannot be brought back under
the tolerance the cause is named: a joint held at its limit that the task
pushes further out (``joint_limit``, with the joint), a (near) singular
Jacobian (``singularity``), a target beyond the arm's reach or anything else
(``unreachable``); a jump of more than 0.3 rad between consecutive samples is
``tracking``.

Everything is deterministic: fixed iteration counts and tolerances, seeded
random restarts, no wall-clock dependence.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .exceptions import MotionFailure
from .robots import Robot

try:  # numpy's SVD kernels without its wrapper (type checks, errstate: 5 of its 18 us)
    from numpy.linalg import _umath_linalg as _LINALG

    _SVD_THIN, _SVD_VALUES = _LINALG.svd_s, _LINALG.svd
except (ImportError, AttributeError):  # another numpy: its public svd
    _SVD_THIN = _SVD_VALUES = None


def svd_thin(J: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``np.linalg.svd(J, full_matrices=False)`` of a real matrix, the same numbers, faster
    (the IK's inner loop does tens of thousands per run)."""
    if _SVD_THIN is not None:
        U, S, Vt = _SVD_THIN(J, signature="d->ddd")
        if S[0] == S[0]:  # not NaN: converged
            return U, S, Vt
    return np.linalg.svd(J, full_matrices=False)  # raises LinAlgError when it does not


def smallest_singular_value(J: np.ndarray) -> float:
    """``np.linalg.svd(J, compute_uv=False)[-1]`` of a real matrix, the same number, faster."""
    if _SVD_VALUES is not None:
        S = _SVD_VALUES(J, signature="d->d")
        if S[0] == S[0]:
            return float(S[-1])
    return float(np.linalg.svd(J, compute_uv=False)[-1])


def _norm(v: np.ndarray) -> float:
    """``np.linalg.norm`` of a real vector, the same number (sqrt of the dot), faster."""
    return math.sqrt(v.dot(v))

logger = logging.getLogger(__name__)

__all__ = [
    "IKSettings",
    "IKSolution",
    "PathTracking",
    "joint_margins",
    "reach_bound",
    "plan_path",
    "solve_pose",
    "solve_pose_all",
    "track_path",
]


@dataclass(frozen=True)
class IKSettings:
    """Tunable constants of both solvers.

    Attributes:
        pos_tol: Position tolerance (m).
        rot_tol: Rotation tolerance (rad).
        inner_pos_tol: Position error at which corrections stop (m); below ``pos_tol``
            so that errors do not pile up along a path.
        inner_rot_tol: Rotation error at which corrections stop (rad).
        sigma_damp: Singular value (of the Jacobian, m/rad and rad/rad mixed) below which
            damping starts.
        lambda_max: Largest damping factor (at a zero singular value).
        sigma_singular: Singular value below which a failure is called a singularity.
        max_step: Largest joint step of one correction (rad, infinity norm).
        null_gain: Gain of the null-space joint-limit avoidance (rad per sample at a
            joint on its limit).
        null_temperature: Softness of the soft minimum of the joint margins (rad).
        center_gain: Weak pull of every joint toward mid-range (fraction of its offset
            per sample).
        max_null_step: Largest null-space step per sample (rad, infinity norm).
        track_iters: Corrections per path sample.
        max_jump: Largest joint change between consecutive samples (rad) before the
            path is declared a ``tracking`` failure (a joint flip).
        pose_iters: Gauss-Newton iterations per seed in :func:`solve_pose`.
        continuation_step: Spacing (m; four times that in rad) of the intermediate
            targets between a seed's TCP pose and the target in :func:`solve_pose`.
        stall_iters: A seed is abandoned after this many iterations without a 5 %
            decrease of its error.
        polish_iters: Null-space iterations after convergence in :func:`solve_pose` that
            increase the joint margin.
        n_random_seeds: Extra deterministic random seeds of :func:`solve_pose`.
        random_seed: Seed of those.
    """

    pos_tol: float = 5e-4
    rot_tol: float = 5e-3
    inner_pos_tol: float = 5e-5
    inner_rot_tol: float = 5e-4
    sigma_damp: float = 0.04
    lambda_max: float = 0.04
    sigma_singular: float = 0.01
    max_step: float = 0.2
    null_gain: float = 0.01
    null_temperature: float = 0.1
    center_gain: float = 0.002
    max_null_step: float = 0.02
    track_iters: int = 8
    max_jump: float = 0.3
    pose_iters: int = 150
    continuation_step: float = 0.1
    stall_iters: int = 8
    polish_iters: int = 20
    n_random_seeds: int = 8
    random_seed: int = 0


DEFAULT_SETTINGS = IKSettings()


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


def joint_margins(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Distance of each joint to its nearest limit (rad); negative outside the range.

    Args:
        robot: The robot.
        q: (7,) or (T,7) arm configurations (rad).
    """
    q = np.asarray(q, dtype=float)
    return np.minimum(q - robot.q_min, robot.q_max - q)


def reach_bound(robot: Robot) -> tuple[np.ndarray, float]:
    """A point fixed in the world and an upper bound of the TCP's distance from it.

    The point is the origin of the first arm joint; the bound is the sum of the
    lengths of the joint offsets after it plus the TCP offset (triangle inequality).

    Returns:
        ``(point (3,), radius)`` in the world frame (m).
    """
    model = robot.model
    jids = [model.getJointId(n) for n in robot.arm_joint_names]
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    point = data.oMi[jids[0]].translation.copy()
    radius = sum(float(np.linalg.norm(model.jointPlacements[j].translation)) for j in jids[1:])
    radius += float(np.linalg.norm(model.frames[robot.tcp_frame_id].placement.translation))
    return point, radius


class _Kinematics:
    """One pin.Data and the arm's index bookkeeping, re-used by every evaluation."""

    def __init__(self, robot: Robot, opening: float, settings: IKSettings):
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.fid = robot.tcp_frame_id
        self.qi = robot.arm_q_idx
        self.vi = robot.arm_v_idx
        self.q_full = robot.full_q(np.zeros(len(robot.arm_q_idx)), opening)
        self.lo = robot.q_min
        self.hi = robot.q_max
        self.mid = 0.5 * (robot.q_min + robot.q_max)
        self.half = 0.5 * (robot.q_max - robot.q_min)
        self.s = settings

    def evaluate(self, q: np.ndarray, oMt: pin.SE3) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Error twist (6,), LOCAL Jacobian (6,7), position error (m), rotation error (rad)."""
        self.q_full[self.qi] = q
        pin.computeJointJacobians(self.model, self.data, self.q_full)  # also the placements
        oMc = pin.updateFramePlacement(self.model, self.data, self.fid)
        J = pin.getFrameJacobian(self.model, self.data, self.fid, pin.LOCAL)
        cMt = oMc.actInv(oMt)
        err = pin.log6(cMt).vector
        rot = err[3:]
        return err, J[:, self.vi], _norm(cMt.translation), _norm(rot)

    def within(self, pos: float, rot: float, inner: bool = False) -> bool:
        if inner:
            return pos <= self.s.inner_pos_tol and rot <= self.s.inner_rot_tol
        return pos <= self.s.pos_tol and rot <= self.s.rot_tol

    def null_gradient(self, q: np.ndarray, gain: float) -> np.ndarray:
        """Joint step (7,) that raises the smallest joint margin (soft minimum) and centres."""
        off = q - self.mid
        margin = self.half - np.abs(off)
        w = np.exp(-(margin - margin.min()) / self.s.null_temperature)
        w /= w.sum()
        z = -gain * w * np.sign(off) * np.exp(-margin.min() / self.s.null_temperature)
        z -= self.s.center_gain * off
        return z

    def _dls(self, J: np.ndarray, e: np.ndarray, z: np.ndarray | None) -> tuple[np.ndarray, float]:
        """Damped least-squares step for error ``e`` plus ``z`` projected on the null space."""
        U, S, Vt = svd_thin(J)
        smin = S[-1]
        lam2 = 0.0
        if smin < self.s.sigma_damp:
            lam2 = (1.0 - (smin / self.s.sigma_damp) ** 2) * self.s.lambda_max**2
        d = 1.0 / (S * S + lam2)
        if z is None:
            dq = Vt.T @ (S * d * (U.T @ e))
        else:
            dq = Vt.T @ (S * d * (U.T @ e) - S * S * d * (Vt @ z)) + z
        big = np.abs(dq).max()
        if big > self.s.max_step:
            dq *= self.s.max_step / big
        return dq, float(smin)

    def step(
        self, q: np.ndarray, err: np.ndarray, J: np.ndarray, z: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None, float]:
        """One saturated damped least-squares step.

        Returns:
            ``(q_new, blocked, sigma_min)``: the new configuration (inside the limits),
            the outward push (rad, >0) the task asked of each joint it held at its limit
            (``None`` when no joint saturated), and the smallest singular value of the
            full Jacobian.
        """
        dq, sigma_min = self._dls(J, err, z)
        qn = q + dq
        over = qn > self.hi
        under = qn < self.lo
        if not (over.any() or under.any()):
            return qn, None, sigma_min
        # Saturation: hold the offending joints at their limits, re-solve with the others.
        n = q.shape[0]
        active = np.zeros(n, dtype=bool)
        fixed = np.zeros(n)
        blocked = np.zeros(n)
        for _ in range(n):
            blocked[over] = (qn - self.hi)[over]
            blocked[under] = (self.lo - qn)[under]
            newly = over | under
            active |= newly
            fixed[newly] = np.minimum(np.maximum(qn, self.lo), self.hi)[newly] - q[newly]
            Jw = J.copy()
            Jw[:, active] = 0.0
            zz = None if z is None else np.where(active, 0.0, z)
            dq, _ = self._dls(Jw, err - J[:, active] @ fixed[active], zz)
            dq[active] = fixed[active]
            qn = q + dq
            over = ~active & (qn > self.hi)
            under = ~active & (qn < self.lo)
            if not (over.any() or under.any()):
                break
        return np.minimum(np.maximum(qn, self.lo), self.hi), blocked, sigma_min


def _classify(
    kin: _Kinematics,
    blocked: np.ndarray | None,
    q: np.ndarray,
    sigma_min: float,
    oMt: pin.SE3,
    reach: tuple[np.ndarray, float],
) -> tuple[str, str | None, str]:
    """Cause, joint name, detail of a failure to reach ``oMt`` from ``q``."""
    point, radius = reach
    dist = float(np.linalg.norm(oMt.translation - point))
    if dist > radius:
        return "unreachable", None, f"target {dist:.3f} m from the shoulder, reach < {radius:.3f} m"
    # A joint at its limit that the task pushes further out.
    at_limit = (q <= kin.lo + 1e-9) | (q >= kin.hi - 1e-9)
    push = np.where(at_limit, blocked, 0.0) if blocked is not None else np.zeros_like(q)
    if push.max() > 0.0:
        j = int(np.argmax(push))
        name = kin.robot.arm_joint_names[j]
        side = "upper" if q[j] >= kin.hi[j] - 1e-9 else "lower"
        return "joint_limit", name, f"{name} at its {side} limit {q[j]:+.4f} rad"
    if sigma_min < kin.s.sigma_singular:
        return "singularity", None, f"smallest singular value of J {sigma_min:.4f}"
    return "unreachable", None, "error does not decrease"


def _as_se3(M: np.ndarray) -> pin.SE3:
    M = np.asarray(M, dtype=float)
    return pin.SE3(M[:3, :3].copy(), M[:3, 3].copy())


def _solve_one(
    kin: _Kinematics, q0: np.ndarray, oMt: pin.SE3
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
            for _ in range(2):
                q, blocked, sigma = kin.step(q, e_i, J_i, kin.null_gradient(q, s.null_gain))
                e_i, J_i, _, _ = kin.evaluate(q, oMi)
                it += 1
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
    kin = _Kinematics(robot, opening, settings)
    oMt = _as_se3(oMtcp)
    seeds = _prepare_seeds(robot, seeds, settings)
    reach = reach_bound(robot)
    point, radius = reach
    if float(np.linalg.norm(oMt.translation - point)) > radius:
        cause, joint, detail = _classify(kin, None, seeds[0], 1.0, oMt, reach)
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
    cause, joint, detail = _classify(kin, blocked, q, sigma, oMt, reach)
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
    kin = _Kinematics(robot, opening, settings)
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
        oMt = _as_se3(path[k])
        if float(np.linalg.norm(oMt.translation - point)) > radius:
            cause, joint, detail = _classify(kin, None, q, 1.0, oMt, reach)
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
            cause, joint, detail = _classify(kin, blocked, q, sigma, oMt, reach)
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
