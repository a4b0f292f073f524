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
