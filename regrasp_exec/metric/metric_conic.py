"""The grasp metric's SOCP in conic form, for the batched solver of :mod:`.metric_fast`.

One segment's problem for all its candidates at once, candidates on the last axis: the
task scalar eliminated, every cone on its own variables (finger, static table contact,
sliding contact), the linear rows left over (:func:`build_conic`); segments of the same
structure stacked into one batch (:func:`stack_conics`). The reductions are exact (they do
not change the answer); see :mod:`.metric_fast`.

Units: SI (m, N, N m, kg).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import MetricError
from .metric_model import GRAVITY

__all__ = ["Cones", "Conic", "build_conic", "stack_conics"]


# ---------------------------------------------------------------------------
# Problem data
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Cones:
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
class Conic:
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
    cones: Cones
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


def build_conic(
    contacts: np.ndarray,
    normals: np.ndarray,
    screw_axis: np.ndarray,
    screw_point: np.ndarray,
    translation: bool,
    com: np.ndarray,
    env_points: np.ndarray,
    env_sliding: np.ndarray,
    params: Any,
) -> Conic:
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
    cones = Cones(n_lin=q + n_lin_var, groups=tuple(groups))
    Q = _complement_basis(v)
    A = np.einsum("pk,nkj->npj", Q, B)
    b = -(Q @ w_g)
    if pad_vars:
        E = np.zeros((len(pad_vars), n_var))
        E[np.arange(len(pad_vars)), pad_vars] = 1.0
        A = np.concatenate([A, np.broadcast_to(E, (n_cand,) + E.shape)], axis=1)
        b = np.concatenate([b, np.zeros(len(pad_vars))])
    return Conic(
        c=-np.einsum("k,nkj->nj", v, B),
        A=A,
        b=np.broadcast_to(b, (n_cand, b.size)),
        F=F,
        g=np.array(rhs, dtype=float),
        cones=cones,
        offset=np.full(n_cand, float(v @ w_g)),
    )


def stack_conics(conics: list[Conic]) -> Conic:
    """One batch of the candidates of several batches of the same :meth:`Conic.structure`."""
    if len(conics) == 1:
        return conics[0]
    first = conics[0]
    return Conic(
        c=np.concatenate([P.c for P in conics]),
        A=np.concatenate([P.A for P in conics]),
        b=np.concatenate([P.b for P in conics]),
        F=first.F,
        g=first.g,
        cones=first.cones,
        offset=np.concatenate([P.offset for P in conics]),
    )
