"""Second-order cone algebra, batched with the candidates on the last axis.

The Jordan product and division of the Lorentz cones, the smallest eigenvalue, the
largest step to a cone's boundary, and the Nesterov-Todd scaling of a primal-dual pair:
the pieces of the interior-point method of :mod:`.conic_ipm`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .metric_conic import Cones

__all__ = ["Scaling", "apply_scaling", "cone_unit", "identity_scaling", "jdiv", "jprod",
           "max_step", "min_eig", "nt_scaling"]


# ---------------------------------------------------------------------------
# Cone algebra, batch last: a cone vector is (m, ...) with the candidates on the
# last axis, so that every scalar entry is a contiguous length-N vector.
# ---------------------------------------------------------------------------


def _blocks(u: np.ndarray, grp: tuple[int, int, int]) -> np.ndarray:
    """View (count, dim, ...) of one group of Lorentz cones of the cone vector u."""
    off, cnt, dim = grp
    return u[off : off + cnt * dim].reshape((cnt, dim) + u.shape[1:])


def cone_unit(cones: Cones) -> np.ndarray:
    """Identity element e (m, 1) of the cone."""
    e = np.zeros((cones.m, 1))
    e[: cones.n_lin] = 1.0
    for off, cnt, dim in cones.groups:
        e[off : off + cnt * dim : dim] = 1.0
    return e


def jprod(u: np.ndarray, v: np.ndarray, cones: Cones) -> np.ndarray:
    """Jordan product u o v of cone vectors (m, N)."""
    out = u * v
    for grp in cones.groups:
        a, b, o = _blocks(u, grp), _blocks(v, grp), _blocks(out, grp)
        o[:, 0] = (a * b).sum(axis=1)
        o[:, 1:] = a[:, :1] * b[:, 1:] + b[:, :1] * a[:, 1:]
    return out


def jdiv(lam: np.ndarray, v: np.ndarray, cones: Cones) -> np.ndarray:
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


def min_eig(u: np.ndarray, cones: Cones) -> np.ndarray:
    """(N,) smallest eigenvalue of the cone vector u (m, N): u in K iff >= 0."""
    low = [u[: cones.n_lin].min(axis=0)] if cones.n_lin else []
    for grp in cones.groups:
        a = _blocks(u, grp)
        low.append((a[:, 0] - np.sqrt((a[:, 1:] ** 2).sum(axis=1))).min(axis=0))
    return np.min(low, axis=0)


def max_step(lam: np.ndarray, d: np.ndarray, cones: Cones) -> np.ndarray:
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
class Scaling:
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


def nt_scaling(s: np.ndarray, z: np.ndarray, cones: Cones) -> Scaling:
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
    return Scaling(d, tuple(w0s), tuple(w1s), tuple(etas), lam)


def identity_scaling(N: int, cones: Cones) -> Scaling:
    return Scaling(
        np.ones((cones.n_lin, N)),
        tuple(np.ones((cnt, N)) for _, cnt, _ in cones.groups),
        tuple(np.zeros((cnt, dim - 1, N)) for _, cnt, dim in cones.groups),
        tuple(np.ones((cnt, N)) for _, cnt, _ in cones.groups),
        np.repeat(cone_unit(cones), N, axis=1),
    )


def apply_scaling(
    sc: Scaling, v: np.ndarray, cones: Cones, inverse: bool = False, start: int = 0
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
