"""A batched primal-dual interior-point method for the conic problems of :mod:`.metric_conic`.

The equalities are eliminated exactly once per candidate (:func:`reduce_equalities`),
then the homogeneous self-dual embedding (HSDE) is solved for all candidates in lockstep:
Nesterov-Todd scaling (:mod:`.cone_algebra`), Mehrotra predictor-corrector, batched
Cholesky factors of the small reduced Newton systems, and Farkas certificates for
infeasible and unbounded candidates (:func:`solve_conic`). Deterministic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cone_algebra import (
    Scaling,
    apply_scaling,
    cone_unit,
    identity_scaling,
    jdiv,
    jprod,
    max_step,
    min_eig,
    nt_scaling,
)
from .metric_conic import Cones, Conic

__all__ = ["FAILED", "INACCURATE", "INFEASIBLE", "OPTIMAL", "STATUS", "UNBOUNDED",
           "reduce_equalities", "solve_conic"]

STATUS = ("optimal", "infeasible", "unbounded", "inaccurate", "failed")
"""Per-candidate outcome codes of :class:`BatchSolution` (index = code)."""

OPTIMAL, INFEASIBLE, UNBOUNDED, INACCURATE, FAILED = range(5)
"""The codes of :data:`STATUS`."""

FEAS_TOL = 1e-7
"""Relative primal/dual residual tolerance of a solution."""

GAP_TOL = 1e-7
"""Duality-gap tolerance of a solution, relative to ``1 + |objective|``."""

INFEAS_TOL = 1e-8
"""Tolerance of an infeasibility certificate (relative residual of the Farkas ray)."""

LOOSE_TOL = 1e-5
"""Tolerance for "inaccurate" when the iteration limit is reached (accepted, logged)."""

MAX_ITER = 60
"""Iteration limit of the interior-point method."""

_STEP = 0.99
"""Fraction of the distance to the cone boundary taken per step."""

_STALL = 4
"""A candidate that has made no progress for this many iterations stops (best iterate kept)."""

_PROGRESS = 0.5
"""Progress means the merit falls below this fraction of the best merit so far."""


# ---------------------------------------------------------------------------
# Exact elimination of the equalities, then a batched HSDE interior-point method
# ---------------------------------------------------------------------------


def _cholesky(S: np.ndarray) -> np.ndarray:
    """Batched Cholesky factor L (k, k, N) of symmetric positive semidefinite S (k, k, N).

    A loop over the k columns, vectorized over the batch (numpy's batched LAPACK
    calls cost microseconds per matrix, more than these tiny systems). A pivot
    that rounding made tiny or negative is replaced by a huge one, so that the
    solution has no component along it (Wright's modified Cholesky for
    interior-point normal equations).
    """
    k = S.shape[0]
    L = np.zeros_like(S)
    for j in range(k):
        Lj = L[j, :j]  # (j, N)
        d = S[j, j] - (Lj * Lj).sum(axis=0)
        ljj = np.where(d > 1e-30 * np.abs(S[j, j]) + 1e-300, np.sqrt(np.abs(d)), 1e64)
        L[j, j] = ljj
        if j + 1 < k:
            L[j + 1 :, j] = (S[j + 1 :, j] - (L[j + 1 :, :j] * Lj).sum(axis=1)) / ljj
    return L


def _tri_inverse(L: np.ndarray) -> np.ndarray:
    """Inverse (k, k, N) of the batched lower-triangular L (k, k, N) (forward substitution)."""
    k = L.shape[0]
    X = np.zeros_like(L)
    for i in range(k):
        # Row i of L^-1: (e_i - sum_{j<i} L[i, j] X[j]) / L[i, i].
        row = -(L[i, :i, None] * X[:i]).sum(axis=0)
        row[i] += 1.0
        X[i] = row / L[i, i]
    return X


def _mm(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Batched M v: M (r, k, N), v (k, c, N) -> (r, c, N)."""
    return np.einsum("rkn,kcn->rcn", M, v)


def _mtm(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Batched M^T v: M (r, k, N), v (r, c, N) -> (k, c, N)."""
    return np.einsum("rkn,rcn->kcn", M, v)


@dataclass(frozen=True, eq=False)
class _Reduced:
    """The batch without equalities (internal, batch last): ``x = x_b tau + Z xi``.

    ``A x = b tau`` holds for every ``xi`` (``x_b = A^+ b``, ``Z`` (n, k, N) an
    orthonormal basis of the null space of each ``A``), so the problem becomes
    ``min c~.xi  s.t.  G~ xi + s = h~ tau, s in K`` with ``c~ = Z^T c`` (k, N),
    ``G~ = G Z = [F Z; -Z]``, ``h~ = h - G x_b = [g - F x_b; x_b]`` (m, N) and
    the objective ``c.x = c~.xi + c.x_b`` (``c0``, (N,)).
    """

    Z: np.ndarray
    FZ: np.ndarray
    cz: np.ndarray
    hh: np.ndarray
    c0: np.ndarray
    cones: Cones

    def take(self, keep: np.ndarray) -> _Reduced:
        return _Reduced(
            self.Z[..., keep],
            self.FZ[..., keep],
            self.cz[:, keep],
            self.hh[:, keep],
            self.c0[keep],
            self.cones,
        )


def _reduced(P: Conic, idx: np.ndarray, xb: np.ndarray, Z: np.ndarray) -> _Reduced:
    """The reduced batch of candidates ``idx`` from ``x_b`` (M, n) and ``Z`` (n, k, M)."""
    return _Reduced(
        Z=Z,
        FZ=np.einsum("qi,ikn->qkn", P.F, Z),
        cz=np.einsum("ikn,ni->kn", Z, P.c[idx]),
        hh=np.concatenate([P.g[:, None] - P.F @ xb.T, xb.T], axis=0),
        c0=np.einsum("ni,ni->n", P.c[idx], xb),
        cones=P.cones,
    )


_QR_TOL = 1e-8
"""A candidate whose ``A^T = Q R`` has ``min |R_ii| <= _QR_TOL max(1, max |R_ii|)`` is
reduced by the SVD instead (rank-revealing)."""


def reduce_equalities(P: Conic, tol: float = 1e-10) -> tuple[list[tuple[np.ndarray, _Reduced]], np.ndarray]:
    """Eliminate ``A x = b`` once per batch.

    A batched QR of ``A^T`` serves every candidate whose ``A`` has clearly full
    row rank (``x_b = Q_1 R_1^-T b``, ``Z = Q_2``); the others (rank deficient or
    nearly so) go through an SVD, grouped by numerical rank, and those whose
    equalities are inconsistent are infeasible outright.

    Returns:
        (list of (candidate indices, reduced batch), indices of inconsistent candidates).
    """
    A, b = P.A, P.b
    N, p, n = A.shape
    groups = []
    inconsistent = [np.zeros(0, dtype=int)]
    rest = np.arange(N)
    if 0 < p < n:
        Q, Rm = np.linalg.qr(A.transpose(0, 2, 1), mode="complete")  # (N, n, n), (N, n, p)
        diag = np.abs(np.diagonal(Rm[:, :p, :p], axis1=1, axis2=2))
        full = diag.min(axis=1) > _QR_TOL * np.maximum(1.0, diag.max(axis=1))
        idx = np.flatnonzero(full)
        if idx.size:
            R1 = Rm[idx, :p, :p]
            y = np.linalg.solve(R1.transpose(0, 2, 1), b[idx][:, :, None])[:, :, 0]
            xb = np.einsum("nip,np->ni", Q[idx, :, :p], y)
            Z = np.ascontiguousarray(Q[idx, :, p:].transpose(1, 2, 0))  # (n, k, M)
            groups.append((idx, _reduced(P, idx, xb, Z)))
        rest = np.flatnonzero(~full)
    if rest.size == 0:
        return groups, np.concatenate(inconsistent)
    U, sv, Vh = np.linalg.svd(A[rest], full_matrices=True)
    rank = np.sum(sv > tol * np.maximum(1.0, sv[:, :1]), axis=1)
    for r in np.unique(rank):
        sel = np.flatnonzero(rank == r)
        idx = rest[sel]
        Ur, bi = U[sel, :, :r], b[idx]
        ub = np.einsum("npr,np->nr", Ur, bi)
        resid = np.linalg.norm(bi - np.einsum("npr,nr->np", Ur, ub), axis=1)
        bad = resid > 1e-9 * np.maximum(1.0, np.linalg.norm(bi, axis=1))
        inconsistent.append(idx[bad])
        sel, idx, ub = sel[~bad], idx[~bad], ub[~bad]
        if idx.size == 0:
            continue
        xb = np.einsum("nri,nr->ni", Vh[sel, :r], ub / sv[sel, :r])  # (M, n)
        Z = np.ascontiguousarray(Vh[sel, r:].transpose(2, 1, 0))  # (n, k, M)
        groups.append((idx, _reduced(P, idx, xb, Z)))
    return groups, np.concatenate(inconsistent)


class _Newton:
    """The Newton system of one iteration of the reduced problem (internal).

    Solves ``[[0, G~^T], [G~, -W^2]] (dxi, dz) = (r1, r3)`` through the normal
    equations ``G~^T W^-2 G~ dxi = r1 + G~^T W^-2 r3``, whose matrix
    ``B^T B + (F Z)^T D (F Z)`` (``B = W_V^-1 Z``, ``D = W_F^-2`` diagonal) is
    formed from scaled factors and factored by :func:`_cholesky`. ``dz_V`` is then
    corrected along ``Z`` so that ``G~^T dz = r1`` holds to rounding: every step
    keeps dual feasibility exactly.
    """

    def __init__(self, R: _Reduced, sc: Scaling, q: int):
        self.R, self.sc, self.q = R, sc, q
        self.B = B = apply_scaling(sc, R.Z, R.cones, inverse=True, start=q)  # (n, k, N)
        Bt = B.transpose(2, 0, 1)  # (N, n, k) view: one batched matmul beats einsum here
        H = np.ascontiguousarray(np.matmul(Bt.transpose(0, 2, 1), Bt).transpose(1, 2, 0))
        if q:
            self.D = 1.0 / sc.d[:q] ** 2  # (q, N)
            H += np.einsum("qan,qbn->abn", R.FZ, self.D[:, None] * R.FZ)
        self.Li = _tri_inverse(_cholesky(H))  # H^-1 = Li^T Li

    def _hsolve(self, r: np.ndarray) -> np.ndarray:
        return _mtm(self.Li, _mm(self.Li, r))

    def solve(self, r1: np.ndarray, r3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(dxi (k, c, N), dz (m, c, N)) for right-hand sides r1 (k, c, N), r3 (m, c, N)."""
        R, sc, q = self.R, self.sc, self.q
        cones = R.cones
        r3F, r3V = r3[:q], r3[q:]
        u = apply_scaling(sc, r3V, cones, inverse=True, start=q)  # W_V^-1 r3_V
        rhs = r1 - _mtm(self.B, u)
        if q:
            rhs += _mtm(R.FZ, self.D[:, None] * r3F)
        dxi = self._hsolve(rhs)
        dz = np.empty_like(r3)
        dzV = -apply_scaling(sc, _mm(self.B, dxi) + u, cones, inverse=True, start=q)  # W_V^-2 (-dx - r3_V)
        e = r1 + _mtm(R.Z, dzV)
        if q:
            dzF = self.D[:, None] * (_mm(R.FZ, dxi) - r3F)
            dz[:q] = dzF
            e -= _mtm(R.FZ, dzF)
        dz[q:] = dzV - _mm(R.Z, e)
        return dxi, dz


@dataclass(frozen=True, eq=False)
class _Direction:
    """A search direction (internal): primal dxi, dual dz, slack ds, tau, kappa; the
    scaled steps dst = W^-1 ds, dzt = W dz and the largest feasible step amax."""

    dxi: np.ndarray
    dz: np.ndarray
    ds: np.ndarray
    dtau: np.ndarray
    dkap: np.ndarray
    dst: np.ndarray
    dzt: np.ndarray
    amax: np.ndarray


class _Step:
    """One interior-point iteration at the iterate (s, z, tau, kappa) (internal)."""

    def __init__(self, R, q, s, z, tau, kap, rx, rz, rt):
        self.R, self.q = R, q
        self.tau, self.kap, self.rx, self.rz, self.rt = tau, kap, rx, rz, rt
        self.sc = nt_scaling(s, z, R.cones)
        self.newton = _Newton(R, self.sc, q)
        self.tau_dir: tuple[np.ndarray, np.ndarray] | None = None

    def direction(self, sig: np.ndarray, ds_rhs: np.ndarray, dk_rhs: np.ndarray) -> _Direction:
        """Search direction for centering sig and the complementarity right-hand sides
        ds_rhs (lambda space) and dk_rhs; the first call also solves the tau column
        (the same for the predictor and the corrector)."""
        R, sc, cones = self.R, self.sc, self.R.cones
        tau, kap, lam = self.tau, self.kap, self.sc.lam
        one = 1.0 - sig
        rz = self.rz
        r3 = -one * rz - apply_scaling(sc, jdiv(lam, ds_rhs, cones)[:, None], cones)[:, 0]
        if self.tau_dir is None:
            X, Zd = self.newton.solve(
                np.stack([-R.cz, -one * self.rx], axis=1), np.stack([R.hh, r3], axis=1)
            )
            self.tau_dir = (X[:, 0], Zd[:, 0])
            x2, z2 = X[:, 1], Zd[:, 1]
        else:
            X, Zd = self.newton.solve((-one * self.rx)[:, None], r3[:, None])
            x2, z2 = X[:, 0], Zd[:, 0]
        x1, z1 = self.tau_dir
        num = one * self.rt + dk_rhs / tau + (R.cz * x2).sum(axis=0) + (R.hh * z2).sum(axis=0)
        den = kap / tau - (R.cz * x1).sum(axis=0) - (R.hh * z1).sum(axis=0)
        dtau = num / den
        dxi = x2 + dtau * x1
        dz = z2 + dtau * z1
        # ds from the linearized primal row (keeps G~ xi + s - h~ tau on its path exactly).
        ds = -_gx(R, dxi[:, None])[:, 0] + R.hh * dtau - one * rz
        dkap = (dk_rhs - kap * dtau) / tau
        dst = apply_scaling(sc, ds[:, None], cones, inverse=True)[:, 0]
        dzt = apply_scaling(sc, dz[:, None], cones)[:, 0]
        a_tau = np.where(dtau < 0, -tau / np.where(dtau < 0, dtau, -1.0), np.inf)
        a_kap = np.where(dkap < 0, -kap / np.where(dkap < 0, dkap, -1.0), np.inf)
        M = tau.size
        steps = max_step(np.concatenate([lam, lam], 1), np.concatenate([dst, dzt], 1), cones)
        amax = np.minimum(np.minimum(steps[:M], steps[M:]), np.minimum(a_tau, a_kap))
        return _Direction(dxi, dz, ds, dtau, dkap, dst, dzt, amax)


def _gx(R: _Reduced, xi: np.ndarray) -> np.ndarray:
    """G~ xi = [F Z xi; -Z xi] for xi (k, c, N) -> (m, c, N)."""
    return np.concatenate([_mm(R.FZ, xi), -_mm(R.Z, xi)], axis=0)


def _gtz(R: _Reduced, z: np.ndarray, q: int) -> np.ndarray:
    """G~^T z = (F Z)^T z_F - Z^T z_V for z (m, c, N) -> (k, c, N)."""
    return _mtm(R.FZ, z[:q]) - _mtm(R.Z, z[q:])


def _hsde(R: _Reduced, q: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Solve a reduced batch with the HSDE interior-point method, all in lockstep.

    The embedding: ``G~^T z + c~ tau = 0``, ``s + G~ xi = h~ tau``,
    ``kappa + c~.xi + h~.z = 0``, ``(s, z) in K x K*``, ``tau, kappa >= 0``; NT
    scaling, Mehrotra predictor-corrector. A candidate leaves the batch when it is
    optimal, has a Farkas certificate of infeasibility (or unboundedness), or
    stalls (its merit ``max(pres, dres, relgap)`` has not halved for ``_STALL``
    iterations, the usual end game of ill-conditioned scalings): then its best
    iterate is kept, as ``inaccurate`` when that meets :data:`LOOSE_TOL`, else
    ``failed``.

    Returns:
        (objective c.x (nan unless optimal/inaccurate), status codes, iterations,
        merit of the returned iterate), each (N,).
    """
    cones = R.cones
    n, k, N = R.Z.shape
    m = q + n
    e = cone_unit(cones)
    nu = cones.degree
    obj = np.full(N, np.nan)
    status = np.full(N, FAILED)
    iters = np.zeros(N, dtype=int)
    merits = np.full(N, np.nan)

    # Initial point (CVXOPT's): least-squares primal and dual points shifted into the cone.
    X, Zd = _Newton(R, identity_scaling(N, cones), q).solve(
        np.stack([np.zeros((k, N)), -R.cz], axis=1), np.stack([R.hh, np.zeros((m, N))], axis=1)
    )
    xi, z, s = X[:, 0], Zd[:, 1], -Zd[:, 0]
    for u in (s, z):
        alpha = -min_eig(u, cones)
        shift = alpha >= -1e-8 * np.maximum(np.sqrt((u**2).sum(axis=0)), 1.0)
        u += e * np.where(shift, 1.0 + alpha, 0.0)
    tau = np.ones(N)
    kap = np.ones(N)
    act = np.arange(N)
    best = np.full(N, np.inf)  # best merit so far
    best_obj = np.full(N, np.nan)
    since = np.zeros(N, dtype=int)  # iterations without progress
    progress = np.full((3, N), np.inf)  # best merit and certificate ratios so far
    nh = np.maximum(1.0, np.sqrt((R.hh**2).sum(axis=0)))
    nc = np.maximum(1.0, np.sqrt((R.cz**2).sum(axis=0)))

    def norm(u: np.ndarray) -> np.ndarray:
        return np.sqrt((u * u).sum(axis=0))

    for it in range(MAX_ITER + 1):
        # Residuals of the embedding and the stopping tests.
        gtz_z = _gtz(R, z[:, None], q)[:, 0]
        rx = gtz_z + R.cz * tau
        gxi = _gx(R, xi[:, None])[:, 0]
        rz = s + gxi - R.hh * tau
        cx, hz = (R.cz * xi).sum(axis=0), (R.hh * z).sum(axis=0)
        rt = kap + cx + hz
        pres = norm(rz) / nh / tau
        dres = norm(rx) / nc / tau
        pcost, dcost = cx / tau + R.c0, -hz / tau + R.c0
        gap = np.maximum((s * z).sum(axis=0) / tau**2, np.abs(pcost - dcost))
        relgap = gap / (1.0 + np.minimum(np.abs(pcost), np.abs(dcost)))
        merit = np.maximum(np.maximum(pres, dres), relgap)
        finite = np.isfinite(merit) & np.isfinite(kap)
        better = finite & (merit < best)
        best = np.where(better, merit, best)
        best_obj = np.where(better, pcost, best_obj)
        optimal = (pres < FEAS_TOL) & (dres < FEAS_TOL) & (relgap < GAP_TOL)
        # Farkas rays: G~^T z = 0 with h~.z < 0 (primal infeasible), G~ xi + s = 0
        # with c~.xi < 0 (dual infeasible); scale-invariant ratios.
        p_ray = np.where(hz < 0, norm(gtz_z) / nc * nh / np.where(hz < 0, -hz, 1.0), np.inf)
        d_ray = np.where(cx < 0, norm(s + gxi) / nh * nc / np.where(cx < 0, -cx, 1.0), np.inf)
        p_inf = (p_ray < INFEAS_TOL) & ~optimal
        d_inf = (d_ray < INFEAS_TOL) & ~(optimal | p_inf)
        # Progress towards a solution or towards either certificate.
        measure = np.stack([merit, p_ray, d_ray])
        moved = finite & np.any(measure < _PROGRESS * progress, axis=0)
        since = np.where(moved, 0, since + 1)
        progress = np.where(finite, np.minimum(progress, measure), progress)
        done = optimal | p_inf | d_inf | (since >= _STALL) | ~finite | (it == MAX_ITER)
        if np.any(done):
            code = np.where(best < LOOSE_TOL, INACCURATE, FAILED)
            code = np.where(d_inf, UNBOUNDED, code)
            code = np.where(p_inf, INFEASIBLE, code)
            code = np.where(optimal, OPTIMAL, code)
            idx = act[done]
            status[idx] = code[done]
            iters[idx] = it
            obj[idx] = np.where(optimal, pcost, best_obj)[done]
            merits[idx] = np.where(optimal, merit, best)[done]
            keep = ~done
            act = act[keep]
            if act.size == 0:
                break
            R = R.take(keep)
            nh, nc = nh[keep], nc[keep]
            xi, z, s, tau, kap = xi[:, keep], z[:, keep], s[:, keep], tau[keep], kap[keep]
            rx, rz, rt = rx[:, keep], rz[:, keep], rt[keep]
            best, best_obj = best[keep], best_obj[keep]
            since, progress = since[keep], progress[:, keep]

        # Newton system with Nesterov-Todd scaling; Mehrotra predictor-corrector.
        step = _Step(R, q, s, z, tau, kap, rx, rz, rt)
        lam = step.sc.lam
        mu = ((s * z).sum(axis=0) + tau * kap) / (nu + 1)
        lam2 = jprod(lam, lam, cones)
        dk_a = -kap * tau
        aff = step.direction(np.zeros(act.size), -lam2, dk_a)
        sig = np.clip(1.0 - np.minimum(1.0, aff.amax), 0.0, 1.0) ** 3
        ds_rhs = -lam2 - jprod(aff.dst, aff.dzt, cones) + e * (sig * mu)
        dk_rhs = dk_a - aff.dkap * aff.dtau + sig * mu
        d = step.direction(sig, ds_rhs, dk_rhs)
        alpha = np.minimum(1.0, _STEP * d.amax)
        xi = xi + alpha * d.dxi
        z = z + alpha * d.dz
        s = s + alpha * d.ds
        tau = tau + alpha * d.dtau
        kap = kap + alpha * d.dkap
    return obj, status, iters, merits


def solve_conic(P: Conic) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Solve a batch: eliminate the equalities, then the HSDE method per rank group.

    Returns:
        (objective c.x, status codes, iterations, merit), each (N,).
    """
    N = P.c.shape[0]
    q = P.F.shape[0]
    obj = np.full(N, np.nan)
    status = np.full(N, FAILED)
    iters = np.zeros(N, dtype=int)
    merits = np.full(N, np.nan)
    groups, inconsistent = reduce_equalities(P)
    status[inconsistent] = INFEASIBLE
    for idx, R in groups:
        if R.Z.shape[1] == 0:
            # The equalities fix x = x_b: feasible iff it lies in the cones.
            ok = min_eig(R.hh, R.cones) >= -1e-9 * np.maximum(1.0, np.abs(R.hh).max(axis=0))
            status[idx] = np.where(ok, OPTIMAL, INFEASIBLE)
            obj[idx] = np.where(ok, R.c0, np.nan)
            merits[idx] = 0.0
            continue
        obj[idx], status[idx], iters[idx], merits[idx] = _hsde(R, q)
    return obj, status, iters, merits
