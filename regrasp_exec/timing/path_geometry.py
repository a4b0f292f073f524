"""Blended polylines in joint space: the geometry of the ruckig time law and of the pieces
that cannot follow a spline (:mod:`.retiming`).

A polyline through joint samples has every interior vertex rounded by a quartic blend

    q(tau) = P_k + b (2 tau - 1) u_{k-1} + b (u_k - u_{k-1}) f(tau),
    f(tau) = 2 tau^3 - tau^4,  tau in [0, 1],

over ``s in [S_k - b, S_k + b]`` (``u`` the unit chord directions; C2, at most
``3/16 b |u_k - u_{k-1}|`` from the polyline). :func:`simplify` (Ramer-Douglas-Peucker)
drops the vertices a tolerance allows first; :func:`polyline_distance` measures how far
points are from a polyline (the tests' and the checks' measure of a deviation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PathGeometry", "blended_polyline", "polyline_distance", "simplify"]


# Blend shape f(tau) = 2 tau^3 - tau^4 and its derivatives.
def _f(t):
    return t * t * t * (2.0 - t)


def _f1(t):
    return t * t * (6.0 - 4.0 * t)


def _f2(t):
    return 12.0 * t * (1.0 - t)


def _f3(t):
    return 12.0 - 24.0 * t


_F_DEV = 3.0 / 16.0  # f(1/2) - 0: deviation of the blend at the vertex, per b |du|


@dataclass(frozen=True, eq=False)
class PathGeometry:
    """A blended polyline ``q(s)``, ``s`` the polyline arc length (rad).

    Attributes:
        P: Vertices (K+1,n).
        S: Arc length at each vertex (K+1,).
        u: Unit chord directions (K,n).
        b: Blend half-length at each vertex (K+1,), 0 at the ends and where straight.
        du: Direction change ``u_k - u_{k-1}`` at each vertex (K+1,n), 0 at the ends.
    """

    P: np.ndarray
    S: np.ndarray
    u: np.ndarray
    b: np.ndarray
    du: np.ndarray

    @property
    def length(self) -> float:
        return float(self.S[-1])

    @staticmethod
    def build(P: np.ndarray, tol: float) -> PathGeometry:
        """Blend the polyline through ``P`` (K+1,n) within ``tol`` (rad) of it."""
        P = np.asarray(P, dtype=float)
        L = np.linalg.norm(np.diff(P, axis=0), axis=1)
        u = np.diff(P, axis=0) / L[:, None]
        S = np.concatenate([[0.0], np.cumsum(L)])
        K = len(L)
        du = np.zeros_like(P)
        b = np.zeros(K + 1)
        if K >= 2:
            du[1:-1] = u[1:] - u[:-1]
            ndu = np.linalg.norm(du[1:-1], axis=1)
            with np.errstate(divide="ignore"):
                b_tol = np.where(ndu > 1e-12, tol / (_F_DEV * ndu), np.inf)
            b[1:-1] = np.minimum(b_tol, 0.5 * np.minimum(L[:-1], L[1:]))
            b[1:-1][ndu <= 1e-12] = 0.0
        return PathGeometry(P=P, S=S, u=u, b=b, du=du)

    @property
    def breakpoints(self) -> np.ndarray:
        """Where ``q''`` is not smooth, and 5 points across each blend (for a time-law grid)."""
        k = np.flatnonzero(self.b > 0)
        f = np.linspace(-1.0, 1.0, 7)
        return np.concatenate([self.S, (self.S[k, None] + self.b[k, None] * f).ravel()])

    def derivative_bounds(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per joint: max |q'|, max |q''|, max |q'''| over the path."""
        d1 = np.abs(self.u).max(axis=0)
        blend = self.b > 0
        if not np.any(blend):
            z = np.zeros_like(d1)
            return d1, z, z
        adu = np.abs(self.du[blend])
        bb = self.b[blend][:, None]
        d2 = (0.75 * adu / bb).max(axis=0)
        d3 = (1.5 * adu / bb**2).max(axis=0)
        return d1, d2, d3

    def evaluate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``q(s), q'(s), q''(s), q'''(s)`` for arc lengths ``s`` (T,) -> (T,n) each."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        K = len(self.u)
        j = np.clip(np.searchsorted(self.S, s, side="right") - 1, 0, K - 1)
        q = self.P[j] + (s - self.S[j])[:, None] * self.u[j]
        d1 = self.u[j].copy()
        d2 = np.zeros_like(q)
        d3 = np.zeros_like(q)
        for k, m in (
            (j, (s - self.S[j]) < self.b[j]),
            (j + 1, (self.S[j + 1] - s) < self.b[j + 1]),
        ):
            if not np.any(m):
                continue
            k = k[m]
            b = self.b[k][:, None]
            du = self.du[k]
            tau = ((s[m] - self.S[k]) / (2.0 * self.b[k]) + 0.5)[:, None]
            uin = self.u[k - 1]
            q[m] = self.P[k] + b * (2.0 * tau - 1.0) * uin + b * du * _f(tau)
            d1[m] = uin + 0.5 * du * _f1(tau)
            d2[m] = du * _f2(tau) / (4.0 * b)
            d3[m] = du * _f3(tau) / (8.0 * b * b)
        return q, d1, d2, d3


def simplify(P: np.ndarray, eps: float) -> tuple[np.ndarray, float]:
    """Ramer-Douglas-Peucker: indices of the vertices of ``P`` (M,n) to keep.

    Every dropped vertex is within ``eps`` of the simplified polyline, and every
    point of the simplified polyline is within ``eps`` of the original one (the
    original runs from one kept vertex to the next inside the eps-tube of the
    segment between them, so it crosses every plane normal to that segment).
    All open ranges are split at once per level (vectorized), which gives the
    same result as the recursive algorithm.

    Returns:
        ``(indices, deviation)``: the kept vertices and the largest distance of
        a dropped vertex from its segment (<= eps; 0 when nothing is dropped).
    """
    P = np.asarray(P, dtype=float)
    M = len(P)
    keep = np.zeros(M, dtype=bool)
    keep[[0, M - 1]] = True
    eps2 = eps * eps
    idx = np.arange(M)
    while True:
        kept = np.flatnonzero(keep)
        free = idx[~keep]
        if len(free) == 0:
            return kept, 0.0
        pos = np.searchsorted(kept, free)
        A, B = P[kept[pos - 1]], P[kept[pos]]
        AB = B - A
        L2 = np.einsum("ij,ij->i", AB, AB)
        rel = P[free] - A
        w = np.clip(np.einsum("ij,ij->i", rel, AB) / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)
        rel -= w[:, None] * AB
        d2 = np.einsum("ij,ij->i", rel, rel)
        # per range (consecutive free points share a left kept vertex): the farthest point
        starts = np.flatnonzero(np.r_[True, pos[1:] != pos[:-1]])
        rmax = np.maximum.reduceat(d2, starts)
        split = rmax > eps2
        if not np.any(split):
            return kept, float(np.sqrt(rmax.max()))
        ends = np.r_[starts[1:], len(free)]
        for lo, hi in zip(starts[split], ends[split]):
            keep[free[lo + int(np.argmax(d2[lo:hi]))]] = True


def blended_polyline(P: np.ndarray, tol: float):
    """The polyline through ``P`` simplified and blended within ``tol``, and that bound (n,)."""
    keep, eps = simplify(P, 0.5 * tol)
    geom = PathGeometry.build(P[keep], 0.995 * (tol - eps))
    return geom, np.full(P.shape[1], tol)


def polyline_distance(points: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Distance of each point (T,n) from the polyline through ``P`` (M,n)."""
    points = np.atleast_2d(points)
    P = np.atleast_2d(P)
    if len(P) == 1:
        return np.linalg.norm(points - P[0], axis=1)
    A, B = P[:-1], P[1:]
    AB = B - A
    L2 = np.maximum(np.einsum("ij,ij->i", AB, AB), 1e-300)
    best = np.full(len(points), np.inf)
    chunk = max(1, 2_000_000 // max(1, len(A) * points.shape[1]))
    for lo in range(0, len(points), chunk):
        X = points[lo : lo + chunk, None, :]
        w = np.clip(np.einsum("tkn,kn->tk", X - A[None], AB) / L2, 0.0, 1.0)
        d = np.linalg.norm(X - (A[None] + w[..., None] * AB[None]), axis=2)
        best[lo : lo + chunk] = d.min(axis=1)
    return best
