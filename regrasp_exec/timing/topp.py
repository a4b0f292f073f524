"""Time-optimal, jerk-limited time laws along a geometric joint path ``q(s)``.

The path parameter ``s`` moves from 0 to the path length ``L`` from rest to rest. Joint
velocity, acceleration and jerk follow from the chain rule:

    qd   = q' sd
    qdd  = q'' sd^2 + q' sdd
    qddd = q''' sd^3 + 3 q'' sd sdd + q' sddd

Three steps:

1. **Velocity and acceleration, time-optimal** (the reachability analysis of TOPP-RA,
   H. Pham and Q.-C. Pham, IEEE T-RO 2018; written from the paper). On a grid
   ``s_0 < ... < s_N`` the state is ``x = sd^2`` and the control ``u = sdd``, constant on
   each interval (``x_{i+1} = x_i + 2 ds_i u_i``). At each grid point the constraints are
   ``|q' sd| <= v``, ``|q' u + q'' x| <= a`` and ``|q'''| sd^3 <= share * j`` (the part of
   the jerk budget that the path's own third derivative may use at cruise). They are linear
   in ``u`` for a given ``x``, so the set of ``x`` from which the robot can still stop at
   ``s_N`` is an interval ``[0, k_i]``, computed backward in closed form; a forward pass
   then takes the largest ``u`` that keeps ``x_{i+1} <= k_{i+1}``. That is the
   time-optimal profile for these constraints (bang-bang, riding the velocity limit).
2. **Jerk.** The profile is averaged over a sliding window ``w``:
   ``s_w(t) = (1/w) int_{t-w}^{t} s``. Then ``sdd_w(t) = (sd(t) - sd(t - w)) / w`` and
   ``sddd_w(t) = (sdd(t) - sdd(t - w)) / w``: the path jerk is bounded by the spread of
   ``sdd`` over the window, so ``w`` follows from the jerk limits (about 10 ms for the
   Panda). Everything stays an exact piecewise polynomial of ``t``; the duration grows by
   ``w``.
3. **Exact limits.** The joint derivatives are evaluated on a time grid twice as fine as
   the samples. Where a limit is exceeded (the grid and the averaging are approximations),
   the velocity bound of the grid points around it is lowered and steps 1-2 are run again;
   what remains is removed by a uniform time dilation (``t -> t / lambda`` scales the
   velocity, acceleration and jerk by ``lambda``, ``lambda^2``, ``lambda^3``), which also
   makes the duration a whole number of samples.

Paths: :class:`CubicPath`, the natural cubic spline through samples, parameterized by
the chord length (C2: continuous acceleration wherever the robot moves).
"""

from __future__ import annotations

import functools
import itertools
import logging
import math
from dataclasses import dataclass

import numpy as np

logger = logging.getLogger(__name__)

__all__ = ["CubicPath", "Profile", "TimeLaw", "evaluate_by_joint", "time_optimal", "topp_grid"]

JERK_SHARE = 0.3
"""Share of each joint's jerk limit that ``q''' sd^3`` may use in the velocity bound."""
WINDOW_SHARE = 1.0
"""Share of each joint's jerk limit that ``q' sddd`` may use when sizing the window."""
TARGET = 0.995
"""Largest fraction of a limit the final time law uses (the rest absorbs rounding)."""
LINES_CHUNK = 128
"""Grid intervals per block of the pairwise bounds in :func:`_lines`."""


@dataclass(frozen=True, eq=False)
class CubicPath:
    """Natural cubic spline ``q(s)`` through samples; ``s`` the cumulative chord length (rad).

    Attributes:
        S: Knots (M,), ``S[0] = 0``, strictly increasing.
        P: Samples (M,n) (the spline passes through them).
        M2: Second derivatives at the knots (M,n); 0 at both ends (natural spline).
    """

    S: np.ndarray
    P: np.ndarray
    M2: np.ndarray

    @property
    def length(self) -> float:
        return float(self.S[-1])

    @staticmethod
    def through(P: np.ndarray) -> CubicPath:
        """The spline through the rows of ``P`` (M,n); consecutive rows must differ."""
        P = np.asarray(P, dtype=float)
        h = np.linalg.norm(np.diff(P, axis=0), axis=1)
        if np.any(h <= 0):
            raise ValueError("CubicPath.through: repeated consecutive samples")
        S = np.concatenate([[0.0], np.cumsum(h)])
        M = len(P)
        M2 = np.zeros_like(P)
        if M > 2:
            # tridiagonal system for the interior second derivatives (Thomas algorithm)
            slope = np.diff(P, axis=0) / h[:, None]
            rhs = 6.0 * (slope[1:] - slope[:-1])
            lo, di, up = h[:-1], 2.0 * (h[:-1] + h[1:]), h[1:]
            # (in Python floats: the rows are short and the passes sequential; the same
            # operations as on the rows as arrays)
            lo, di, up, rhs = lo.tolist(), di.tolist(), up.tolist(), rhs.tolist()
            c = up[0] / di[0]
            row = [r / di[0] for r in rhs[0]]
            cp, dp = [c], [row]
            for i in range(1, M - 2):
                den = di[i] - lo[i] * c
                c = up[i] / den
                lo_i = lo[i]
                row = [(r - lo_i * d) / den for r, d in zip(rhs[i], row)]
                cp.append(c)
                dp.append(row)
            X = [row]
            for c, d in zip(reversed(cp[:-1]), reversed(dp[:-1])):
                row = [a - c * b for a, b in zip(d, row)]
                X.append(row)
            M2[1:-1] = X[::-1]
        return CubicPath(S=S, P=P, M2=M2)

    def evaluate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``q, q', q'', q'''`` at arc lengths ``s`` (T,) -> (T,n) each (clipped to the path)."""
        s, k = self._intervals(s)
        # (np.take: the same numbers as indexing, gathered faster; each one contiguous)
        return _cubic(*np.take(self._pieces, k, axis=1), (s - np.take(self.S, k))[:, None])

    def evaluate_by_joint(self, s: np.ndarray) -> tuple[np.ndarray, ...]:
        """:meth:`evaluate`'s ``q, q', q'', q'''`` joint by joint, (n,T) each: the same
        numbers, each joint's samples contiguous (the products with the (T,) factors then
        run along them, not across 7-wide rows)."""
        s, k = self._intervals(s)
        return _cubic(*np.take(self._pieces_by_joint, k, axis=2), s - np.take(self.S, k))

    def _intervals(self, s) -> tuple[np.ndarray, np.ndarray]:
        """``s`` clipped to the path, and the knot interval of each."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        k = np.searchsorted(self.S, s, side="right") - 1
        np.clip(k, 0, len(self.S) - 2, out=k)
        return s, k

    @functools.cached_property
    def _pieces_by_joint(self) -> np.ndarray:
        """:attr:`_pieces` as (5,n,M-1)."""
        return np.ascontiguousarray(self._pieces.transpose(0, 2, 1))

    @functools.cached_property
    def _pieces(self) -> np.ndarray:
        """Per knot interval (5,M-1,n): the sample at its start, the slope ``b`` and the
        third derivative ``d3`` of its cubic there, ``q''`` there and half of it: what
        :meth:`evaluate` takes of the interval of each ``s``, computed once (each number as
        it would be for one ``s``)."""
        h = (self.S[1:] - self.S[:-1])[:, None]
        m0, m1 = self.M2[:-1], self.M2[1:]
        b = (self.P[1:] - self.P[:-1]) / h - h * (2.0 * m0 + m1) / 6.0
        return np.stack([self.P[:-1], b, (m1 - m0) / h, m0, 0.5 * m0])

    def chord_deviation(self, per_interval: int = 8) -> np.ndarray:
        """Largest distance per joint (n,) of the spline from the chords between its knots."""
        d = self.interval_deviation(per_interval)
        return d.max(axis=0) if len(d) else np.zeros(self.P.shape[1])

    def interval_deviation(self, per_interval: int = 8) -> np.ndarray:
        """Largest distance per joint of the spline from each chord between two knots
        (M-1,n), sampled ``per_interval`` times per interval (computed once; a copy)."""
        memo = self.__dict__.setdefault("_deviation_memo", {})
        if per_interval not in memo:
            f = (np.arange(1, per_interval) / per_interval)[None, :]
            q = self.interval_samples(per_interval)[:, 1:per_interval]
            lin = self.P[:-1, None, :] + f[..., None] * np.diff(self.P, axis=0)[:, None, :]
            memo[per_interval] = np.abs(q - lin).max(axis=1)
        return memo[per_interval].copy()

    def interval_samples(self, per_interval: int = 8) -> np.ndarray:
        """The spline at ``S_k + (i / per_interval) (S_{k+1} - S_k)``, ``i = 0 ..
        per_interval``, on each knot interval ``k``: (M-1, per_interval + 1, n), computed
        once (read-only)."""
        memo = self.__dict__.setdefault("_sample_memo", {})
        if per_interval not in memo:
            f = (np.arange(per_interval + 1) / per_interval)[None, :]
            h = np.diff(self.S)[:, None]
            q = self.evaluate((self.S[:-1, None] + f * h).ravel())[0]
            q = q.reshape(len(h), per_interval + 1, -1)
            q.flags.writeable = False
            memo[per_interval] = q
        return memo[per_interval]


def _cubic(p0, b, d3, m0, h0, t):
    """``q, q', q'', q'''`` of cubics at ``t`` past their starts: ``p0`` the value there,
    ``b`` the slope, ``d3`` the third derivative, ``m0`` the second and ``h0`` half of it."""
    q = p0 + t * (b + t * (h0 + t * d3 / 6.0))
    d1 = b + t * (m0 + 0.5 * t * d3)
    d2 = m0 + t * d3
    return q, d1, d2, d3


def _lines(e, f, lo, hi):
    """Constraints ``lo <= e u + f x <= hi`` as ``u in [max(alo + beta x), min(ahi + beta x)]``.

    ``e, f`` (N,m) per interval and constraint row; ``lo, hi`` broadcast to (N,m), ``lo < 0 <
    hi`` (rest is feasible). Rows with ``e = 0`` only bound ``x`` (returned as ``xmax`` (N,),
    with the bound that keeps the interval non-empty). Returns ``alo, ahi, beta, xmax``.
    """
    lo, hi = np.broadcast_to(lo, e.shape), np.broadcast_to(hi, e.shape)
    ae = np.abs(e)
    small = ae < 1e-9
    with np.errstate(divide="ignore", invalid="ignore"):
        es = np.where(small, 1.0, e)
        beta = np.where(small, 0.0, -f / es)
        # e > 0: u in [lo/e, hi/e]; e < 0: u in [hi/e, lo/e] (plus beta x)
        ahi = np.where(small, np.inf, np.where(e > 0, hi, lo) / es)
        alo = np.where(small, -np.inf, np.where(e > 0, lo, hi) / es)
        fs = np.where(np.abs(f) > 1e-12, f, 1.0)
        x0 = np.where(small & (f > 1e-12), hi / fs,
                      np.where(small & (f < -1e-12), lo / fs, np.inf)).min(axis=1)
        # alo_j + beta_j x <= ahi_k + beta_k x for every pair of rows (LINES_CHUNK
        # intervals at a time: the (chunk,m,m) arrays stay small)
        xp = np.empty(len(e))
        for i0 in range(0, len(e), LINES_CHUNK):
            sl = slice(i0, i0 + LINES_CHUNK)
            db = beta[sl, :, None] - beta[sl, None, :]
            rhs = ahi[sl, None, :] - alo[sl, :, None]
            q = np.full(db.shape, np.inf)
            np.divide(rhs, db, out=q, where=db > 1e-12)
            xp[sl] = q.min(axis=(1, 2))
    return alo, ahi, beta, np.minimum(x0, xp)


def topp_grid(d1, d2, d3, ds, v, a, j, share: float = JERK_SHARE, xcap=None,
              torque=None) -> np.ndarray:
    """Time-optimal ``x = sd^2`` (N+1,) on a grid, from rest to rest (step 1 of the module doc).

    Args:
        d1, d2, d3: ``q', q'', q'''`` at the grid points (N+1,n).
        ds: Interval lengths (N,).
        v, a, j: Joint limits (n,).
        share: Share of ``j`` for ``|q'''| sd^3``.
        xcap: Optional extra upper bound on ``x`` per grid point (N+1,).
        torque: Optional ``(A, B, C, L, floor)``: ``|A u + B x + C| <= L`` at the grid
            points (A, B, C, L (N+1,m), :mod:`.torque`; floor (m,)); where ``|C|`` alone
            leaves less than ``floor`` of room, the room is ``floor``.
    """
    return _GridProblem(d1, d2, d3, ds, v, a, j, share, torque).solve(xcap)


class _GridProblem:
    """The constraint rows of :func:`topp_grid` on one grid, which do not depend on ``xcap``:
    made once, solved for each cap (the rounds of :func:`time_optimal` lower only the cap)."""

    def __init__(self, d1, d2, d3, ds, v, a, j, share: float = JERK_SHARE, torque=None):
        ad1, ad3 = np.abs(d1), np.abs(d3)
        with np.errstate(divide="ignore", invalid="ignore"):
            xv = np.where(ad1 > 1e-12, (v / np.where(ad1 > 1e-12, ad1, 1.0)) ** 2,
                          np.inf).min(axis=1)
            xj = np.where(ad3 > 1e-12, (share * j / np.where(ad3 > 1e-12, ad3, 1.0))
                          ** (2.0 / 3.0), np.inf).min(axis=1)
        # the acceleration of interval i at both of its ends (x_{i+1} = x_i + 2 ds_i u_i)
        two = 2.0 * ds
        e = np.concatenate([d1[:-1], d1[1:] + two[:, None] * d2[1:]], axis=1)
        f = np.concatenate([d2[:-1], d2[1:]], axis=1)
        lo = -np.concatenate([a, a])
        hi = -lo
        if torque is not None:
            tA, tB, tC, tmax, floor = torque
            # the bound around the static torque: rest stays feasible where gravity alone
            # would exceed it (then the dynamic torque keeps within ``floor``)
            room_hi, room_lo = _torque_room(tC, tmax, floor)
            # rows the velocity and acceleration limits alone keep under the bound
            # everywhere are left out (|u| <= (a + |q''| x) / |q'| for every joint, x <=
            # the velocity's)
            xhi = np.minimum(xv, xj)
            with np.errstate(divide="ignore", invalid="ignore"):
                uhi = np.where(ad1 > 1e-12, (a + np.abs(d2) * xhi[:, None]) / np.where(
                    ad1 > 1e-12, ad1, 1.0), np.inf).min(axis=1)
                reach = np.abs(tA) * uhi[:, None] + np.abs(tB) * xhi[:, None]
            keep = np.any(~(reach < 0.99 * np.minimum(room_hi, room_lo)), axis=0)
            tA, tB = tA[:, keep], tB[:, keep]
            room_hi, room_lo = room_hi[:, keep], room_lo[:, keep]
            t_hi, t_lo = room_hi, -room_lo
            e = np.concatenate([e, tA[:-1], tA[1:] + two[:, None] * tB[1:]], axis=1)
            f = np.concatenate([f, tB[:-1], tB[1:]], axis=1)
            lo = np.concatenate([np.broadcast_to(lo, (len(ds), len(lo))), t_lo[:-1],
                                 t_lo[1:]], axis=1)
            hi = np.concatenate([np.broadcast_to(hi, (len(ds), len(hi))), t_hi[:-1],
                                 t_hi[1:]], axis=1)
        alo, ahi, beta, xa = _lines(e, f, lo, hi)
        self.xmax = np.minimum(np.minimum(xv, xj), np.append(xa, np.inf))
        self.N = len(ds)
        # Python floats: these loops are sequential and the rows few (2 n per interval)
        c = 1.0 + two[:, None] * beta
        with np.errstate(divide="ignore", invalid="ignore"):
            self.pa = np.where(c > 0, -two[:, None] * alo / c, np.inf)  # x <= k_{i+1} / c + pa
            self.ia = np.where(c > 0, 1.0 / c, 0.0)
            self.cb = np.where(c < 0, two[:, None] * ahi / -c, np.inf).min(axis=1)
        self.beta, self.ahi, self.two = beta, ahi, two
        self._rows: dict = {}

    def _pruned(self, prune: bool):
        """The backward and the forward pass's rows (:func:`_lower_rows`), made once each."""
        if prune not in self._rows:
            rows = _lower_rows(self.ia, self.pa, prune)
            lines = _lower_rows(self.beta, self.ahi, prune, swap=True)
            self._rows[prune] = (rows, lines, _finite(rows), _finite(lines))
        return self._rows[prune]

    def solve(self, xcap=None) -> np.ndarray:
        """``x`` (N+1,) under the extra cap ``xcap`` (N+1,) or none."""
        xmax = self.xmax
        if xcap is not None:
            xmax = np.minimum(xmax, xcap)
        xmax = np.maximum(xmax, 0.0)
        N = self.N
        cap = np.minimum(xmax[:-1], self.cb)
        # Each pass takes, per interval, the least of affine functions of a state >= 0: a
        # row that another row's slope and offset both bound from below is never below it
        # (also in floating point: rounding is monotonic), so only the others are
        # evaluated. The state stays finite when the caps are (no NaN from inf * 0);
        # otherwise all rows are.
        prune = bool(np.isfinite(cap).all())
        rows, lines, rows_finite, lines_finite = self._pruned(prune)
        cap = cap.tolist()
        k = [0.0] * (N + 1)
        kn = 0.0
        if prune and rows_finite:
            # the same as below, written out: with every number finite, taking the running
            # least is min() (each keeps the first of equal values), three times faster
            for i in range(N - 1, -1, -1):
                m = cap[i]
                for w, p in rows[i]:
                    t = kn * w + p
                    if t < m:
                        m = t
                kn = m if m > 0.0 else 0.0
                k[i] = kn
        else:
            for i in range(N - 1, -1, -1):
                kn = max(0.0, min(cap[i], min(kn * w + p for w, p in rows[i])))
                k[i] = kn
        x = [0.0] * (N + 1)
        twol = self.two.tolist()
        xi = 0.0
        if prune and lines_finite:
            for i in range(N):
                it = iter(lines[i])
                h, b = next(it)
                u = h + b * xi
                for h, b in it:
                    t = h + b * xi
                    if t < u:
                        u = t
                last = (k[i + 1] - xi) / twol[i]
                if last < u:
                    u = last
                xi = min(max(xi + twol[i] * u, 0.0), k[i + 1])
                x[i + 1] = xi
        else:
            for i in range(N):
                u = min(min(h + b * xi for h, b in lines[i]), (k[i + 1] - xi) / twol[i])
                xi = min(max(xi + twol[i] * u, 0.0), k[i + 1])
                x[i + 1] = xi
        return np.array(x)


def _finite(rows: list) -> bool:
    """Whether every row has a pair and every number of the pairs is finite."""
    if not all(rows):
        return False
    return math.isfinite(sum(itertools.chain.from_iterable(itertools.chain.from_iterable(rows))))


def _lower_rows(W: np.ndarray, P: np.ndarray, prune: bool, swap: bool = False) -> list:
    """Per row ``i`` of ``W, P`` (N,m): the pairs ``(W[i, r], P[i, r])`` (``(P, W)`` with
    ``swap``) as Python floats, for ``min(w * y + p)`` over them at a ``y >= 0``; with
    ``prune`` only those not bounded from below by another pair: ``r`` goes when some
    ``r'`` has ``W <= `` and ``P <= `` (one of them strictly, or the same pair at a lower
    index), or when its ``P`` is +inf and another's is not. The least value is the same
    for every finite ``y >= 0``, bit for bit."""
    if not prune or np.isnan(W).any() or np.isnan(P).any():
        A, B = (P, W) if swap else (W, P)
        return [list(zip(a, b)) for a, b in zip(A.tolist(), B.tolist())]
    N, m = W.shape
    # in the order of (W, P, index), a pair another bounds from below is one whose P is at
    # least the least P before it (comparisons only: the pairs of the definition)
    order = np.lexsort((np.broadcast_to(np.arange(m), W.shape), P, W), axis=-1)
    Ps = np.take_along_axis(P, order, axis=1)
    gone_sorted = np.zeros((N, m), dtype=bool)
    gone_sorted[:, 1:] = np.minimum.accumulate(Ps, axis=1)[:, :-1] <= Ps[:, 1:]
    gone = np.empty_like(gone_sorted)
    np.put_along_axis(gone, order, gone_sorted, axis=1)
    inf = np.isposinf(P)
    gone |= inf & (~inf).any(axis=1, keepdims=True)
    keep = ~gone
    A, B = (P[keep], W[keep]) if swap else (W[keep], P[keep])  # row by row, in order
    pairs = list(zip(A.tolist(), B.tolist()))
    ends = np.cumsum(keep.sum(axis=1)).tolist()
    return [pairs[a:b] for a, b in zip([0] + ends[:-1], ends)]


@dataclass(frozen=True, eq=False)
class Profile:
    """``s(t)`` piecewise quadratic (constant ``sdd`` per grid interval), averaged over ``w``.

    Attributes:
        T: Times of the grid points (N+1,), s.
        s0, v0: ``s`` and ``sd`` at the grid points (N+1,).
        u: ``sdd`` on each interval (N,).
        I0: ``int_0^{T_i} s dt`` (N+1,).
        w: Averaging window (s); 0: none.
    """

    T: np.ndarray
    s0: np.ndarray
    v0: np.ndarray
    u: np.ndarray
    I0: np.ndarray
    w: float

    @property
    def length(self) -> float:
        return float(self.s0[-1])

    @property
    def duration(self) -> float:
        return float(self.T[-1]) + self.w

    @staticmethod
    def from_grid(s_grid: np.ndarray, x: np.ndarray, w: float) -> Profile:
        sd = np.sqrt(np.maximum(x, 0.0))
        ds = np.diff(s_grid)
        dt = 2.0 * ds / np.maximum(sd[:-1] + sd[1:], 1e-300)
        u = (sd[1:] - sd[:-1]) / dt
        T = np.concatenate([[0.0], np.cumsum(dt)])
        inc = s_grid[:-1] * dt + 0.5 * sd[:-1] * dt**2 + u * dt**3 / 6.0
        I0 = np.concatenate([[0.0], np.cumsum(inc)])
        return Profile(T=T, s0=np.asarray(s_grid, float) - s_grid[0], v0=sd, u=u, I0=I0, w=float(w))

    @functools.cached_property
    def _starts(self) -> np.ndarray:
        """``T, s0, v0, I0`` at the start of each interval and its ``u`` (5,N)."""
        N = len(self.u)
        return np.stack([self.T[:N], self.s0[:N], self.v0[:N], self.I0[:N], self.u])

    def _raw(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        """``s, sd, sdd, int s`` of the un-averaged profile at times ``t`` (rest outside)."""
        T, N = self.T, len(self.u)
        tc = np.clip(t, 0.0, T[-1])
        i = np.searchsorted(T, tc, side="right") - 1
        np.clip(i, 0, N - 1, out=i)
        Ti, s0, v0, I0, u = np.take(self._starts, i, axis=1)
        tau = tc - Ti
        s = s0 + tau * (v0 + 0.5 * u * tau)
        sd = v0 + u * tau
        sdd = u.copy()
        integ = I0 + tau * (s0 + tau * (0.5 * v0 + u * tau / 6.0))
        after = t > T[-1]
        before = t < 0.0
        integ = np.where(after, self.I0[-1] + self.length * (t - T[-1]), integ)
        integ = np.where(before, 0.0, integ)
        s = np.where(before, 0.0, s)
        for arr in (sd, sdd):
            arr[before | after] = 0.0
        return s, sd, sdd, integ

    def state(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``s, sd, sdd, sddd`` of the averaged profile at times ``t`` (T,)."""
        t = np.asarray(t, dtype=float)
        s, sd, sdd, integ = self._raw(t)
        if self.w <= 0.0:
            return s, sd, sdd, np.zeros_like(s)
        s1, sd1, sdd1, integ1 = self._raw(t - self.w)
        w = self.w
        return (integ - integ1) / w, (s - s1) / w, (sd - sd1) / w, (sdd - sdd1) / w


@dataclass(frozen=True, eq=False)
class TimeLaw:
    """A time law ``s(t)`` sampled at ``dt`` (from :func:`time_optimal`).

    Attributes:
        t: Sample times (K,), ``k dt``.
        s, sd, sdd, sddd: The path parameter and its derivatives at the samples (K,).
        ratios: Peak fraction of the velocity, acceleration and jerk limits (3,).
        scale: The final time dilation ``lambda`` (<= 1).
        iterations: Rounds of step 3 that lowered the velocity bound.
        torque_ratio: With a torque bound, the peak |tau| / tau_max over the samples and
            joints (the feed-forward torque, interpolated from the grid's coefficients).
        geometry: The path at ``s``, ``path.evaluate(s)`` joint by joint (``q, q', q'',
            q'''`` (n,K) each), kept from the last check of the limits; None when that was
            not at ``s``.
    """

    t: np.ndarray
    s: np.ndarray
    sd: np.ndarray
    sdd: np.ndarray
    sddd: np.ndarray
    ratios: tuple[float, float, float]
    scale: float
    iterations: int
    torque_ratio: float | None = None
    geometry: tuple | None = None


@dataclass(frozen=True, eq=False)
class _Samples:
    """What one check of the limits (:func:`_joint_ratios`) computed at its times.

    Attributes:
        state: ``s, sd, sdd, sddd`` of the profile (T,) each.
        geometry: ``q, q', q'', q'''`` at ``s`` joint by joint, (n,T) each
            (:func:`evaluate_by_joint`).
        torque: ``A, B, C, L`` interpolated at ``s`` (:meth:`_TorqueGrid.at`, (m,T) each),
            or None.
    """

    state: tuple
    geometry: tuple
    torque: tuple | None


def _joint_ratios(path, prof: Profile, t, v, a, j, tq=None):
    """Per time sample: the largest velocity, acceleration and jerk ratios over the joints,
    and (``tq``, a :class:`_TorqueGrid`) the torque's: the factor ``r`` such that slowing the
    motion down by ``lambda`` (``tau = lambda^2 (A sdd + B sd^2) + C``) keeps the bound when
    ``lambda^2 r <= 1``; and the :class:`_Samples` they were computed from."""
    s, sd, sdd, sddd = prof.state(t)
    geometry = evaluate_by_joint(path, s)
    _, d1, d2, d3 = geometry  # (n,T): each joint's row times the (T,) path speeds
    rv = np.abs(d1 * sd) / v[:, None]
    ra = np.abs(d2 * sd**2 + d1 * sdd) / a[:, None]
    rj = np.abs(d3 * sd**3 + 3.0 * d2 * sd * sdd + d1 * sddd) / j[:, None]
    rt = at_s = None
    if tq is not None:
        at_s = tq.at(s)
        D, C, tmax = _TorqueGrid.parts(at_s, sd, sdd)
        hi, lo = _torque_room(C, tmax, tq.floor[:, None])
        rt = np.where(D > 0, D / hi, -D / lo).max(axis=0)
    return (s, rv.max(axis=0), ra.max(axis=0), rj.max(axis=0), rt,
            _Samples((s, sd, sdd, sddd), geometry, at_s))


def evaluate_by_joint(path, s: np.ndarray) -> tuple[np.ndarray, ...]:
    """``path.evaluate(s)`` joint by joint: ``q, q', q'', q'''`` (n,T) each."""
    by_joint = getattr(path, "evaluate_by_joint", None)
    if by_joint is not None:
        return by_joint(s)
    return tuple(np.ascontiguousarray(x.T) for x in path.evaluate(s))


def _torque_room(C, tmax, floor):
    """The room (both > 0) for the dynamic torque above and below the static one ``C``,
    at least ``floor``, as :func:`topp_grid` bounds it."""
    return np.maximum(tmax - C, floor), np.maximum(tmax + C, floor)


class _TorqueGrid:
    """A :class:`.torque.TorqueBound`'s coefficients ``A, B, C, L`` (N+1,m) each on the grid
    ``sg`` (N+1,), and their linear interpolation between its points (row by row, (m,T)).

    Attributes:
        sg: The grid.
        rows: ``(A, B, C, L, floor)``, the ``torque`` argument of :func:`topp_grid`.
        floor: (m,) the room each row keeps for the dynamic torque.
    """

    def __init__(self, torque, path, sg):
        q, d1, d2, _ = path.evaluate(sg)
        A, B, C, L = torque.coefficients(q, d1, d2)
        self.sg = sg
        self.floor = np.asarray(torque.floor, dtype=float)
        self.rows = (A, B, C, L, self.floor)
        # per grid interval (4,m,N), the four stacked row by row: the value at its start,
        # the change over it; and its length (at least 1e-300)
        X = np.stack([A.T, B.T, C.T, L.T])
        self._X0 = np.ascontiguousarray(X[:, :, :-1])
        self._dX = X[:, :, 1:] - X[:, :, :-1]
        self._ds = np.maximum(sg[1:] - sg[:-1], 1e-300)

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``A, B, C, L`` at path points ``s`` (T,), interpolated linearly: (m,T) each."""
        sg = self.sg
        i = np.searchsorted(sg, s, side="right") - 1
        np.clip(i, 0, len(sg) - 2, out=i)
        f = (s - np.take(sg, i)) / np.take(self._ds, i)
        A, B, C, L = np.take(self._X0, i, axis=2) + f * np.take(self._dX, i, axis=2)
        return A, B, C, L

    @staticmethod
    def parts(at_s, sd, sdd) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Dynamic torque, static torque and bound (m,T) each at path points whose
        coefficients are ``at_s`` (:meth:`at`), at path speeds ``sd`` and ``sdd`` (T,)."""
        A, B, C, L = at_s
        return A * sdd + B * sd**2, C, L


def time_optimal(path, v, a, j, dt: float = 0.001, grid_step: float = 0.01,
                 max_rounds: int = 1, torque=None) -> TimeLaw:
    """The time-optimal jerk-limited time law along ``path``, rest to rest, sampled at ``dt``.

    Args:
        path: Anything with ``length`` and ``evaluate(s) -> q, q', q'', q'''`` (e.g. :class:`CubicPath`).
        v, a, j: Joint limits (n,).
        dt: Sample period (s).
        grid_step: Largest grid interval in ``s`` (rad); at least 20 and at most 2000 intervals.
        max_rounds: Rounds of local slow-down before the uniform dilation.
        torque: A :class:`.torque.TorqueBound`: the joint torques of the motion (inverse
            dynamics) stay within its ``tau_max`` too (linear constraints on the grid,
            checked on the samples like the other limits).
    """
    L = path.length
    n_uni = int(min(2000, max(20, math.ceil(L / grid_step))))
    # the path's own knots too: between grid points its q'' is then linear
    knots = getattr(path, "breakpoints", getattr(path, "S", np.zeros(0)))
    knots = np.asarray(knots, dtype=float)
    knots = knots[(knots > 0.0) & (knots < L)]
    sg = np.unique(np.concatenate([np.linspace(0.0, L, n_uni + 1), knots]))
    sg = sg[np.concatenate([[True], np.diff(sg) > 1e-9 * max(L, 1.0)])]
    sg[-1] = L
    N = len(sg) - 1
    _, d1, d2, d3 = path.evaluate(sg)
    ds = np.diff(sg)
    tq = None if torque is None else _TorqueGrid(torque, path, sg)
    rows = None if tq is None else tq.rows
    xcap = None
    share = WINDOW_SHARE
    grid = _GridProblem(d1, d2, d3, ds, v, a, j, JERK_SHARE, rows)
    for rounds in range(max_rounds + 1):
        x = grid.solve(xcap)
        prof0 = Profile.from_grid(sg, x, 0.0)
        spread = float(prof0.u.max() - prof0.u.min()) if len(prof0.u) else 0.0
        w = float(np.max(np.abs(d1).max(axis=0) * spread / (share * j)))
        w = max(w, 2.0 * dt)
        prof = Profile.from_grid(sg, x, w)
        tf = np.linspace(0.0, prof.duration, int(math.ceil(prof.duration / (0.5 * dt))) + 1)
        s, rv, ra, rj, rt, _ = _joint_ratios(path, prof, tf, v, a, j, tq)
        worst = np.maximum.reduce([rv, np.sqrt(ra), np.cbrt(rj)]
                                  + ([] if rt is None else [np.sqrt(np.maximum(rt, 0.0))]))
        over = worst > TARGET
        if not np.any(over) or rounds == max_rounds:
            break
        # lower the velocity bound around each excess, by the excess (x ~ sd^2 ~ 1/lambda^2)
        cap = np.full(N + 1, np.inf)
        idx = np.clip(np.searchsorted(sg, s[over]), 0, N)
        f = (TARGET / worst[over]) ** 2
        for lo in (-2, -1, 0, 1, 2):
            np.minimum.at(cap, np.clip(idx + lo, 0, N), f * x[np.clip(idx + lo, 0, N)])
        xcap = cap if xcap is None else np.minimum(xcap, cap)
    lam = float(min(1.0, TARGET / max(float(worst.max()), 1e-300)))
    for _ in range(6):  # the samples themselves must keep the limits too
        n = max(int(math.ceil(prof.duration / (lam * dt) - 1e-9)), 1)
        lam = prof.duration / (n * dt)
        t = np.arange(n + 1) * dt
        _, sv, sa, sj, st, checked = _joint_ratios(path, prof, t * lam, v, a, j, tq)
        peak = max(float(sv.max()) * lam, float(sa.max()) * lam**2, float(sj.max()) * lam**3,
                   0.0 if st is None else float(np.sqrt(max(float(st.max()), 0.0))) * lam)
        if peak <= TARGET:
            break
        lam *= (TARGET / peak) ** (1.0 / 3.0) * (1.0 - 1e-6)
        checked = None  # the samples below are at other times than the check's
    if checked is not None:  # the check's samples are the law's: taken, not computed again
        (s, sd, sdd, sddd), geometry, at_s = checked.state, checked.geometry, checked.torque
    else:
        s, sd, sdd, sddd = prof.state(t * lam)
        geometry = at_s = None
    s[-1], sd[-1], sdd[-1], sddd[-1] = L, 0.0, 0.0, 0.0
    if geometry is not None:  # its last sample moved to the end of the path
        for g, e in zip(geometry, evaluate_by_joint(path, s[-1:])):
            g[:, -1] = e[:, 0]
    ratios = (max(float(rv.max()), float(sv.max())) * lam,
              max(float(ra.max()), float(sa.max())) * lam**2,
              max(float(rj.max()), float(sj.max())) * lam**3)
    t_ratio = None
    if tq is not None:
        if at_s is None:
            at_s = tq.at(s)
        else:
            for g, e in zip(at_s, tq.at(s[-1:])):
                g[:, -1] = e[:, 0]
        D, C, tmax = _TorqueGrid.parts(at_s, sd * lam, sdd * lam**2)
        t_ratio = float((np.abs(D + C) / np.maximum(tmax, 1e-12)).max())  # the grip's too
    logger.debug("time_optimal: L=%.3f rad, %d grid points, window %.1f ms, %d rounds, "
                 "lambda %.4f, %.3f s, peak %.3f, torque %s", L, N + 1, w * 1e3, rounds, lam,
                 n * dt, max(ratios), t_ratio)
    return TimeLaw(t=t, s=s, sd=sd * lam, sdd=sdd * lam**2, sddd=sddd * lam**3,
                   ratios=ratios, scale=lam, iterations=rounds, torque_ratio=t_ratio,
                   geometry=geometry)
