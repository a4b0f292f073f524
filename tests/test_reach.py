"""The batched reachability screen against forward kinematics and the pose IK."""

from __future__ import annotations

import numpy as np

from regrasp_exec.ik import IKSettings, solve_pose
from regrasp_exec.reach import reachable_poses


def test_poses_of_configurations_within_the_limits_are_reachable(panda):
    rng = np.random.default_rng(3)
    lo, hi = panda.q_min, panda.q_max
    qs = lo + 0.05 * (hi - lo) + rng.random((60, 7)) * 0.9 * (hi - lo)
    poses = np.array([panda.tcp_pose(q) for q in qs])
    ok = reachable_poses(panda, poses)
    assert ok.mean() >= 0.95, ok.mean()


def test_poses_beyond_the_reach_are_not(panda):
    M = panda.tcp_pose(np.asarray(panda.spec.q_home))
    far = np.repeat(M[None], 5, axis=0)
    far[:, 0, 3] = [1.2, 1.4, 2.0, -1.5, 1.1]
    assert not reachable_poses(panda, far).any()
    assert reachable_poses(panda, M[None]).all()


def test_a_pass_is_a_pose_the_ik_reaches(panda):
    """No false positive: every pose the screen passes, the 6-D pose IK solves too."""
    rng = np.random.default_rng(4)
    M = panda.tcp_pose(np.asarray(panda.spec.q_home))
    poses = np.repeat(M[None], 30, axis=0)
    poses[:, :3, 3] = rng.uniform([0.2, -0.6, -0.1], [0.9, 0.6, 0.6], (30, 3))
    ok = reachable_poses(panda, poses)
    assert 0 < ok.sum() < len(ok)
    for k in np.flatnonzero(ok):
        sol = solve_pose(panda, poses[k], np.array([panda.spec.q_home]),
                         settings=IKSettings(n_random_seeds=30))
        assert sol.ok, k


def test_deterministic(panda):
    rng = np.random.default_rng(5)
    M = panda.tcp_pose(np.asarray(panda.spec.q_home))
    poses = np.repeat(M[None], 20, axis=0)
    poses[:, :3, 3] = rng.uniform([0.3, -0.4, 0.0], [0.8, 0.4, 0.5], (20, 3))
    assert np.array_equal(reachable_poses(panda, poses), reachable_poses(panda, poses))
