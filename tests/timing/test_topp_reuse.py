"""What timing/topp.py computes once and reuses gives the numbers of the formulas written
out, bit for bit: the spline's per-interval coefficients, the torque coefficients'
interpolation, and the path at the law's samples kept from the last check."""

from __future__ import annotations

import numpy as np

from regrasp_exec.timing.path_geometry import PathGeometry
from regrasp_exec.timing.topp import CubicPath, _TorqueGrid, time_optimal


def _spline(seed: int, M: int = 7) -> CubicPath:
    rng = np.random.default_rng(seed)
    return CubicPath.through(np.cumsum(rng.normal(0.0, 0.4, (M, 7)), axis=0))


def _evaluate_written_out(path: CubicPath, s):
    """The natural cubic spline at ``s``, every coefficient from the knots of its interval."""
    S, P, M2 = path.S, path.P, path.M2
    s = np.clip(np.asarray(s, dtype=float), 0.0, path.length)
    k = np.clip(np.searchsorted(S, s, side="right") - 1, 0, len(S) - 2)
    h = (S[k + 1] - S[k])[:, None]
    t = (s - S[k])[:, None]
    m0, m1 = M2[k], M2[k + 1]
    b = (P[k + 1] - P[k]) / h - h * (2.0 * m0 + m1) / 6.0
    d3 = (m1 - m0) / h
    q = P[k] + t * (b + t * (0.5 * m0 + t * d3 / 6.0))
    d1 = b + t * (m0 + 0.5 * t * d3)
    d2 = m0 + t * d3
    return q, d1, d2, d3


def test_the_spline_evaluates_as_its_formula_bit_for_bit():
    rng = np.random.default_rng(3)
    for seed in range(4):
        path = _spline(seed, M=3 + 4 * seed)
        # inside, at the knots, outside (clipped), and both ends
        s = np.concatenate([rng.uniform(-0.1, path.length + 0.1, 500), path.S,
                            [0.0, path.length]])
        for got, want in zip(path.evaluate(s), _evaluate_written_out(path, s)):
            assert got.shape == want.shape
            assert np.array_equal(got, want)
        # a row evaluated alone is the row of the batch (the law's last sample is)
        one = path.evaluate(s[7:8])
        assert all(np.array_equal(a[0], b[7]) for a, b in zip(one, path.evaluate(s)))


class _Linear:
    """A stand-in torque bound: coefficients that are fixed functions of the path."""

    floor = np.full(3, 0.5)

    def coefficients(self, q, d1, d2):
        A = q[:, :3] * 2.0 + d1[:, 3:6]
        B = d2[:, :3] - q[:, 4:7]
        C = np.sin(q[:, :3])
        return A, B, C, np.full_like(A, 40.0)


def test_the_torque_coefficients_interpolate_as_their_formula_bit_for_bit():
    rng = np.random.default_rng(8)
    path = _spline(11)
    sg = np.unique(np.concatenate([np.linspace(0.0, path.length, 37), rng.uniform(
        0.0, path.length, 20)]))
    tg = _TorqueGrid(_Linear(), path, sg)
    A, B, C, L, floor = tg.rows
    s = np.concatenate([rng.uniform(0.0, path.length, 400), sg])
    sd, sdd = rng.uniform(0.0, 2.0, len(s)), rng.normal(0.0, 3.0, len(s))
    i = np.clip(np.searchsorted(sg, s, side="right") - 1, 0, len(sg) - 2)
    f = ((s - sg[i]) / np.maximum(sg[i + 1] - sg[i], 1e-300))[:, None]

    def at(X):
        return X[i] + f * (X[i + 1] - X[i])

    got = tg.at(s)  # row by row: (m,T)
    for g, X in zip(got, (A, B, C, L)):
        assert np.array_equal(g.T, at(X))
    D, Cs, Ls = _TorqueGrid.parts(got, sd, sdd)
    assert np.array_equal(D.T, at(A) * sdd[:, None] + at(B) * (sd**2)[:, None])
    assert np.array_equal(Cs.T, at(C)) and np.array_equal(Ls.T, at(L))
    assert np.array_equal(floor, _Linear.floor)


def test_the_law_keeps_the_path_at_its_samples_bit_for_bit():
    v, a, j = np.full(7, 2.0), np.full(7, 10.0), np.full(7, 5000.0)
    blended = PathGeometry.build(np.cumsum(np.random.default_rng(2).normal(0, 0.3, (5, 7)),
                                           axis=0), 0.05)
    kept = 0
    for path in (_spline(1), _spline(5, M=12), blended):
        law = time_optimal(path, v, a, j)
        assert law.s[-1] == path.length
        if law.geometry is None:
            continue
        kept += 1
        for got, want in zip(law.geometry, path.evaluate(law.s)):
            assert np.array_equal(got.T, want)  # joint by joint
    assert kept >= 2


def test_the_spline_evaluates_joint_by_joint_as_row_by_row_bit_for_bit():
    rng = np.random.default_rng(13)
    for seed in range(3):
        path = _spline(seed, M=5 + 6 * seed)
        s = np.concatenate([rng.uniform(-0.1, path.length + 0.1, 300), path.S])
        for got, want in zip(path.evaluate_by_joint(s), path.evaluate(s)):
            assert got.shape == want.T.shape and got.flags.c_contiguous
            assert np.array_equal(got, want.T)


def test_the_chord_deviations_and_the_limit_samples_are_their_formulas_bit_for_bit():
    """interval_deviation and the joint-limit check sample the spline once per interval
    (both ends and the points between): the numbers of sampling it for each."""
    from regrasp_exec.timing.retiming import _within

    for seed, per in ((0, 8), (4, 8), (6, 5)):
        path = _spline(seed, M=4 + 3 * seed)
        f = (np.arange(1, per) / per)[None, :]
        h = np.diff(path.S)[:, None]
        q = path.evaluate((path.S[:-1, None] + f * h).ravel())[0].reshape(len(h), per - 1, -1)
        lin = path.P[:-1, None, :] + f[..., None] * np.diff(path.P, axis=0)[:, None, :]
        want = np.abs(q - lin).max(axis=1)
        got = path.interval_deviation(per)
        assert np.array_equal(got, want)
        got[:] = 0.0  # a copy: the next caller gets the deviation
        assert np.array_equal(path.interval_deviation(per), want)
        assert np.array_equal(path.chord_deviation(per), want.max(axis=0))
        fl = np.arange(per + 1) / per
        q_all = path.evaluate((path.S[:-1, None] + fl * np.diff(path.S)[:, None]).ravel())[0]
        lo, hi = q_all.min(axis=0), q_all.max(axis=0)
        assert _within(path, lo, hi, per)
        for k in range(7):  # each joint's extreme sample decides
            assert not _within(path, lo + np.eye(7)[k] * 1e-12, hi, per)
            assert not _within(path, lo, hi - np.eye(7)[k] * 1e-12, per)


def _through_with_arrays(P):
    """The natural spline's second derivatives, the Thomas algorithm on numpy rows."""
    h = np.linalg.norm(np.diff(P, axis=0), axis=1)
    M2 = np.zeros_like(P)
    slope = np.diff(P, axis=0) / h[:, None]
    rhs = 6.0 * (slope[1:] - slope[:-1])
    lo, di, up = h[:-1], 2.0 * (h[:-1] + h[1:]), h[1:]
    m = len(P) - 2
    cp, dp = np.empty(m), np.empty((m, P.shape[1]))
    cp[0], dp[0] = up[0] / di[0], rhs[0] / di[0]
    for i in range(1, m):
        den = di[i] - lo[i] * cp[i - 1]
        cp[i] = up[i] / den
        dp[i] = (rhs[i] - lo[i] * dp[i - 1]) / den
    X = np.empty((m, P.shape[1]))
    X[-1] = dp[-1]
    for i in range(m - 2, -1, -1):
        X[i] = dp[i] - cp[i] * X[i + 1]
    M2[1:-1] = X
    return M2


def test_the_spline_through_samples_solves_as_on_arrays_bit_for_bit():
    rng = np.random.default_rng(6)
    for M in (3, 4, 9, 60):
        P = np.cumsum(rng.normal(0.0, 0.3, (M, 7)), axis=0)
        assert np.array_equal(CubicPath.through(P).M2, _through_with_arrays(P))
    assert np.array_equal(CubicPath.through(P[:2]).M2, np.zeros((2, 7)))
