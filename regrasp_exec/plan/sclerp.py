"""Screw linear interpolation (ScLERP) between poses.

ScLERP follows the constant screw between two poses:
``sclerp(oMa, oMb, tau) = oMa @ exp(tau * log(oMa^-1 @ oMb))``, computed with
Pinocchio's ``exp6``/``log6`` (the same path as the dual-quaternion form
``A (A^* B)^tau`` of Sarker et al., 2020). The relative rotation is taken the
short way (angle in ``[0, pi]``); for a displacement of more than half a turn
interpolate the screw itself (:func:`regrasp_exec.plan.screws.screw_displace`).

Because the interpolated path is a one-parameter subgroup, ScLERP between the
end-effector poses ``oMobj(0) @ objMtcp`` and ``oMobj(1) @ objMtcp`` of a rigidly
held object reproduces the object's constant screw exactly.

Dual quaternions appear only in :func:`to_dual_quaternion` /
:func:`from_dual_quaternion`, with the layout
``[qr_w, qr_x, qr_y, qr_z, qd_w, qd_x, qd_y, qd_z]``, ``qd = 0.5 * (0, p) * qr``.

Units: m, rad.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import pinocchio as pin

logger = logging.getLogger(__name__)

__all__ = [
    "from_dual_quaternion",
    "sclerp",
    "sclerp_path",
    "sclerp_steps",
    "to_dual_quaternion",
]


def _se3(M: np.ndarray) -> pin.SE3:
    M = np.asarray(M, dtype=float)
    return pin.SE3(M[:3, :3], M[:3, 3])


def _relative_twist(oMa: np.ndarray, oMb: np.ndarray) -> tuple[pin.SE3, np.ndarray]:
    A = _se3(oMa)
    return A, np.array(pin.log6(A.actInv(_se3(oMb))).vector)


def sclerp(oMa: np.ndarray, oMb: np.ndarray, tau: float) -> np.ndarray:
    """The pose at fraction ``tau`` of the constant screw from ``oMa`` to ``oMb``.

    Args:
        oMa: Start pose (4x4).
        oMb: End pose (4x4).
        tau: Path parameter; 0 gives ``oMa``, 1 gives ``oMb``.

    Returns:
        ``oMa @ exp(tau * log(oMa^-1 @ oMb))`` (4x4).
    """
    A, xi = _relative_twist(oMa, oMb)
    return (A * pin.exp6(tau * xi)).homogeneous


def sclerp_steps(
    oMa: np.ndarray, oMb: np.ndarray, max_step_m: float = 0.01, max_step_rad: float = 0.02
) -> int:
    """Number of equal ScLERP steps so that consecutive poses differ by at most the given bounds.

    The moving frame's origin travels along a helix at constant speed ``|v|`` (the linear
    part of the body-frame twist), and every step is the same relative transform, so
    ``ceil(|v| / max_step_m)`` steps bound the origin's chord per step and
    ``ceil(|w| / max_step_rad)`` steps bound the rotation per step.

    Returns:
        At least 1.
    """
    return _steps(_relative_twist(oMa, oMb)[1], max_step_m, max_step_rad)


def _steps(xi: np.ndarray, max_step_m: float, max_step_rad: float) -> int:
    lin, ang = float(np.linalg.norm(xi[:3])), float(np.linalg.norm(xi[3:]))
    return max(1, math.ceil(lin / max_step_m), math.ceil(ang / max_step_rad))


def sclerp_path(
    oMa: np.ndarray, oMb: np.ndarray, max_step_m: float = 0.01, max_step_rad: float = 0.02
) -> np.ndarray:
    """Poses along the constant screw from ``oMa`` to ``oMb``, both endpoints included.

    Args:
        oMa: Start pose (4x4).
        oMb: End pose (4x4).
        max_step_m: Largest displacement of the moving frame's origin between consecutive
            poses (m).
        max_step_rad: Largest rotation between consecutive poses (rad).

    Returns:
        (T,4,4) poses, ``T >= 2``; the first is ``oMa`` and the last ``oMb`` exactly.
    """
    A, xi = _relative_twist(oMa, oMb)
    n = _steps(xi, max_step_m, max_step_rad)
    out = np.empty((n + 1, 4, 4))
    for k in range(n + 1):
        out[k] = (A * pin.exp6((k / n) * xi)).homogeneous
    out[0] = np.asarray(oMa, dtype=float)
    out[-1] = np.asarray(oMb, dtype=float)
    return out


def to_dual_quaternion(M: np.ndarray) -> np.ndarray:
    """Unit dual quaternion of a pose, with a non-negative real scalar part.

    Args:
        M: Pose (4x4).

    Returns:
        (8,) ``[qr_w, qr_x, qr_y, qr_z, qd_w, qd_x, qd_y, qd_z]`` with ``qd = 0.5 (0, p) qr``.
    """
    M = np.asarray(M, dtype=float)
    q = pin.Quaternion(M[:3, :3]).normalized()
    qr = np.array([q.w, q.x, q.y, q.z])
    if qr[0] < 0:
        qr = -qr
    qd = 0.5 * _qmul(np.concatenate([[0.0], M[:3, 3]]), qr)
    return np.concatenate([qr, qd])


def from_dual_quaternion(dq: np.ndarray) -> np.ndarray:
    """Pose of a dual quaternion (``dq`` and ``-dq`` give the same pose).

    The real part is normalized first (and the dual part scaled with it).

    Args:
        dq: (8,) ``[qr_w, qr_x, qr_y, qr_z, qd_w, qd_x, qd_y, qd_z]``.

    Returns:
        The 4x4 pose.

    Raises:
        ValueError: When the real part is (near) zero.
    """
    dq = np.asarray(dq, dtype=float).reshape(8)
    qr, qd = dq[:4], dq[4:]
    n = float(np.linalg.norm(qr))
    if not n > 1e-12:
        raise ValueError(f"dual quaternion with a zero real part: {dq.tolist()}")
    qr, qd = qr / n, qd / n
    w, x, y, z = qr
    M = np.eye(4)
    M[:3, :3] = pin.Quaternion(w, x, y, z).toRotationMatrix()
    t = 2.0 * _qmul(qd, qr * np.array([1.0, -1.0, -1.0, -1.0]))
    M[:3, 3] = t[1:]
    return M


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions given as ``(w, x, y, z)``."""
    aw, av = a[0], a[1:]
    bw, bv = b[0], b[1:]
    return np.concatenate([[aw * bw - av @ bv], aw * bv + bw * av + np.cross(av, bv)])
