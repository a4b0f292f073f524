"""The rows the time-optimal passes evaluate (timing/topp.py ``_lower_rows``): leaving out
the rows another bounds from below never changes the least value, bit for bit."""

from __future__ import annotations

import numpy as np

from regrasp_exec.timing.topp import _lower_rows


def test_the_pruned_rows_give_the_least_value_of_all_rows_bit_for_bit():
    rng = np.random.default_rng(5)
    N, m = 300, 14
    W = rng.choice([0.0, 0.5, 1.0, 2.0], size=(N, m)) * rng.uniform(0.2, 2.0, size=(N, m))
    P = rng.normal(size=(N, m)) * rng.choice([1e-3, 1.0, 10.0], size=(N, m))
    P[rng.random((N, m)) < 0.2] = np.inf  # rows that bound nothing
    P[:5] = np.inf  # rows all +inf
    W[5:10], P[5:10] = W[5:10, :1], P[5:10, :1]  # rows all the same pair
    kept = _lower_rows(W, P, prune=True)
    every = _lower_rows(W, P, prune=False)
    assert sum(map(len, kept)) < 0.6 * N * m
    for y in (0.0, 1e-9, 0.37, 1.0, 3.3, 1e6):
        for a, b in zip(kept, every):
            assert len(a) >= 1
            va, vb = min(y * w + p for w, p in a), min(y * w + p for w, p in b)
            assert va == vb or (np.isinf(va) and np.isinf(vb))
    # (offset, slope) pairs for ``min(h + b y)``
    swapped = _lower_rows(W, P, prune=True, swap=True)
    assert [[(p, w) for w, p in r] for r in kept] == swapped


def _grid_case(seed: int):
    """A spline through random samples of 7 joints, its derivatives on a grid."""
    from regrasp_exec.timing.topp import CubicPath

    rng = np.random.default_rng(seed)
    P = np.cumsum(rng.normal(0.0, 0.3, (6, 7)), axis=0)
    path = CubicPath.through(P)
    sg = np.linspace(0.0, path.length, 400)
    _, d1, d2, d3 = path.evaluate(sg)
    v, a, j = np.full(7, 2.0), np.full(7, 10.0), np.full(7, 5000.0)
    return d1, d2, d3, np.diff(sg), v, a, j, rng


def test_the_written_out_passes_give_the_generators_least_values_bit_for_bit(monkeypatch):
    """topp_grid's passes written out as running least (every number finite) and as min()
    over generators (the general case) give the same x, bit for bit, with and without caps;
    a problem solved again under another cap gives what a fresh one gives."""
    from regrasp_exec.timing import topp

    for seed in (1, 2, 3):
        d1, d2, d3, ds, v, a, j, rng = _grid_case(seed)
        caps = [None, rng.uniform(0.05, 2.0, len(ds) + 1)]
        grid = topp._GridProblem(d1, d2, d3, ds, v, a, j)
        assert grid._pruned(True)[2] and grid._pruned(True)[3]  # the fast passes run
        fast = [grid.solve(c) for c in caps]
        with monkeypatch.context() as m:
            m.setattr(topp, "_finite", lambda rows: False)
            slow = [topp._GridProblem(d1, d2, d3, ds, v, a, j).solve(c) for c in caps]
        for f, s_ in zip(fast, slow):
            assert np.array_equal(f, s_) and f.max() > 0
        assert not np.array_equal(fast[0], fast[1])  # the cap matters
        assert np.array_equal(topp.topp_grid(d1, d2, d3, ds, v, a, j, xcap=caps[1]), fast[1])


def _dominated_pairwise(W, P):
    """The pairs another bounds from below, from their definition, every pair compared."""
    m = W.shape[1]
    le = (W[:, :, None] <= W[:, None, :]) & (P[:, :, None] <= P[:, None, :])
    lt = (W[:, :, None] < W[:, None, :]) | (P[:, :, None] < P[:, None, :])
    lt |= np.arange(m)[:, None] < np.arange(m)[None, :]
    gone = (le & lt).any(axis=1)
    inf = np.isposinf(P)
    return gone | (inf & (~inf).any(axis=1, keepdims=True))


def test_the_pruned_rows_are_those_of_the_pairwise_definition():
    """_lower_rows finds the dominated pairs by one sort per row: the same pairs as
    comparing every two, with ties (equal slopes, equal offsets, equal pairs, -0.0 and 0.0)
    and infinities."""
    rng = np.random.default_rng(12)
    N, m = 500, 17
    W = rng.choice([0.0, -0.0, 0.5, 1.0, 2.0, 3.7], size=(N, m))
    P = rng.choice([-1.0, 0.0, -0.0, 0.25, 1.0, np.inf], size=(N, m))
    W[::3] += rng.normal(0.0, 1.0, (len(W[::3]), m))  # rows without ties too
    P[1::3] += rng.normal(0.0, 1.0, (len(P[1::3]), m))
    P[7] = np.inf
    kept = _lower_rows(W, P, prune=True)
    keep = ~_dominated_pairwise(W, P)
    want = [list(zip(W[i][keep[i]].tolist(), P[i][keep[i]].tolist())) for i in range(N)]
    assert kept == want
    assert N < keep.sum() < 0.5 * N * m  # rows with several pairs kept, many gone


def _lines_one_by_one(e, f, lo, hi):
    """topp._lines written out row by row in Python floats: each constraint ``lo <= e u +
    f x <= hi`` as ``alo + beta x <= u <= ahi + beta x`` (only a bound on x where e ~ 0),
    and the largest x for which every lower line stays under every upper one."""
    N, m = e.shape
    alo, ahi, beta, xmax = (np.empty((N, m)), np.empty((N, m)), np.empty((N, m)),
                            np.empty(N))
    for i in range(N):
        x = np.inf
        for r in range(m):
            ei, fi, lw, h = float(e[i, r]), float(f[i, r]), float(lo[r]), float(hi[r])
            if abs(ei) < 1e-9:
                alo[i, r], ahi[i, r], beta[i, r] = -np.inf, np.inf, 0.0
                if fi > 1e-12:
                    x = min(x, h / fi)
                elif fi < -1e-12:
                    x = min(x, lw / fi)
            else:
                beta[i, r] = -fi / ei
                ahi[i, r] = (h if ei > 0 else lw) / ei
                alo[i, r] = (lw if ei > 0 else h) / ei
        for a in range(m):
            for b in range(m):
                db = beta[i, a] - beta[i, b]
                if db > 1e-12:
                    x = min(x, (ahi[i, b] - alo[i, a]) / db)
        xmax[i] = x
    return alo, ahi, beta, xmax


def test_the_lines_bound_in_blocks_is_the_row_by_row_one_bit_for_bit():
    from regrasp_exec.timing import topp

    rng = np.random.default_rng(21)
    N, m = 3 * topp.LINES_CHUNK + 17, 16
    e = rng.normal(0.0, 1.0, (N, m)) * rng.choice([1.0, 1e-10, 0.0], size=(N, m), p=[.8, .1, .1])
    f = rng.normal(0.0, 2.0, (N, m)) * rng.choice([1.0, 0.0], size=(N, m), p=[.9, .1])
    lim = rng.uniform(1.0, 5.0, m)
    got = topp._lines(e, f, -lim, lim)
    want = _lines_one_by_one(e, f, -lim, lim)
    for g, w in zip(got, want):
        assert np.array_equal(g, w)
    assert np.isfinite(got[3]).sum() > N // 2
