"""The damped least-squares step of the TCP inverse kinematics, and what it needs.

The error is ``e = log6(oMtcp(q)^-1 * oMtarget)`` (a body twist of the TCP frame,
Pinocchio order: linear first) with the frame Jacobian expressed in the same (LOCAL)
frame, so that ``J dq = e`` to first order. The step is damped least squares from the
SVD of the 6x7 Jacobian, with the damping raised smoothly near singularities
(Nakamura/Maciejewski). Joint limits are enforced by saturation: a joint whose step
would leave its range is moved exactly to the limit and removed from the task (its
column zeroed, its contribution subtracted from the error), and the remaining joints
are re-solved (after Flacco et al., "saturation in the null space"). The 7th degree of
freedom is used, in the null space of the task, to keep the joints away from their
limits (gradient of a soft minimum of the joint margins plus a weak pull to mid-range).
:func:`classify_failure` names why a pose is not reached. The solvers built on the
step: :mod:`.ik` (single poses), :mod:`.ik_path` and :mod:`.carry` (paths).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .robots import Robot

__all__ = [
    "DEFAULT_SETTINGS",
    "ArmKinematics",
    "IKSettings",
    "as_se3",
    "classify_failure",
    "joint_margins",
    "reach_bound",
    "smallest_singular_value",
    "svd_thin",
]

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


# the reductions and Pinocchio calls of the inner loop, looked up once (ndarray.min() and
# the like are these ufuncs' reduce behind a Python wrapper: the same numbers)
_MIN, _MAX, _SUM = np.minimum.reduce, np.maximum.reduce, np.add.reduce
_JOINT_JACOBIANS = pin.computeJointJacobians
_FRAME_PLACEMENT = pin.updateFramePlacement
_FRAME_JACOBIAN = pin.getFrameJacobian
_LOCAL = pin.LOCAL
_LOG6 = pin.log6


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

    The point is the origin of the first arm joint; the bound is the chain's
    (:func:`axis_ik.arm_reaches` plus the TCP's offset from the last joint).

    Returns:
        ``(point (3,), radius)`` in the world frame (m).
    """
    from .axis_ik import arm_chain

    chain = arm_chain(robot)
    return chain.shoulder.copy(), float(chain.reach)


class ArmKinematics:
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
        # the settings the inner loop reads, as plain attributes (the same numbers)
        self._damp = settings.sigma_damp
        self._lam2 = settings.lambda_max**2
        self._max_step = settings.max_step
        self._temperature = settings.null_temperature
        self._center = settings.center_gain

    def evaluate(self, q: np.ndarray, oMt: pin.SE3) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Error twist (6,), LOCAL Jacobian (6,7), position error (m), rotation error (rad)."""
        model, data, fid = self.model, self.data, self.fid
        self.q_full[self.qi] = q
        _JOINT_JACOBIANS(model, data, self.q_full)  # also the placements
        oMc = _FRAME_PLACEMENT(model, data, fid)
        J = _FRAME_JACOBIAN(model, data, fid, _LOCAL)
        cMt = oMc.actInv(oMt)
        err = _LOG6(cMt).vector
        t = cMt.translation
        rot = err[3:]
        return err, J[:, self.vi], math.sqrt(t.dot(t)), math.sqrt(rot.dot(rot))

    def within(self, pos: float, rot: float, inner: bool = False) -> bool:
        if inner:
            return pos <= self.s.inner_pos_tol and rot <= self.s.inner_rot_tol
        return pos <= self.s.pos_tol and rot <= self.s.rot_tol

    def null_gradient(self, q: np.ndarray, gain: float) -> np.ndarray:
        """Joint step (7,) that raises the smallest joint margin (soft minimum) and centres."""
        off = q - self.mid
        margin = self.half - np.abs(off)
        m = _MIN(margin)
        # exp(-(margin - m) / T): m - margin is -(margin - m) to the bit (a zero's sign
        # aside, which exp does not see)
        w = np.exp((m - margin) / self._temperature)
        w /= _SUM(w)
        z = -gain * w * np.sign(off) * np.exp(-m / self._temperature)
        z -= self._center * off
        return z

    def _dls(self, J: np.ndarray, e: np.ndarray, z: np.ndarray | None) -> tuple[np.ndarray, float]:
        """Damped least-squares step for error ``e`` plus ``z`` projected on the null space:
        ``V S (S^2 + l^2)^-1 U^T e`` plus ``z`` less its part ``V S^2 (S^2 + l^2)^-1 V^T z``
        that the task would undo.

        (The products as ndarray.dot: the same BLAS products as ``@``, with less of
        numpy's dispatch; tests/kinematics compares the two to the bit.)"""
        U, S, Vt = svd_thin(J)
        smin = S[-1]
        SS = S * S
        if smin < self._damp:
            d = 1.0 / (SS + (1.0 - (smin / self._damp) ** 2) * self._lam2)
        else:
            d = 1.0 / SS  # (S * S + 0.0: the same numbers, S * S >= +0)
        if z is None:
            dq = Vt.T.dot(S * d * U.T.dot(e))
        else:
            dq = Vt.T.dot(S * d * U.T.dot(e) - SS * d * Vt.dot(z)) + z
        big = _MAX(np.abs(dq))
        if big > self._max_step:
            dq *= self._max_step / big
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


def classify_failure(
    kin: ArmKinematics,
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


def as_se3(M: np.ndarray) -> pin.SE3:
    M = np.asarray(M, dtype=float)
    return pin.SE3(M[:3, :3].copy(), M[:3, 3].copy())
