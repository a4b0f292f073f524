"""Proofs that no configuration within the joint limits holds a TCP pose: the shoulder seen
from the last joint, and the elbow's and the wrist's joints searched as intervals.

An arm whose first three joints' axes pass through one point ``s`` (the shoulder; the
Panda's and the FR3's do: :func:`axis_ik.arm_chain` checks it) keeps ``s`` at fixed
coordinates ``sigma`` in the frame of the third joint after its rotation, whatever the
first three angles. Going back from the TCP pose ``T`` through the last joints instead:

    J6' = T tcp^-1                                   (the last joint's frame, after it turns)
    v   = J6'^-1 s                                   (the shoulder seen from there)
    u(q4, q5, q6) = P4 R4(q4) P5 R5(q5) P6 R6(q6) v  (the shoulder seen from the elbow's
                                                      frame after it turns; 0-based joints)

with ``Pk`` the joint placements and ``Rk`` the rotations about their axes. A configuration
holding ``T`` therefore has ``u = R3(-q3) P3^-1 sigma`` for its elbow angle ``q3``: ``u``
lies on an arc about the elbow's axis (a circle, cut by the elbow's limits). That is 3
equations in the 4 angles of the elbow and the wrist, **with their limits**, and no other
assumption (the first three joints' limits are left out: a relaxation, so a pose it rules
out is out of reach, not the converse). It only needs ``v``: three numbers per pose.

:func:`prove_unreachable` searches the wrist's three angles as boxes (branch and bound)
for every pose at once: over a box of half widths ``h``, ``u`` moves at most

    rho = r6 h6 + r5' h5 + r4' h4

from its value at the centre (the point rotated by joint ``k`` is at most ``rk'`` from its
axis: its distance at the centre plus how far the joints after it moved it; a turn by
``t`` moves a point at distance ``r`` from the axis by at most ``r |t|``). A box whose
centre's ``u`` is farther than ``rho + slack`` from the elbow's arc holds no solution of
any pose whose ``v`` is within ``slack`` of this one (the map from ``v`` to ``u`` is rigid
for fixed angles); the others are halved along their widest contribution until every box
is gone (proven), or one is within :data:`TOLERANCE` of the arc (its movement bound or its
centre's distance beyond the slack; not proven: a solution may exist there), or the boxes
evaluated for the pose would exceed :data:`BUDGET` (not proven).

The distance from a point to the arc is exact: on the circle's angular range it is the
distance to the circle, beyond it the distance to the nearer end (a point's distance to the
points of a circle grows with the angle between them, up to half a turn).

Units: m, rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .axis_ik import ArmChain

__all__ = ["BUDGET", "TOLERANCE", "ReachProof", "pose_slack", "prove_unreachable",
           "shoulder_in_last_frame"]

#: A box whose movement bound ``rho`` is below this and still reaches the arc leaves the
#: pose unproven (m).
TOLERANCE = 1e-3
#: Most boxes evaluated for one pose; beyond it the pose is left unproven.
BUDGET = 20000
#: Initial boxes along the wrist's three joints (the last three).
START = (6, 4, 6)
#: Levels of halving at most.
MAX_LEVELS = 60


@dataclass(frozen=True, eq=False)
class ReachProof:
    """Result of :func:`prove_unreachable`.

    Attributes:
        proven: (N,) bool: no configuration with the elbow's and the wrist's angles within
            their limits holds the pose, nor any pose whose ``v`` is within its slack.
        applies: Whether the chain has the structure the proof needs (seven joints, the
            first three axes through the shoulder); when not, nothing is proven.
        boxes: (N,) boxes evaluated per pose (the cost).
        closest: (N,) for poses not proven, the residual at the centre of the box that
            stopped the search (m; a solution may lie there); nan for proven poses.
    """

    proven: np.ndarray
    applies: bool
    boxes: np.ndarray
    closest: np.ndarray


def pose_slack(chain: ArmChain, T: np.ndarray, pos_tol: float, rot_tol: float) -> np.ndarray:
    """(N,) how far ``v`` (:func:`shoulder_in_last_frame`) moves when the TCP pose ``T``
    (N,4,4) is off by up to ``pos_tol`` (m) and ``rot_tol`` (rad): ``v`` is the shoulder seen
    from the TCP (at ``|s - p|``) carried rigidly to the last joint, so at most
    ``pos_tol + |s - p| rot_tol``. The slack that makes a proof cover every configuration
    an inverse kinematics with those tolerances would accept."""
    T = np.asarray(T, dtype=float).reshape(-1, 4, 4)
    return pos_tol + np.linalg.norm(T[:, :3, 3] - np.asarray(chain.shoulder), axis=1) * rot_tol


def _rot(axis: int, q: np.ndarray) -> np.ndarray:
    """(N,3,3) rotations by ``q`` (N,) about coordinate axis ``axis`` (0 x, 1 y, 2 z), in the
    convention of :func:`axis_ik.chain_fk`."""
    q = np.asarray(q, dtype=float)
    c, s = np.cos(q), np.sin(q)
    R = np.zeros(q.shape + (3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3
    R[..., axis, axis] = 1.0
    R[..., i, i] = c
    R[..., j, j] = c
    R[..., j, i] = s
    R[..., i, j] = -s
    return R


@dataclass(frozen=True, eq=False)
class _Structure:
    applies: bool
    w0: np.ndarray  # the shoulder in the elbow's frame before it turns (the arc at q3 = 0)
    lo: np.ndarray  # (4,) limits of joints 3..6
    hi: np.ndarray


_STRUCTURES: dict[int, tuple[ArmChain, _Structure]] = {}


def _structure(chain: ArmChain) -> _Structure:
    hit = _STRUCTURES.get(id(chain))
    if hit is not None and hit[0] is chain:
        return hit[1]
    from .axis_ik import chain_fk

    P = np.asarray(chain.placements, dtype=float)
    applies = len(P) == 7
    w0 = np.zeros(3)
    if applies:
        _, _, o, a = chain_fk(chain, np.zeros((1, 7)))
        s = np.asarray(chain.shoulder, dtype=float)
        applies = all(np.linalg.norm(np.cross(s - o[0, k], a[0, k])) < 1e-9 for k in range(3))
        J2 = P[0] @ P[1] @ P[2]  # the third joint's frame at q = 0 (after it turns: q2 = 0)
        sigma = np.linalg.solve(J2, np.r_[s, 1.0])[:3]
        P3i = np.linalg.inv(P[3])
        w0 = P3i[:3, :3] @ sigma + P3i[:3, 3]
    st = _Structure(applies, w0, np.asarray(chain.q_min, float)[3:].copy(),
                    np.asarray(chain.q_max, float)[3:].copy())
    _STRUCTURES[id(chain)] = (chain, st)
    return st


def shoulder_in_last_frame(chain: ArmChain, T: np.ndarray) -> np.ndarray:
    """(N,3) ``v``: the shoulder in the last joint's frame after it turns, for TCP poses
    ``T`` (N,4,4) (world)."""
    T = np.asarray(T, dtype=float).reshape(-1, 4, 4)
    J6 = T @ np.linalg.inv(np.asarray(chain.tcp, dtype=float))
    d = np.asarray(chain.shoulder, dtype=float) - J6[:, :3, 3]
    return np.einsum("nji,nj->ni", J6[:, :3, :3], d)


def _arc_distance(u: np.ndarray, w0: np.ndarray, axis: int, lo: float, hi: float) -> np.ndarray:
    """(N,) distance from the points ``u`` (N,3) to the arc ``{R(-t) w0 : t in [lo, hi]}`` of
    rotations about coordinate axis ``axis``."""
    i, j = (axis + 1) % 3, (axis + 2) % 3
    r_u, r0 = np.hypot(u[:, i], u[:, j]), float(np.hypot(w0[i], w0[j]))
    dh = u[:, axis] - w0[axis]
    phi_u = np.arctan2(u[:, j], u[:, i])
    phi0 = float(np.arctan2(w0[j], w0[i]))
    start = phi0 - hi  # the arc's angles run over [phi0 - hi, phi0 - lo]
    span = hi - lo
    inside = np.mod(phi_u - start, 2 * np.pi) <= span
    ring = np.hypot(r_u - r0, dh)
    ends = []
    for t in (lo, hi):
        e = _rot(axis, np.array([-t]))[0] @ w0
        ends.append(np.linalg.norm(u - e, axis=1))
    return np.where(inside, ring, np.minimum(ends[0], ends[1]))


def _turn(x: list, axis: int, q: np.ndarray) -> list:
    """The points ``x`` (three coordinate arrays) turned by ``q`` about coordinate axis
    ``axis`` (the convention of :func:`_rot`)."""
    i, j = (axis + 1) % 3, (axis + 2) % 3
    c, s = np.cos(q), np.sin(q)
    out = list(x)
    out[i] = c * x[i] - s * x[j]
    out[j] = s * x[i] + c * x[j]
    return out


def _place(M: np.ndarray, x: list) -> list:
    """``M`` (4,4) applied to the points ``x`` (three coordinate arrays)."""
    return [M[r, 0] * x[0] + M[r, 1] * x[1] + M[r, 2] * x[2] + M[r, 3] for r in range(3)]


def _off_axis(x: list, axis: int) -> np.ndarray:
    """Distances of the points ``x`` (three coordinate arrays) from coordinate axis
    ``axis``."""
    return np.hypot(x[(axis + 1) % 3], x[(axis + 2) % 3])


def _forward(P, ax, c: np.ndarray, v: np.ndarray):
    """``u`` (M,3) at the wrist angles ``c`` (M,3) (joints 4, 5, 6) for the shoulders ``v``
    (M,3), and the distances of the points joints 5 and 4 turn from their axes (M,)."""
    x = _place(P[6], _turn([v[:, 0], v[:, 1], v[:, 2]], ax[6], c[:, 2]))
    d5 = _off_axis(x, ax[5])
    x = _place(P[5], _turn(x, ax[5], c[:, 1]))
    d4 = _off_axis(x, ax[4])
    x = _place(P[4], _turn(x, ax[4], c[:, 0]))
    return np.stack(x, axis=1), d5, d4


#: Gauss-Newton iterations of the local search for a solution (the early exit).
LOCAL_ITERATIONS = 8
#: The local search runs at every third level up to this one (seed 1's t0165: of 920
#: searches, those at levels 1, 4, 7 and 10 found 2645, 350, 336 and 53 solutions, the 116
#: after them 2).
LOCAL_LEVELS = 10


def _local_solution(P, ax, st: _Structure, c: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(M,) the least distance of ``u`` from the elbow's arc met by a few Gauss-Newton steps
    from ``c`` (M,3) within the wrist's limits: a search that finds solutions (a pose whose
    value is within the tolerance is not proven), never a bound."""
    lo, hi = st.lo[1:], st.hi[1:]
    q = c.copy()
    M = len(q)
    best = np.full(M, np.inf)
    eps = 1e-6
    v4 = np.tile(v, (4, 1))
    for _ in range(LOCAL_ITERATIONS):
        # ``u`` at ``q`` and at ``q`` moved by ``eps`` along each joint, in one evaluation
        dq = np.tile(q, (4, 1))
        for k in range(3):
            dq[(k + 1) * M:(k + 2) * M, k] += eps
        u4 = _forward(P, ax, dq, v4)[0]
        u = u4[:M]
        d = _arc_distance(u, st.w0, ax[3], float(st.lo[0]), float(st.hi[0]))
        best = np.minimum(best, d)
        target = _arc_nearest(u, st.w0, ax[3], float(st.lo[0]), float(st.hi[0]))
        J = np.empty((M, 3, 3))
        for k in range(3):
            J[:, :, k] = (u4[(k + 1) * M:(k + 2) * M] - u) / eps
        e = target - u
        JT = np.transpose(J, (0, 2, 1))
        A = JT @ J + 1e-6 * np.eye(3)
        step = np.linalg.solve(A, np.einsum("nij,nj->ni", JT, e)[..., None])[..., 0]
        step = np.clip(step, -0.3, 0.3)
        q = np.clip(q + step, lo, hi)
    u, _, _ = _forward(P, ax, q, v)
    return np.minimum(best, _arc_distance(u, st.w0, ax[3], float(st.lo[0]), float(st.hi[0])))


def _arc_nearest(u: np.ndarray, w0: np.ndarray, axis: int, lo: float, hi: float) -> np.ndarray:
    """(N,3) the point of the arc of :func:`_arc_distance` nearest to each of ``u``."""
    i, j = (axis + 1) % 3, (axis + 2) % 3
    r0 = float(np.hypot(w0[i], w0[j]))
    phi_u = np.arctan2(u[:, j], u[:, i])
    phi0 = float(np.arctan2(w0[j], w0[i]))
    start, span = phi0 - hi, hi - lo
    off = np.mod(phi_u - start, 2 * np.pi)
    # beyond the arc: the nearer end (by angle, on the circle's far side the farther one)
    off = np.where(off <= span, off, np.where(off - span < 2 * np.pi - off, span, 0.0))
    phi = start + off
    out = np.empty_like(u)
    out[:, axis] = w0[axis]
    out[:, i] = r0 * np.cos(phi)
    out[:, j] = r0 * np.sin(phi)
    return out


def prove_unreachable(chain: ArmChain, T: np.ndarray, slack=0.0, tolerance: float = TOLERANCE,
                      budget: int = BUDGET) -> ReachProof:
    """Which TCP poses ``T`` (N,4,4) no configuration within the elbow's and the wrist's joint
    limits holds, even with ``v`` (:func:`shoulder_in_last_frame`) moved by up to ``slack``
    (m; scalar or (N,)) (module docstring). Deterministic."""
    T = np.asarray(T, dtype=float).reshape(-1, 4, 4)
    N = len(T)
    slack = np.broadcast_to(np.asarray(slack, dtype=float), (N,)).copy()
    st = _structure(chain)
    if not st.applies or N == 0:
        return ReachProof(np.zeros(N, dtype=bool), st.applies, np.zeros(N, dtype=int),
                          np.full(N, np.nan))
    P = np.asarray(chain.placements, dtype=float)
    ax = [int(a) for a in chain.axes]
    v = shoulder_in_last_frame(chain, T)
    lo, hi = st.lo[1:], st.hi[1:]  # joints 4, 5, 6
    # the starting boxes: a grid over the three wrist joints, for every pose
    edges = [np.linspace(lo[k], hi[k], START[k] + 1) for k in range(3)]
    cen = [0.5 * (e[1:] + e[:-1]) for e in edges]
    g = np.stack(np.meshgrid(*cen, indexing="ij"), axis=-1).reshape(-1, 3)
    h0 = np.array([(hi[k] - lo[k]) / (2 * START[k]) for k in range(3)])
    who = np.repeat(np.arange(N), len(g))
    c = np.tile(g, (N, 1))
    h = np.tile(h0, (len(c), 1))
    unproven = np.zeros(N, dtype=bool)
    closest = np.full(N, np.nan)
    boxes = np.zeros(N, dtype=int)
    r6_all = _off_axis([v[:, 0], v[:, 1], v[:, 2]], ax[6])
    arc = (st.w0, ax[3], float(st.lo[0]), float(st.hi[0]))
    for level in range(MAX_LEVELS):
        if not len(c):
            break
        boxes += np.bincount(who, minlength=N)
        u, d5, d4 = _forward(P, ax, c, v[who])
        r6 = r6_all[who]
        r5 = d5 + r6 * h[:, 2]
        r4 = d4 + r6 * h[:, 2] + r5 * h[:, 1]
        parts = np.stack([r4 * h[:, 0], r5 * h[:, 1], r6 * h[:, 2]], axis=1)
        rho = parts.sum(axis=1)
        d = _arc_distance(u, *arc)
        keep = d <= rho + slack[who] + 1e-9
        # a box this small that still reaches the arc, or a centre within the slack and the
        # tolerance of it: a solution may be there
        stuck = keep & ((rho <= tolerance) | (d <= slack[who] + tolerance))
        if level % 3 == 1 and level <= LOCAL_LEVELS and keep.any():
            # a few Gauss-Newton steps from each pose's most promising box: a pose with a
            # solution (within its slack) stops here instead of at the tolerance
            kk = np.flatnonzero(keep)
            order = np.lexsort((d[kk] - rho[kk], who[kk]))
            kk = kk[order]
            firsts = kk[np.r_[True, who[kk][1:] != who[kk][:-1]]]
            local = _local_solution(P, ax, st, c[firsts], v[who[firsts]])
            near = local <= slack[who[firsts]] + tolerance
            stuck[firsts[near]] = True
            d[firsts[near]] = np.minimum(d[firsts[near]], local[near])
        if stuck.any():
            n_st = who[stuck]
            new = ~unproven[n_st]
            m = np.full(N, np.inf)
            np.minimum.at(m, n_st[new], d[stuck][new])
            hit = np.isfinite(m)
            closest[hit] = m[hit]
            unproven |= hit
        keep &= ~unproven[who]
        over = boxes + 2 * np.bincount(who[keep], minlength=N) > budget
        over &= ~unproven
        if over.any():
            m = np.full(N, np.inf)
            sel = keep & over[who]
            np.minimum.at(m, who[sel], d[sel])
            closest[over] = m[over]
            unproven |= over
            keep &= ~unproven[who]
        c, h, who, parts = c[keep], h[keep], who[keep], parts[keep]
        if not len(c):
            break
        # halve each box along the joint whose turn moves u most
        k = np.argmax(parts, axis=1)
        rows = np.arange(len(c))
        h = h.copy()
        h[rows, k] *= 0.5
        c1, c2 = c.copy(), c.copy()
        c1[rows, k] -= h[rows, k]
        c2[rows, k] += h[rows, k]
        c = np.concatenate([c1, c2])
        h = np.concatenate([h, h])
        who = np.concatenate([who, who])
    else:
        unproven[np.unique(who)] = True
    proven = ~unproven
    return ReachProof(proven, True, boxes, np.where(proven, np.nan, closest))
