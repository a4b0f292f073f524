"""Fast grasp metric: all candidates of a segment in one batched conic interior-point solve.

The metric of DESIGN.md section 4 is a small second-order cone program (SOCP) per
candidate contact pair. The candidates of one segment share everything except
the two contact points and normals, so every candidate's SOCP has the same cone
structure; this module solves all of them in lockstep (numpy arrays with the
candidates on the last axis, no per-candidate Python loop) with a primal-dual
interior-point method on the homogeneous self-dual embedding (HSDE): Nesterov-Todd
scaling, Mehrotra predictor-corrector, and Farkas certificates for infeasible
(``eta = -inf``) and unbounded (``+inf``) candidates instead of a phase I.

Exact reductions before the solve (they do not change the answer):

* the task scalar ``t`` is eliminated: with ``Q`` an orthonormal basis of the
  complement of the unit task direction ``v``, ``sum w + w_g = t v`` is
  ``Q (B x + w_g) = 0`` (5 equalities) and ``t = v . (B x + w_g)``;
* every cone is written on its own variables: finger ``(mu fz, fx, fy, mz/e_r)``
  in a 4-dimensional Lorentz cone, static table contact ``(mu_env gz, gx, gy)``
  in a 3-dimensional one (padded to 4 with a coordinate fixed at 0, so that all
  cones form one group), sliding ``fn >= 0``; what is left are the linear rows
  ``fz <= f_max`` and, only when ``sigma < mu e_r`` (otherwise it is implied by
  the cone), ``|mz| <= sigma fz``;
* the equalities are eliminated once per candidate (a batched QR of ``A^T``,
  an SVD where ``A`` is rank deficient or nearly so): ``x = x_b + Z xi``
  with ``Z`` a basis of the null space, so each Newton step is a k x k
  positive-definite system (k = 3 for a pickup or a pour, 4 for a slide, 9 for a
  pivot), factored by a batched Cholesky;
* segments of the same structure (e.g. the pivots of a plan) are solved as one
  batch (:func:`solve_batches`): an iteration has about a millisecond of fixed
  cost whatever the batch size;
* degenerate parameters shrink the cones (``mu = 0``: frictionless fingers,
  ``sigma = 0``: no torsion, ``f_max = 0``: no fingers, ``mu_env = 0``:
  frictionless table).

Every step keeps the primal and dual residuals on their path exactly (the slack
step is taken from the linearized primal row, the dual step corrected along
``Z``), so the rounding of the ill-conditioned end game only affects
complementarity; candidates that stall there keep their best iterate.

Units: SI (m, N, N m, kg). Deterministic (no randomness at all).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .exceptions import MetricError

log = logging.getLogger(__name__)

__all__ = [
    "BatchSolution",
    "raise_on_failure",
    "solve_batch",
    "solve_batches",
    "solve_eta_batch",
    "solve_eta_batches",
]

GRAVITY = np.array([0.0, 0.0, -9.81])
"""Gravitational acceleration in the world frame (m/s^2), as in grasp_metric."""

STATUS = ("optimal", "infeasible", "unbounded", "inaccurate", "failed")
"""Per-candidate outcome codes of :class:`BatchSolution` (index = code)."""

_OPTIMAL, _INFEASIBLE, _UNBOUNDED, _INACCURATE, _FAILED = range(5)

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


@dataclass(frozen=True, eq=False)
class BatchSolution:
    """Result of one batched solve (one segment).

    Attributes:
        eta: (N,) eta (N for a translation, N m for a rotation); ``-inf`` where
            infeasible, ``+inf`` where unbounded, ``nan`` where the solver failed.
        status: (N,) int codes into :data:`STATUS`.
        iterations: (N,) interior-point iterations used per candidate.
        merit: (N,) ``max(primal residual, dual residual, relative gap)`` of the
            returned iterate (nan for certificates of infeasibility).
        time_s: Wall time of the whole batch (s), or its share of a batch of
            several segments (:func:`solve_batches`).
    """

    eta: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    merit: np.ndarray
    time_s: float

    @property
    def status_names(self) -> list[str]:
        """Status of each candidate as a string."""
        return [STATUS[int(k)] for k in self.status]


# ---------------------------------------------------------------------------
# Problem data
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Cones:
    """Cone structure of the slack ``s = h - G x``: ``n_lin`` nonnegative entries,
    then Lorentz cones; ``groups`` lists ``(offset, count, dim)`` of consecutive
    cones of equal dimension."""

    n_lin: int
    groups: tuple[tuple[int, int, int], ...]

    @property
    def m(self) -> int:
        if not self.groups:
            return self.n_lin
        off, cnt, dim = self.groups[-1]
        return off + cnt * dim

    @property
    def degree(self) -> int:
        return self.n_lin + sum(cnt for _, cnt, _ in self.groups)


@dataclass(frozen=True, eq=False)
class _Conic:
    """Batch of SOCPs ``min c.x  s.t.  A x = b,  F x <= g,  x in K_x`` (internal).

    Every variable lies in a cone of its own (``K_x``: ``n_lin_var`` nonnegative
    variables first, then Lorentz blocks); ``F x <= g`` are ``q`` further linear
    rows. In the standard form ``G x + s = h, s in K`` this is ``G = [F; -I]``,
    ``h = [g; 0]``, ``s = [g - F x; x]`` (so ``cones`` has ``q + n_lin_var``
    nonnegative entries first). ``c`` (N, n), ``A`` (N, p, n), ``b`` (N, p) and
    ``offset`` (N,) vary per candidate (``b`` and ``offset`` per segment, so that
    the candidates of several segments of the same structure form one batch);
    ``F``, ``g`` and the cones are shared. ``eta = -c.x + offset``.
    """

    c: np.ndarray
    A: np.ndarray
    b: np.ndarray
    F: np.ndarray
    g: np.ndarray
    cones: _Cones
    offset: np.ndarray

    def structure(self) -> tuple:
        """What candidates must share to be solved in one batch."""
        cones = (self.cones.n_lin, self.cones.groups)
        return (self.c.shape[1], self.A.shape[1], cones, self.F.tobytes(), self.g.tobytes())

    @property
    def G(self) -> np.ndarray:
        return np.concatenate([self.F, -np.eye(self.c.shape[1])])

    @property
    def h(self) -> np.ndarray:
        return np.concatenate([self.g, np.zeros(self.c.shape[1])])


def _tangents(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents (t1, t2) orthogonal to the unit normals n (..., 3)."""
    a = np.zeros_like(n)
    idx = np.argmin(np.abs(n), axis=-1)
    np.put_along_axis(a, idx[..., None], 1.0, axis=-1)
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1, axis=-1, keepdims=True)
    return t1, np.cross(n, t1)


def _complement_basis(v: np.ndarray) -> np.ndarray:
    """(5, 6) orthonormal rows spanning the complement of the unit 6-vector v."""
    # Householder reflection mapping v to e_k: its other rows span v's complement.
    k = int(np.argmax(np.abs(v)))
    e = np.zeros(6)
    e[k] = 1.0
    w = v - np.sign(v[k]) * e
    H = np.eye(6) - 2.0 * np.outer(w, w) / float(w @ w) if w @ w > 0 else np.eye(6)
    return np.delete(H, k, axis=0)


def _param(params: Any, name: str) -> float:
    try:
        value = float(getattr(params, name))
    except (AttributeError, TypeError, ValueError):
        raise MetricError(
            f"metric parameter {name!r} missing or not a number in {params!r}"
        ) from None
    if not np.isfinite(value) or value < 0:
        raise MetricError(f"metric parameter {name} must be finite and >= 0 (got {value!r})")
    return value


def _build(
    contacts: np.ndarray,
    normals: np.ndarray,
    screw_axis: np.ndarray,
    screw_point: np.ndarray,
    translation: bool,
    com: np.ndarray,
    env_points: np.ndarray,
    env_sliding: np.ndarray,
    params: Any,
) -> _Conic:
    """The batch of reduced SOCPs of one segment (see the module docstring)."""
    mass, mu, e_r, sigma, f_max, mu_env = (
        _param(params, k) for k in ("mass", "mu", "e_r", "sigma", "f_max", "mu_env")
    )
    if e_r <= 0:
        raise MetricError(f"metric parameter e_r must be > 0 (got {e_r!r})")
    contacts = np.asarray(contacts, dtype=float).reshape(-1, 2, 3)
    normals = np.asarray(normals, dtype=float).reshape(-1, 2, 3)
    if contacts.shape != normals.shape:
        raise MetricError(f"contacts {contacts.shape} and normals {normals.shape} differ in shape")
    nrm = np.linalg.norm(normals, axis=-1, keepdims=True)
    if not (np.all(np.isfinite(contacts)) and np.all(np.isfinite(normals)) and np.all(nrm > 1e-12)):
        raise MetricError("contacts and normals must be finite, normals nonzero")
    normals = normals / nrm
    u = np.asarray(screw_axis, dtype=float).reshape(3)
    if not (np.all(np.isfinite(u)) and np.linalg.norm(u) > 1e-12):
        raise MetricError(f"screw axis must be a finite nonzero vector (got {u})")
    u = u / np.linalg.norm(u)
    com = np.asarray(com, dtype=float).reshape(3)
    env = np.asarray(env_points, dtype=float).reshape(-1, 3)
    slide = np.asarray(env_sliding, dtype=float).reshape(3)
    ref = com if translation else np.asarray(screw_point, dtype=float).reshape(3)
    v = np.concatenate([u, np.zeros(3)]) if translation else np.concatenate([np.zeros(3), u])
    f_g = mass * GRAVITY
    w_g = np.concatenate([f_g, np.cross(com - ref, f_g)])
    sliding = bool(np.linalg.norm(slide) > 1e-9)
    if sliding and env.shape[0] != 1:
        raise MetricError(
            f"a sliding segment needs exactly one environment contact (got {env.shape[0]})"
        )

    n_cand = contacts.shape[0]
    # Variable blocks: (cone dimension or 0 for one nonnegative variable, (N, 6, width)
    # wrench per unit of each variable, finger index or -1).
    var_blocks: list[tuple[int, np.ndarray, int]] = []

    def wrench(force: np.ndarray, rel: np.ndarray) -> np.ndarray:
        return np.concatenate([force, np.cross(rel, force)], axis=-1)

    ez = np.array([0.0, 0.0, 1.0])
    if f_max > 0:
        t1, t2 = _tangents(normals)
        rel = contacts - ref
        for k in range(2):
            n_k, r_k = normals[:, k], rel[:, k]
            if mu > 0:  # (mu fz, fx, fy[, mz / e_r]) in a Lorentz cone
                cols = [wrench(n_k / mu, r_k), wrench(t1[:, k], r_k), wrench(t2[:, k], r_k)]
                if sigma > 0:
                    cols.append(np.concatenate([np.zeros_like(n_k), e_r * n_k], axis=-1))
                var_blocks.append((len(cols), np.stack(cols, axis=-1), k))
            else:  # frictionless: fz >= 0 only
                var_blocks.append((0, wrench(n_k, r_k)[:, :, None], k))
    if sliding:
        d = ez - mu_env * slide / np.linalg.norm(slide)
        var_blocks.append(
            (0, np.broadcast_to(wrench(d, env[0] - ref)[:, None], (n_cand, 6, 1)), -1)
        )
    else:
        for p in env:
            r_p = p - ref
            if mu_env > 0:  # (mu_env gz, gx, gy) in a Lorentz cone
                cols = [
                    wrench(ez / mu_env, r_p),
                    wrench(np.eye(3)[0], r_p),
                    wrench(np.eye(3)[1], r_p),
                ]
                var_blocks.append((3, np.broadcast_to(np.stack(cols, -1), (n_cand, 6, 3)), -1))
            else:
                var_blocks.append(
                    (0, np.broadcast_to(wrench(ez, r_p)[:, None], (n_cand, 6, 1)), -1)
                )

    # Every Lorentz block is padded to the largest dimension (one group of equal cones
    # halves the work of the cone algebra): a padding coordinate has no wrench and is
    # fixed at 0 by an equality, so the feasible set is unchanged.
    dmax = max((dim for dim, _, _ in var_blocks), default=0)
    padded: list[tuple[int, np.ndarray, int]] = []
    n_pad: list[int] = []
    for dim, cols, finger in var_blocks:
        pad = dmax - dim if dim > 0 else 0
        if pad:
            cols = np.concatenate([cols, np.zeros(cols.shape[:2] + (pad,))], axis=-1)
        padded.append((dim + pad, cols, finger))
        n_pad.append(pad)
    var_blocks = padded
    # Variable order: nonnegative variables first, then the Lorentz blocks.
    order = sorted(range(len(var_blocks)), key=lambda i: (var_blocks[i][0] > 0, i))
    var_blocks = [var_blocks[i] for i in order]
    n_pad = [n_pad[i] for i in order]
    start: list[int] = []
    n_var = 0
    for dim, _, _ in var_blocks:
        start.append(n_var)
        n_var += max(dim, 1)
    pad_vars = [
        i0 + dim - j - 1
        for (dim, _, _), i0, pad in zip(var_blocks, start, n_pad)
        for j in range(pad)
    ]
    n_lin_var = sum(1 for dim, _, _ in var_blocks if dim == 0)
    B = (
        np.concatenate([cols for _, cols, _ in var_blocks], axis=-1)
        if var_blocks
        else np.zeros((n_cand, 6, 0))
    )

    # Linear rows beyond the cones: fz <= f_max per finger; |mz| <= sigma fz where
    # the cone does not already imply it (sigma >= mu e_r).
    rows: list[np.ndarray] = []
    rhs: list[float] = []
    for (dim, _, finger), i0 in zip(var_blocks, start):
        if finger < 0:
            continue
        r = np.zeros(n_var)
        r[i0] = 1.0
        rows.append(r)
        rhs.append(mu * f_max if dim > 0 else f_max)
        if dim == 4 and sigma < mu * e_r:
            for sgn in (1.0, -1.0):  # sigma a0 / mu -+ e_r a3 >= 0
                r = np.zeros(n_var)
                r[i0] = -sigma / mu
                r[i0 + 3] = sgn * e_r
                rows.append(r)
                rhs.append(0.0)
    q = len(rows)
    F = np.array(rows).reshape(q, n_var)
    groups: list[tuple[int, int, int]] = []
    off = q + n_lin_var
    for dim in sorted({d for d, _, _ in var_blocks if d > 0}, reverse=True):
        cnt = sum(1 for d, _, _ in var_blocks if d == dim)
        groups.append((off, cnt, dim))
        off += cnt * dim
    cones = _Cones(n_lin=q + n_lin_var, groups=tuple(groups))
    Q = _complement_basis(v)
    A = np.einsum("pk,nkj->npj", Q, B)
    b = -(Q @ w_g)
    if pad_vars:
        E = np.zeros((len(pad_vars), n_var))
        E[np.arange(len(pad_vars)), pad_vars] = 1.0
        A = np.concatenate([A, np.broadcast_to(E, (n_cand,) + E.shape)], axis=1)
        b = np.concatenate([b, np.zeros(len(pad_vars))])
    return _Conic(
        c=-np.einsum("k,nkj->nj", v, B),
        A=A,
        b=np.broadcast_to(b, (n_cand, b.size)),
        F=F,
        g=np.array(rhs, dtype=float),
        cones=cones,
        offset=np.full(n_cand, float(v @ w_g)),
    )


def _stack(conics: list[_Conic]) -> _Conic:
    """One batch of the candidates of several batches of the same :meth:`_Conic.structure`."""
    if len(conics) == 1:
        return conics[0]
    first = conics[0]
    return _Conic(
        c=np.concatenate([P.c for P in conics]),
        A=np.concatenate([P.A for P in conics]),
        b=np.concatenate([P.b for P in conics]),
        F=first.F,
        g=first.g,
        cones=first.cones,
        offset=np.concatenate([P.offset for P in conics]),
    )


# ---------------------------------------------------------------------------
# Cone algebra, batch last: a cone vector is (m, ...) with the candidates on the
# last axis, so that every scalar entry is a contiguous length-N vector.
# ---------------------------------------------------------------------------


def _blocks(u: np.ndarray, grp: tuple[int, int, int]) -> np.ndarray:
    """View (count, dim, ...) of one group of Lorentz cones of the cone vector u."""
    off, cnt, dim = grp
    return u[off : off + cnt * dim].reshape((cnt, dim) + u.shape[1:])


def _unit(cones: _Cones) -> np.ndarray:
    """Identity element e (m, 1) of the cone."""
    e = np.zeros((cones.m, 1))
    e[: cones.n_lin] = 1.0
    for off, cnt, dim in cones.groups:
        e[off : off + cnt * dim : dim] = 1.0
    return e


def _jprod(u: np.ndarray, v: np.ndarray, cones: _Cones) -> np.ndarray:
    """Jordan product u o v of cone vectors (m, N)."""
    out = u * v
    for grp in cones.groups:
        a, b, o = _blocks(u, grp), _blocks(v, grp), _blocks(out, grp)
        o[:, 0] = (a * b).sum(axis=1)
        o[:, 1:] = a[:, :1] * b[:, 1:] + b[:, :1] * a[:, 1:]
    return out


def _jdiv(lam: np.ndarray, v: np.ndarray, cones: _Cones) -> np.ndarray:
    """The u with lam o u = v (lam in the interior of the cone), (m, N)."""
    out = np.empty_like(v)
    L = cones.n_lin
    out[:L] = v[:L] / lam[:L]
    for grp in cones.groups:
        a, b, o = _blocks(lam, grp), _blocks(v, grp), _blocks(out, grp)
        a0, a1, b0, b1 = a[:, 0], a[:, 1:], b[:, 0], b[:, 1:]
        u0 = (a0 * b0 - (a1 * b1).sum(axis=1)) / (a0 * a0 - (a1 * a1).sum(axis=1))
        o[:, 0] = u0
        o[:, 1:] = (b1 - u0[:, None] * a1) / a0[:, None]
    return out


def _min_eig(u: np.ndarray, cones: _Cones) -> np.ndarray:
    """(N,) smallest eigenvalue of the cone vector u (m, N): u in K iff >= 0."""
    low = [u[: cones.n_lin].min(axis=0)] if cones.n_lin else []
    for grp in cones.groups:
        a = _blocks(u, grp)
        low.append((a[:, 0] - np.sqrt((a[:, 1:] ** 2).sum(axis=1))).min(axis=0))
    return np.min(low, axis=0)


def _max_step(lam: np.ndarray, d: np.ndarray, cones: _Cones) -> np.ndarray:
    """(N,) largest alpha with lam + alpha d in the cone (inf if unbounded)."""
    L = cones.n_lin
    steps = []
    if L:
        dl = d[:L]
        steps.append(np.where(dl < 0, -lam[:L] / np.where(dl < 0, dl, -1.0), np.inf).min(axis=0))
    for grp in cones.groups:
        a, b = _blocks(lam, grp), _blocks(d, grp)
        nrm = np.sqrt(np.maximum(a[:, 0] ** 2 - (a[:, 1:] ** 2).sum(axis=1), 1e-300))
        a = a / nrm[:, None]
        b = b / nrm[:, None]
        # Eigenvalues of P(a^-1/2) b are rho0 +- ||rho1|| (a normalized to J-norm 1).
        rho0 = a[:, 0] * b[:, 0] - (a[:, 1:] * b[:, 1:]).sum(axis=1)
        rho1 = b[:, 1:] - ((b[:, 0] + rho0) / (a[:, 0] + 1.0))[:, None] * a[:, 1:]
        lo = rho0 - np.sqrt((rho1**2).sum(axis=1))
        steps.append(np.where(lo < 0, -1.0 / np.where(lo < 0, lo, -1.0), np.inf).min(axis=0))
    return np.min(steps, axis=0)


@dataclass(frozen=True, eq=False)
class _Scaling:
    """Nesterov-Todd scaling W of a batch (block diagonal, symmetric; internal).

    Linear entries: ``W = diag(d)``, ``d = (s/z)^(1/2)``. A Lorentz cone with
    scaling point ``w = (w0, w1)`` (``w^T J w = 1``) and ``eta = (|s|_J/|z|_J)^(1/2)``:
    ``W = eta [[w0, w1^T], [w1, I + w1 w1^T/(1 + w0)]]`` (a Lorentz boost, ``W^2 =
    eta^2 (2 w w^T - J)``), ``W^-1`` the same with ``-w1`` and ``1/eta``.
    ``lam = W z = W^-1 s``. Arrays batch last: d (L, N), w0 and eta (count, N),
    w1 (count, dim - 1, N) per group, lam (m, N).
    """

    d: np.ndarray
    w0: tuple[np.ndarray, ...]
    w1: tuple[np.ndarray, ...]
    eta: tuple[np.ndarray, ...]
    lam: np.ndarray


def _nt_scaling(s: np.ndarray, z: np.ndarray, cones: _Cones) -> _Scaling:
    """The Nesterov-Todd scaling of the interior pair (s, z), both (m, N)."""
    L = cones.n_lin
    d = np.sqrt(s[:L] / z[:L])
    lam = np.empty_like(s)
    lam[:L] = np.sqrt(s[:L] * z[:L])
    w0s, w1s, etas = [], [], []
    for grp in cones.groups:
        a, b, lv = _blocks(s, grp), _blocks(z, grp), _blocks(lam, grp)
        sn = np.sqrt(np.maximum(a[:, 0] ** 2 - (a[:, 1:] ** 2).sum(axis=1), 1e-300))
        zn = np.sqrt(np.maximum(b[:, 0] ** 2 - (b[:, 1:] ** 2).sum(axis=1), 1e-300))
        sb = a / sn[:, None]
        zb = b / zn[:, None]
        gam = np.sqrt(np.maximum(0.5 * (1.0 + (sb * zb).sum(axis=1)), 1e-300))
        w0 = (sb[:, 0] + zb[:, 0]) / (2.0 * gam)
        w1 = (sb[:, 1:] - zb[:, 1:]) / (2.0 * gam)[:, None]
        eta = np.sqrt(sn / zn)
        w0s.append(w0)
        w1s.append(w1)
        etas.append(eta)
        w1z = (w1 * b[:, 1:]).sum(axis=1)
        lv[:, 0] = eta * (w0 * b[:, 0] + w1z)
        lv[:, 1:] = eta[:, None] * (b[:, 1:] + (b[:, 0] + w1z / (1.0 + w0))[:, None] * w1)
    return _Scaling(d, tuple(w0s), tuple(w1s), tuple(etas), lam)


def _identity_scaling(N: int, cones: _Cones) -> _Scaling:
    return _Scaling(
        np.ones((cones.n_lin, N)),
        tuple(np.ones((cnt, N)) for _, cnt, _ in cones.groups),
        tuple(np.zeros((cnt, dim - 1, N)) for _, cnt, dim in cones.groups),
        tuple(np.ones((cnt, N)) for _, cnt, _ in cones.groups),
        np.repeat(_unit(cones), N, axis=1),
    )


def _apply(
    sc: _Scaling, v: np.ndarray, cones: _Cones, inverse: bool = False, start: int = 0
) -> np.ndarray:
    """W v (or W^-1 v) for v (m - start, c, N): the cone entries from ``start`` on
    (``start = q``: the variable part of a cone vector), c columns."""
    L = cones.n_lin
    out = np.empty_like(v)
    d = sc.d[start:L, None]
    out[: L - start] = v[: L - start] / d if inverse else v[: L - start] * d
    for (off, cnt, dim), w0, w1, eta in zip(cones.groups, sc.w0, sc.w1, sc.eta):
        grp = (off - start, cnt, dim)
        blk, ov = _blocks(v, grp), _blocks(out, grp)
        u0, u1 = blk[:, 0], blk[:, 1:]  # (cnt, c, N), (cnt, dim - 1, c, N)
        we = w1[:, :, None]
        w1u = (we * u1).sum(axis=1)
        w0e = w0[:, None]
        f = (1.0 / eta if inverse else eta)[:, None]
        if inverse:
            ov[:, 0] = f * (w0e * u0 - w1u)
            coef = f * (w1u / (1.0 + w0e) - u0)
        else:
            ov[:, 0] = f * (w0e * u0 + w1u)
            coef = f * (w1u / (1.0 + w0e) + u0)
        ov[:, 1:] = f[:, None] * u1 + we * coef[:, None]
    return out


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
    cones: _Cones

    def take(self, keep: np.ndarray) -> _Reduced:
        return _Reduced(
            self.Z[..., keep],
            self.FZ[..., keep],
            self.cz[:, keep],
            self.hh[:, keep],
            self.c0[keep],
            self.cones,
        )


def _reduced(P: _Conic, idx: np.ndarray, xb: np.ndarray, Z: np.ndarray) -> _Reduced:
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


def _reduce(P: _Conic, tol: float = 1e-10) -> tuple[list[tuple[np.ndarray, _Reduced]], np.ndarray]:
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

    def __init__(self, R: _Reduced, sc: _Scaling, q: int):
        self.R, self.sc, self.q = R, sc, q
        self.B = B = _apply(sc, R.Z, R.cones, inverse=True, start=q)  # (n, k, N)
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
        u = _apply(sc, r3V, cones, inverse=True, start=q)  # W_V^-1 r3_V
        rhs = r1 - _mtm(self.B, u)
        if q:
            rhs += _mtm(R.FZ, self.D[:, None] * r3F)
        dxi = self._hsolve(rhs)
        dz = np.empty_like(r3)
        dzV = -_apply(sc, _mm(self.B, dxi) + u, cones, inverse=True, start=q)  # W_V^-2 (-dx - r3_V)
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
        self.sc = _nt_scaling(s, z, R.cones)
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
        r3 = -one * rz - _apply(sc, _jdiv(lam, ds_rhs, cones)[:, None], cones)[:, 0]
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
        dst = _apply(sc, ds[:, None], cones, inverse=True)[:, 0]
        dzt = _apply(sc, dz[:, None], cones)[:, 0]
        a_tau = np.where(dtau < 0, -tau / np.where(dtau < 0, dtau, -1.0), np.inf)
        a_kap = np.where(dkap < 0, -kap / np.where(dkap < 0, dkap, -1.0), np.inf)
        M = tau.size
        steps = _max_step(np.concatenate([lam, lam], 1), np.concatenate([dst, dzt], 1), cones)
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
    e = _unit(cones)
    nu = cones.degree
    obj = np.full(N, np.nan)
    status = np.full(N, _FAILED)
    iters = np.zeros(N, dtype=int)
    merits = np.full(N, np.nan)

    # Initial point (CVXOPT's): least-squares primal and dual points shifted into the cone.
    X, Zd = _Newton(R, _identity_scaling(N, cones), q).solve(
        np.stack([np.zeros((k, N)), -R.cz], axis=1), np.stack([R.hh, np.zeros((m, N))], axis=1)
    )
    xi, z, s = X[:, 0], Zd[:, 1], -Zd[:, 0]
    for u in (s, z):
        alpha = -_min_eig(u, cones)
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
            code = np.where(best < LOOSE_TOL, _INACCURATE, _FAILED)
            code = np.where(d_inf, _UNBOUNDED, code)
            code = np.where(p_inf, _INFEASIBLE, code)
            code = np.where(optimal, _OPTIMAL, code)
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
        lam2 = _jprod(lam, lam, cones)
        dk_a = -kap * tau
        aff = step.direction(np.zeros(act.size), -lam2, dk_a)
        sig = np.clip(1.0 - np.minimum(1.0, aff.amax), 0.0, 1.0) ** 3
        ds_rhs = -lam2 - _jprod(aff.dst, aff.dzt, cones) + e * (sig * mu)
        dk_rhs = dk_a - aff.dkap * aff.dtau + sig * mu
        d = step.direction(sig, ds_rhs, dk_rhs)
        alpha = np.minimum(1.0, _STEP * d.amax)
        xi = xi + alpha * d.dxi
        z = z + alpha * d.dz
        s = s + alpha * d.ds
        tau = tau + alpha * d.dtau
        kap = kap + alpha * d.dkap
    return obj, status, iters, merits


def _solve_conic(P: _Conic) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Solve a batch: eliminate the equalities, then the HSDE method per rank group.

    Returns:
        (objective c.x, status codes, iterations, merit), each (N,).
    """
    N = P.c.shape[0]
    q = P.F.shape[0]
    obj = np.full(N, np.nan)
    status = np.full(N, _FAILED)
    iters = np.zeros(N, dtype=int)
    merits = np.full(N, np.nan)
    groups, inconsistent = _reduce(P)
    status[inconsistent] = _INFEASIBLE
    for idx, R in groups:
        if R.Z.shape[1] == 0:
            # The equalities fix x = x_b: feasible iff it lies in the cones.
            ok = _min_eig(R.hh, R.cones) >= -1e-9 * np.maximum(1.0, np.abs(R.hh).max(axis=0))
            status[idx] = np.where(ok, _OPTIMAL, _INFEASIBLE)
            obj[idx] = np.where(ok, R.c0, np.nan)
            merits[idx] = 0.0
            continue
        obj[idx], status[idx], iters[idx], merits[idx] = _hsde(R, q)
    return obj, status, iters, merits


# ---------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------


def solve_batch(
    contacts: np.ndarray,
    normals: np.ndarray,
    screw_axis: np.ndarray,
    screw_point: np.ndarray,
    translation: bool,
    com: np.ndarray,
    env_points: np.ndarray,
    env_sliding: np.ndarray,
    params: Any,
) -> BatchSolution:
    """eta of every candidate of one segment, with per-candidate evidence.

    Args:
        contacts: (N, 2, 3) finger contact points, world frame (m).
        normals: (N, 2, 3) inward normals, world frame (normalized here).
        screw_axis: (3,) screw axis direction (normalized here).
        screw_point: (3,) point on the screw axis (m); unused for a translation.
        translation: True for a pure translation (force along the axis, moments
            about ``com``), False otherwise (moment about the axis through ``screw_point``).
        com: (3,) bounding-box centre, where gravity acts (m).
        env_points: (M, 3) environment contact points (m).
        env_sliding: (3,) unit horizontal sliding direction, zeros for static contacts.
        params: Anything with ``mass`` (kg), ``mu``, ``e_r`` (m), ``sigma``,
            ``f_max`` (N), ``mu_env`` (e.g. :class:`grasp_metric.MetricParams`).

    Returns:
        A :class:`BatchSolution`.

    Raises:
        MetricError: Bad parameters or shapes.
    """
    t0 = time.perf_counter()
    P = _build(
        contacts,
        normals,
        screw_axis,
        screw_point,
        translation,
        com,
        env_points,
        env_sliding,
        params,
    )
    return _solve_built(P, t0)


def _solve_built(P: _Conic, t0: float) -> BatchSolution:
    """Solve a built batch; ``t0`` is when its building began (``time.perf_counter``)."""
    N, n = P.c.shape
    if N == 0 or n == 0:
        # No variables: only gravity, feasible iff it has no component off the task direction.
        ok = np.linalg.norm(P.b, axis=1) <= 1e-9 * np.maximum(1.0, np.abs(P.offset))
        eta = np.where(ok, P.offset, -np.inf)
        status = np.where(ok, _OPTIMAL, _INFEASIBLE)
        return BatchSolution(eta, status, np.zeros(N, int), np.zeros(N), time.perf_counter() - t0)
    with np.errstate(all="ignore"):  # non-finite iterates are detected and stopped
        obj, status, iters, merit = _solve_conic(P)
    eta = np.where(
        status == _INFEASIBLE, -np.inf, np.where(status == _UNBOUNDED, np.inf, P.offset - obj)
    )
    n_bad = int(np.sum(status == _FAILED))
    n_inacc = int(np.sum(status == _INACCURATE))
    if n_bad or n_inacc:
        log.warning("fast metric: %d inaccurate, %d failed of %d candidates", n_inacc, n_bad, N)
    return BatchSolution(eta, status, iters, merit, time.perf_counter() - t0)


def solve_batches(problems: Sequence[Mapping[str, Any]]) -> list[BatchSolution]:
    """:func:`solve_batch` on several segments, those of the same structure in one batch.

    Segments whose SOCPs have the same variables, cones and linear rows (e.g. the
    pivots of one plan: same fingers, same number of table contacts) are solved
    together: an interior-point iteration costs about a millisecond of fixed
    overhead whatever the batch size, so one batch of 3N candidates is cheaper
    than three of N. Every candidate's answer is the one :func:`solve_batch` gives
    it (the method is the same per candidate; only rounding may differ).

    Args:
        problems: One mapping per segment with the keyword arguments of
            :func:`solve_batch` (``contacts, normals, screw_axis, screw_point,
            translation, com, env_points, env_sliding, params``).

    Returns:
        One :class:`BatchSolution` per segment, in order; its ``time_s`` is its
        share (by candidates) of the wall time of the batch it was solved in,
        building included.
    """
    t0 = time.perf_counter()
    built = [_build(**prob) for prob in problems]
    t_build = time.perf_counter() - t0
    by_structure: dict[tuple, list[int]] = {}
    for i, P in enumerate(built):
        by_structure.setdefault(P.structure(), []).append(i)
    n_total = max(1, sum(P.c.shape[0] for P in built))
    out: list[BatchSolution | None] = [None] * len(built)
    for members in by_structure.values():
        t1 = time.perf_counter()
        sol = _solve_built(_stack([built[i] for i in members]), t1)
        sizes = [built[i].c.shape[0] for i in members]
        n_group = max(1, sum(sizes))
        lo = 0
        for i, size in zip(members, sizes):
            sl = slice(lo, lo + size)
            share = sol.time_s * size / n_group + t_build * size / n_total
            out[i] = BatchSolution(
                sol.eta[sl], sol.status[sl], sol.iterations[sl], sol.merit[sl], share
            )
            lo += size
    return out  # type: ignore[return-value]


def raise_on_failure(sol: BatchSolution, what: str = "") -> None:
    """Raise :class:`MetricError` if the solver failed on a candidate of ``sol``
    (``what`` names the batch in the message, e.g. ``" of segment 2"``)."""
    failed = np.flatnonzero(sol.status == _FAILED)
    if failed.size:
        raise MetricError(
            f"fast metric failed on {failed.size} of {sol.eta.size} candidates{what} "
            f"(first: {failed[:5].tolist()})"
        )


def solve_eta_batches(problems: Sequence[Mapping[str, Any]]) -> list[np.ndarray]:
    """eta of each segment's candidates, as :func:`solve_eta_batch`, through :func:`solve_batches`.

    Raises:
        MetricError: Bad input, or a candidate on which the solver failed.
    """
    sols = solve_batches(problems)
    for s, sol in enumerate(sols):
        raise_on_failure(sol, f" of segment {s}")
    return [sol.eta for sol in sols]


def solve_eta_batch(
    contacts: np.ndarray,
    normals: np.ndarray,
    screw_axis: np.ndarray,
    screw_point: np.ndarray,
    translation: bool,
    com: np.ndarray,
    env_points: np.ndarray,
    env_sliding: np.ndarray,
    params: Any,
) -> np.ndarray:
    """eta (N,) of one segment's candidates; ``-inf`` where infeasible (see :func:`solve_batch`).

    Raises:
        MetricError: Bad input, or a candidate on which the solver failed.
    """
    sol = solve_batch(
        contacts,
        normals,
        screw_axis,
        screw_point,
        translation,
        com,
        env_points,
        env_sliding,
        params,
    )
    raise_on_failure(sol)
    return sol.eta
