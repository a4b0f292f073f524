"""Batched reachability of many TCP poses at once: a cheap screen before the carry planner.

A grasp group has a few hundred grasp candidates (cells x approach angles x the pi
flip), and the carry planner (:mod:`carry`) costs a tenth of a second or more per
candidate. Most candidates that fail do so because some pose of their path cannot be
reached at all within the joint limits. This module answers "is this TCP pose
reachable?" for thousands of poses in one vectorized damped-least-squares solve over
the arm's kinematic chain (:func:`axis_ik.arm_chain` / :func:`axis_ik.chain_fk`), from a
few seeds each. The executive tries first the grasps whose key poses (pre-grasp,
grasp, points along the carry, retreat) all pass.

A pass is necessary, not sufficient, for a carry (the branches between the key poses
may not connect); a fail of the screen is a hint, not a proof (the seeds are few).

:func:`unreachable_certificate` is the same solve made exhaustive over a 15 deg grid of
approaches: at a sample of a segment, every grasp that could serve it (every cell of its
region, every approach about the closing line every 15 deg whose palm clears the object,
both closing signs) is tried from many seeds. It is a *sampled* search (the approach grid,
IK non-convergence, the table as a plane), so it is no certificate: grasps between the
samples can follow a segment that it finds none for (issue 26). Certificates are
:mod:`..motion.certificates`' check with the angle covered as a continuum
(:mod:`.free_angle`); :func:`reachable_cells` (the executive's widening) and
:func:`follow_grasps` (its follower tries) use this follow. Deterministic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics.axis_ik import arm_chain, chain_fk
from .hand_check import hand_points

__all__ = ["follow_grasps", "hand_clears_table", "hand_points", "reachable_cells",
           "reachable_poses", "rotation_error", "screen_seeds", "unreachable_certificate"]

POS_TOL = 1e-3  # m
ROT_TOL = 0.01  # rad
ITERATIONS = 40
DAMPING = 1e-3
MAX_STEP = 0.3  # rad, per iteration and joint
STALL = 8  # iterations without a 1 % decrease of the error before a seed is dropped


def screen_seeds(robot, n_random: int = 5, seed: int = 0) -> np.ndarray:
    """The seeds of a screen: home, home with the elbow and wrist turned, and random ones."""
    home = np.asarray(robot.spec.q_home, dtype=float)
    lo, hi = np.asarray(robot.q_min), np.asarray(robot.q_max)
    rng = np.random.default_rng(seed)
    rand = lo + 0.15 * (hi - lo) + rng.random((n_random, 7)) * 0.7 * (hi - lo)
    alt = home.copy()
    alt[[4, 6]] = -alt[[4, 6]] if np.any(alt[[4, 6]]) else [1.0, -1.0]
    return np.vstack([home, alt, rand])


def rotation_error(R: np.ndarray, R_t: np.ndarray) -> np.ndarray:
    """World-frame rotation error (B,3): the rotation vector ``theta * a`` of ``R_t R^T``.

    Its norm is the angle between the two orientations, zero only when they are equal. (The
    skew part alone, ``0.5 * sum_i r_i x rt_i = sin(theta) a``, also vanishes at a half turn:
    a pose turned by pi would pass for the target.) Near a half turn the axis comes from the
    symmetric part of ``R_e = R_t R^T``: ``(R_e + R_e^T) / 2 = cos(theta) I + (1 - cos(theta)) a a^T``.
    """
    a, b = R, R_t  # columns r_i, rt_i
    v = 0.5 * np.stack([
        (a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]).sum(axis=1),
        (a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]).sum(axis=1),
        (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum(axis=1)], axis=1)
    cos = np.clip(0.5 * (np.einsum("bij,bij->b", a, b) - 1.0), -1.0, 1.0)
    theta = np.arccos(cos)
    sin = np.sqrt(np.einsum("bi,bi->b", v, v))
    out = v * np.where(sin > 1e-9, theta / np.maximum(sin, 1e-12), 1.0)[:, None]
    far = cos < -0.9  # beyond about 154 deg: sin(theta) is small and its direction unsure
    if far.any():
        Re = np.einsum("bik,bjk->bij", b[far], a[far])  # R_t R^T
        sym = 0.5 * (Re + Re.transpose(0, 2, 1)) - cos[far][:, None, None] * np.eye(3)
        k = np.argmax(np.einsum("bii->bi", sym), axis=1)
        col = sym[np.arange(len(k)), :, k]
        axis = col / np.linalg.norm(col, axis=1, keepdims=True)
        sign = np.where(np.einsum("bi,bi->b", axis, v[far]) < 0, -1.0, 1.0)
        out[far] = (sign * theta[far])[:, None] * axis
    return out


def reachable_poses(robot, oMtcp: np.ndarray, seeds: np.ndarray | None = None,
                    iterations: int = ITERATIONS, stop_at_first: bool = False,
                    solutions: np.ndarray | None = None,
                    pose_seeds: np.ndarray | None = None) -> np.ndarray:
    """Which TCP poses have an IK solution within the joint limits (from one of the seeds).

    Args:
        robot: The :class:`robots.Robot`.
        oMtcp: (P,4,4) TCP poses in the world.
        seeds: (S,7) start configurations (default :func:`screen_seeds`).
        iterations: Damped least-squares iterations.
        stop_at_first: Return as soon as one pose is reached (the others stay False).
        solutions: Optional (P,7) array filled with the configuration that reached each
            reached pose (rows of the others are left as they are).
        pose_seeds: Optional (P,7) one more seed per pose (e.g. its solution at the previous
            sample of a path), tried with the common ones.

    Returns:
        (P,) bool: some seed converged to 1 mm / 0.01 rad.
    """
    chain = _chain(robot)
    poses = np.asarray(oMtcp, dtype=float).reshape(-1, 4, 4)
    seeds = screen_seeds(robot) if seeds is None else np.atleast_2d(seeds)
    P, S = len(poses), len(seeds)
    if P == 0:
        return np.zeros(0, dtype=bool)
    out = np.zeros(P, dtype=bool)
    # Farther than the arm reaches: no solve needed.
    near = np.linalg.norm(poses[:, :3, 3] - chain.shoulder, axis=1) <= chain.reach
    idx = np.flatnonzero(near)
    if not len(idx):
        return out
    R_t = np.repeat(poses[idx, :3, :3], S, axis=0)
    p_t = np.repeat(poses[idx, :3, 3], S, axis=0)
    q = np.tile(np.clip(seeds, chain.q_min, chain.q_max), (len(idx), 1))
    owner = np.repeat(idx, S)
    if pose_seeds is not None:
        own = np.asarray(pose_seeds, dtype=float)[idx]
        have = np.isfinite(own).all(axis=1)
        R_t = np.concatenate([poses[idx[have], :3, :3], R_t])
        p_t = np.concatenate([poses[idx[have], :3, 3], p_t])
        q = np.concatenate([np.clip(own[have], chain.q_min, chain.q_max), q])
        owner = np.concatenate([idx[have], owner])
    # The working set is compacted every iteration (no fancy indexing into full arrays).
    best = np.full(len(q), np.inf)
    since = np.zeros(len(q), dtype=int)
    eye6 = DAMPING * np.eye(6)
    for _ in range(iterations):
        if not len(q):
            break
        R, p, origins, axes = chain_fk(chain, q)
        e_p = p_t - p
        e_r = rotation_error(R, R_t)
        n_p = np.sqrt(np.einsum("bi,bi->b", e_p, e_p))
        n_r = np.sqrt(np.einsum("bi,bi->b", e_r, e_r))
        err = n_p + 0.1 * n_r
        better = err < 0.99 * best
        best = np.where(better, err, best)
        since = np.where(better, 0, since + 1)
        done = (n_p < POS_TOL) & (n_r < ROT_TOL)
        if done.any():
            out[owner[done]] = True
            if solutions is not None:
                solutions[owner[done]] = q[done]
            if stop_at_first:
                return out
        # every other seed of a pose already reached can stop too, and so can a seed
        # whose error has not fallen by 1 % in STALL iterations (a local minimum, almost
        # always against a joint limit)
        keep = ~done & ~out[owner] & (since < STALL)
        if not keep.all():
            q, p_t, R_t, owner = q[keep], p_t[keep], R_t[keep], owner[keep]
            best, since = best[keep], since[keep]
            e_p, e_r, origins, axes, p = e_p[keep], e_r[keep], origins[keep], axes[keep], p[keep]
        if not len(q):
            break
        d = p[:, None, :] - origins
        Jv = np.stack([axes[..., 1] * d[..., 2] - axes[..., 2] * d[..., 1],
                       axes[..., 2] * d[..., 0] - axes[..., 0] * d[..., 2],
                       axes[..., 0] * d[..., 1] - axes[..., 1] * d[..., 0]], axis=1)  # (B,3,7)
        J = np.concatenate([Jv, axes.transpose(0, 2, 1)], axis=1)  # (B,6,7)
        e = np.concatenate([e_p, e_r], axis=1)
        A = J @ J.transpose(0, 2, 1) + eye6
        dq = np.einsum("bji,bj->bi", J, np.linalg.solve(A, e[:, :, None])[:, :, 0])
        big = np.abs(dq).max(axis=1, keepdims=True)
        dq *= np.minimum(1.0, MAX_STEP / np.maximum(big, 1e-12))
        q = np.clip(q + dq, chain.q_min, chain.q_max)
    return out


def hand_clears_table(points_tcp: np.ndarray, oMtcp: np.ndarray, table_height: float,
                      margin: float = 0.0) -> np.ndarray:
    """(P,) bool: at each TCP pose (P,4,4) every hand point is ``margin`` above the table."""
    oMtcp = np.asarray(oMtcp, dtype=float).reshape(-1, 4, 4)
    if not len(points_tcp):
        return np.ones(len(oMtcp), dtype=bool)
    z = np.einsum("pj,vj->pv", oMtcp[:, 2, :3], points_tcp) + oMtcp[:, 2, 3][:, None]
    return z.min(axis=1) >= table_height + margin


_CHAINS: dict[int, object] = {}


def _chain(robot):
    key = id(robot)
    if key not in _CHAINS:
        _CHAINS[key] = arm_chain(robot)
    return _CHAINS[key]


CERT_SEEDS = 16
CERT_ITERATIONS = 60
VERIFY_SEEDS = 32
VERIFY_ITERATIONS = 100
CERT_FRACTIONS = tuple(np.linspace(0.0, 1.0, 11))


def unreachable_certificate(robot, segments, candidates, regions, *, extents,
                            finger_depth: float, max_opening: float, table_height: float,
                            segment_indices=None, fractions=CERT_FRACTIONS,
                            cells_name: str = "region's cells",
                            margin: float = 0.0) -> str | None:
    """A segment that no grasp of its region on the 15 deg approach grid can follow within
    the joint limits, or None: a sampled search (module docstring), evidence, not a
    certificate.

    Every grasp that could serve segment ``i`` (:func:`grasp_poses.body_grasps`: every
    cell of its region, every approach about the closing line every 15 deg that clears
    the palm and keeps the finger tips above the table at one of the start poses of
    segments 0..i, where the grasp may close, both closing signs; no collision or
    pre-grasp condition) must keep the collision geometry rigid with the TCP
    (:func:`hand_points`: the hand, the fingers and the last arm link) ``margin`` or more
    above the table and its TCP pose reachable at every sample of the segment (the
    planner's collision check asks the robot's clearance margin of every robot-table pair,
    so a grasp that breaks it is rejected whatever the arm does). The grasps are followed
    along the samples (each seeded with its own solution at the previous sample and
    :data:`CERT_SEEDS` common seeds); one that fails a sample is checked again from
    :data:`VERIFY_SEEDS` seeds and :data:`VERIFY_ITERATIONS` iterations before it is
    dropped. When none is left, no grasp can do the segment.

    Args:
        robot: The :class:`robots.Robot`.
        segments: The segments (:class:`screws.Segment`), indexable by segment index.
        candidates: The :class:`grasp_metric.Candidates`.
        regions: (S,N) bool grasping regions.
        extents, finger_depth, max_opening: The object's box and the gripper.
        table_height: Height of the table top (m).
        segment_indices: Which segments to check (default all).
        fractions: Where along each segment (both ends included).
        cells_name: What ``regions`` holds, for the text (e.g. "cells of positive metric").
        margin: The robot's clearance margin to the table (m; ``robots/*.yaml``).

    Returns:
        The certificate's text, or None when some grasp of every checked segment stays
        reachable at every sample.
    """
    from .grasp_poses import APPROACH_STEP_DEG

    todo = range(len(regions)) if segment_indices is None else segment_indices
    for i in todo:
        f = _follow(robot, segments, candidates, regions, i, extents=extents,
                    finger_depth=finger_depth, max_opening=max_opening,
                    table_height=table_height, fractions=fractions, margin=margin)
        if f is None or f.alive.any():
            continue
        seg = segments[i]
        return (f"no grasp can follow segment {i} ({seg.kind}): each of the "
                f"{len(f.alive)} grasps of its {len(np.unique(f.cells))} {cells_name} "
                f"(every approach about the closing line every {APPROACH_STEP_DEG:.0f} deg "
                f"that clears the palm with the finger tips above the table where the "
                f"grasp can close, both closing signs) puts the hand, the fingers or the last "
                f"arm link (their collision model, rigid with the TCP) within "
                f"{margin * 1e3:.0f} mm of the table (the robot's clearance margin) or has "
                f"no inverse kinematics within the joint limits at some sample of the "
                f"segment (all gone at "
                f"{100 * f.last:.0f}%; samples every {100 * fractions[1]:.0f}%, "
                f"{f.n_seeds} seeds at the start, 4 and the previous sample's solution "
                f"after, then "
                f"{f.n_strong} seeds; {POS_TOL * 1e3:.0f} mm / {ROT_TOL} rad)")
    return None


def reachable_cells(robot, segments, candidates, cells, i: int, *, extents,
                    finger_depth: float, max_opening: float, table_height: float,
                    fractions=CERT_FRACTIONS, margin: float = 0.0) -> np.ndarray:
    """The cells of ``cells`` (N,) bool with a grasp that follows segment ``i``.

    The same exhaustive check as :func:`unreachable_certificate` (every approach every 15
    deg, both closing signs, at every sample of the segment), on the given cells: a cell
    is kept when one of its grasps keeps the hand ``margin`` above the table and reachable
    within the joint limits all along the segment. Returns (N,) bool.
    """
    regions = np.zeros((i + 1, len(np.asarray(cells))), dtype=bool)
    regions[i] = np.asarray(cells, dtype=bool)
    out = np.zeros(regions.shape[1], dtype=bool)
    f = _follow(robot, segments, candidates, regions, i, extents=extents,
                finger_depth=finger_depth, max_opening=max_opening,
                table_height=table_height, fractions=fractions, margin=margin)
    if f is not None:
        out[np.unique(f.cells[f.alive])] = True
    return out


@dataclass(frozen=True, eq=False)
class _Followed:
    """Grasps of a segment followed along its samples (:func:`_follow`)."""

    alive: np.ndarray  # (G,) bool: the grasp stayed reachable at every sample
    cells: np.ndarray  # (G,) its cell index
    last: float  # the last fraction looked at
    n_seeds: int
    n_strong: int


def follow_grasps(robot, segments, group, objMtcp: np.ndarray,
                  fractions=CERT_FRACTIONS, solutions: list | None = None) -> np.ndarray:
    """(G,) bool: which grasps (``objMtcp`` (G,4,4), TCP in the body frame) keep their TCP
    pose reachable within the joint limits at every sample of the segments ``group``, in
    order: the check of :func:`unreachable_certificate` (:data:`CERT_SEEDS` seeds at the
    first sample, 4 and each grasp's previous solution after, a :data:`VERIFY_SEEDS` look
    before a grasp is dropped) on given grasps, e.g. the executive's candidates of a group
    whose screened grasps all failed. ``solutions``, a list, gets one (G,7) array per
    sample: each grasp's solution there (nan where it is out)."""
    from ..plan.screws import screw_displace

    seeds = screen_seeds(robot, n_random=CERT_SEEDS - 2, seed=1)
    strong = screen_seeds(robot, n_random=VERIFY_SEEDS - 2, seed=2)
    objMtcp = np.asarray(objMtcp, dtype=float).reshape(-1, 4, 4)
    alive = np.ones(len(objMtcp), dtype=bool)
    q_prev = np.full((len(objMtcp), 7), np.nan)
    first = True
    for i in group:
        seg = segments[i]
        for f in fractions:
            a = np.flatnonzero(alive)
            if not len(a):
                return alive
            poses = screw_displace(seg.screw, seg.start_pose, f)[None] @ objMtcp[a]
            _follow_step(robot, poses, a, alive, q_prev, seeds if first else seeds[:4], strong)
            first = False
            if solutions is not None:
                solutions.append(np.where(alive[:, None], q_prev, np.nan))
    return alive


def _follow_step(robot, poses, a, alive, q_prev, seeds, strong) -> None:
    """One sample of a follow: grasps ``a`` at ``poses``, each seeded with its previous
    solution too; one that fails is looked at again from ``strong`` seeds before it is
    dropped. Updates ``alive`` and ``q_prev`` in place."""
    sols = np.full((len(a), 7), np.nan)
    ok = reachable_poses(robot, poses, seeds, CERT_ITERATIONS, solutions=sols,
                         pose_seeds=q_prev[a])
    if not ok.all():  # a second, stronger look before a grasp is dropped
        b = np.flatnonzero(~ok)
        sols_b = np.full((len(b), 7), np.nan)
        ok[b] = reachable_poses(robot, poses[b], strong, VERIFY_ITERATIONS,
                                solutions=sols_b, pose_seeds=q_prev[a[b]])
        sols[b] = sols_b
    alive[a[~ok]] = False
    q_prev[a[ok]] = sols[ok]


#: :func:`_follow`'s last results, by their inputs' content (a failed run follows the same
#: cells twice: the widening and the reach certificate); each entry keeps its candidates
_FOLLOWED: dict[tuple, tuple] = {}
_FOLLOWED_SIZE = 8


def _follow(robot, segments, candidates, regions, i: int, *, extents, finger_depth: float,
            max_opening: float, table_height: float, fractions,
            margin: float = 0.0) -> _Followed | None:
    """Every grasp of segment ``i``'s region followed along its samples (None: no grasp).
    Deterministic, so the result of the same inputs is kept (:data:`_FOLLOWED`)."""
    from ..plan.screws import screw_displace

    seg = segments[i]
    key = (np.asarray(regions[i], dtype=bool).tobytes(), i,
           np.stack([segments[j].start_pose for j in range(i + 1)]).tobytes(),
           np.stack([screw_displace(seg.screw, seg.start_pose, f) for f in fractions]).tobytes(),
           tuple(float(f) for f in fractions), tuple(np.asarray(extents, float).tolist()),
           float(finger_depth), float(max_opening), float(table_height), float(margin),
           robot.spec.name, np.asarray(robot.oMbase).tobytes(),
           np.asarray(robot.q_min).tobytes(), np.asarray(robot.q_max).tobytes())
    hit = _FOLLOWED.get(key)
    if hit is not None and hit[0] is candidates:
        return hit[1]
    out = _follow_uncached(robot, segments, candidates, regions, i, extents=extents,
                           finger_depth=finger_depth, max_opening=max_opening,
                           table_height=table_height, fractions=fractions, margin=margin)
    if len(_FOLLOWED) >= _FOLLOWED_SIZE:
        _FOLLOWED.pop(next(iter(_FOLLOWED)))
    _FOLLOWED[key] = (candidates, out)
    return out


def _follow_uncached(robot, segments, candidates, regions, i: int, *, extents,
                     finger_depth: float, max_opening: float, table_height: float, fractions,
                     margin: float = 0.0) -> _Followed | None:
    """:func:`_follow` computed."""
    from ..plan.screws import screw_displace
    from .grasp_poses import body_grasps

    seeds = screen_seeds(robot, n_random=CERT_SEEDS - 2, seed=1)
    strong = screen_seeds(robot, n_random=VERIFY_SEEDS - 2, seed=2)
    supported = np.asarray(candidates.supported, dtype=bool)
    starts = np.stack([segments[j].start_pose for j in range(i + 1)])
    objMtcp, cells = body_grasps(candidates, regions[i] & supported, extents, finger_depth,
                                 max_opening, start_poses=starts, table_height=table_height)
    if not len(objMtcp):
        return None
    seg = segments[i]
    # the hand with its fingers closed on each grasp's own cell
    widths = np.round(np.asarray(candidates.width, dtype=float)[cells], 4)
    hands = {w: hand_points(robot, w) for w in np.unique(widths)}
    alive = np.ones(len(objMtcp), dtype=bool)
    q_prev = np.full((len(objMtcp), 7), np.nan)
    last = fractions[0]
    for f in fractions:
        oMobj = screw_displace(seg.screw, seg.start_pose, f)
        # a hand through the table holds nothing, whatever the arm does
        for w, hand in hands.items():
            sel = np.flatnonzero(alive & (widths == w))
            alive[sel] = hand_clears_table(hand, oMobj[None] @ objMtcp[sel], table_height,
                                           margin)
        a = np.flatnonzero(alive)
        if not len(a):
            last = f
            break
        poses = oMobj[None] @ objMtcp[a]
        _follow_step(robot, poses, a, alive, q_prev,
                     seeds if f == fractions[0] else seeds[:4], strong)
        last = f
        if not alive.any():
            break
    return _Followed(alive, np.asarray(cells), float(last), len(seeds), len(strong))
