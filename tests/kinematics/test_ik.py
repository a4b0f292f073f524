"""Tests of regrasp_exec.kinematics.ik: pose IK, resolved-rate path tracking, failures, determinism.

The poses reached are measured with tests/trajectory_check.py's own Pinocchio model (built
from the URDF there), not with the robot model whose kinematics the IK uses.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from regrasp_exec.exceptions import MotionFailure
from regrasp_exec.kinematics import ik, ik_path

from ..trajectory_check import arm_world, tcp_poses

POS_TOL = ik.DEFAULT_SETTINGS.pos_tol
ROT_TOL = ik.DEFAULT_SETTINGS.rot_tol


def body_path(oMa: np.ndarray, xi_body, step_m: float = 0.01, step_rad: float = 0.02) -> np.ndarray:
    """ScLERP samples (T,4,4) of ``oMa * exp(tau * xi_body)``, tau in [0, 1]."""
    xi = np.asarray(xi_body, dtype=float)
    n = int(np.ceil(max(np.linalg.norm(xi[:3]) / step_m, np.linalg.norm(xi[3:]) / step_rad, 1)))
    A = pin.SE3(oMa)
    return np.array([(A * pin.exp6(pin.Motion(xi * (k / n)))).homogeneous for k in range(n + 1)])


def sclerp_path(oMa: np.ndarray, oMb: np.ndarray, **kw) -> np.ndarray:
    xi = pin.log6(pin.SE3(oMa).actInv(pin.SE3(oMb))).vector
    return body_path(oMa, xi, **kw)


def pose_error(robot, q: np.ndarray, oMt: np.ndarray) -> tuple[float, float]:
    """Position (m) and rotation (rad) error of FK(q) w.r.t. oMt, computed independently: the
    forward kinematics of tests/trajectory_check.py's own model, not the robot's that the IK
    uses."""
    M = tcp_poses(arm_world(robot.spec, robot.oMbase), q)[0]
    dp = float(np.linalg.norm(M[:3, 3] - oMt[:3, 3]))
    dr = float(np.linalg.norm(pin.log3(M[:3, :3].T @ oMt[:3, :3])))
    return dp, dr


def within_limits(robot, q: np.ndarray) -> bool:
    q = np.atleast_2d(q)
    return bool(np.all(q >= robot.q_min) and np.all(q <= robot.q_max))


@pytest.fixture(scope="module")
def q_home(panda) -> np.ndarray:
    return np.array(panda.spec.q_home)


def test_fk_ik_round_trip_random_poses(panda, q_home):
    rng = np.random.default_rng(7)
    lo = panda.q_min + 0.15 * (panda.q_max - panda.q_min)
    hi = panda.q_max - 0.15 * (panda.q_max - panda.q_min)
    for _ in range(6):
        q_true = lo + rng.random(7) * (hi - lo)
        oMt = panda.tcp_pose(q_true)
        sol = ik.solve_pose(panda, oMt, q_home)
        assert sol.ok, sol.failure
        assert sol.failure is None
        dp, dr = pose_error(panda, sol.q, oMt)
        assert dp <= POS_TOL and dr <= ROT_TOL
        assert abs(dp - sol.pos_error) < 1e-9 and abs(dr - sol.rot_error) < 1e-6
        assert within_limits(panda, sol.q)
        assert sol.min_joint_margin == pytest.approx(float(np.min(ik.joint_margins(panda, sol.q))))


def test_solve_pose_prefers_largest_margin(panda, q_home):
    oMt = panda.tcp_pose(q_home + np.array([0.2, 0.1, -0.1, 0.2, 0.1, -0.1, 0.3]))
    sols = ik.solve_pose_all(panda, oMt, q_home)
    assert all(s.ok for s in sols)
    margins = [s.min_joint_margin for s in sols]
    assert margins == sorted(margins, reverse=True)
    best = ik.solve_pose(panda, oMt, q_home)
    assert np.array_equal(best.q, sols[0].q)
    # Distinct solutions really are distinct configurations of the same pose.
    for s in sols:
        dp, dr = pose_error(panda, s.q, oMt)
        assert dp <= POS_TOL and dr <= ROT_TOL
    for a in range(len(sols)):
        for b in range(a + 1, len(sols)):
            assert np.abs(sols[a].q - sols[b].q).max() >= 0.05


def test_straight_line_tracked_within_tolerance(panda, q_home):
    oMa = panda.tcp_pose(q_home)
    oMb = oMa.copy()
    oMb[:3, 3] += [0.05, 0.15, -0.1]
    oMb[:3, :3] = oMb[:3, :3] @ pin.exp3(np.array([0.0, 0.0, 0.4]))
    path = sclerp_path(oMa, oMb)
    assert len(path) > 15
    res = ik_path.track_path(panda, q_home, path, phase="approach", segments=(0,))
    assert res.ok, res.failure
    assert res.failure is None and res.failed_index is None
    assert res.q.shape == (len(path), 7)
    assert res.max_pos_error <= POS_TOL and res.max_rot_error <= ROT_TOL
    assert within_limits(panda, res.q)
    for k in (0, len(path) // 2, len(path) - 1):
        dp, dr = pose_error(panda, res.q[k], path[k])
        assert dp <= POS_TOL and dr <= ROT_TOL
    assert np.abs(np.diff(res.q, axis=0)).max() < 0.1
    margin = float(np.min(ik.joint_margins(panda, res.q)))
    assert res.min_joint_margin == pytest.approx(margin)


def test_path_into_joint_limit_names_the_joint(panda, q_home):
    # Pitching the hand 2 rad about its closing axis folds the elbow onto its limit.
    path = body_path(panda.tcp_pose(q_home), [0.0, 0.0, 0.0, 0.0, 2.0, 0.0])
    res = ik_path.track_path(panda, q_home, path, phase="carry", segments=(2, 3))
    assert not res.ok
    f = res.failure
    assert isinstance(f, MotionFailure)
    assert f.cause == "joint_limit"
    assert f.joint == "panda_joint4"
    assert f.phase == "carry" and f.segments == (2, 3)
    assert f"sample {res.failed_index} of {len(path)}" in f.detail
    assert 0 < res.failed_index < len(path) - 1
    assert res.q.shape == (res.failed_index, 7)
    # Everything before the failure was tracked and stayed inside the limits.
    assert res.max_pos_error <= POS_TOL and res.max_rot_error <= ROT_TOL
    assert within_limits(panda, res.q)
    j4 = panda.arm_joint_names.index("panda_joint4")
    assert res.q[-1, j4] - panda.q_min[j4] < 0.05
    assert res.min_joint_margin < 0.05


def test_path_through_singularity(panda, q_home):
    # Raising the hand (pointing down) straight up aligns joints 1, 3 and 7.
    path = body_path(panda.tcp_pose(q_home), [0.0, 0.0, -0.8, 0.0, 0.0, 0.0])
    res = ik_path.track_path(panda, q_home, path, phase="carry")
    assert not res.ok
    assert res.failure.cause == "singularity"
    assert within_limits(panda, res.q)


def test_unreachable_pose(panda, q_home):
    oMt = np.eye(4)
    oMt[:3, 3] = [2.0, 0.0, 0.3]
    sol = ik.solve_pose(panda, oMt, q_home, phase="transit", segments=(1,))
    assert not sol.ok
    assert sol.failure.cause == "unreachable"
    assert sol.failure.phase == "transit" and sol.failure.segments == (1,)
    assert within_limits(panda, sol.q)
    # A path that leaves the workspace fails the same way, at the first sample outside.
    path = sclerp_path(panda.tcp_pose(q_home), oMt, step_m=0.05)
    res = ik_path.track_path(panda, q_home, path, phase="carry")
    assert not res.ok
    assert res.failure.cause in ("unreachable", "singularity", "joint_limit")
    point, radius = ik.reach_bound(panda)
    outside = [k for k, M in enumerate(path) if np.linalg.norm(M[:3, 3] - point) > radius]
    assert res.failed_index <= outside[0]


def test_jump_between_samples_is_a_tracking_failure(panda, q_home):
    oMa = panda.tcp_pose(q_home)
    turned = (pin.SE3(oMa) * pin.SE3(pin.exp3(np.array([0.0, 0.0, 0.6])), np.zeros(3))).homogeneous
    res = ik_path.track_path(panda, q_home, np.array([oMa, oMa, turned]), phase="carry")
    assert not res.ok
    assert res.failure.cause == "tracking"
    assert res.failed_index == 2


def test_determinism_bitwise(panda, q_home):
    oMt = panda.tcp_pose(q_home + 0.3)
    a = ik.solve_pose(panda, oMt, q_home)
    b = ik.solve_pose(panda, oMt, q_home)
    assert a.ok and np.array_equal(a.q, b.q)
    path = body_path(panda.tcp_pose(q_home), [0.1, -0.1, 0.05, 0.3, 0.0, 0.5])
    r1 = ik_path.track_path(panda, q_home, path)
    r2 = ik_path.track_path(panda, q_home, path)
    assert r1.ok and np.array_equal(r1.q, r2.q)
    assert r1.max_pos_error == r2.max_pos_error


def test_plan_path_chooses_a_start_that_tracks(panda, q_home):
    # The hand is pitched about its closing axis: from home this folds the elbow onto
    # its limit (see above); plan_path's start is free and finds a branch that tracks.
    path = body_path(panda.tcp_pose(q_home), [0.0, 0.0, 0.0, 0.0, 1.2, 0.0])
    single = ik_path.track_path(panda, q_home, path)
    assert not single.ok and single.failure.joint == "panda_joint4"
    planned = ik_path.plan_path(panda, path, q_home, phase="carry")
    assert planned.ok, planned.failure
    assert planned.q.shape == (len(path), 7)
    assert within_limits(panda, planned.q)
    for k in (0, len(path) - 1):
        dp, dr = pose_error(panda, planned.q[k], path[k])
        assert dp <= POS_TOL and dr <= ROT_TOL
    assert planned.max_pos_error <= POS_TOL and planned.max_rot_error <= ROT_TOL
    assert planned.min_joint_margin > 0.0


def test_plan_path_unreachable_start(panda, q_home):
    oMt = np.eye(4)
    oMt[:3, 3] = [2.0, 0.0, 0.3]
    res = ik_path.plan_path(panda, np.array([oMt, oMt]), q_home, phase="carry", segments=(0,))
    assert not res.ok
    assert res.failure.cause == "unreachable"
    assert res.q.shape == (0, 7)
