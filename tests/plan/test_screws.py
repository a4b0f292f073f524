"""Tests of regrasp_exec.plan.screws: SE(3) exp/log, screws from poses, plan segments."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from regrasp_exec.exceptions import PlanError, RegraspError
from regrasp_exec.plan.parse import Motion, PoseSpec
from regrasp_exec.plan.screws import (
    Screw,
    box_vertices,
    exp_se3,
    log_se3,
    plan_segments,
    screw_displace,
    screw_from_poses,
    screw_twist,
)

from .. import strategies

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True)
EXT = np.array([0.16, 0.06, 0.21])

unit = strategies.unit
vec = strategies.vectors(1.0)


poses = strategies.poses(1.0)


def pose(rpy, xyz) -> np.ndarray:
    return PoseSpec(tuple(xyz), tuple(rpy)).matrix()


def twist(axis, theta, v) -> np.ndarray:
    u = np.asarray(axis) / np.linalg.norm(axis)
    return np.concatenate([np.asarray(v), u * theta])


def rest_pose(yaw=0.0, xy=(0.5, 0.0)) -> np.ndarray:
    """The test box resting on a table at z=0."""
    return pose((0, 0, yaw), (xy[0], xy[1], EXT[2] / 2))


def pivot(edge="+x", angle=np.pi / 2, i=0) -> Motion:
    return Motion("pivot", f"motions[{i}].pivot", edge=edge, angle=angle)


# ------------------------------------------------------------------------- exp / log


@SETTINGS
@given(unit, st.floats(0.0, np.pi - 1e-6), vec)
def test_log_exp_round_trip(axis, theta, v):
    xi = twist(axis, theta, v)
    np.testing.assert_allclose(log_se3(exp_se3(xi)), xi, atol=1e-7)


@SETTINGS
@given(poses)
def test_exp_log_round_trip(M):
    np.testing.assert_allclose(exp_se3(log_se3(M)), M, atol=1e-9)


@SETTINGS
@given(unit, st.floats(0.0, 1e-6), vec)
def test_exp_log_near_zero_angle(axis, theta, v):
    M = exp_se3(twist(axis, theta, v))
    np.testing.assert_allclose(exp_se3(log_se3(M)), M, atol=1e-10)
    np.testing.assert_allclose(log_se3(M), twist(axis, theta, v), atol=1e-8)


@SETTINGS
@given(unit, st.floats(np.pi - 1e-5, np.pi), vec)
def test_exp_log_near_pi(axis, theta, v):
    M = exp_se3(twist(axis, theta, v))
    xi = log_se3(M)
    np.testing.assert_allclose(exp_se3(xi), M, atol=1e-8)
    assert np.linalg.norm(xi[3:]) == pytest.approx(theta, abs=1e-6)


# ------------------------------------------------------------------------- screws


@SETTINGS
@given(poses, poses)
def test_screw_from_poses_reproduces_pair(oMa, oMb):
    s = screw_from_poses(oMa, oMb)
    np.testing.assert_allclose(screw_displace(s, oMa), oMb, atol=1e-8)
    assert np.linalg.norm(s.axis) == pytest.approx(1.0)
    assert 0.0 <= s.angle <= np.pi + 1e-9
    if not s.is_translation:
        # the point is on the axis and the one closest to the origin
        assert abs(np.dot(s.point, s.axis)) < 1e-8
        assert s.distance == pytest.approx(s.pitch * s.angle)


@SETTINGS
@given(poses, unit, st.floats(1e-4, 2.0))
def test_pure_translation(oMa, d, dist):
    u = np.asarray(d) / np.linalg.norm(d)
    oMb = oMa.copy()
    oMb[:3, 3] += dist * u
    s = screw_from_poses(oMa, oMb)
    assert s.is_translation and np.isinf(s.pitch) and s.angle == 0.0
    assert s.distance == pytest.approx(dist, rel=1e-9)
    np.testing.assert_allclose(s.axis, u, atol=1e-9)
    np.testing.assert_allclose(screw_displace(s, oMa), oMb, atol=1e-10)
    np.testing.assert_allclose(screw_twist(s), np.concatenate([dist * u, np.zeros(3)]), atol=1e-10)


@SETTINGS
@given(poses, unit, vec, st.floats(-0.2, 0.2), st.floats(-6.0, 6.0), st.floats(0.0, 1.0))
def test_screw_rotation_constant_axis(oMa, axis, point, pitch, angle, f):
    """Points on the axis only move along it; the displacement angle/distance are as given."""
    s = Screw.rotation(axis, point, pitch, angle)
    assert s.angle >= 0 and s.distance == pytest.approx(s.pitch * s.angle)
    M = screw_displace(s, oMa, f)
    # the rotation part is a rotation by f*angle about the axis
    dR = M[:3, :3] @ oMa[:3, :3].T
    c = (np.trace(dR) - 1) / 2
    assert c == pytest.approx(np.cos(f * s.angle), abs=1e-9)
    # a point on the axis (at the origin-closest point) is translated by f*distance along u
    T = M @ np.linalg.inv(oMa)
    moved = T[:3, :3] @ s.point + T[:3, 3]
    np.testing.assert_allclose(moved, s.point + f * s.distance * s.axis, atol=1e-9)


def test_negative_angle_flips_axis():
    a = Screw.rotation([0, 0, 1], [1, 0, 0], 0.01, -1.0)
    b = Screw.rotation([0, 0, -1], [1, 0, 5], 0.01, 1.0)
    np.testing.assert_allclose(screw_twist(a), screw_twist(b), atol=1e-12)
    np.testing.assert_allclose(a.axis, [0, 0, -1])
    t = Screw.translation([0, 2, 0], -0.3)
    np.testing.assert_allclose(t.axis, [0, -1, 0])
    assert t.distance == pytest.approx(0.3)
    with pytest.raises(ValueError):
        Screw.rotation([0, 0, 0], [0, 0, 0], 0.0, 1.0)


def test_identity_is_zero_translation():
    s = screw_from_poses(np.eye(4), np.eye(4))
    assert s.is_translation and s.distance == 0.0
    assert s.as_dict()["pitch"] == "inf"


# ------------------------------------------------------------------------- pivots


@SETTINGS
@given(
    st.sampled_from(["+x", "-x", "+y", "-y"]),
    st.floats(-np.pi, np.pi),
    st.floats(0.05, np.pi / 2),
)
def test_pivot_geometry(edge, yaw, angle):
    oMg1 = rest_pose(yaw)
    (seg,) = plan_segments([pivot(edge, angle)], oMg1, EXT, 0.0)
    target = {"+x": [1, 0, 0], "-x": [-1, 0, 0], "+y": [0, 1, 0], "-y": [0, -1, 0]}[edge]
    s = seg.screw
    assert s.pitch == 0.0 and s.angle == pytest.approx(angle)
    assert abs(s.axis[2]) < 1e-12  # horizontal axis u = ez x n
    n = np.cross(s.axis, [0, 0, 1])  # u = ez x n  =>  n = u x ez
    # n is the horizontal outward normal of a bottom edge, the one closest to the target
    side_normals = [oMg1[:3, j] * sg for j in (0, 1) for sg in (1, -1)]
    best = max(float(np.dot(m, target)) for m in side_normals)
    assert float(np.dot(n, target)) == pytest.approx(best, abs=1e-9)
    # the edge's two vertices are on the table, on the axis, and stay fixed
    assert seg.env_points.shape == (2, 3)
    np.testing.assert_allclose(seg.env_points[:, 2], 0.0, atol=1e-12)
    for p in seg.env_points:
        off = p - s.point
        assert np.linalg.norm(off - np.dot(off, s.axis) * s.axis) < 1e-9
        moved = seg.end_pose @ np.linalg.inv(seg.start_pose) @ np.append(p, 1.0)
        np.testing.assert_allclose(moved[:3], p, atol=1e-9)
    np.testing.assert_allclose(seg.env_sliding, 0.0)
    # the top moves toward n
    top0 = seg.start_pose[:3, 3] + seg.start_pose[:3, 2] * EXT[2] / 2
    top1 = seg.end_pose[:3, 3] + seg.end_pose[:3, 2] * EXT[2] / 2
    assert np.dot(top1 - top0, n) > 0
    assert np.min(box_vertices(seg.end_pose, EXT)[:, 2]) > -1e-9



@pytest.mark.parametrize("edge", ["+x", "-x", "+y", "-y"])
def test_pivot_90_ends_on_table_and_next_pivot_uses_new_bottom(edge):
    """After a 90 degree pivot a side face is at the bottom; a second pivot uses its edges."""
    motions = [pivot(edge, np.pi / 2, 0), pivot(edge, np.pi / 2, 1), pivot("+y", np.pi / 2, 2)]
    segs = plan_segments(motions, rest_pose(0.3), EXT, 0.0)
    for seg in segs:
        z = box_vertices(seg.end_pose, EXT)[:, 2]
        assert z.min() == pytest.approx(0.0, abs=1e-9)
        assert np.sum(np.abs(z) < 1e-9) == 4  # a whole face on the table
        assert seg.start_pose is not seg.end_pose
    for a, b in zip(segs[:-1], segs[1:], strict=True):
        np.testing.assert_allclose(a.end_pose, b.start_pose)
    # the second pivot's edge is an edge of the face that is now at the bottom
    R1 = segs[1].start_pose[:3, :3]
    k = int(np.argmax(np.abs(R1.T @ [0, 0, 1])))
    assert k != 2  # the body z face is no longer the bottom one
    edge_len = np.linalg.norm(segs[1].env_points[0] - segs[1].env_points[1])
    assert any(edge_len == pytest.approx(EXT[m]) for m in range(3) if m != k)


def test_pivot_not_resting_raises():
    oMg1 = rest_pose()
    oMg1[2, 3] += 0.02
    with pytest.raises(PlanError) as e:
        plan_segments([pivot("+x", np.pi / 2, 3)], oMg1, EXT, 0.0, file="p.yaml")
    assert e.value.key_path == "motions[3].pivot" and "p.yaml" in str(e.value)
    assert isinstance(e.value, RegraspError)
    # half a pivot leaves the box on an edge: a second pivot is refused
    with pytest.raises(PlanError, match="resting"):
        plan_segments([pivot("+x", np.pi / 4, 0), pivot("+x", np.pi / 4, 1)], rest_pose(), EXT, 0.0)


def test_negative_pivot_goes_into_table():
    with pytest.raises(PlanError) as e:
        plan_segments([pivot("+x", -np.pi / 2, 0)], rest_pose(), EXT, 0.0)
    assert e.value.key_path == "motions[0].pivot" and "above the table" in e.value.expected


# ------------------------------------------------------------------------- other kinds


def test_slide_pickup_translate_screw():
    motions = [
        Motion("slide", "motions[0].slide", direction=(0.0, 1.0, 0.0), distance=0.1),
        Motion("pickup", "motions[1].pickup", height=0.1),
        Motion("translate", "motions[2].translate", direction=(1.0, 0.0, 0.0), distance=0.05),
        Motion(
            "screw", "motions[3].screw", axis=(0.0, 1.0, 0.0), point=(0.55, 0.0, 0.3), pitch=0.0,
            angle=np.pi / 2,
        ),
    ]
    oMg1 = rest_pose()
    segs = plan_segments(motions, oMg1, EXT, 0.0)
    assert [s.kind for s in segs] == ["slide", "pickup", "translate", "screw"]
    slide, pickup, trans, screw = segs
    assert slide.translation and slide.screw.distance == pytest.approx(0.1)
    np.testing.assert_allclose(slide.env_points, [[0.5, 0.0, 0.0]], atol=1e-12)
    np.testing.assert_allclose(slide.env_sliding, [0, 1, 0])
    np.testing.assert_allclose(slide.end_pose[:3, 3], [0.5, 0.1, EXT[2] / 2])
    np.testing.assert_allclose(pickup.end_pose[:3, 3], [0.5, 0.1, EXT[2] / 2 + 0.1])
    assert pickup.env_points.shape == (0, 3) and not pickup.env_sliding.any()
    np.testing.assert_allclose(trans.end_pose[:3, 3], [0.55, 0.1, EXT[2] / 2 + 0.1])
    assert not screw.translation and screw.screw.pitch == 0.0
    np.testing.assert_allclose(screw.screw.point, [0.55, 0.0, 0.3], atol=1e-12)
    assert screw.env_points.shape == (0, 3)


@SETTINGS
@given(st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(0.0, 0.4)), vec)
def test_pose_motion_round_trip(dxyz, rpy):
    oMg1 = rest_pose()
    xyz = (0.5 + dxyz[0], dxyz[1], 0.3 + dxyz[2])  # high enough for any orientation
    spec = PoseSpec(xyz=xyz, rpy=tuple(float(a) for a in rpy))
    (seg,) = plan_segments([Motion("pose", "motions[0].pose", pose=spec)], oMg1, EXT, 0.0)
    np.testing.assert_allclose(seg.end_pose, spec.matrix(), atol=1e-12)
    np.testing.assert_allclose(screw_displace(seg.screw, oMg1), spec.matrix(), atol=1e-8)


def test_motion_into_table_raises_with_key_path():
    oMg1 = rest_pose()
    down = Motion("translate", "motions[1].translate", direction=(0.0, 0.0, -1.0), distance=0.01)
    up = Motion("pickup", "motions[0].pickup", height=0.005)
    with pytest.raises(PlanError) as e:
        plan_segments([up, down], oMg1, EXT, 0.0, file="plan.yaml")
    assert e.value.key_path == "motions[1].translate"
    assert str(e.value).startswith("plan.yaml: motions[1].translate:")
    # within the 1 mm tolerance it is accepted
    ok = Motion("translate", "motions[1].translate", direction=(0.0, 0.0, -1.0), distance=0.0059)
    assert len(plan_segments([up, ok], oMg1, EXT, 0.0)) == 2


def test_intermediate_penetration_is_caught():
    """A screw whose end pose is fine but whose path sweeps through the table."""
    oMg1 = rest_pose()
    oMg1[2, 3] += 0.3
    # a full turn about a horizontal axis 0.35 m below the box centre: the end pose equals the start
    m = Motion(
        "screw", "motions[0].screw", axis=(1.0, 0.0, 0.0), point=(0.5, 0.0, oMg1[2, 3] - 0.35),
        pitch=0.0, angle=2 * np.pi,
    )
    with pytest.raises(PlanError, match="of the motion"):
        plan_segments([m], oMg1, EXT, 0.0)


def test_slide_must_be_horizontal():
    m = Motion("slide", "motions[0].slide", direction=(0.0, 1.0, 0.1), distance=0.1)
    with pytest.raises(PlanError) as e:
        plan_segments([m], rest_pose(), EXT, 0.0, file="p.yaml")
    assert e.value.key_path == "motions[0].slide.direction"
