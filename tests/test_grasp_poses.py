"""Tests of regrasp_exec.grasp_poses on a synthetic box."""

from __future__ import annotations

import numpy as np
import pytest

from regrasp_exec.grasp_metric import make_candidates
from regrasp_exec.grasp_poses import (
    FINGER_HALF_WIDTH,
    MAX_APPROACH_UP,
    TABLE_CLEARANCE,
    grasp_candidates,
    neighbour_fraction,
)
from regrasp_exec.plan import rpy_to_matrix

EXT = np.array([0.16, 0.06, 0.21])
FINGER_DEPTH = 0.035
MAX_OPENING = 0.08


def pose(rpy=(0.0, 0.0, 0.0), xyz=(0.5, 0.0, EXT[2] / 2)) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3] = rpy_to_matrix(rpy)
    M[:3, 3] = xyz
    return M


@pytest.fixture(scope="module")
def cands():
    return make_candidates(EXT, np.zeros((0, 3)), MAX_OPENING, 0.01)


def run(cands, mask=None, eta_n=None, oMobj=None, table=0.0, **kw):
    n = len(cands.axis)
    mask = np.ones(n, bool) if mask is None else mask
    eta_n = np.ones((1, n)) if eta_n is None else eta_n
    return grasp_candidates(
        cands, mask, eta_n, EXT, pose() if oMobj is None else oMobj, table,
        kw.pop("finger_depth", FINGER_DEPTH), kw.pop("max_opening", MAX_OPENING), **kw,
    )


def test_pose_conventions(cands):
    oMobj = pose()
    grasps = run(cands)
    assert grasps
    for g in grasps:
        c = cands.contacts_body[g.cand_index]
        np.testing.assert_allclose(g.contacts_body, c)
        T = g.objMtcp
        R = T[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(T[:3, 3], c.mean(axis=0), atol=1e-12)  # TCP at the midpoint
        line = (c[0] - c[1]) / np.linalg.norm(c[0] - c[1])
        assert abs(abs(R[:, 1] @ line) - 1.0) < 1e-12  # y along the contact line
        assert abs(R[:, 2] @ line) < 1e-12  # approach perpendicular to it
        np.testing.assert_allclose(np.cross(R[:, 1], R[:, 2]), R[:, 0], atol=1e-12)
        np.testing.assert_allclose(R[:, 2], g.approach_body)
        assert np.count_nonzero(g.approach_body) == 1  # along a body axis
        # pre-grasp 0.1 m back along -z_tcp, same orientation
        np.testing.assert_allclose(g.objMpre[:3, :3], R)
        np.testing.assert_allclose(g.objMpre[:3, 3], T[:3, 3] - 0.1 * R[:, 2], atol=1e-12)
        assert g.width == pytest.approx(EXT[cands.axis[g.cand_index]]) and g.width <= MAX_OPENING
        # never from below, fingers above the table
        z_world = oMobj[:3, :3] @ g.approach_body
        assert z_world[2] <= MAX_APPROACH_UP
        tips = (oMobj @ np.c_[c, np.ones(2)].T).T[:, :3]
        assert tips[:, 2].min() >= TABLE_CLEARANCE
        assert 0.0 <= g.depth <= FINGER_DEPTH + 1e-12


def test_depth_filter_and_counts(cands):
    """Exact counts for the 0.06 m closing axis: 16 x 21 cells on the x-z faces."""
    grasps = run(cands)
    by_app = {}
    for g in grasps:
        assert cands.axis[g.cand_index] == 1  # only y fits in 0.08 m
        key = tuple(int(v) for v in g.approach_body)
        by_app[key] = by_app.get(key, 0) + 1
    # from above (z_tcp = -z): cells whose centre is within 35 mm of the top: z rows 17..20
    assert by_app[(0, 0, -1)] == 16 * 4
    # never from below (z_tcp = +z would come up through the table)
    assert (0, 0, 1) not in by_app
    # from the sides along x: x columns 0..3 (resp. 12..15), z rows with a tip >= 5 mm +
    # finger half width above the table (x_tcp vertical for a horizontal approach)
    zc = -EXT[2] / 2 + (np.arange(21) + 0.5) * 0.01 + EXT[2] / 2
    rows = int(np.sum(zc - FINGER_HALF_WIDTH >= TABLE_CLEARANCE - 1e-12))
    assert by_app[(1, 0, 0)] == 4 * rows and by_app[(-1, 0, 0)] == 4 * rows
    assert len(grasps) == 64 + 8 * rows


def test_finger_depth_and_opening_limits(cands):
    assert run(cands, max_opening=0.05) == []
    assert all(g.depth <= 0.012 for g in run(cands, finger_depth=0.012))
    assert len(run(cands, finger_depth=0.012)) < len(run(cands))


def test_table_clearance_rejects_low_cells(cands):
    """Raising the table to 0.05 m (the box half sunk) removes low side grasps."""
    low = run(cands, table=0.05)
    for g in low:
        c = cands.contacts_body[g.cand_index] + pose()[:3, 3]
        assert c[:, 2].min() >= 0.05 + TABLE_CLEARANCE
    assert len(low) < len(run(cands))


def test_rotated_object_excludes_the_new_bottom(cands):
    """After a pivot about the y axis by -90 deg the body +x face is at the bottom."""
    oMobj = pose(rpy=(0.0, np.pi / 2, 0.0), xyz=(0.5, 0.0, EXT[0] / 2))
    assert oMobj[:3, :3] @ [1, 0, 0] == pytest.approx([0, 0, -1])
    grasps = run(cands, oMobj=oMobj)
    apps = {tuple(int(v) for v in g.approach_body) for g in grasps}
    # body -x is world +z (up): approaching along body -x comes from below now
    assert (-1, 0, 0) not in apps
    assert (1, 0, 0) in apps  # from above (through the body -x face, now on top)
    for g in grasps:
        assert (oMobj[:3, :3] @ g.approach_body)[2] <= MAX_APPROACH_UP


def test_ranking_margin_and_border(cands):
    n = len(cands.axis)
    sel = np.flatnonzero(cands.axis == 1)
    cell = cands.cell
    # region: a 5x3 block of cells near the top of the face (x index 5..9, z rows 18..20)
    mask = np.zeros(n, bool)
    block = sel[(cell[sel, 0] >= 5) & (cell[sel, 0] <= 9) & (cell[sel, 1] >= 18)]
    mask[block] = True
    eta_n = np.full((2, n), 0.8)
    rng = np.random.default_rng(0)
    eta_n[:, block] = 0.8 + 0.2 * rng.random((2, block.size))
    grasps = run(cands, mask=mask, eta_n=eta_n)
    assert {g.cand_index for g in grasps} <= set(block.tolist())
    scores = [g.score for g in grasps]
    assert scores == sorted(scores, reverse=True)
    frac = neighbour_fraction(cands, mask)
    for g in grasps:
        assert g.margin == pytest.approx(eta_n[:, g.cand_index].min())
        assert g.border == pytest.approx(frac[g.cand_index])
        assert g.score == pytest.approx(g.margin + g.border)
    # the best cell is an interior one (row 19, not the face's top row 20)
    best = grasps[0]
    assert cell[best.cand_index, 1] == 19 and 6 <= cell[best.cand_index, 0] <= 8
    # deterministic, and the approach from above comes first among a cell's approaches
    again = run(cands, mask=mask, eta_n=eta_n)
    assert [(g.cand_index, tuple(g.approach_body)) for g in again] == [
        (g.cand_index, tuple(g.approach_body)) for g in grasps
    ]
    same_cell = [g for g in grasps if g.cand_index == best.cand_index]
    assert tuple(same_cell[0].approach_body) == (0, 0, -1)


def test_neighbour_fraction_counts_face_border_as_outside(cands):
    mask = np.ones(len(cands.axis), bool)
    frac = neighbour_fraction(cands, mask)
    nb, nc = cands.shape[1]
    sel = np.flatnonzero(cands.axis == 1)
    ib, ic = cands.cell[sel, 0], cands.cell[sel, 1]
    corner = (ib == 0) & (ic == 0)
    edge = (ib == 0) & (ic > 0) & (ic < nc - 1)
    inner = (ib > 0) & (ib < nb - 1) & (ic > 0) & (ic < nc - 1)
    assert np.allclose(frac[sel[corner]], 3 / 8)
    assert np.allclose(frac[sel[edge]], 5 / 8)
    assert np.allclose(frac[sel[inner]], 1.0)


def test_y_sign_follows_ready_orientation(cands):
    """For a top-down grasp the hand's x axis points along world +x when possible."""
    for yaw in (0.0, 0.4, np.pi - 0.2):
        oMobj = pose(rpy=(0.0, 0.0, yaw))
        top = [g for g in run(cands, oMobj=oMobj) if tuple(g.approach_body) == (0, 0, -1)]
        assert top
        for g in top:
            x_world = oMobj[:3, :3] @ g.objMtcp[:3, 0]
            assert x_world[0] >= 0
