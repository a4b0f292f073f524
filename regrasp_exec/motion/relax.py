"""Relaxing a whole joint path along the arm's self-motion, toward the shortest one.

The carry planner (:mod:`carry`) chooses an inverse-kinematics branch through layers of IK
solutions a few samples apart and tracks it; :mod:`smoothing` removes its kinks. What is
left still wanders in the Panda's seventh degree of freedom: between two chosen nodes the
tracker pulls toward the straight joint line between them, not toward a path that is short
overall. The time law along the path (:mod:`topp`) is limited by how fast and how sharply
the joints turn per metre of the TCP path, so a joint path that is shorter and straighter in
the self-motion runs faster with the same TCP path.

:func:`relax_path` moves every sample along the null space of its Jacobian at once: a
Gauss-Newton iteration of a least-squares problem in one scalar per sample (tridiagonal),
with the pose corrected in the same step and the joint margins kept.
"""

from __future__ import annotations

import numpy as np

from .smoothing import polish

__all__ = ["relax_path", "relax_self_motion"]


def relax_self_motion(robot, oMtcp_path: np.ndarray, q: np.ndarray, opening: float,
                      anchor: np.ndarray | None = None, exact=(), **kw) -> np.ndarray | None:
    """:func:`relax_path` for ``robot`` along the TCP poses ``oMtcp_path`` (T,4,4), each
    joint's steps weighted by ``1 / sqrt(a_max)`` (the time to cover a joint distance at
    full acceleration grows as its square root over the limit), with the IK tolerances of
    :mod:`ik`; then the samples ``exact`` (where the fingers close or open) polished to
    the tracker's inner tolerance. ``None`` when the relaxation is not accepted."""
    from ..kinematics.ik_step import DEFAULT_SETTINGS, ArmKinematics, as_se3

    kin = ArmKinematics(robot, opening, DEFAULT_SETTINGS)
    targets = [as_se3(M) for M in oMtcp_path]
    out = relax_path(kin, targets, q, 1.0 / np.sqrt(robot.a_max), anchor=anchor, **kw)
    if out is None:
        return None
    for i in exact:
        out[i] = polish(kin, targets[i], out[i])
    return out


def relax_path(kin, targets, q: np.ndarray, weights: np.ndarray, iters: int = 15,
               trust: float = 0.3, margin_keep: float = 0.1, damping: float = 1e-4,
               polish_iters: int = 10, max_jump: float = 0.3,
               anchor: np.ndarray | None = None, tol: float = 0.01) -> np.ndarray | None:
    """The joint path ``q`` (T,7) moved along the self-motion toward the shortest one.

    The TCP poses stay where they are; the Panda's seventh degree of freedom is chosen
    for the whole path at once. Each iteration linearizes every sample: the pose
    correction ``p_i`` (damped least squares) and the unit null-space direction ``n_i``
    of the Jacobian. It then minimizes the weighted squared joint steps of the corrected
    path, ``sum_i |W (c_{i+1} + n_{i+1} z_{i+1} - c_i - n_i z_i)|^2 + damping |z|^2``
    with ``c = q + p``, over one scalar ``z_i`` per sample: a tridiagonal linear system.
    Each ``z_i`` is then clipped to ``trust`` and to the interval that keeps every joint
    at least ``min(margin_keep, its margin before)`` from its limits, and applied with
    the correction as one step. A final polish brings every sample back to the tracker's
    inner tolerance.

    A straighter joint path turns less between samples, so the time law along it runs
    faster (the carries of cheezit_pivot3 with `regrasp run --relax`: 1.20 -> 0.87 s and
    1.96 -> 1.64 s).

    Args:
        kin: An :class:`ik_step.ArmKinematics` (evaluate, step, within).
        targets: The TCP pose of every sample (``pin.SE3``, T of them).
        q: The tracked joint path (T,7), each sample within the IK tolerance.
        weights: Per-joint weights ``W`` of the steps (7,), e.g. ``1 / v_max``.
        iters: Most linearize-solve-step iterations.
        trust: Largest null-space move of a sample in one iteration (rad).
        margin_keep: Joint margin (rad) the relaxation does not go below, unless a sample
            had less already (then it keeps that).
        damping: Regularization of ``z`` (keeps the system well posed).
        polish_iters: Pose corrections per sample after the iterations.
        max_jump: Largest joint change between consecutive samples (rad).
        anchor: The arm's configuration before the path (the transit's start), or None:
            the step from it to the first sample counts in the sum too.
        tol: The iterations stop when no sample moves more than this (rad).

    Returns:
        The relaxed path (T,7), or ``None`` when some sample does not get back within the
        inner tolerance or a step between samples grows beyond ``max_jump``.
    """
    out = np.array(q, dtype=float)
    T = len(out)
    if T < 3:
        return None
    lo, hi = kin.lo, kin.hi
    keep = np.minimum(margin_keep, np.minimum(out - lo, hi - out).min(axis=1))  # (T,)
    w2 = np.asarray(weights, dtype=float) ** 2
    for _ in range(iters):
        E = np.empty((T, 6))
        Js = np.empty((T, 6, 7))
        for i in range(T):
            E[i], Js[i], _, _ = kin.evaluate(out[i], targets[i])
        N = _null_directions(Js)
        # least-squares correction of each sample's pose error (each is within the IK
        # tolerance already: a small step, away from singularities that the tracker avoided)
        JJt = np.einsum("tij,tkj->tik", Js, Js) + 1e-9 * np.eye(6)
        y = np.linalg.solve(JJt, E[:, :, None])[:, :, 0]
        dq = np.einsum("tij,ti->tj", Js, y)
        big = np.abs(dq).max(axis=1, keepdims=True)  # at most the IK's own step
        C = out + dq * np.minimum(1.0, kin.s.max_step / np.maximum(big, 1e-300))
        # normal equations of the tridiagonal least squares in z
        R = np.diff(C, axis=0)  # (T-1, 7): r_i = c_{i+1} - c_i
        nn = np.einsum("ij,j,ij->i", N, w2, N)
        off = np.einsum("ij,j,ij->i", N[:-1], w2, N[1:])  # n_i W^2 n_{i+1}
        deg = np.full(T, 2.0)
        deg[0] = deg[-1] = 1.0
        Rp = np.vstack([np.zeros(7), R, np.zeros(7)])  # r_{-1} = r_{T-1} = 0
        b = np.einsum("ij,j,ij->i", N, w2, Rp[1:] - Rp[:-1])
        dg = deg * nn + damping
        if anchor is not None:  # the way from the arm's configuration to the first sample
            dg[0] += nn[0]
            b[0] += float(N[0] @ (w2 * (anchor - C[0])))
        z = np.clip(_tridiagonal(-off, dg, -off, b), -trust, trust)
        done = float(np.abs(z).max()) < tol
        # the interval of z that keeps each joint ``keep`` inside its limits
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (lo + keep[:, None] - C) / N
            t2 = (hi - keep[:, None] - C) / N
        small = np.abs(N) < 1e-9
        zlo = np.where(small, -np.inf, np.minimum(t1, t2)).max(axis=1)
        zhi = np.where(small, np.inf, np.maximum(t1, t2)).min(axis=1)
        z = np.where(zlo <= zhi, np.clip(z, np.minimum(zlo, 0.0), np.maximum(zhi, 0.0)), 0.0)
        out = np.minimum(np.maximum(C + N * z[:, None], lo), hi)
        if done:
            break
    for i in range(T):
        out[i] = polish(kin, targets[i], out[i], iters=polish_iters)
        _, _, pos, rot = kin.evaluate(out[i], targets[i])
        if not kin.within(pos, rot, inner=True):
            return None
    if np.abs(np.diff(out, axis=0)).max() > max(max_jump, np.abs(np.diff(q, axis=0)).max()):
        return None
    return out


def _null_directions(Js: np.ndarray) -> np.ndarray:
    """Unit vector spanning the null space of each 6x7 Jacobian (T,6,7) -> (T,7): the
    signed 6x6 minors (the generalized cross product of the six rows)."""
    T = len(Js)
    cols = np.array([[c for c in range(7) if c != k] for k in range(7)])  # (7,6)
    minors = np.linalg.det(Js[:, :, cols].transpose(0, 2, 1, 3))  # (T,7)
    n = minors * np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0])
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.where(norm > 0.0, norm, 1.0) if T else n


def _tridiagonal(lower: np.ndarray, diag: np.ndarray, upper: np.ndarray,
                 rhs: np.ndarray) -> np.ndarray:
    """Solution of a tridiagonal system (Thomas algorithm; ``lower``/``upper`` (T-1,)),
    without pivoting: for a symmetric positive definite one, as the normal equations are."""
    n = len(diag)
    c = np.empty(n - 1)
    d = np.empty(n)
    c0, d0 = upper[0] / diag[0], rhs[0] / diag[0]
    c[0], d[0] = c0, d0
    for i in range(1, n):
        m = diag[i] - lower[i - 1] * c[i - 1]
        if i < n - 1:
            c[i] = upper[i] / m
        d[i] = (rhs[i] - lower[i - 1] * d[i - 1]) / m
    x = np.empty(n)
    x[-1] = d[-1]
    for i in range(n - 2, -1, -1):
        x[i] = d[i] - c[i] * x[i + 1]
    return x
