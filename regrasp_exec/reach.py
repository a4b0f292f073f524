"""Batched reachability of many TCP poses at once: a cheap screen before the carry planner.

A grasp group has a few hundred grasp candidates (cells x approach angles x the pi
flip), and the carry planner (:mod:`carry`) costs a tenth of a second or more per
candidate. Most candidates that fail do so because some pose of their path cannot be
reached at all within the joint limits. This module answers "is this TCP pose
reachable?" for thousands of poses in one vectorized damped-least-squares solve over
the arm's kinematic chain (:func:`certify.arm_chain` / :func:`certify.chain_fk`), from a
few seeds each. The executive tries first the grasps whose key poses (pre-grasp,
grasp, points along the carry, retreat) all pass.

A pass is necessary, not sufficient, for a carry (the branches between the key poses
may not connect); a fail is a strong hint, not a proof (the seeds are few). Nothing
is certified from here. Deterministic.
"""

from __future__ import annotations

import numpy as np

from .certify import arm_chain, chain_fk

__all__ = ["reachable_poses", "screen_seeds"]

POS_TOL = 1e-3  # m
ROT_TOL = 0.01  # rad
ITERATIONS = 40
DAMPING = 1e-3
MAX_STEP = 0.3  # rad, per iteration and joint


def screen_seeds(robot, n_random: int = 5, seed: int = 0) -> np.ndarray:
    """The seeds of a screen: home, home with the elbow and wrist turned, and random ones."""
    home = np.asarray(robot.spec.q_home, dtype=float)
    lo, hi = np.asarray(robot.q_min), np.asarray(robot.q_max)
    rng = np.random.default_rng(seed)
    rand = lo + 0.15 * (hi - lo) + rng.random((n_random, 7)) * 0.7 * (hi - lo)
    alt = home.copy()
    alt[[4, 6]] = -alt[[4, 6]] if np.any(alt[[4, 6]]) else [1.0, -1.0]
    return np.vstack([home, alt, rand])


def _rotation_error(R: np.ndarray, R_t: np.ndarray) -> np.ndarray:
    """World-frame rotation error (B,3): ``0.5 * sum_i r_i x rt_i`` (zero when equal)."""
    return 0.5 * np.cross(R.transpose(0, 2, 1), R_t.transpose(0, 2, 1)).sum(axis=1)


def reachable_poses(robot, oMtcp: np.ndarray, seeds: np.ndarray | None = None,
                    iterations: int = ITERATIONS) -> np.ndarray:
    """Which TCP poses have an IK solution within the joint limits (from one of the seeds).

    Args:
        robot: The :class:`robots.Robot`.
        oMtcp: (P,4,4) TCP poses in the world.
        seeds: (S,7) start configurations (default :func:`screen_seeds`).
        iterations: Damped least-squares iterations.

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
    active = np.ones(len(q), dtype=bool)
    for _ in range(iterations):
        a = np.flatnonzero(active)
        if not len(a):
            break
        R, p, origins, axes = chain_fk(chain, q[a])
        e_p = p_t[a] - p
        e_r = _rotation_error(R, R_t[a])
        done = (np.linalg.norm(e_p, axis=1) < POS_TOL) & (np.linalg.norm(e_r, axis=1) < ROT_TOL)
        if done.any():
            out[owner[a[done]]] = True
        # every other seed of a pose already reached can stop too
        keep = ~done & ~out[owner[a]]
        active[a[~keep]] = False
        a, e_p, e_r = a[keep], e_p[keep], e_r[keep]
        if not len(a):
            break
        origins, axes, p = origins[keep], axes[keep], p[keep]
        Jv = np.cross(axes, p[:, None, :] - origins)  # (B,7,3)
        J = np.concatenate([Jv, axes], axis=2).transpose(0, 2, 1)  # (B,6,7)
        e = np.concatenate([e_p, e_r], axis=1)
        A = J @ J.transpose(0, 2, 1) + DAMPING * np.eye(6)
        dq = np.einsum("bji,bj->bi", J, np.linalg.solve(A, e[:, :, None])[:, :, 0])
        big = np.abs(dq).max(axis=1, keepdims=True)
        dq *= np.minimum(1.0, MAX_STEP / np.maximum(big, 1e-12))
        q[a] = np.clip(q[a] + dq, chain.q_min, chain.q_max)
    return out


_CHAINS: dict[int, object] = {}


def _chain(robot):
    key = id(robot)
    if key not in _CHAINS:
        _CHAINS[key] = arm_chain(robot)
    return _CHAINS[key]
