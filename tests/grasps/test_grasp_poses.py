"""Tests of regrasp_exec.grasps.grasp_poses on a synthetic box and on the shipped pivot plan."""

from __future__ import annotations

import numpy as np
import pytest

from regrasp_exec.grasps.grasp_poses import (
    FINGER_HALF_WIDTH,
    MAX_APPROACH_UP,
    TABLE_CLEARANCE,
    TILT_PENALTY,
    approach_angles,
    approach_depth,
    explain_ungraspable,
    grasp_candidates,
    graspable_mask,
    neighbour_fraction,
    reachable_by_fingers,
)
from regrasp_exec.metric.grasp_metric import make_candidates
from regrasp_exec.plan.parse import rpy_to_matrix

from ..conftest import REPO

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


def tilt(g) -> float:
    """Angle of a grasp's approach to the nearest body axis (rad)."""
    r = g.approach_angle % (np.pi / 2)
    return min(r, np.pi / 2 - r)


def test_pose_conventions(cands):
    oMobj = pose()
    grasps = run(cands)
    assert grasps
    assert any(tilt(g) > 0.1 for g in grasps)  # tilted approaches near the edges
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
        # z = cos(theta) e_b + sin(theta) e_c, b < c the axes across the closing axis a
        b, c_ax = (k for k in range(3) if k != cands.axis[g.cand_index])
        z = np.zeros(3)
        z[b], z[c_ax] = np.cos(g.approach_angle), np.sin(g.approach_angle)
        np.testing.assert_allclose(g.approach_body, z, atol=1e-12)
        assert np.degrees(g.approach_angle) / 15 == pytest.approx(round(np.degrees(g.approach_angle) / 15))
        if tilt(g) == 0:
            assert np.count_nonzero(g.approach_body) == 1  # exactly along a body axis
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
    """The paper's axis-aligned rule (step 90): exact counts on the 16 x 21 cells of the x-z faces."""
    grasps = run(cands, approach_step_deg=90)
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
    grasps = run(cands, mask=mask, eta_n=eta_n, approach_step_deg=90)
    assert {g.cand_index for g in grasps} <= set(block.tolist())
    scores = [g.score for g in grasps]
    assert scores == sorted(scores, reverse=True)
    # with tilted approaches: ranked by score minus the tilt penalty, axis-aligned first on ties
    tilted = run(cands, mask=mask, eta_n=eta_n)
    keys = [(-round(g.score - TILT_PENALTY * tilt(g), 9), round(tilt(g), 9)) for g in tilted]
    assert keys == sorted(keys) and len(tilted) > len(grasps)
    aligned = [(g.cand_index, g.objMtcp.tobytes()) for g in tilted if tilt(g) == 0]
    assert aligned == [(g.cand_index, g.objMtcp.tobytes()) for g in grasps]
    frac = neighbour_fraction(cands, mask)
    for g in grasps:
        assert g.margin == pytest.approx(eta_n[:, g.cand_index].min())
        assert g.border == pytest.approx(frac[g.cand_index])
        assert g.score == pytest.approx(g.margin + g.border)
    # the best cell is an interior one (row 19, not the face's top row 20)
    best = grasps[0]
    assert cell[best.cand_index, 1] == 19 and 6 <= cell[best.cand_index, 0] <= 8
    # deterministic, and the approach from above comes first among a cell's approaches
    for ref, kw in ((grasps, {"approach_step_deg": 90}), (tilted, {})):
        again = run(cands, mask=mask, eta_n=eta_n, **kw)
        assert [(g.cand_index, g.objMtcp.tobytes()) for g in again] == [
            (g.cand_index, g.objMtcp.tobytes()) for g in ref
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


def test_approach_angles_include_the_axes():
    th = approach_angles()
    assert th.size == 24 and np.allclose(np.degrees(th), np.arange(0, 360, 15))
    assert approach_angles(90).size == 4 and approach_angles(45).size == 8
    for bad in (7, 0, -15, 120, float("nan")):
        with pytest.raises(ValueError, match="divide 90"):
            approach_angles(bad)


@pytest.mark.parametrize("ext", [EXT, np.array([0.075, 0.075, 0.25]), np.array([0.05, 0.2, 0.07])])
def test_depth_formula_against_brute_force(ext):
    """depth(z) = h(-z) + z . mid equals the largest (mid - p) . z over points p of the box.

    The box (the object model the candidates live on) is sampled on a 3D grid that contains
    its corners; its points behind the TCP along the approach are what the palm must clear.
    """
    c = make_candidates(ext, np.zeros((0, 3)), MAX_OPENING, 0.01)
    depth = approach_depth(c, ext)  # (N, 24)
    th = approach_angles()
    u = np.linspace(-0.5, 0.5, 21)
    pts = np.stack(np.meshgrid(u, u, u, indexing="ij"), axis=-1).reshape(-1, 3) * ext
    mid = c.contacts_body.mean(axis=1)
    for i in range(0, len(c), 7):
        b, c_ax = (k for k in range(3) if k != c.axis[i])
        z = np.zeros((th.size, 3))
        z[:, b], z[:, c_ax] = np.cos(th), np.sin(th)
        brute = ((mid[i] - pts) @ z.T).max(axis=0)
        np.testing.assert_allclose(depth[i], brute, atol=1e-12)
    # at the axis-aligned angles: the paper's distance below the approach face
    for k, (sign, which) in zip((0, 6, 12, 18), ((1, 0), (1, 1), (-1, 0), (-1, 1))):
        for i in range(0, len(c), 11):
            ax = [a for a in range(3) if a != c.axis[i]][which]
            assert depth[i, k] == pytest.approx(sign * mid[i, ax] + ext[ax] / 2, abs=1e-12)


def test_grasp_depth_is_the_formula_and_the_shallowest_is_axis_aligned(cands):
    depth = approach_depth(cands, EXT)
    k_of = {round(a, 9): k for k, a in enumerate(approach_angles())}
    for g in run(cands):
        assert g.depth == pytest.approx(depth[g.cand_index, k_of[round(g.approach_angle, 9)]], abs=1e-15)
    # on a fine sampling (1 degree) the smallest depth of a cell is at an axis-aligned angle
    fine = approach_depth(cands, EXT, approach_step_deg=1)
    np.testing.assert_allclose(fine.min(axis=1), fine[:, ::90].min(axis=1), atol=1e-15)


def test_graspable_mask_is_what_grasp_candidates_gives(cands):
    """Cell i graspable at pose s iff grasp_candidates (all cells) gives a grasp of it there."""
    n = len(cands)
    poses = [pose(), pose(rpy=(0.0, np.pi / 2, 0.0), xyz=(0.5, 0.0, EXT[0] / 2)),
             pose(rpy=(0.3, -0.7, 1.2), xyz=(0.5, 0.1, 0.12)), pose(rpy=(np.pi / 2, 0, 0), xyz=(0.5, 0, 0.03))]
    for step in (90, 15):
        mask = graspable_mask(cands, np.stack(poses), EXT, 0.0, FINGER_DEPTH, MAX_OPENING, step)
        assert mask.shape == (len(poses), n)
        for s, oMobj in enumerate(poses):
            got = {g.cand_index for g in run(cands, oMobj=oMobj, approach_step_deg=step)}
            assert set(np.flatnonzero(mask[s]).tolist()) == got
        assert not (mask & ~reachable_by_fingers(cands, EXT, FINGER_DEPTH, MAX_OPENING)).any()
    assert graspable_mask(cands, pose(), EXT, 0.0, FINGER_DEPTH, MAX_OPENING).shape == (1, n)


def test_tilted_approaches_add_cells_on_a_tilted_box(cands):
    """Box rolled 60 deg about its closing axis: near the edges a tilted approach is the only one
    that neither comes from below nor puts a finger into the table."""
    oMobj = pose(rpy=(0.0, np.radians(60), 0.0), xyz=(0.5, 0.0, 0.15))
    m90 = graspable_mask(cands, oMobj, EXT, 0.0, FINGER_DEPTH, MAX_OPENING, 90)[0]
    m15 = graspable_mask(cands, oMobj, EXT, 0.0, FINGER_DEPTH, MAX_OPENING)[0]
    assert not (m90 & ~m15).any() and (m15 & ~m90).any()
    for g in run(cands, oMobj=oMobj):
        assert (oMobj[:3, :3] @ g.approach_body)[2] <= MAX_APPROACH_UP
        if not m90[g.cand_index]:
            assert tilt(g) > 0


def test_reachable_by_fingers_does_not_depend_on_the_sampling(cands):
    reach = reachable_by_fingers(cands, EXT, FINGER_DEPTH, MAX_OPENING)
    for step in (90, 30, 15, 5):
        d = approach_depth(cands, EXT, step)
        wide = cands.width > MAX_OPENING
        np.testing.assert_array_equal(reach, ~wide & (d <= FINGER_DEPTH).any(axis=1))
    assert reach.any() and not reach[cands.axis != 1].any()  # only y fits the opening
    # a cell in the middle of the big face is 8 cm from every border: not reachable
    sel = np.flatnonzero((cands.axis == 1) & (cands.cell[:, 0] == 8) & (cands.cell[:, 1] == 10))
    assert not reach[sel].any()


def test_explain_ungraspable(cands):
    deep = (cands.axis == 1) & (cands.cell[:, 0] == 8) & (cands.cell[:, 1] == 10)
    assert explain_ungraspable(cands, deep, pose(), EXT, 0.0, FINGER_DEPTH, MAX_OPENING) == (
        "contacts deeper than 3.5 cm below every face the fingers can come from")
    assert explain_ungraspable(cands, deep, pose(), EXT, 0.0, FINGER_DEPTH, 0.05) == (
        "wider than the opening (5 cm)")
    # the bottom corner cell: shallow only from the side, where a finger tip goes into the table
    corner = (cands.axis == 1) & (cands.cell[:, 0] == 0) & (cands.cell[:, 1] == 0)
    text = explain_ungraspable(cands, deep | corner, pose(), EXT, 0.0, FINGER_DEPTH, MAX_OPENING)
    assert text == ("1 with contacts deeper than 3.5 cm below every face the fingers can come from, "
                    "1 where a finger tip would go into the table")
    # upside down, the top cells are deep from above and only shallow from below
    flipped = pose(rpy=(np.pi, 0.0, 0.0))
    row = (cands.axis == 1) & (cands.cell[:, 1] == 20) & (cands.cell[:, 0] == 8)
    assert explain_ungraspable(cands, row, flipped, EXT, 0.0, FINGER_DEPTH, MAX_OPENING) == (
        "reachable only from below the table")
    top = (cands.axis == 1) & (cands.cell[:, 1] == 20)
    assert explain_ungraspable(cands, top, pose(), EXT, 0.0, FINGER_DEPTH, MAX_OPENING) == ""


# The paper's rule (the implementation before tilted approaches, commit 0b9a17f) on the groups
# of plans/cheezit_pivot3.yaml: "<candidate><approach z_tcp><closing y_tcp>" in the body frame.
PIVOT3_PAPER = {
    (0,): """22+x-y 23+x-y 24+x-y 25+x-y 26+x-y 27+x-y 28+x-y 29+x-y 30+x-y 31+x-y 32+x-y 33+x-y 34+x-y
35+x-y 36+x-y 37+x-y 38-z-y 38+x-y 39-z-y 39+x-y 40-z-y 40+x-y 61-z-y 61+x-y 43+x-y 44+x-y
45+x-y 46+x-y 47+x-y 48+x-y 49+x-y 50+x-y 51+x-y 52+x-y 53+x-y 54+x-y 55+x-y 56+x-y 57+x-y
58+x-y 59-z-y 59+x-y 60-z-y 60+x-y 5+x-y 6+x-y 7+x-y 8+x-y 9+x-y 10+x-y 11+x-y 12+x-y 13+x-y
14+x-y 15+x-y 19-z-y 19+x-y 1+x-y 2+x-y 3+x-y 4+x-y 16+x-y 17-z-y 17+x-y 18-z-y 18+x-y
41-z-y 41+x-y 62-z-y 62+x-y 79+x-y 80-z-y 80+x-y 81-z-y 81+x-y 82-z-y 82+x-y 64+x-y 65+x-y
66+x-y 67+x-y 68+x-y 69+x-y 70+x-y 71+x-y 72+x-y 73+x-y 74+x-y 75+x-y 76+x-y 77+x-y 78+x-y
20-z-y 20+x-y 83-z-y 83+x-y""",
    (1, 2): """274+z-y 253+z-y 232+z-y 211+z-y 190+z-y 169+z-y 148+z-y 127+z-y 106+z-y 85+z-y 64+x-y 64+z-y
43+x-y 43+z-y 22+x-y 22+z-y 23+x-y 44+x-y 65+x-y 23+z-y 44+z-y 65+z-y 275+z-y 254+z-y
233+z-y 212+z-y 191+z-y 170+z-y 149+z-y 128+z-y 107+z-y 86+z-y 24+x-y 45+x-y 66+x-y 24+z-y
45+z-y 66+z-y 87+z-y 108+z-y 129+z-y 150+z-y 171+z-y 276+z-y 255+z-y 234+z-y 213+z-y 192+z-y
168+z-y 147+z-y 126+z-y 189+z-y 105+z-y 210+z-y 84+z-y 231+z-y 63+x-y 63+z-y 252+z-y 42+x-y
42+z-y 273+z-y 21+x-y 21+z-y 1+x-y 1+z-y 2+x-y 2+z-y 3+x-y 3+z-y 25+x-y 46+x-y 67+x-y 0+x-y
0+z-y 4+x-y""",
}


@pytest.fixture(scope="module")
def pivot3():
    """The grasp stages of plans/cheezit_pivot3.yaml (without the executive)."""
    from regrasp_exec.metric.grasp_metric import MetricParams, evaluate_segments
    from regrasp_exec.metric.partition import minimal_partition
    from regrasp_exec.metric.regions import grasping_regions
    from regrasp_exec.perception.point_cloud import build_object
    from regrasp_exec.plan.parse import load_plan
    from regrasp_exec.plan.screws import plan_segments

    plan = load_plan(REPO / "plans" / "cheezit_pivot3.yaml")
    obj = build_object(plan.object, plan.environment.table_height)
    segs = plan_segments(plan.motions, obj.box.oMb, obj.box.extents, obj.table_height)
    grip = plan.robot.gripper
    c = make_candidates(obj.box.extents, obj.points_body, grip.max_opening, plan.grid)
    params = MetricParams(mass=plan.object.mass, mu=plan.environment.friction.gripper, e_r=grip.e_r,
                          sigma=grip.sigma, f_max=grip.f_max, mu_env=plan.environment.friction.table)
    eta_n, regions = grasping_regions(evaluate_segments(c, obj, segs, params).eta, c.supported,
                                      plan.thresholds.eta)
    part = minimal_partition(regions, plan.thresholds.gamma)
    assert part.groups == tuple(PIVOT3_PAPER)

    def grasps(group, **kw):
        u = part.groups.index(group)
        return grasp_candidates(c, part.intersections[u], eta_n[list(group)], obj.box.extents,
                                segs[group[0]].start_pose, obj.table_height, grip.finger_depth,
                                grip.max_opening, **kw)

    return grasps


def _code(g) -> str:
    def axis(v):
        j = int(np.argmax(np.abs(v)))
        assert abs(abs(v[j]) - 1.0) < 1e-12
        return ("+" if v[j] > 0 else "-") + "xyz"[j]

    return f"{g.cand_index}{axis(g.objMtcp[:3, 2])}{axis(g.objMtcp[:3, 1])}"


@pytest.mark.parametrize("group", list(PIVOT3_PAPER), ids=str)
def test_axis_aligned_grasps_unchanged_on_cheezit_pivot3(pivot3, group):
    """Step 90 is the paper's list; with 15 degrees its axis-aligned grasps keep that order,
    and the first ones (what the executive tries first) are the paper's."""
    paper = PIVOT3_PAPER[group].split()
    assert [_code(g) for g in pivot3(group, approach_step_deg=90)] == paper
    grasps = pivot3(group)
    assert [_code(g) for g in grasps if tilt(g) == 0] == paper
    assert [_code(g) for g in grasps[:15]] == paper[:15]
    assert len(grasps) < 4 * len(paper)
