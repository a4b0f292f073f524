"""Tests of regrasp_exec.regions: normalization, gamma, minimal and max-min partitions."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from regrasp_exec.regions import (
    grasping_regions,
    greedy_partition,
    group_gamma,
    group_gammas,
    minimal_partition,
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
