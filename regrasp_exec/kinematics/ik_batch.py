"""The pose IK of :mod:`.ik` for a batch of seeds and targets, in numpy.

The same algorithm as :func:`ik._solve_one` (ScLERP continuation from the seed's own TCP
pose, Gauss-Newton with a stall test, margin polishing in the null space) and the same
step as :class:`ik_step.ArmKinematics` (damped least squares, the damping raised near
singularities, saturated joint limits re-solved with the other joints, the soft-minimum
null-space gradient), but every element of a batch (any seeds toward any targets)
advances together: the forward kinematics and the LOCAL frame Jacobian of the arm as a
chain of homogeneous transforms (:class:`axis_ik.ArmChain`), ``log6``/``exp6`` of the
pose error in closed form, the damped least squares in its normal-equation form with the
6x6 systems and eigenvalues stacked. One Python iteration then serves tens of solves
instead of one; it costs several of Pinocchio's single evaluations, so batches of a few
elements gain nothing (the carry's layer-to-layer continuation stays per node).

The numbers agree with the per-solve solver to rounding (numpy's kinematics is not
Pinocchio's to the last bit, so a solve that sits on a tolerance may end one iteration
earlier or later): tests/kinematics/test_ik_batch.py compares them on random targets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .axis_ik import ArmChain
from .ik_step import IKSettings

__all__ = ["BatchKinematics", "BatchSolve", "exp6", "log3", "log6", "solve_batch"]


try:  # numpy's stacked LAPACK kernels without their wrappers' type checks (as ik_step's SVD)
    from numpy.linalg import _umath_linalg as _LINALG

    def _eigvalsh(A):
        return _LINALG.eigvalsh_lo(A, signature="d->d")

    def _solve1(A, b):
        return _LINALG.solve1(A, b, signature="dd->d")
except (ImportError, AttributeError):  # another numpy: the public functions
    _eigvalsh = np.linalg.eigvalsh

    def _solve1(A, b):
        return np.linalg.solve(A, b[..., None])[..., 0]

_MAX = np.maximum.reduce
_EYES: dict[int, np.ndarray] = {}


def _eye(n: int) -> np.ndarray:
    """``np.eye(n)``, made once (read-only)."""
    got = _EYES.get(n)
    if got is None:
        got = _EYES[n] = np.eye(n)
        got.flags.writeable = False
    return got


#: Levi-Civita symbol: ``einsum("ijk,...j,...k->...i", _EPS, a, b)`` is ``a x b``.
_EPS = np.zeros((3, 3, 3))
_EPS[0, 1, 2] = _EPS[1, 2, 0] = _EPS[2, 0, 1] = 1.0
_EPS[0, 2, 1] = _EPS[2, 1, 0] = _EPS[1, 0, 2] = -1.0
_VEE_A = (slice(None), [2, 0, 1], [1, 2, 0])  # R[2,1], R[0,2], R[1,0]
_VEE_B = (slice(None), [1, 2, 0], [2, 0, 1])  # R[1,2], R[2,0], R[0,1]


def log3(R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rotation vectors (B,3) of (B,3,3) rotations, with their angles (B,) in [0, pi] and
    the angles' cosines and sines (from the matrices)."""
    vee = R[_VEE_A] - R[_VEE_B]
    c = np.minimum(np.maximum(0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0), -1.0), 1.0)
    s = 0.5 * np.sqrt(np.einsum("bi,bi->b", vee, vee))
    theta = np.arctan2(s, c)
    f = np.where(s > 1e-8, theta / np.maximum(2.0 * s, 1e-300), 0.5 + theta * theta / 12.0)
    w = f[:, None] * vee
    near_pi = c < -0.5
    if near_pi.any():
        # the symmetric part (1 - c) a a^T + c I holds the axis where sin(theta) is small
        Rn, cn, vn = R[near_pi], c[near_pi], vee[near_pi]
        Bm = 0.5 * (Rn + Rn.transpose(0, 2, 1)) - cn[:, None, None] * np.eye(3)
        d = np.einsum("bii->bi", Bm)
        i = np.argmax(d, axis=1)
        col = Bm[np.arange(len(i)), :, i]
        a = col / np.sqrt(np.maximum(d[np.arange(len(i)), i] * (1.0 - cn), 1e-300))[:, None]
        a *= np.where(np.einsum("bi,bi->b", a, vn) < 0.0, -1.0, 1.0)[:, None]
        w[near_pi] = theta[near_pi, None] * a
    return w, theta, c, s


def log6(R: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Twists (B,6) (linear first, Pinocchio's order) of the placements (R, p), and their
    rotation angles (B,)."""
    w, t, c, s = log3(R)
    t2 = t * t
    small = t < 1e-4
    # V^-1 p = alpha p - w x p / 2 + beta (w.p) w, alpha = (t/2) cot(t/2), beta = (1 - alpha)/t^2
    alpha = np.where(small, 1.0 - t2 / 12.0, t * s / np.maximum(2.0 * (1.0 - c), 1e-300))
    beta = np.where(small, 1.0 / 12.0 + t2 / 720.0, (1.0 - alpha) / np.maximum(t2, 1e-300))
    v = (alpha[:, None] * p - 0.5 * np.einsum("ijk,bj,bk->bi", _EPS, w, p)
         + (beta * np.einsum("bi,bi->b", w, p))[:, None] * w)
    return np.concatenate([v, w], axis=1), t


def _hat(w: np.ndarray) -> np.ndarray:
    """(B,3,3) skew matrices of (B,3) vectors."""
    return np.einsum("ijk,bj->bik", _EPS, w)


def exp6(xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R (B,3,3), p (B,3)) of the (B,6) twists (linear first)."""
    v, w = xi[:, :3], xi[:, 3:]
    t2 = np.einsum("bi,bi->b", w, w)
    t = np.sqrt(t2)
    small = t < 1e-4
    ts = np.where(small, 1.0, t)
    a = np.where(small, 1.0 - t2 / 6.0, np.sin(ts) / ts)
    b = np.where(small, 0.5 - t2 / 24.0, (1.0 - np.cos(ts)) / (ts * ts))
    c = np.where(small, 1.0 / 6.0 - t2 / 120.0, (ts - np.sin(ts)) / (ts * ts * ts))
    W = _hat(w)
    W2 = W @ W
    eye = np.eye(3)
    R = eye + a[:, None, None] * W + b[:, None, None] * W2
    V = eye + b[:, None, None] * W + c[:, None, None] * W2
    return R, np.einsum("bij,bj->bi", V, v)


class BatchKinematics:
    """The arm's chain and limits, and the batched evaluation and step (module text)."""

    def __init__(self, chain: ArmChain, settings: IKSettings):
        self.chain = chain
        self.lo, self.hi = chain.q_min, chain.q_max
        self.mid = 0.5 * (chain.q_min + chain.q_max)
        self.half = 0.5 * (chain.q_max - chain.q_min)
        self.s = settings
        n = len(chain.axes)
        self.n = n
        k = np.arange(n)
        a = np.asarray(chain.axes, dtype=int)
        i, j = (a + 1) % 3, (a + 2) % 3
        # the entries of each joint's rotation: c at (i,i), (j,j); -s at (i,j); s at (j,i)
        self._cc = (slice(None), np.concatenate([k, k]), np.concatenate([i, j]),
                    np.concatenate([i, j]))
        self._sn = (slice(None), k, i, j)
        self._sp = (slice(None), k, j, i)
        G0 = np.tile(np.eye(4), (n, 1, 1))
        G0[k, i, i] = G0[k, j, j] = 0.0
        self._G0 = G0
        self._axis_of = np.eye(3)[a]  # (n,3) one-hot: which column of a frame is its axis
        self._same_axis = int(a[0]) if np.all(a == a[0]) else None  # the Panda: all z
        self._placements = np.asarray(chain.placements, dtype=float)
        self._tcp = np.asarray(chain.tcp, dtype=float)

    def fk(self, q: np.ndarray):
        """TCP rotation (B,3,3), position (B,3) and the LOCAL Jacobian (B,6,7)."""
        B, n = q.shape
        c, s = np.cos(q), np.sin(q)
        G = np.empty((B, n, 4, 4))
        G[:] = self._G0
        G[self._cc] = np.concatenate([c, c], axis=1)
        G[self._sn] = -s
        G[self._sp] = s
        A = self._placements @ G  # each joint's frame in its parent's, at q
        W = np.empty_like(A)  # each joint's frame in the world
        W[:, 0] = A[:, 0]
        for k in range(1, n):
            np.matmul(W[:, k - 1], A[:, k], out=W[:, k])
        T = W[:, -1] @ self._tcp
        R, p = T[:, :3, :3], T[:, :3, 3]
        Rt = R.transpose(0, 2, 1)
        # the joints' frames in the TCP frame: origins o and axes a there give the LOCAL
        # Jacobian, J_v = a x (0 - o) = o x a, J_w = a
        Tinv = np.zeros((B, 1, 4, 4))
        Tinv[:, 0, :3, :3] = Rt
        Tinv[:, 0, :3, 3] = -(Rt @ p[:, :, None])[:, :, 0]
        Tinv[:, 0, 3, 3] = 1.0
        rel = Tinv @ W
        o = rel[:, :, :3, 3]
        ax = (rel[:, :, :3, self._same_axis] if self._same_axis is not None
              else np.einsum("bkjl,kl->bkj", rel[:, :, :3, :3], self._axis_of))
        J = np.empty((B, 6, n))
        J[:, :3] = np.einsum("ijk,bnj,bnk->bin", _EPS, o, ax)
        J[:, 3:] = ax.transpose(0, 2, 1)
        return R, p, J, Rt

    def evaluate(self, q: np.ndarray, R_t: np.ndarray, p_t: np.ndarray):
        """Error twist (B,6), LOCAL Jacobian (B,6,7), position and rotation errors (B,)."""
        R, p, J, Rt = self.fk(q)
        p_ct = (Rt @ (p_t - p)[:, :, None])[:, :, 0]
        err, rot = log6(Rt @ R_t, p_ct)
        return err, J, np.sqrt(np.einsum("bi,bi->b", p_ct, p_ct)), rot

    def within(self, pos: np.ndarray, rot: np.ndarray, inner: bool = False) -> np.ndarray:
        if inner:
            return (pos <= self.s.inner_pos_tol) & (rot <= self.s.inner_rot_tol)
        return (pos <= self.s.pos_tol) & (rot <= self.s.rot_tol)

    def null_gradient(self, q: np.ndarray, gain: float) -> np.ndarray:
        """(B,7) joint steps that raise the smallest joint margin (soft minimum) and centre."""
        off = q - self.mid
        margin = self.half - np.abs(off)
        m = margin.min(axis=1, keepdims=True)
        w = np.exp(-(margin - m) / self.s.null_temperature)
        w *= (-gain * np.exp(-m / self.s.null_temperature)) / w.sum(axis=1, keepdims=True)
        return w * np.sign(off) - self.s.center_gain * off

    def _dls(self, J: np.ndarray, e: np.ndarray, z: np.ndarray):
        """``ArmKinematics._dls`` in its normal-equation form: with ``J = U S V^T``,
        ``V S (S^2 + l^2)^-1 U^T = J^T (J J^T + l^2)^-1`` and ``V S^2 (S^2 + l^2)^-1 V^T =
        J^T (J J^T + l^2)^-1 J``; the smallest singular value from the eigenvalues of
        ``J J^T`` (whose smallest eigenvalue plus the damping never drops below
        ``lambda_max^2``)."""
        s = self.s
        A = J @ J.transpose(0, 2, 1)
        smin = np.sqrt(np.maximum(_eigvalsh(A)[:, 0], 0.0))
        lam2 = np.where(smin < s.sigma_damp,
                        (1.0 - (smin / s.sigma_damp) ** 2) * s.lambda_max ** 2, 0.0)
        A += lam2[:, None, None] * _eye(A.shape[1])
        r = e - (J @ z[:, :, None])[:, :, 0]
        dq = (_solve1(A, r)[:, None, :] @ J)[:, 0, :] + z
        big = _MAX(np.abs(dq), axis=1)  # (np.abs(dq).max(axis=1) without its wrapper)
        dq *= np.minimum(1.0, s.max_step / np.maximum(big, 1e-300))[:, None]
        return dq, smin

    def step(self, q: np.ndarray, err: np.ndarray, J: np.ndarray, z: np.ndarray):
        """One saturated damped least-squares step of every element (``ArmKinematics.step``).

        Returns:
            ``(q_new (B,7), blocked (B,7), saturated (B,) bool, sigma_min (B,))``:
            ``blocked`` (the outward push of the joints held at a limit) means something
            only where ``saturated``.
        """
        lo, hi = self.lo, self.hi
        dq, smin = self._dls(J, err, z)
        qn = q + dq
        over, under = qn > hi, qn < lo
        sat = (over | under).any(axis=1)
        blocked = np.zeros_like(q)
        if not sat.any():
            return qn, blocked, sat, smin
        rows = np.flatnonzero(sat)
        qs, Js, es, zs = q[rows], J[rows], err[rows], z[rows]
        qns, ov, un = qn[rows], over[rows], under[rows]
        active = np.zeros_like(ov)
        fixed = np.zeros_like(qs)
        bl = np.zeros_like(qs)
        go = np.ones(len(rows), dtype=bool)
        for _ in range(q.shape[1]):
            g = np.flatnonzero(go)
            o, u, qg, qng = ov[g], un[g], qs[g], qns[g]
            bl[g] = np.where(o, qng - hi, np.where(u, lo - qng, bl[g]))
            newly = o | u
            act = active[g] | newly
            active[g] = act
            fixed[g] = np.where(newly, np.minimum(np.maximum(qng, lo), hi) - qg, fixed[g])
            Jg = Js[g]
            fx = np.where(act, fixed[g], 0.0)
            Jw = Jg * ~act[:, None, :]
            d, _ = self._dls(Jw, es[g] - np.einsum("bij,bj->bi", Jg, fx), np.where(act, 0.0, zs[g]))
            d = np.where(act, fixed[g], d)
            qng = qg + d
            qns[g] = qng
            o, u = ~act & (qng > hi), ~act & (qng < lo)
            ov[g], un[g] = o, u
            go[g] = (o | u).any(axis=1)
            if not go.any():
                break
        qn[rows] = np.minimum(np.maximum(qns, lo), hi)
        blocked[rows] = bl
        return qn, blocked, sat, smin


@dataclass(frozen=True, eq=False)
class BatchSolve:
    """Result of :func:`solve_batch`, one row per element.

    Attributes:
        q: (B,7) the (polished) solution, or the last iterate where not ``ok``.
        ok: (B,) converged within the (outer) tolerance.
        pos, rot: (B,) position (m) and rotation (rad) errors of ``q``.
        blocked: (B,7) the outward push of the joints the last step held at a limit,
            meaningful where ``saturated``.
        saturated: (B,) the last step held a joint at a limit.
        sigma: (B,) the smallest singular value of the Jacobian at the last step (1 where
            no step was taken).
        J: (B,6,7) the LOCAL Jacobian at ``q`` (toward its target).
    """

    q: np.ndarray
    ok: np.ndarray
    pos: np.ndarray
    rot: np.ndarray
    blocked: np.ndarray
    saturated: np.ndarray
    sigma: np.ndarray
    J: np.ndarray


class _State:
    """The iterates of a batch: q, error, Jacobian, errors, the last step's evidence."""

    def __init__(self, bk: BatchKinematics, q: np.ndarray, R_t: np.ndarray, p_t: np.ndarray):
        self.q = q
        self.err, self.J, self.pos, self.rot = bk.evaluate(q, R_t, p_t)
        B = len(q)
        self.blocked = np.zeros_like(q)
        self.saturated = np.zeros(B, dtype=bool)
        self.sigma = np.ones(B)

    def step(self, bk: BatchKinematics, a: np.ndarray, z: np.ndarray, err=None, J=None):
        """Step the elements ``a`` (indices) with null-space steps ``z`` on the error
        ``err`` / Jacobian ``J`` (default: the state's own); returns their new q."""
        err = self.err[a] if err is None else err
        J = self.J[a] if J is None else J
        qn, bl, sat, smin = bk.step(self.q[a], err, J, z)
        self.q[a], self.blocked[a], self.saturated[a], self.sigma[a] = qn, bl, sat, smin
        return qn

    def evaluate(self, bk: BatchKinematics, a: np.ndarray, R_t: np.ndarray, p_t: np.ndarray):
        e, J, pos, rot = bk.evaluate(self.q[a], R_t, p_t)
        self.err[a], self.J[a], self.pos[a], self.rot[a] = e, J, pos, rot


def solve_batch(bk: BatchKinematics, q0: np.ndarray, R_t: np.ndarray, p_t: np.ndarray
                ) -> BatchSolve:
    """:func:`ik._solve_one` for every element: seed ``q0[b]`` toward ``(R_t[b], p_t[b])``.

    The polished solution where ``ok``; else the last iterate with its evidence.
    """
    s = bk.s
    q = np.minimum(np.maximum(np.array(q0, dtype=float, ndmin=2), bk.lo), bk.hi)
    B = len(q)
    R_t = np.broadcast_to(R_t, (B, 3, 3))
    p_t = np.broadcast_to(p_t, (B, 3))
    st = _State(bk, q, R_t, p_t)
    it = np.zeros(B, dtype=int)
    # ScLERP continuation from each seed's own TCP pose
    err0 = st.err.copy()
    n_sub = np.ceil(np.maximum(np.sqrt(np.einsum("bi,bi->b", err0[:, :3], err0[:, :3]))
                               / s.continuation_step,
                               np.sqrt(np.einsum("bi,bi->b", err0[:, 3:], err0[:, 3:]))
                               / (4.0 * s.continuation_step))).astype(int)
    sub = np.flatnonzero(n_sub > 1)
    if len(sub):
        R_c, p_c, _, _ = bk.fk(q[sub])
        for i in range(1, int(n_sub.max())):
            k = np.flatnonzero(n_sub[sub] > i)
            a = sub[k]
            dR, dp = exp6(err0[a] * (i / n_sub[a])[:, None])
            R_i = R_c[k] @ dR
            p_i = p_c[k] + np.einsum("bij,bj->bi", R_c[k], dp)
            e_i, J_i, _, _ = bk.evaluate(st.q[a], R_i, p_i)
            qa = st.step(bk, a, bk.null_gradient(st.q[a], s.null_gain), e_i, J_i)
            e_i, J_i, _, _ = bk.evaluate(qa, R_i, p_i)
            # the second correction toward this pose (its error at the new q is not needed:
            # the next pose's, or the target's, is evaluated there)
            st.step(bk, a, bk.null_gradient(st.q[a], s.null_gain), e_i, J_i)
            it[a] += 2
        st.evaluate(bk, sub, R_t[sub], p_t[sub])
    # Gauss-Newton until the inner tolerance, the iteration budget or a stall
    best = np.full(B, np.inf)
    since = np.zeros(B, dtype=int)
    a = np.arange(B)
    while True:
        a = a[(it[a] < s.pose_iters) & ~bk.within(st.pos[a], st.rot[a], inner=True)]
        if not len(a):
            break
        st.step(bk, a, bk.null_gradient(st.q[a], s.null_gain))
        st.evaluate(bk, a, R_t[a], p_t[a])
        it[a] += 1
        cost = st.pos[a] + 0.1 * st.rot[a]
        better = cost < 0.95 * best[a]
        best[a] = np.where(better, cost, best[a])
        since[a] = np.where(better, 0, since[a] + 1)
        a = a[since[a] < s.stall_iters]
    ok = bk.within(st.pos, st.rot)
    # Polish the converged ones along the self-motion manifold, keep the largest margin seen
    out_q, out_pos, out_rot, out_J = st.q.copy(), st.pos.copy(), st.rot.copy(), st.J.copy()
    margin_of = lambda qq: np.minimum(qq - bk.lo, bk.hi - qq).min(axis=1)  # noqa: E731
    best_margin = margin_of(st.q)
    since = np.zeros(B, dtype=int)
    saved = (st.blocked.copy(), st.saturated.copy(), st.sigma.copy())
    a = np.flatnonzero(ok)
    for _ in range(s.polish_iters):
        if not len(a):
            break
        z = bk.null_gradient(st.q[a], 5.0 * s.null_gain)
        big = np.abs(z).max(axis=1)
        z *= np.where(big > s.max_null_step, s.max_null_step / np.maximum(big, 1e-300), 1.0)[:, None]
        st.step(bk, a, z)
        st.evaluate(bk, a, R_t[a], p_t[a])
        c = a
        for _ in range(3):
            c = c[~bk.within(st.pos[c], st.rot[c], inner=True)]
            if not len(c):
                break
            st.step(bk, c, np.zeros((len(c), 7)))
            st.evaluate(bk, c, R_t[c], p_t[c])
        a = a[bk.within(st.pos[a], st.rot[a])]
        m = margin_of(st.q[a])
        up = m > best_margin[a] + 1e-4
        u = a[up]
        out_q[u], out_pos[u], out_rot[u], out_J[u] = st.q[u], st.pos[u], st.rot[u], st.J[u]
        best_margin[u] = m[up]
        since[a] = np.where(up, 0, since[a] + 1)
        a = a[since[a] < 5]
    blocked, saturated, sigma = saved
    return BatchSolve(out_q, ok, out_pos, out_rot, blocked, saturated, sigma, out_J)
