"""Tests of regrasp_exec.plan.sclerp: ScLERP endpoints, constant screw, step bounds, dual quaternions."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from regrasp_exec.plan.sclerp import (
    from_dual_quaternion,
    sclerp,
    sclerp_path,
    sclerp_steps,
    to_dual_quaternion,
)
from regrasp_exec.plan.screws import Screw, exp_se3, screw_displace, screw_from_poses

from .. import strategies

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True)

vec = strategies.vectors(0.5)
unit = strategies.unit


poses = strategies.poses(0.5)


def rot_angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def check_steps(path: np.ndarray, max_m=0.01, max_rad=0.02) -> None:
    for a, b in zip(path[:-1], path[1:], strict=True):
        assert np.linalg.norm(b[:3, 3] - a[:3, 3]) <= max_m + 1e-12
        assert rot_angle(a[:3, :3], b[:3, :3]) <= max_rad + 1e-9


@SETTINGS
@given(poses, poses)
def test_endpoints_and_step_bounds(oMa, oMb):
    np.testing.assert_allclose(sclerp(oMa, oMb, 0.0), oMa, atol=1e-12)
    np.testing.assert_allclose(sclerp(oMa, oMb, 1.0), oMb, atol=1e-9)
    path = sclerp_path(oMa, oMb)
    assert path.shape[1:] == (4, 4) and len(path) >= 2
    assert len(path) == sclerp_steps(oMa, oMb) + 1
    np.testing.assert_array_equal(path[0], oMa)
    np.testing.assert_array_equal(path[-1], oMb)
    check_steps(path)
    # the penultimate pose is consistent with the exact end (no jump at the end)
    check_steps(np.stack([sclerp(oMa, oMb, (len(path) - 2) / (len(path) - 1)), oMb]))


def test_step_count_is_tight():
    oMa = np.eye(4)
    oMb = np.eye(4)
    oMb[:3, 3] = [0.1, 0.0, 0.0]
    assert len(sclerp_path(oMa, oMb)) == 11
    oMb = exp_se3([0, 0, 0, 0, 0, 0.2])
    assert len(sclerp_path(oMa, oMb)) == 11
    assert len(sclerp_path(oMa, oMa)) == 2
    assert len(sclerp_path(oMa, oMb, max_step_rad=0.1)) == 3


@SETTINGS
@given(poses, poses)
def test_constant_screw_along_path(oMa, oMb):
    total = screw_from_poses(oMa, oMb)
    path = sclerp_path(oMa, oMb, max_step_m=0.1, max_step_rad=0.2)
    n = len(path) - 1
    for k in range(1, n + 1):
        s = screw_from_poses(oMa, path[k])
        if total.is_translation:
            assert s.is_translation
            np.testing.assert_allclose(s.axis, total.axis, atol=1e-7)
            assert s.distance == pytest.approx(k / n * total.distance, abs=1e-9)
            continue
        np.testing.assert_allclose(s.axis, total.axis, atol=1e-6)
        np.testing.assert_allclose(s.point, total.point, atol=1e-5 / max(total.angle, 1e-3))
        assert s.pitch == pytest.approx(total.pitch, abs=1e-6 / max(total.angle, 1e-3))
        assert s.angle == pytest.approx(k / n * total.angle, abs=1e-9)


@SETTINGS
@given(poses, unit, st.floats(np.pi - 1e-4, np.pi - 1e-9), vec, st.floats(-0.05, 0.05))
def test_angles_near_pi(oMa, axis, angle, point, pitch):
    s = Screw.rotation(axis, point, pitch, angle)
    oMb = screw_displace(s, oMa)
    path = sclerp_path(oMa, oMb)
    np.testing.assert_allclose(path[-1], oMb)
    check_steps(path)
    mid = sclerp(oMa, oMb, 0.5)
    np.testing.assert_allclose(mid, screw_displace(s, oMa, 0.5), atol=1e-6)
    assert rot_angle(oMa[:3, :3], mid[:3, :3]) == pytest.approx(angle / 2, abs=1e-6)


@SETTINGS
@given(poses)
def test_dual_quaternion_round_trip_and_double_cover(M):
    dq = to_dual_quaternion(M)
    assert dq[0] >= 0
    assert np.linalg.norm(dq[:4]) == pytest.approx(1.0)
    assert abs(dq[:4] @ dq[4:]) < 1e-12  # unit dual quaternion: qr . qd = 0
    np.testing.assert_allclose(from_dual_quaternion(dq), M, atol=1e-12)
    np.testing.assert_allclose(from_dual_quaternion(-dq), M, atol=1e-12)
    np.testing.assert_allclose(from_dual_quaternion(3.0 * dq), M, atol=1e-12)


@SETTINGS
@given(poses, poses, st.floats(0.0, 1.0))
def test_double_cover_gives_same_interpolation(oMa, oMb, tau):
    """Poses built from q and -q are identical, and so is the ScLERP between them."""
    da, db = to_dual_quaternion(oMa), to_dual_quaternion(oMb)
    ref = sclerp(oMa, oMb, tau)
    for sa in (1.0, -1.0):
        for sb in (1.0, -1.0):
            got = sclerp(from_dual_quaternion(sa * da), from_dual_quaternion(sb * db), tau)
            np.testing.assert_allclose(got, ref, atol=1e-9)


def test_from_dual_quaternion_rejects_zero():
    with pytest.raises(ValueError):
        from_dual_quaternion(np.zeros(8))


@SETTINGS
@given(poses, poses, unit, vec, st.floats(-0.05, 0.05), st.floats(0.0, 3.0), st.floats(0.0, 1.0))
def test_held_object_screw_is_reproduced(oMobj0, objMtcp, axis, point, pitch, angle, tau):
    """ScLERP between the TCP poses of a rigidly held object follows the object's screw."""
    s = Screw.rotation(axis, point, pitch, angle)
    oMobj1 = screw_displace(s, oMobj0)
    ee = sclerp(oMobj0 @ objMtcp, oMobj1 @ objMtcp, tau)
    np.testing.assert_allclose(ee, screw_displace(s, oMobj0, tau) @ objMtcp, atol=1e-8)
    path = sclerp_path(oMobj0 @ objMtcp, oMobj1 @ objMtcp)
    for k in range(0, len(path), max(1, len(path) // 5)):
        expect = screw_displace(s, oMobj0, k / (len(path) - 1)) @ objMtcp
        np.testing.assert_allclose(path[k], expect, atol=1e-8)


@SETTINGS
@given(poses, poses, unit, st.floats(0.0, 0.5), st.floats(0.0, 1.0))
def test_held_object_translation_is_reproduced(oMobj0, objMtcp, d, dist, tau):
    s = Screw.translation(d, dist)
    ee = sclerp(oMobj0 @ objMtcp, screw_displace(s, oMobj0) @ objMtcp, tau)
    np.testing.assert_allclose(ee, screw_displace(s, oMobj0, tau) @ objMtcp, atol=1e-9)
