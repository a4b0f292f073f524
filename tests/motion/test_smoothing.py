"""Tests of regrasp_exec.motion.smoothing: kinks of a joint path removed within the self-motion.

The kinked path is made here: a smooth joint curve of the real Panda, then a window of
its samples pushed along the self-motion (the Jacobian's null space, re-projected onto
each sample's TCP pose) by a triangular bump, which leaves the TCP path as it was and
puts sharp turns into the joint path. The checks are independent of the smoother: forward
kinematics of the answer, the turn angles, the joint limits.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from regrasp_exec.motion.smoothing import KINK_RAD, kinks, smooth_self_motion, turn_angles

from ..trajectory_check import arm_world, tcp_poses


def pose_error(robot, q, M) -> tuple[float, float]:
    """Position (m) and rotation (rad) error of the TCP at ``q`` from ``M``, by the forward
    kinematics of tests/trajectory_check.py's own model (not the robot's the smoother uses)."""
    T = tcp_poses(arm_world(robot.spec, robot.oMbase), q)[0]
    return (float(np.linalg.norm(T[:3, 3] - M[:3, 3])),
            float(np.linalg.norm(pin.log3(T[:3, :3].T @ M[:3, :3]))))


def null_move(robot, q, M, amount: float, steps: int = 20) -> np.ndarray:
    """``q`` moved by about ``amount`` rad along its self-motion, staying on pose ``M``."""
    x = q.copy()
    model, data = robot.model, robot.model.createData()
    for _ in range(steps):
        qf = robot.full_q(x, 0.04)
        pin.computeJointJacobians(model, data, qf)
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(model, data, robot.tcp_frame_id, pin.LOCAL)[:, robot.arm_v_idx]
        n = np.linalg.svd(J)[2][-1]
        x = x + (amount / steps) * n * np.sign(n[0] or 1.0)
        for _ in range(5):  # back onto the pose
            qf = robot.full_q(x, 0.04)
            pin.computeJointJacobians(model, data, qf)
            oMc = pin.updateFramePlacement(model, data, robot.tcp_frame_id)
            J = pin.getFrameJacobian(model, data, robot.tcp_frame_id, pin.LOCAL)[:, robot.arm_v_idx]
            e = pin.log6(oMc.actInv(pin.SE3(M))).vector
            x = x + np.linalg.pinv(J) @ e
    return x


def smooth_curve(panda, n: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """A smooth joint curve of the Panda from its home configuration (n,7), about 1 cm /
    0.02 rad of TCP per sample, and its TCP poses (n,4,4)."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    amp = np.array([0.3, 0.2, 0.2, 0.2, 0.2, 0.2, 0.3])
    q = np.array(panda.spec.q_home) + amp * np.sin(0.5 * np.pi * s)
    return q, np.array([panda.tcp_pose(x) for x in q])


def detour(panda, q, P, bump) -> np.ndarray:
    """Each sample of ``q`` moved by ``bump[i]`` rad along its self-motion, on its pose."""
    return np.array([null_move(panda, x, M, b) if b else x for x, M, b in zip(q, P, bump)])


@pytest.fixture(scope="module")
def kinked(panda):
    q, P = smooth_curve(panda)
    bump = np.zeros(len(q))
    bump[25:31] = 0.08 * np.array([1, 2, 3, 3, 2, 1]) / 3  # a sharp self-motion detour
    qk = detour(panda, q, P, bump)
    assert max(pose_error(panda, x, M)[0] for x, M in zip(qk, P)) < 1e-6  # the premise
    assert kinks(qk)  # the detour turns sharply
    assert not kinks(q)
    return q, qk, P


def test_kinks_removed_tcp_kept(panda, kinked):
    _, qk, P = kinked
    out, n = smooth_self_motion(panda, P, qk, 0.04)
    assert n == len(kinks(qk)) and not kinks(out)
    assert turn_angles(out).max() < KINK_RAD < turn_angles(qk).max()
    err = np.array([pose_error(panda, x, M) for x, M in zip(out, P)])
    assert err[:, 0].max() <= 5e-5 and err[:, 1].max() <= 5e-4
    assert np.all(out >= panda.q_min) and np.all(out <= panda.q_max)
    assert np.array_equal(out[0], qk[0]) and np.array_equal(out[-1], qk[-1])


def test_smooth_path_unchanged(panda, kinked):
    q, _, P = kinked
    out, n = smooth_self_motion(panda, P, q, 0.04)
    assert n == 0 and np.array_equal(out, q) and out is not q


def test_kept_samples_do_not_move(panda, kinked):
    _, qk, P = kinked
    keep = kinks(qk)
    out, n = smooth_self_motion(panda, P, qk, 0.04, keep=keep)
    assert n == 0 and np.array_equal(out, qk)  # every kink is the TCP path's own


def test_exact_samples_polished(panda, kinked):
    """A sample left 0.3 mm off its pose (within the tracker's outer tolerance) is put back
    on it to the inner tolerance when it is where the fingers close or open."""
    q, _, P = kinked
    off = q.copy()
    off[-1] = off[-1] + np.array([0, 0, 0, 0, 0, 0.002, 0])
    assert pose_error(panda, off[-1], P[-1])[0] > 1e-4
    out, _ = smooth_self_motion(panda, P, off, 0.04, exact=(len(q) - 1,))
    assert pose_error(panda, out[-1], P[-1])[0] <= 5e-5

