"""The arm as a numpy revolute chain, and a batched 5-D inverse kinematics on it.

:func:`arm_chain` takes the arm's serial chain of revolute joints from the Pinocchio
model (the joint placements, with the base already placed) and true bounds of its
reach (:func:`arm_reaches`); :func:`chain_fk` is the
forward kinematics of a batch of configurations as a numpy product over that chain
(checked against Pinocchio in the tests), so that thousands of restarts cost a few
milliseconds per iteration. :func:`solve_axis_batch` / :func:`solve_axis` solve the 5-D
target of a grasp whose rotation about the closing line is free (TCP position and the
direction of ``y_tcp``) by damped least squares within the joint limits, from
deterministic random restarts. Used by the certificate (:mod:`.certify`) and the
batched reach checks (:mod:`.reach`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "AXIS_TOL",
    "POS_TOL",
    "ArmChain",
    "AxisSolution",
    "StallWatch",
    "arm_chain",
    "arm_reaches",
    "chain_fk",
    "circle_out_of_reach",
    "limited_step",
    "solve_axis",
    "solve_axis_batch",
    "wrist_circle",
]

#: Largest TCP position error of a converged 5-D solution (m).
POS_TOL = 1e-3
#: Largest angle between ``y_tcp`` and the target axis of a converged solution (rad).
AXIS_TOL = 0.01
#: Length (m) that weighs an axis error (rad) against a position error in the least squares.
AXIS_WEIGHT = 0.1
#: Gauss-Newton iterations of every restart, and of the cheap first probe of a sample.
ITERATIONS = 120
PROBE_ITERATIONS = 60
#: Largest joint step of one iteration (rad, infinity norm).
MAX_STEP = 0.5
#: Damping: ``lambda^2 = DAMP_MIN + DAMP_GAIN * |e|^2`` (Levenberg-Marquardt-like).
DAMP_MIN = 1e-6
DAMP_GAIN = 0.05
#: Largest TCP displacement (m) and axis turn (rad) one iteration aims at (keeps the
#: linearization valid).
MAX_POS_STEP = 0.1
MAX_AXIS_STEP = 0.5
#: Null-space pull of every joint toward mid-range (fraction of its offset per iteration).
NULL_GAIN = 0.1
#: An element whose error has not decreased by 1 % in this many iterations is dropped.
STALL_ITERATIONS = 25
#: A restart that ends this close (m, rad) without converging leaves the sample undecided
#: (not certified): near the boundary of the workspace convergence is slow, not impossible.
NEAR_POS = 5e-3
NEAR_AXIS = 0.05
#: Restarts solved in one batch (bounds the memory and allows stopping early).
CHUNK = 1024
_AXIS_INDEX = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}


@dataclass(frozen=True, eq=False)
class ArmChain:
    """The arm as a serial chain of revolute joints (world frame, base already placed).

    Attributes:
        placements: (7,4,4) placement of each joint in its parent joint's frame
            (the first one in the world).
        axes: (7,) index of each joint's rotation axis in its own frame (0 x, 1 y, 2 z).
        tcp: (4,4) placement of the TCP in the last joint's frame.
        q_min, q_max: (7,) joint limits (rad).
        q_home: (7,) the home configuration (rad).
        shoulder: (3,) origin of the first joint in the world; no joint moves it.
        reach: Upper bound of the TCP's distance from ``shoulder`` (m): ``wrist_reach``
            plus the TCP's distance from the last joint's origin (triangle inequality).
        wrist_reach: Upper bound of the last joint's origin's distance from ``shoulder``
            within the joint limits (m; :func:`arm_reaches`).
        penult_reach: The same for the origin of the joint before the last (m), which
            lies on a circle about the last joint's axis (:func:`wrist_circle`).
    """

    placements: np.ndarray
    axes: np.ndarray
    tcp: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    q_home: np.ndarray
    shoulder: np.ndarray
    reach: float
    wrist_reach: float = np.inf
    penult_reach: float = np.inf


@dataclass(frozen=True, eq=False)
class AxisSolution:
    """Result of :func:`solve_axis`.

    Attributes:
        ok: Some restart converged (position error < :data:`POS_TOL`, axis error
            < :data:`AXIS_TOL`).
        q: (7,) the converged configuration, else the restart with the smallest error.
        pos_error: Its TCP position error (m).
        axis_error: Its angle between ``y_tcp`` and the target axis (rad).
        restarts: Starting configurations tried.
    """

    ok: bool
    q: np.ndarray
    pos_error: float
    axis_error: float
    restarts: int


def arm_chain(robot) -> ArmChain:
    """The batched-kinematics description of ``robot``'s arm (a :class:`robots.Robot`).

    Raises:
        ValueError: When the arm is not a chain of x/y/z revolute joints ending at the TCP
            frame (the evidence names the joint).
    """
    model = robot.model
    jids = [model.getJointId(n) for n in robot.arm_joint_names]
    for k, j in enumerate(jids):
        kind = model.joints[j].shortname()
        if kind not in _AXIS_INDEX:
            raise ValueError(f"{model.names[j]} is a {kind}, not an x/y/z revolute joint")
        parent = jids[k - 1] if k else 0
        if model.parents[j] != parent:
            raise ValueError(f"{model.names[j]}'s parent is joint {model.parents[j]}, not {parent}")
    frame = model.frames[robot.tcp_frame_id]
    if frame.parentJoint != jids[-1]:
        raise ValueError(f"TCP frame {frame.name} is not attached to {model.names[jids[-1]]}")
    placements = np.array([model.jointPlacements[j].homogeneous for j in jids])
    tcp = np.array(frame.placement.homogeneous)
    axes = np.array([_AXIS_INDEX[model.joints[j].shortname()] for j in jids])
    q_min = np.asarray(robot.q_min, dtype=float).copy()
    q_max = np.asarray(robot.q_max, dtype=float).copy()
    r6, r7 = arm_reaches(placements, axes, q_min, q_max)
    return ArmChain(
        placements=placements,
        axes=axes,
        tcp=tcp,
        q_min=q_min,
        q_max=q_max,
        q_home=np.asarray(robot.spec.q_home, dtype=float).copy(),
        shoulder=placements[0, :3, 3].copy(),
        reach=r7 + float(np.linalg.norm(tcp[:3, 3])),
        wrist_reach=r7,
        penult_reach=r6,
    )


#: Grid step (rad) of :func:`arm_reaches`'s search over the elbow joint.
REACH_GRID = 1e-3


def arm_reaches(placements: np.ndarray, axes: np.ndarray, q_min: np.ndarray,
                q_max: np.ndarray) -> tuple[float, float]:
    """``(penult, wrist)``: upper bounds of the distances of the origins of the joint before
    the last and of the last joint from the first joint's origin (the shoulder ``s``) over
    every configuration within the joint limits (m). Cached per chain.

    The triangle inequality over the joint offsets (0.879 m for the Panda's last joint)
    ignores that an arm's offsets do not all line up: the Panda's elbow offsets (0.0825 m
    out and back) cancel, and its elbow does not straighten within its limits. Tighter, and
    still bounds:

    * a joint whose rotation axis passes through ``s`` moves every later point on a circle
      about a line through ``s``: its distance from ``s`` does not change. The first joints
      whose axes all pass through ``s`` (checked on the chain; the Panda's first three)
      are such; they rotate the rest of the chain rigidly about such lines, so the property
      holds at every configuration;
    * the next joint ``m`` (the Panda's elbow) moves the next joint's origin ``o`` by
      at most ``L = |offset|`` per radian (its distance from the axis), so the largest
      ``|o - s|`` over ``[q_min[m], q_max[m]]`` is at most its largest on a grid of step
      ``h`` (:data:`REACH_GRID`) plus ``L h / 2``;
    * the offsets after ``o`` add at most their lengths (the triangle inequality): up to the
      joint before the last for ``penult``, the last offset too for ``wrist``.

    For the Panda this gives 0.7196 and 0.8076 m; Pinocchio's own largest, over random
    configurations polished by a bounded optimizer, 0.7193 and 0.8074 m (the tests). Never
    more than the triangle inequality's bounds."""
    P = np.asarray(placements, dtype=float)
    key = (P.tobytes(), np.asarray(axes).tobytes(), np.asarray(q_min, float).tobytes(),
           np.asarray(q_max, float).tobytes())
    if key not in _REACHES:
        _REACHES[key] = _compute_reaches(P, axes, q_min, q_max)
    return _REACHES[key]


_REACHES: dict[tuple, tuple[float, float]] = {}


def _compute_reaches(P: np.ndarray, axes, q_min, q_max) -> tuple[float, float]:
    n = len(P)
    triangle = float(sum(np.linalg.norm(P[k, :3, 3]) for k in range(1, n)))
    last = float(np.linalg.norm(P[n - 1, :3, 3]))
    chain = ArmChain(P, np.asarray(axes), np.eye(4), np.asarray(q_min), np.asarray(q_max),
                     np.zeros(n), P[0, :3, 3].copy(), np.inf)
    _, _, o, a = chain_fk(chain, np.zeros((1, n)))
    s = o[0, 0]
    m = 0
    while m < n and np.linalg.norm(np.cross(s - o[0, m], a[0, m])) < 1e-9:
        m += 1
    if m >= n - 2:  # the joint before the last moves only about lines through the shoulder
        penult = float(np.linalg.norm(o[0, n - 2] - s)) + 1e-9
    else:
        qm = np.arange(float(q_min[m]), float(q_max[m]) + REACH_GRID, REACH_GRID)
        qm = np.minimum(qm, float(q_max[m]))
        Q = np.zeros((len(qm), n))
        Q[:, m] = qm
        _, _, o, _ = chain_fk(chain, Q)
        g = np.linalg.norm(o[:, m + 1] - s, axis=1)
        L = float(np.linalg.norm(P[m + 1, :3, 3]))
        after = float(sum(np.linalg.norm(P[k, :3, 3]) for k in range(m + 2, n - 1)))
        penult = float(g.max()) + L * REACH_GRID / 2 + after + 1e-9
    return min(triangle - last, penult), min(triangle, penult + last)


def wrist_circle(chain: ArmChain) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Where the joint before the last can be, seen from the TCP: ``(o, a, c, r)``, the last
    joint's origin ``o`` and unit axis ``a`` in the TCP frame; the origin of the joint
    before it lies on the circle of radius ``r`` about that axis, centred at ``o + c a``
    (the last joint turns the offset between them about its own axis; which point of the
    circle depends on the last joint's angle)."""
    R, t = chain.tcp[:3, :3], chain.tcp[:3, 3]
    o = -R.T @ t
    e = np.zeros(3)
    e[int(chain.axes[-1])] = 1.0
    a = R.T @ e
    Rp, tp = chain.placements[-1][:3, :3], chain.placements[-1][:3, 3]
    v = -Rp.T @ tp  # the joint before's origin from the last's, in the last's frame at 0
    c = float(v @ e)
    return o, a, c, float(np.linalg.norm(v - c * e))


def circle_out_of_reach(chain: ArmChain, o_w: np.ndarray, a_w: np.ndarray,
                        slack) -> np.ndarray:
    """(N,) bool: every point of the circle where the joint before the last would be
    (:func:`wrist_circle`; last joint's origin ``o_w`` (N,3), unit axis ``a_w`` (N,3), world)
    is farther from the shoulder than :attr:`ArmChain.penult_reach` by more than ``slack``
    (m; scalar or (N,)): no configuration within the joint limits holds that pose. The
    circle's nearest point to a point ``w`` off-centre by ``d_par`` along the axis and
    ``d_perp`` across is ``sqrt((d_perp - r)^2 + d_par^2)`` away."""
    _, _, c, r = wrist_circle(chain)
    o_w, a_w = np.asarray(o_w, dtype=float), np.asarray(a_w, dtype=float)
    w = chain.shoulder - (o_w + c * a_w)
    d_par = np.einsum("...i,...i->...", w, a_w)
    d_perp = np.linalg.norm(w - d_par[..., None] * a_w, axis=-1)
    near = np.sqrt((d_perp - r) ** 2 + d_par ** 2)
    return near - slack > chain.penult_reach + 1e-9


def chain_fk(chain: ArmChain, q: np.ndarray):
    """Batched forward kinematics of the TCP.

    Args:
        chain: The arm.
        q: (B,7) configurations (rad).

    Returns:
        ``(R (B,3,3), p (B,3), origins (B,7,3), axes (B,7,3))``: the TCP's world rotation
        and position, and each joint's world origin and unit rotation axis.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    B, n = q.shape
    R = np.broadcast_to(np.eye(3), (B, 3, 3)).copy()
    p = np.zeros((B, 3))
    origins = np.empty((B, n, 3))
    axes = np.empty((B, n, 3))
    c, s = np.cos(q), np.sin(q)
    for k in range(n):
        M = chain.placements[k]
        # R @ M for every element as one (3B,3) x (3,3) product
        p = p + (R.reshape(-1, 3) @ M[:3, 3]).reshape(B, 3)
        R = (R.reshape(-1, 3) @ M[:3, :3]).reshape(B, 3, 3)
        a = int(chain.axes[k])
        i, j = (a + 1) % 3, (a + 2) % 3
        origins[:, k] = p
        axes[:, k] = R[:, :, a]
        ci, cj = R[:, :, i], R[:, :, j]  # (views: both new columns are made before either is written)
        ck, sk = c[:, k, None], s[:, k, None]
        new_i = ck * ci + sk * cj
        R[:, :, j] = ck * cj - sk * ci
        R[:, :, i] = new_i
    p = p + (R.reshape(-1, 3) @ chain.tcp[:3, 3]).reshape(B, 3)
    R = (R.reshape(-1, 3) @ chain.tcp[:3, :3]).reshape(B, 3, 3)
    return R, p, origins, axes


def _errors(chain, q, p_t, u_t):
    """Position error (B,3), axis rotation vector (B,3), their norms, and the FK."""
    R, p, origins, axes = chain_fk(chain, q)
    y = R[:, :, 1]
    e_p = p_t - p
    cr = np.cross(y, u_t)
    sn = np.linalg.norm(cr, axis=1)
    ang = np.arctan2(sn, np.einsum("bi,bi->b", y, u_t))
    # y antiparallel to u (sn = 0, ang = pi): turn about any axis perpendicular to y.
    perp = np.cross(y, np.where(np.abs(y[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    axis = np.where((sn > 1e-12)[:, None], cr, perp)
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    e_a = axis * ang[:, None]
    return e_p, e_a, np.linalg.norm(e_p, axis=1), ang, (y, p, origins, axes)


def _dls(J, e, z=None):
    """Damped least squares ``J^+ e + (I - J^+ J) z`` with ``J^+ = J^T (J J^T + lambda^2 I)^-1``."""
    lam2 = DAMP_MIN + DAMP_GAIN * np.einsum("bi,bi->b", e, e)
    A = J @ J.transpose(0, 2, 1) + lam2[:, None, None] * np.eye(J.shape[1])
    if z is None:
        return np.einsum("bji,bj->bi", J, np.linalg.solve(A, e[:, :, None])[:, :, 0])
    r = e - np.einsum("bij,bj->bi", J, z)
    return z + np.einsum("bji,bj->bi", J, np.linalg.solve(A, r[:, :, None])[:, :, 0])


def limited_step(J, e, z, q, lo, hi):
    """One damped least squares step of a batch from ``q`` (B,7) toward the task error ``e``
    (Jacobian ``J``, null-space motion ``z``) within the joint limits: the joints at a limit
    that the step would push beyond it are held (the step solved again without them), no
    joint moves more than ``MAX_STEP``, and the result is clipped to ``[lo, hi]``."""
    dq = _dls(J, e, z)
    blocked = ((q <= lo + 1e-12) & (dq < 0)) | ((q >= hi - 1e-12) & (dq > 0))
    if blocked.any():
        rows = blocked.any(axis=1)
        Jb = J[rows] * (~blocked[rows])[:, None, :]
        dq[rows] = _dls(Jb, e[rows], np.where(blocked[rows], 0.0, z[rows]))
    big = np.abs(dq).max(axis=1, keepdims=True)
    dq *= np.minimum(1.0, MAX_STEP / np.maximum(big, 1e-300))
    return np.clip(q + dq, lo, hi)


class StallWatch:
    """Which elements of a batched iterative solve go on (:func:`solve_axis_batch`, and
    :func:`grasps.free_angle`'s angle-free solve): those not converged whose cost fell by
    1 % within the last ``stall`` iterations and, with ``groups`` ((B,) non-negative ints,
    the restarts of one target share a group), none of whose group has converged."""

    def __init__(self, n: int, stall: int, groups: np.ndarray | None = None):
        self.stall = stall
        self.best = np.full(n, np.inf)
        self.since = np.zeros(n, dtype=int)
        self.group = None if groups is None else np.asarray(groups, dtype=int)
        self.settled = (None if self.group is None
                        else np.zeros(int(self.group.max(initial=-1)) + 1, dtype=bool))

    def keep(self, alive: np.ndarray, cost: np.ndarray, conv: np.ndarray) -> np.ndarray:
        """(A,) bool over the ``alive`` elements (indices into the batch) with ``cost`` and
        ``conv`` (converged) this iteration: which go on."""
        better = cost < 0.99 * self.best[alive]
        self.best[alive] = np.where(better, cost, self.best[alive])
        self.since[alive] = np.where(better, 0, self.since[alive] + 1)
        keep = ~conv & (self.since[alive] < self.stall)
        if self.group is not None:
            self.settled[self.group[alive[conv]]] = True
            keep &= ~self.settled[self.group[alive]]
        return keep


def solve_axis_batch(chain: ArmChain, p_target: np.ndarray, u_target: np.ndarray,
                     q0: np.ndarray, iterations: int = ITERATIONS, stop_at_first: bool = True,
                     groups: np.ndarray | None = None):
    """5-D inverse kinematics for a batch: TCP at ``p_target``, ``y_tcp`` along ``u_target``.

    Gauss-Newton with Levenberg-Marquardt-like damping on the stacked error
    ``[p_t - p; w * theta * (y x u)/|y x u|]`` (``w`` = :data:`AXIS_WEIGHT`, each part
    capped at :data:`MAX_POS_STEP` / :data:`MAX_AXIS_STEP` per iteration) with the Jacobian
    ``[J_v; w (I - y y^T) J_w]`` (a rotation about ``y`` does not move ``y``), plus a weak
    pull to mid-range in the null space. Joints on a limit that the step pushes further
    out are removed from the step; every configuration stays within the limits. An
    element whose error has not decreased by 1 % in :data:`STALL_ITERATIONS` iterations
    sits in a local minimum (almost always against a joint limit) and is dropped.

    Args:
        chain: The arm.
        p_target: (B,3) TCP positions (world, m).
        u_target: (B,3) unit target directions of ``y_tcp`` (world).
        q0: (B,7) starting configurations (clipped to the limits).
        iterations: Largest number of iterations per element.
        stop_at_first: Return as soon as one element has converged.
        groups: (B,) non-negative ints: the restarts of one target share a group, and the
            other restarts of a group stop when one of them converges.

    Returns:
        ``(q (B,7), pos_error (B,), axis_error (B,), converged (B,) bool)``, each element
        as it was when it converged, stalled or ran out of iterations.
    """
    lo, hi = chain.q_min, chain.q_max
    mid, half = 0.5 * (hi + lo), 0.5 * (hi - lo)
    q_all = np.clip(np.array(q0, dtype=float, ndmin=2), lo, hi)
    P_all = np.broadcast_to(np.asarray(p_target, dtype=float), q_all[:, :3].shape)
    U_all = np.broadcast_to(np.asarray(u_target, dtype=float), q_all[:, :3].shape)
    B = q_all.shape[0]
    pos_all = np.full(B, np.inf)
    ang_all = np.full(B, np.inf)
    conv_all = np.zeros(B, dtype=bool)
    alive = np.arange(B)
    watch = StallWatch(B, STALL_ITERATIONS, groups)
    q = q_all
    for it in range(iterations + 1):
        p_t, u_t = P_all[alive], U_all[alive]
        e_p, e_a, pos, ang, (y, p, origins, axes) = _errors(chain, q, p_t, u_t)
        conv = (pos < POS_TOL) & (ang < AXIS_TOL)
        q_all[alive], pos_all[alive], ang_all[alive] = q, pos, ang
        conv_all[alive] = conv
        if it == iterations or (stop_at_first and conv.any()):
            break
        keep = watch.keep(alive, pos + AXIS_WEIGHT * ang, conv)
        if not keep.all():
            alive, q = alive[keep], q[keep]
            if alive.size == 0:
                break
            e_p, e_a, pos, ang = e_p[keep], e_a[keep], pos[keep], ang[keep]
            y, p, origins, axes = y[keep], p[keep], origins[keep], axes[keep]
        Jv = np.cross(axes, p[:, None, :] - origins).transpose(0, 2, 1)
        Jw = axes.transpose(0, 2, 1)
        Jw = Jw - y[:, :, None] * np.einsum("bi,bij->bj", y, Jw)[:, None, :]
        J = np.concatenate([Jv, AXIS_WEIGHT * Jw], axis=1)
        e_p = e_p * np.minimum(1.0, MAX_POS_STEP / np.maximum(pos, 1e-300))[:, None]
        e_a = e_a * np.minimum(1.0, MAX_AXIS_STEP / np.maximum(ang, 1e-300))[:, None]
        e = np.concatenate([e_p, AXIS_WEIGHT * e_a], axis=1)
        z = NULL_GAIN * (mid - q) / half
        q = limited_step(J, e, z, q, lo, hi)
    return q_all, pos_all, ang_all, conv_all


def _random_starts(chain: ArmChain, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    span = chain.q_max - chain.q_min
    return chain.q_min + 0.02 * span + rng.random((n, span.shape[0])) * 0.96 * span


def _starts(chain: ArmChain, restarts: int, seed: int, warm=()) -> np.ndarray:
    """Warm starts, then the home configuration, then ``restarts`` seeded random ones."""
    return np.vstack([np.asarray(w, dtype=float).reshape(1, -1) for w in warm]
                     + [chain.q_home[None, :], _random_starts(chain, restarts, seed)])


def solve_axis(chain: ArmChain, p: np.ndarray, u: np.ndarray, restarts: int = 16,
               seed: int = 0, both_signs: bool = False) -> AxisSolution:
    """Is ``y_tcp`` along ``u`` (or ``-u`` with ``both_signs``) at TCP position ``p`` reachable?

    From the home configuration and ``restarts`` seeded random configurations.
    """
    starts = _starts(chain, restarts, seed)
    us = [np.asarray(u, dtype=float) / np.linalg.norm(u)]
    if both_signs:
        us.append(-us[0])
    U = np.repeat(np.array(us), len(starts), axis=0)
    Q0 = np.tile(starts, (len(us), 1))
    P = np.broadcast_to(np.asarray(p, dtype=float), U.shape)
    q, pos, ang, conv = solve_axis_batch(chain, P, U, Q0)
    k = int(np.argmax(conv)) if conv.any() else int(np.argmin(pos + AXIS_WEIGHT * ang))
    return AxisSolution(bool(conv.any()), q[k].copy(), float(pos[k]), float(ang[k]), len(Q0))
