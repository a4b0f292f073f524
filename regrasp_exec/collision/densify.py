"""Joint paths interpolated to the collision check's resolution.

:func:`densify` interpolates a joint path in joint space so that consecutive
configurations are at most ``MAX_STEP_M`` / ``MAX_STEP_RAD`` apart in TCP motion (verified
on the interpolated configurations, refined where the interpolation bends), at most
``MAX_STEP_JOINT`` apart in any joint, and the object moves at most ``MAX_STEP_M`` /
``MAX_STEP_RAD`` between them. :func:`collision.check_path` checks every configuration it
returns, and bounds the motion between them (:mod:`.swept_reach`).
"""

from __future__ import annotations

import logging

import numpy as np
import pinocchio as pin

from ..kinematics.robots import Robot

logger = logging.getLogger(__name__)

__all__ = ["MAX_STEP_JOINT", "MAX_STEP_M", "MAX_STEP_RAD", "densify", "interp_poses", "pose_steps",
           "rot_angle", "tcp_poses"]

MAX_STEP_M = 0.01
"""Largest TCP (and object) translation between two checked configurations (m)."""
MAX_STEP_RAD = 0.02
"""Largest TCP (and object) rotation between two checked configurations (rad)."""
MAX_STEP_JOINT = 0.05
"""Largest change of any joint between two checked configurations (rad)."""


def rot_angle(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Rotation angle of ``Ra^T Rb`` for stacks of rotations (...,3,3), rad."""
    c = (np.einsum("...ji,...ji->...", Ra, Rb) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


def tcp_poses(robot: Robot, data: pin.Data, q0: np.ndarray, q_arm: np.ndarray) -> np.ndarray:
    """World TCP poses (T,4,4) for arm configurations ``q_arm`` (T,7) (other joints at ``q0``)."""
    out = np.empty((len(q_arm), 4, 4))
    fid = robot.tcp_frame_id
    q = q0.copy()
    for i, qa in enumerate(q_arm):
        q[robot.arm_q_idx] = qa
        pin.forwardKinematics(robot.model, data, q)
        out[i] = pin.updateFramePlacement(robot.model, data, fid).homogeneous
    return out


def pose_steps(Ma: np.ndarray, Mb: np.ndarray) -> np.ndarray:
    """max(translation / MAX_STEP_M, rotation / MAX_STEP_RAD) between pose stacks."""
    dp = np.linalg.norm(Mb[..., :3, 3] - Ma[..., :3, 3], axis=-1) / MAX_STEP_M
    dr = rot_angle(Ma[..., :3, :3], Mb[..., :3, :3]) / MAX_STEP_RAD
    return np.maximum(dp, dr)


def _fractions(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Segment index and fraction in (0, 1] of every interpolated configuration."""
    seg = np.repeat(np.arange(len(n)), n)
    start = np.concatenate([[0], np.cumsum(n)[:-1]])
    j = np.arange(len(seg)) - start[seg] + 1
    return seg, j / n[seg]


def interp_poses(M: np.ndarray, seg: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Geodesic interpolation ``M[k] exp(f log(M[k]^-1 M[k+1]))`` (N,4,4) for k = seg."""
    out = M[seg + 1].copy()
    moving = np.abs(M[1:] - M[:-1]).max(axis=(1, 2)) > 1e-12
    lo = np.searchsorted(seg, np.arange(len(M) - 1), side="left")
    hi = np.searchsorted(seg, np.arange(len(M) - 1), side="right")
    for k in np.flatnonzero(moving):
        A = pin.SE3(M[k])
        xi = pin.log6(A.actInv(pin.SE3(M[k + 1]))).vector
        for i in range(lo[k], hi[k] - 1):  # the last one is sample k+1 itself
            out[i] = (A * pin.exp6(f[i] * xi)).homogeneous
    return out


def densify(
    robot: Robot,
    q_path: np.ndarray,
    opening: np.ndarray,
    oMobj: np.ndarray,
    held: bool,
    data: pin.Data | None = None,
    max_refine: int = 6,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Interpolate a joint path to the checking resolution.

    Consecutive output configurations are at most ``MAX_STEP_M`` / ``MAX_STEP_RAD``
    apart in TCP motion (verified on the interpolated configurations, refined
    where the joint-space interpolation bends), ``MAX_STEP_JOINT`` in any joint,
    and the object moves at most ``MAX_STEP_M`` / ``MAX_STEP_RAD``. A held object
    keeps its pose relative to the TCP (interpolated between samples); a free one
    is interpolated in the world.

    Args:
        robot: The robot.
        q_path: Arm joint path (T,7), rad.
        opening: Finger opening per sample (T,), m.
        oMobj: Object pose per sample (T,4,4).
        held: Whether the object moves with the hand.
        data: Pinocchio data to reuse.
        max_refine: Maximum number of refinement rounds.

    Returns:
        ``(q (N,7), opening (N,), oMobj (N,4,4), at (N,))`` where ``at`` is the
        fractional input-sample index of each configuration.
    """
    data = data or robot.model.createData()
    q_path = np.asarray(q_path, dtype=float)
    T = len(q_path)
    q0 = pin.neutral(robot.model)
    oMtcp = tcp_poses(robot, data, q0, q_path)
    if T == 1:
        return q_path.copy(), opening.copy(), oMobj.copy(), np.zeros(1)
    dq = np.abs(np.diff(q_path, axis=0)).max(axis=1) / MAX_STEP_JOINT
    need = np.maximum(pose_steps(oMtcp[:-1], oMtcp[1:]), dq)
    need = np.maximum(need, pose_steps(oMobj[:-1], oMobj[1:]))
    n = np.maximum(1, np.ceil(need - 1e-9)).astype(int)
    for _ in range(max_refine + 1):
        seg, f = _fractions(n)
        q = q_path[seg] + f[:, None] * (q_path[seg + 1] - q_path[seg])
        # Dense TCP poses; the input samples' poses are reused (f == 1).
        Mk = np.empty((len(f), 4, 4))
        last = f >= 1.0
        Mk[last] = oMtcp[seg[last] + 1]
        if not np.all(last):
            Mk[~last] = tcp_poses(robot, data, q0, q[~last])
        prev = np.concatenate([oMtcp[:1], Mk[:-1]])
        step = pose_steps(prev, Mk)
        worst = np.zeros(T - 1)
        np.maximum.at(worst, seg, step)
        bad = worst > 1.0 + 1e-9
        if not np.any(bad):
            break
        n[bad] = np.ceil(n[bad] * worst[bad] * 1.05).astype(int)
    else:  # pragma: no cover - smooth kinematics converge in one or two rounds
        logger.warning("densify: %d segments did not reach the resolution", int(bad.sum()))
    ops = opening[seg] + f * (opening[seg + 1] - opening[seg])
    if held:
        tcpMobj = np.linalg.inv(oMtcp) @ oMobj
        objs = Mk @ interp_poses(tcpMobj, seg, f)
    else:
        objs = interp_poses(oMobj, seg, f)
    return (
        np.concatenate([q_path[:1], q]),
        np.concatenate([opening[:1], ops]),
        np.concatenate([oMobj[:1], objs]),
        np.concatenate([[0.0], seg + f]),
    )
