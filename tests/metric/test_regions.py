"""Tests of regrasp_exec.metric.regions: normalization, gamma, minimal and max-min partitions."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from regrasp_exec.metric.partition import (
    explain_partition_difference,
    greedy_partition,
    minimal_partition,
)
from regrasp_exec.metric.regions import (
    grasping_regions,
    group_gamma,
    group_gammas,
    holdable_regions,
    normalize,
)

SETTINGS = settings(max_examples=150, deadline=None, derandomize=True)


def contiguous_partitions(S: int):
    """Every partition of 0..S-1 into contiguous groups."""
    for cuts in itertools.product([False, True], repeat=S - 1):
        groups, cur = [], [0]
        for i, cut in enumerate(cuts, start=1):
            if cut:
                groups.append(cur)
                cur = [i]
            else:
                cur.append(i)
        groups.append(cur)
        yield groups


def valid(regions, g, th) -> bool:
    inter = np.logical_and.reduce(regions[g], axis=0).sum()
    return inter > 0 and min(inter / regions[i].sum() for i in g) >= th


@st.composite
def region_sets(draw):
    """Random regions with shared structure (so that groups of several segments occur)."""
    S = draw(st.integers(1, 6))
    N = draw(st.integers(4, 30))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    base = rng.random(N) < 0.6
    flips = rng.random((S, N)) < draw(st.floats(0.0, 0.5))
    regions = base[None, :] ^ flips
    for i in range(S):  # non-empty regions
        if not regions[i].any():
            regions[i, rng.integers(N)] = True
    th = draw(st.floats(0.05, 0.95))
    return regions, th


def test_normalize_min_max():
    eta = np.array([[1.0, 3.0, -np.inf, np.nan, 2.0], [5.0, 5.0, 5.0, np.nan, -np.inf]])
    sup = np.array([True, True, True, True, False])
    n = normalize(eta, sup)
    np.testing.assert_allclose(n[0, :2], [0.0, 1.0])
    assert np.isnan(n[0, 2:]).all()  # infeasible, unsolved, unsupported
    np.testing.assert_allclose(n[1, :3], 1.0)  # max == min: all 1
    assert np.isnan(n[1, 3:]).all()
    eta_n, reg = grasping_regions(eta, sup, 0.75)
    assert reg.tolist() == [[False, True, False, False, False], [True, True, True, False, False]]
    assert np.isnan(normalize(np.full((1, 3), -np.inf), np.ones(3, bool))).all()


def test_paper_example_two_grasps():
    """Segments 0 and 1 overlap, segment 2 is disjoint from both: alpha = 2, Z = {{0,1},{2}}."""
    r = np.zeros((3, 20), dtype=bool)
    r[0, 0:12] = True
    r[1, 5:12] = True
    r[2, 14:20] = True
    p = minimal_partition(r, 0.25)
    assert p.feasible and p.reason is None
    assert p.alpha == 2 and p.groups == ((0, 1), (2,))
    assert p.gammas[0] == pytest.approx((7 / 12, 1.0))
    assert p.intersections.shape == (2, 20)
    assert p.intersections[0].sum() == 7 and p.intersections[1].sum() == 6
    assert not p.maxmin and p.greedy_groups == p.groups


def test_last_segment_not_dropped_and_j_starts_after_i():
    r = np.ones((4, 5), dtype=bool)
    assert greedy_partition(r, 0.25) == [[0, 1, 2, 3]]
    r = np.eye(4, dtype=bool)
    assert greedy_partition(r, 0.25) == [[0], [1], [2], [3]]


def test_maxmin_differs_from_greedy():
    r = np.zeros((3, 10), dtype=bool)
    r[0, 0:10] = True  # 10 cells
    r[1, 0:5] = True  # overlap with 0: 5 -> gamma_0 = 0.5
    r[2, 1:5] = True
    r[2, 9] = True  # {1,2}: inter 4 -> gammas 0.8, 0.8 ; {0,1,2}: inter 4 -> 0.4, 0.8, 0.8
    p = minimal_partition(r, 0.45)
    assert p.greedy_groups == ((0, 1), (2,))
    assert p.groups == ((0,), (1, 2)) and p.maxmin
    assert min(min(g) for g in p.gammas) == pytest.approx(0.8)
    assert p.min_gamma == pytest.approx(0.8)


def test_empty_region_is_infeasible_and_named():
    r = np.zeros((3, 6), dtype=bool)
    r[0, :3] = True
    r[2, :3] = True
    p = minimal_partition(r, 0.25)
    assert not p.feasible and "segment 1" in p.reason
    assert p.groups == ((0,), (1,), (2,))


def test_zero_threshold_still_needs_an_intersection():
    r = np.zeros((2, 4), dtype=bool)
    r[0, :2] = True
    r[1, 2:] = True
    assert minimal_partition(r, 0.0).alpha == 2


@SETTINGS
@given(region_sets())
def test_alpha_and_maxmin_match_brute_force(data):
    regions, th = data
    S = regions.shape[0]
    p = minimal_partition(regions, th)
    assert p.feasible
    feasible = [g for g in contiguous_partitions(S) if all(valid(regions, grp, th) for grp in g)]
    alpha = min(len(g) for g in feasible)
    assert p.alpha == alpha == len(p.groups)
    assert len(p.greedy_groups) == alpha
    best = max(min(group_gamma(regions, grp) for grp in g) for g in feasible if len(g) == alpha)
    assert p.min_gamma == pytest.approx(best, abs=1e-12)
    assert all(valid(regions, list(g), th) for g in p.groups)
    assert [i for g in p.groups for i in g] == list(range(S))
    greedy_min = min(group_gamma(regions, list(g)) for g in p.greedy_groups)
    assert p.maxmin == (p.groups != p.greedy_groups)
    assert p.maxmin == (best > greedy_min + 1e-12)


@SETTINGS
@given(region_sets(), st.data())
def test_gamma_monotone_when_adding_a_segment(data, draw):
    regions, _ = data
    S = regions.shape[0]
    a = draw.draw(st.integers(0, S - 1))
    b = draw.draw(st.integers(a + 1, S))
    grp = list(range(a, b))
    g0 = group_gammas(regions, grp)
    for extra in (a - 1, b):
        if 0 <= extra < S:
            bigger = sorted(grp + [extra])
            g1 = dict(zip(bigger, group_gammas(regions, bigger), strict=True))
            for i, gi in zip(grp, g0, strict=True):
                assert g1[i] <= gi + 1e-15
            assert group_gamma(regions, bigger) <= group_gamma(regions, grp) + 1e-15


# --- graspable partitions: a group [a..b] uses only the cells graspable at segment a's start ---


def valid_masked(regions, mask, g, th) -> bool:
    """Brute-force validity on graspable cells: gamma_i = |cells| / |I_i & G_a| (the docstring's)."""
    cells = np.logical_and.reduce(regions[g], axis=0) & mask[g[0]]
    if not cells.any():
        return False
    return min(cells.sum() / (regions[i] & mask[g[0]]).sum() for i in g) >= th


def gamma_masked(regions, mask, g) -> float:
    cells = np.logical_and.reduce(regions[g], axis=0) & mask[g[0]]
    return min(cells.sum() / max((regions[i] & mask[g[0]]).sum(), 1) for i in g)


def same_partition(p, q) -> bool:
    return (p.groups == q.groups and p.gammas == q.gammas and p.alpha == q.alpha
            and np.array_equal(p.intersections, q.intersections) and p.greedy_groups == q.greedy_groups
            and p.maxmin == q.maxmin and p.feasible == q.feasible and p.reason == q.reason)


@SETTINGS
@given(region_sets(), st.booleans(), st.floats(0.0, 1.5))
def test_all_graspable_is_the_paper(data, empty_one, th2):
    regions, th = data
    if empty_one:  # also the infeasible paths: an empty region, a threshold above 1
        regions = regions.copy()
        regions[regions.shape[0] // 2] = False
        th = th2
    paper = minimal_partition(regions, th)
    p = minimal_partition(regions, th, start_mask=np.ones_like(regions))
    assert same_partition(paper, p), (paper, p)
    assert p.graspable and not paper.graspable and p.gamma_th == paper.gamma_th == th
    assert explain_partition_difference(paper, p, regions, np.ones_like(regions)) is None
    for a in range(regions.shape[0]):
        for b in range(a + 1, regions.shape[0] + 1):
            g = list(range(a, b))
            assert group_gammas(regions, g, np.ones_like(regions)) == group_gammas(regions, g)


@st.composite
def masked_sets(draw):
    regions, th = draw(region_sets())
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    mask = rng.random(regions.shape) < draw(st.floats(0.2, 1.0))
    return regions, mask, th


@SETTINGS
@given(masked_sets())
def test_graspable_alpha_and_maxmin_match_brute_force(data):
    regions, mask, th = data
    S = regions.shape[0]
    p = minimal_partition(regions, th, start_mask=mask)
    parts = [g for g in contiguous_partitions(S) if all(valid_masked(regions, mask, grp, th) for grp in g)]
    assert p.feasible == bool(parts)
    assert [i for g in p.groups for i in g] == list(range(S))
    if not parts:
        assert "segment" in p.reason
        return
    alpha = min(len(g) for g in parts)
    assert p.alpha == alpha
    best = max(min(gamma_masked(regions, mask, grp) for grp in g) for g in parts if len(g) == alpha)
    assert p.min_gamma == pytest.approx(best, abs=1e-12)
    for u, g in enumerate(p.groups):
        assert valid_masked(regions, mask, list(g), th)
        cells = np.logical_and.reduce(regions[list(g)], axis=0) & mask[g[0]]
        np.testing.assert_array_equal(p.intersections[u], cells)
        assert p.gammas[u] == pytest.approx([cells.sum() / (regions[i] & mask[g[0]]).sum() for i in g])


@SETTINGS
@given(masked_sets(), st.data())
def test_graspable_gamma_monotone_when_adding_a_segment_at_the_end(data, draw):
    """For a fixed grasp pose (the first segment) the paper's argument still holds to the right."""
    regions, mask, _ = data
    S = regions.shape[0]
    a = draw.draw(st.integers(0, S - 1))
    b = draw.draw(st.integers(a + 1, S))
    grp = list(range(a, b))
    if b < S:
        g0, g1 = group_gammas(regions, grp, mask), group_gammas(regions, grp + [b], mask)
        assert all(x1 <= x0 + 1e-15 for x0, x1 in zip(g0, g1))


def test_ungraspable_intersection_forces_a_bigger_alpha():
    """Two pivots share 8 cells (paper: one grasp), but at the first start pose only cells outside
    the intersection are graspable: two grasps, and the explanation says why."""
    r = np.zeros((2, 16), dtype=bool)
    r[0, 0:12] = True
    r[1, 4:16] = True  # intersection 4..11: gamma 8/12 >= 0.25
    mask = np.zeros_like(r)
    mask[0, 0:4] = True  # at segment 0's start only cells 0..3 (outside the intersection)
    mask[1, 10:16] = True
    paper = minimal_partition(r, 0.25)
    assert paper.groups == ((0, 1),) and paper.alpha == 1
    p = minimal_partition(r, 0.25, start_mask=mask)
    assert p.feasible and p.alpha == 2 and p.groups == ((0,), (1,))
    assert p.gammas == ((1.0,), (1.0,))
    assert p.intersections[0].tolist() == mask[0].tolist()
    text = explain_partition_difference(paper, p, r, mask)
    assert text == "group [0, 1]'s intersection has 8 cells, none graspable at segment 0's start pose, so it is split"
    why = explain_partition_difference(paper, p, r, mask, why=lambda s, cells: f"{int(cells.sum())} too deep at {s}")
    assert why == ("group [0, 1]'s intersection has 8 cells, none graspable at segment 0's start pose: "
                   "8 too deep at 0, so it is split")
    # a few graspable common cells, too few for the threshold
    mask[0, 4] = True
    p = minimal_partition(r, 0.25, start_mask=mask)
    assert p.groups == ((0,), (1,))
    assert group_gammas(r, [0, 1], mask) == pytest.approx((1 / 5, 1 / 1))  # of I_i & G_0
    assert explain_partition_difference(paper, p, r, mask) == (
        "group [0, 1]: 1 of its intersection's 8 cells are graspable at segment 0's start pose, "
        "gamma 0.20 on graspable cells is below 0.25, so it is split")


def test_a_segment_ungraspable_at_its_start_is_carried_from_an_earlier_grasp():
    """Segment 2 cannot be grasped where it starts, but the grasp taken at segment 1 carries it;
    the greedy grouping ({0,1},{2}) would leave it alone, the dynamic program does not."""
    r = np.zeros((3, 12), dtype=bool)
    r[0, 0:6] = True
    r[1, 0:9] = True
    r[2, 6:12] = True
    mask = np.ones_like(r)
    mask[2] = False
    p = minimal_partition(r, 0.25, start_mask=mask)
    assert p.greedy_groups == ((0, 1), (2,))
    assert p.feasible and p.groups == ((0,), (1, 2)) and p.alpha == 2
    paper = minimal_partition(r, 0.25)
    assert paper.groups == ((0, 1), (2,))
    assert explain_partition_difference(paper, p, r, mask) == (
        "segment 2's region has 6 cells, none graspable at its start pose, so it is carried by "
        "group [1, 2], grasped at segment 1's start pose")


def test_no_grasp_reaches_a_segment():
    r = np.zeros((3, 12), dtype=bool)
    r[0, 0:6] = True
    r[1, 6:12] = True
    r[2, 6:12] = True
    mask = np.ones_like(r)
    mask[1] = False  # nothing graspable at segment 1's start, and segment 0 shares no cell with it
    p = minimal_partition(r, 0.25, start_mask=mask)
    assert not p.feasible
    assert p.reason.startswith("segment 1: none of its region's 6 cells is graspable at its start pose")
    paper = minimal_partition(r, 0.25)
    text = explain_partition_difference(paper, p, r, mask, why=lambda s, c: "contacts too deep")
    assert text.startswith("segment 1's region has 6 cells, none graspable at its start pose: contacts too deep")


def test_graspable_cells_can_merge_what_the_paper_splits():
    """The paper's gamma counts cells no grasp at the first start pose can use: on graspable
    cells the two segments share everything they can grasp, one grasp suffices."""
    r = np.zeros((2, 20), dtype=bool)
    r[0, 0:20] = True
    r[1, 0:4] = True  # paper gamma_0 = 4/20 < 0.25
    mask = np.zeros_like(r)
    mask[:, 0:6] = True
    paper = minimal_partition(r, 0.25)
    p = minimal_partition(r, 0.25, start_mask=mask)
    assert paper.alpha == 2 and p.alpha == 1 and p.gammas == ((4 / 6, 1.0),)
    text = explain_partition_difference(paper, p, r, mask)
    assert text.startswith("group [0, 1] is valid on graspable cells (gamma 0.67 >= 0.25)")
    assert text.endswith("so 1 grasps instead of 2")


def test_start_mask_shape_is_checked():
    with pytest.raises(ValueError, match="start_mask"):
        minimal_partition(np.ones((2, 5), bool), 0.25, start_mask=np.ones((2, 4), bool))


def test_holdable_regions_replace_only_an_unholdable_region():
    """A region none of whose cells can be held is replaced by the best holdable cells of
    positive metric (the same threshold on the range that ends at the best holdable one);
    a region with a holdable cell, or a segment with no holdable positive cell, is kept."""
    eta = np.array([
        [10.0, 9.0, 4.0, 3.0, 1.0, -2.0],  # region {0, 1}: neither holdable
        [10.0, 9.0, 4.0, 3.0, 1.0, -2.0],  # cell 1 holdable: kept
        [-1.0, -2.0, -3.0, 5.0, -np.inf, np.nan],  # only cell 3 positive, not holdable
    ])
    supported = np.ones(6, dtype=bool)
    _, regions = grasping_regions(eta, supported, 0.75)
    holdable = np.array([[0, 0, 1, 1, 1, 1], [0, 1, 1, 1, 1, 1], [1, 1, 1, 0, 1, 1]], bool)
    out, replaced = holdable_regions(eta, supported, regions, holdable, 0.75)
    assert replaced == (0,)
    # lo = -2 (the floor of all feasible cells), hi = 4 (best holdable): (eta + 2) / 6 >= 0.75
    assert out[0].tolist() == [False, False, True, True, False, False]
    assert np.array_equal(out[1:], regions[1:])
    assert not (out[2] & holdable[2]).any()  # nothing positive to hold: left unholdable
    # every replaced cell is holdable and resists the task (eta > 0)
    assert np.all(holdable[0][out[0]]) and np.all(eta[0][out[0]] > 0)
    # nothing holdable at all: the paper's region stands
    none, rep = holdable_regions(eta, supported, regions, np.zeros_like(holdable), 0.75)
    assert rep == () and np.array_equal(none, regions)
