"""Tests of regrasp_exec.grasps.grasp_order and of the executive's merged grasp groups.

Grasps are the real ones of a shipped plan (cheezit_pivot3, group 0), plus a few made
by hand where the approach direction has to be exactly known. The merge tests run the
executive on a pickup followed by a pour.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import yaml

from regrasp_exec.executive import RunOptions, run_plan
from regrasp_exec.grasps.grasp_order import order_for_robot, screw_tcp_path, spread, with_flips
from regrasp_exec.grasps.grasp_poses import GraspCandidate
from regrasp_exec.plan.screws import Screw, Segment, screw_displace

from ..conftest import REPO

RZ_PI = np.diag([-1.0, -1.0, 1.0, 1.0])
UP = np.array([0.0, 0.0, -1.0])  # an approach from above points down


@pytest.fixture(scope="module")
def pivot3():
    return run_plan(REPO / "plans" / "cheezit_pivot3.yaml", RunOptions(motion=False)).stages


@pytest.fixture(scope="module")
def grasps(pivot3) -> list:
    g = list(pivot3.grasps[0])
    assert len(g) > 50  # premise: many candidates, several approach directions
    return g


def approach_class(c, oMobj: np.ndarray) -> tuple:
    """The world approach direction, rounded as order_for_robot groups them."""
    return tuple(np.round(oMobj[:3, :3] @ c.approach_body, 1))


def ids(seq) -> list[int]:
    return [id(c) for c in seq]


def synthetic(approach_world, position=(0.0, 0.0, 0.0), index: int = 0) -> GraspCandidate:
    """A grasp of an object at the identity orientation: TCP z along ``approach_world``."""
    z = np.asarray(approach_world, dtype=float)
    z /= np.linalg.norm(z)
    y = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    y /= np.linalg.norm(y)
    M = np.eye(4)
    M[:3, :3] = np.column_stack([np.cross(y, z), y, z])
    M[:3, 3] = position
    pre = M.copy()
    pre[:3, 3] -= 0.1 * z
    contacts = np.array([M[:3, 3] + 0.03 * y, M[:3, 3] - 0.03 * y])
    return GraspCandidate(index, contacts, M, pre, z.copy(), 0.06, 1.0)


# --------------------------------------------------------------------------- with_flips


def test_with_flips_adds_the_same_grasp_turned_by_pi(grasps):
    opts = grasps[:20]
    out = with_flips(opts)
    assert len(out) == 2 * len(opts)
    assert ids(out[0::2]) == ids(opts)  # the originals, in their order
    for c, twin in zip(opts, out[1::2]):
        assert np.allclose(twin.objMtcp, c.objMtcp @ RZ_PI, atol=1e-12)
        assert np.allclose(twin.objMpre, c.objMpre @ RZ_PI, atol=1e-12)
        # same TCP position, same approach, closing direction (y) reversed
        assert np.allclose(twin.objMtcp[:3, 3], c.objMtcp[:3, 3], atol=1e-12)
        assert np.allclose(twin.objMtcp[:3, 2], c.objMtcp[:3, 2], atol=1e-12)
        assert np.allclose(twin.objMtcp[:3, 1], -c.objMtcp[:3, 1], atol=1e-12)
        assert np.allclose(twin.objMtcp[:3, :3] @ twin.objMtcp[:3, :3].T, np.eye(3), atol=1e-12)
        assert np.linalg.det(twin.objMtcp[:3, :3]) == pytest.approx(1.0)
        assert twin.cand_index == c.cand_index and twin.width == c.width
        assert np.array_equal(twin.approach_body, c.approach_body)
        assert np.array_equal(twin.contacts_body, c.contacts_body)
        # the same physical grasp: the two fingertips (TCP +- width/2 along y) are the
        # contacts, and the twin puts its fingers on the same two points
        for M in (c.objMtcp, twin.objMtcp):
            tips = M[:3, 3] + np.outer([0.5, -0.5], c.width * M[:3, 1])
            d = np.linalg.norm(tips[:, None, :] - c.contacts_body[None, :, :], axis=2)
            assert d.min(axis=1).max() < 1e-9
    assert with_flips([]) == []


# --------------------------------------------------------------------------- spread


def test_spread_is_a_farthest_point_order(grasps):
    out = spread(grasps)
    assert sorted(ids(out)) == sorted(ids(grasps))  # a permutation
    assert out[0] is grasps[0]  # the best-ranked first
    P = np.array([c.objMtcp[:3, 3] for c in out])
    for i in range(1, len(out)):
        d_min = np.linalg.norm(P[i:, None, :] - P[None, :i, :], axis=2).min(axis=1)
        # out[i] is the farthest of the rest from those before
        assert d_min[0] >= d_min.max() - 1e-12
    # the first few cover the face far better than the ranking's first few
    k = 4
    def min_pair(seq):
        Q = np.array([c.objMtcp[:3, 3] for c in seq[:k]])
        D = np.linalg.norm(Q[:, None] - Q[None], axis=2)
        return D[np.triu_indices(k, 1)].min()
    assert min_pair(out) > min_pair(grasps)
    assert min_pair(out) > 0.02


def test_spread_keeps_short_lists_and_breaks_ties_by_rank():
    a, b = synthetic(UP), synthetic(UP, (0.25, 0, 0))
    assert spread([]) == [] and ids(spread([a])) == ids([a]) and ids(spread([b, a])) == ids([b, a])
    # exactly equidistant from the first (binary fractions): the better ranked comes first
    first, near, far_low, far_high = (synthetic(UP, p) for p in
                                      [(0, 0, 0), (0.25, 0, 0), (0, 0.5, 0), (0, -0.5, 0)])
    out = spread([first, near, far_high, far_low])
    assert ids(out) == ids([first, far_high, far_low, near])
    out = spread([first, near, far_low, far_high])
    assert ids(out) == ids([first, far_low, far_high, near])


# --------------------------------------------------------------------------- order_for_robot


def test_order_for_robot_is_a_deterministic_permutation(pivot3, grasps):
    oMobj = pivot3.segments[0].start_pose
    oMbase = np.eye(4)
    out = order_for_robot(grasps, oMobj, oMbase)
    assert sorted(ids(out)) == sorted(ids(grasps))
    assert ids(order_for_robot(grasps, oMobj, oMbase)) == ids(out)
    assert order_for_robot([], oMobj, oMbase) == []
    classes = {}
    for c in grasps:
        classes.setdefault(approach_class(c, oMobj), []).append(c)
    assert len(classes) >= 3
    # the first tries cover every approach direction once
    assert len({approach_class(c, oMobj) for c in out[: len(classes)]}) == len(classes)
    for key, members in classes.items():
        sub = [c for c in out if approach_class(c, oMobj) == key]
        assert sub[0] is members[0]  # each direction starts with its best-ranked grasp
        assert ids(sub) == ids(spread(members))  # then spread over the face


def first_index(out, oMobj, direction) -> int:
    return next(k for k, c in enumerate(out)
                if np.allclose(oMobj[:3, :3] @ c.approach_body, direction, atol=1e-6))


def test_order_for_robot_from_above_before_back_at_the_base(pivot3, grasps):
    """Real grasps of the CheezIt at (0.5, -0.15): some from above, many along world +y."""
    oMobj = pivot3.segments[0].start_pose
    side = np.array([0.0, 1.0, 0.0])
    # the real base at the origin: +y is sideways to the arm
    out = order_for_robot(grasps, oMobj, np.eye(4))
    assert first_index(out, oMobj, UP) < first_index(out, oMobj, side)
    # a base at y = +0.6 m: an approach along +y points back at it and is tried last
    oMbase = np.eye(4)
    oMbase[:3, 3] = [0.5, 0.6, 0.0]
    out = order_for_robot(grasps, oMobj, oMbase)
    classes = {approach_class(c, oMobj) for c in grasps}
    firsts = sorted(next(i for i, c in enumerate(out) if approach_class(c, oMobj) == k)
                    for k in classes)
    assert first_index(out, oMobj, UP) < first_index(out, oMobj, side) == firsts[-1]


def test_order_for_robot_ranks_approach_directions():
    """From above, then horizontal away from the base, sideways, back at the base."""
    oMobj = np.eye(4)
    oMobj[:3, 3] = [0.5, 0.0, 0.1]
    back, side, away, above = (synthetic(a, index=i) for i, a in
                               enumerate([(-1, 0, 0), (0, 1, 0), (1, 0, 0), UP]))
    out = order_for_robot([back, side, away, above], oMobj, np.eye(4))
    assert ids(out) == ids([above, away, side, back])


def test_order_for_robot_judges_the_worst_pose_of_the_carry():
    """Turned by 90 deg about world y during the carry, the approach from above ends
    pointing back at the base and the one away from the base ends from above."""
    oMobj = np.eye(4)
    oMobj[:3, 3] = [0.5, 0.0, 0.1]
    end = oMobj.copy()
    end[:3, :3] = pin.exp3(np.array([0.0, np.pi / 2, 0.0]))
    above, away = synthetic(UP, index=0), synthetic((1, 0, 0), index=1)
    assert np.allclose(end[:3, :3] @ above.approach_body, [-1, 0, 0], atol=1e-12)
    assert ids(order_for_robot([away, above], oMobj, np.eye(4))) == ids([above, away])
    assert ids(order_for_robot([above, away], oMobj, np.eye(4), [oMobj, end])) == ids([away, above])


# --------------------------------------------------------------------------- screw_tcp_path


def assert_screw_path(path: np.ndarray, seg: Segment, objMtcp: np.ndarray) -> None:
    assert path.ndim == 3 and path.shape[1:] == (4, 4) and len(path) >= 2
    assert np.allclose(path[0], seg.start_pose @ objMtcp, atol=1e-12)
    assert np.allclose(path[-1], seg.end_pose @ objMtcp, atol=1e-9)
    dp = np.linalg.norm(np.diff(path[:, :3, 3], axis=0), axis=1)
    dr = [np.linalg.norm(pin.log3(A[:3, :3].T @ B[:3, :3])) for A, B in zip(path[:-1], path[1:])]
    assert dp.max() <= 0.01 + 1e-9 and max(dr) <= 0.02 + 1e-9
    # the grasp is rigid: in the object frame the TCP stays at objMtcp
    oMobj = path @ np.linalg.inv(objMtcp)
    z0 = np.array([screw_displace(seg.screw, seg.start_pose, f)[2, 3] for f in (0.0, 1.0)])
    assert np.allclose(oMobj[[0, -1], 2, 3], z0, atol=1e-9)


def test_screw_tcp_path_of_shipped_segments(pivot3, grasps):
    spp = run_plan(REPO / "plans" / "cheezit_slide_pivot_pickup.yaml",
                   RunOptions(motion=False)).stages
    segs = list(pivot3.segments) + list(spp.segments)
    kinds = {s.kind for s in segs}
    assert {"pivot", "slide", "pickup"} <= kinds
    for seg in segs:
        for c in grasps[:3] + with_flips(grasps[-1:]):
            assert_screw_path(screw_tcp_path(seg, c.objMtcp), seg, c.objMtcp)


def test_screw_tcp_path_beyond_pi_and_with_pitch():
    """A helix of 4 rad (> pi, where a ScLERP between the end poses would turn the short
    way) with a pitch of 2 cm/rad: every sample is on the screw, at the right angle."""
    oMa = np.eye(4)
    oMa[:3, 3] = [0.5, 0.1, 0.2]
    sc = Screw.rotation([0.0, 0.0, 1.0], [0.45, 0.0, 0.0], 0.02, 4.0)
    seg = Segment(0, "screw", "motions[0].screw", sc, oMa, screw_displace(sc, oMa),
                  np.zeros((0, 3)), np.zeros(3))
    objMtcp = synthetic((0, 1, 0), position=(0.0, 0.03, 0.02)).objMtcp
    path = screw_tcp_path(seg, objMtcp)
    assert_screw_path(path, seg, objMtcp)
    n = len(path) - 1
    for k in (n // 4, n // 2, n):
        assert np.allclose(path[k], screw_displace(sc, oMa, k / n) @ objMtcp, atol=1e-9)
    turned = np.linalg.norm(pin.log3(path[0][:3, :3].T @ path[n // 2][:3, :3]))
    assert turned == pytest.approx(2.0, abs=1e-9)  # half of 4 rad, not half of 2 pi - 4
    # coarser limits give fewer samples, still within them
    coarse = screw_tcp_path(seg, objMtcp, max_step_m=0.05, max_step_rad=0.2)
    assert len(coarse) < len(path)
    assert np.allclose(coarse[-1], seg.end_pose @ objMtcp, atol=1e-9)


# --------------------------------------------------------------------------- merges


def in_the_air(report: dict, seg_index: int, tol_m: float = 0.005) -> bool:
    """Whether the object's lowest corner is above the table at the end of a segment."""
    ext = np.asarray(report["object"]["box_extents"])
    segs = report["segments"] + list((report.get("motion") or {}).get("inserted_segments") or [])
    M = np.asarray(segs[seg_index]["end_pose"])
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    z = (M[:3, :3] @ (0.5 * signs * ext).T)[2] + M[2, 3]
    return bool(z.min() > report["table_height"] + tol_m)


def assert_no_regrasp_in_the_air(report: dict) -> None:
    groups = report["motion"]["groups_executed"]
    for g in groups[:-1]:
        assert not in_the_air(report, g[-1]), f"regrasp after segment {g[-1]} in the air"
    n = len(report["segments"])
    flat = [s for g in groups for s in g]
    inserted = [s["index"] for s in report["motion"].get("inserted_segments") or []]
    assert [s for s in flat if s < n] == list(range(len([s for s in flat if s < n])))
    assert sorted(s for s in flat if s >= n) == [i for i in inserted if i in flat]


@pytest.fixture(scope="module")
def pour_two_groups(tmp_path_factory):
    """spam_pour with the pour about world y: no cell serves both the pickup and the pour,
    so the paper's partition has two groups with the can in the air between them."""
    plan = yaml.safe_load((REPO / "plans" / "spam_pour.yaml").read_text())
    plan["motions"][1]["screw"]["axis"] = [0, 1, 0]
    path = tmp_path_factory.mktemp("pour") / "spam_pour_y.yaml"
    path.write_text(yaml.safe_dump(plan))
    return run_plan(path, RunOptions(motion=True))


def test_no_regrasp_in_the_air_after_a_pickup(pour_two_groups):
    rep = pour_two_groups.report
    assert rep["alpha_executed"] == 2 and rep["partition_executed"] == [[0], [1]]  # premise
    assert in_the_air(rep, 0)
    m = rep["motion"]
    # Either one common grasp serves both (a merge), or the can is put down on the table
    # between them (the executive inserts a put-down and a re-lift); never a regrasp in the air.
    assert m["merges"] or m["inserted_segments"], m
    assert_no_regrasp_in_the_air(rep)
    if m["merges"]:
        merge = m["merges"][0]
        assert merge["groups"] == [[0], [1]] and merge["into"] == [0, 1]
        assert "after segment 0" in merge["reason"] and "in the air" in merge["reason"]
    if m["inserted_segments"]:
        kinds = [s["kind"] for s in m["inserted_segments"]]
        assert kinds == ["place", "pickup"]
        if m["feasible"]:
            assert m["groups_executed"] == [[0, 2], [3, 1]]
    if not m["feasible"]:
        assert not pour_two_groups.feasible and pour_two_groups.trajectory is None


def test_shipped_pour_is_one_group_held_to_the_end():
    r = run_plan(REPO / "plans" / "spam_pour.yaml", RunOptions(motion=True))
    m = r.report["motion"]
    assert r.feasible and m["groups_executed"] == [[0, 1]] and not m["merges"]
    assert m["holds_object_at_end"]
    assert_no_regrasp_in_the_air(r.report)


def test_regrasps_on_the_table_stay_allowed():
    """cheezit_pivot3: two groups, the regrasp where the box rests on the table."""
    r = run_plan(REPO / "plans" / "cheezit_pivot3.yaml", RunOptions(motion=True))
    m = r.report["motion"]
    assert r.feasible and len(m["groups_executed"]) == 2 and not m["merges"]
    assert not in_the_air(r.report, m["groups_executed"][0][-1])
    assert_no_regrasp_in_the_air(r.report)
