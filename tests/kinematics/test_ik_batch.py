"""Tests of regrasp_exec.kinematics.ik_batch: the batched pose IK against
the per-solve solver of ik.py / ik_step.py (Pinocchio's kinematics), and the poses its
solutions reach measured with tests/trajectory_check.py's own model."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from regrasp_exec.kinematics.axis_ik import arm_chain
from regrasp_exec.kinematics.ik import _random_seeds, _solve_one
from regrasp_exec.kinematics.ik_batch import BatchKinematics, exp6, log6, solve_batch
from regrasp_exec.kinematics.ik_step import DEFAULT_SETTINGS, ArmKinematics, as_se3

from ..trajectory_check import arm_world, tcp_poses

FRESH = replace(DEFAULT_SETTINGS, pose_iters=60, polish_iters=5, stall_iters=5)


@pytest.fixture(scope="module")
def kins(panda):
    return ArmKinematics(panda, 0.08, FRESH), BatchKinematics(arm_chain(panda), FRESH)


def _targets(robot, n: int, seed: int):
    T = np.array([robot.tcp_pose(q) for q in _random_seeds(robot, n, seed)])
    return T, T[:, :3, :3], T[:, :3, 3]


def test_log6_exp6_match_pinocchio():
    rng = np.random.default_rng(1)
    xi = rng.standard_normal((40, 6))
    xi[:10, 3:] *= 1e-6  # near the identity
    w = xi[10:20, 3:]
    xi[10:20, 3:] = w / np.linalg.norm(w, axis=1, keepdims=True) * (np.pi - 1e-3)  # near pi
    R, p = exp6(xi)
    for b in range(len(xi)):
        M = pin.exp6(pin.Motion(xi[b]))
        assert np.abs(R[b] - M.rotation).max() < 1e-12 and np.abs(p[b] - M.translation).max() < 1e-12
    v, _ = log6(R, p)
    for b in range(len(xi)):
        ref = pin.log6(pin.SE3(R[b], p[b])).vector
        assert np.abs(v[b] - ref).max() < 1e-9, (b, v[b], ref)


def test_evaluate_and_step_match_the_per_solve_kinematics(panda, kins):
    kin, bk = kins
    Q = _random_seeds(panda, 60, 11)
    Q[:, 3] = panda.q_max[3] - 1e-3  # joint 4 at its limit: saturated steps
    Q[::2, 5] = panda.q_min[5] + 1e-3
    T, R_t, p_t = _targets(panda, 60, 12)
    err, J, pos, rot = bk.evaluate(Q, R_t, p_t)
    qn, blocked, saturated, sigma = bk.step(Q, err, J, bk.null_gradient(Q, 0.01))
    assert saturated.sum() > 20
    for b in range(len(Q)):
        e1, J1, p1, r1 = kin.evaluate(Q[b], as_se3(T[b]))
        assert np.abs(e1 - err[b]).max() < 1e-9 and np.abs(J1 - J[b]).max() < 1e-12
        assert abs(p1 - pos[b]) < 1e-12 and abs(r1 - rot[b]) < 1e-9
        q1, bl1, s1 = kin.step(Q[b], e1, J1, kin.null_gradient(Q[b], 0.01))
        assert (bl1 is not None) == saturated[b]
        assert np.abs(q1 - qn[b]).max() < 1e-9 and abs(s1 - sigma[b]) < 1e-9
        if bl1 is not None:
            assert np.abs(bl1 - blocked[b]).max() < 1e-9


def test_solve_batch_agrees_with_solve_one(panda, kins):
    """Random seeds toward random reachable targets: the same verdict per seed, the same
    solution where both converge, and the batch's solutions reach the target as measured by
    an independent model of the arm."""
    kin, bk = kins
    seeds = _random_seeds(panda, 40, 5)
    T, R_t, p_t = _targets(panda, 40, 6)
    res = solve_batch(bk, seeds, R_t, p_t)
    ok_one = []
    for b in range(len(seeds)):
        q, ok, pos, rot, _, blocked, sigma = _solve_one(kin, seeds[b], as_se3(T[b]))
        ok_one.append(ok)
        assert ok == bool(res.ok[b]), b
        assert np.abs(q - res.q[b]).max() < 1e-6, (b, ok)
        if not ok:
            assert (blocked is not None) == bool(res.saturated[b])
            assert abs(sigma - res.sigma[b]) < 1e-6
    assert 10 <= sum(ok_one) < len(seeds)  # both verdicts occur
    M = tcp_poses(arm_world(panda.spec, panda.oMbase), res.q[res.ok])
    dp = np.linalg.norm(M[:, :3, 3] - p_t[res.ok], axis=1)
    dr = [np.linalg.norm(pin.log3(A[:3, :3].T @ Rb)) for A, Rb in zip(M, R_t[res.ok])]
    assert dp.max() < FRESH.pos_tol and max(dr) < FRESH.rot_tol
    assert np.all(res.q >= panda.q_min) and np.all(res.q <= panda.q_max)
