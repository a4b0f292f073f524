"""Approach angles about a closing line that put the hand into an obstacle, bin by bin.

:mod:`.free_angle` covers the grasp's rotation about its closing line as a continuum of
``STEP_DEG`` bins and rules a bin out only as a whole (the hand in the object's box or the
table box at every angle of it). :func:`obstacle_admissible` does the same for the cell's
obstacles: a vertex of the geometry rigid with the TCP (:func:`reach.hand_points`: the last
link, the hand, the fingers closed on the cell; vertices of the collision meshes, whose
hulls the collision scene uses) moves by at most ``r`` times the half bin when the hand
turns within the bin (``r`` its distance from the closing line), and an obstacle's
distance bound (:meth:`Obstacle.distance_bound`) is 1-Lipschitz. So a vertex whose bound
at the bin's centre is below ``margin - r * half - SLACK`` is nearer than ``margin`` to
the obstacle (or inside it) at every angle of the bin: the planner's collision check
(robot-obstacle pairs keep the robot's clearance margin) rejects every grasp there, on
every inverse-kinematics branch. A mesh obstacle and the outside of a hull have no bound
(nothing is ruled out by them: sound, if weaker).

Units: m, rad. Deterministic.
"""

from __future__ import annotations

import numpy as np

from .angle_bins import SLACK, STEP_DEG, bin_angles, pair_frames, rigid_points, sinusoids

__all__ = ["obstacle_admissible"]

_ROWS = 48  # contact pairs per batch of the bound (memory: rows x vertices x bins x 3)


def obstacle_admissible(candidates, cells, oMobj, robot, obstacles, margin: float,
                        step_deg: float = STEP_DEG, half: float | None = None,
                        need: np.ndarray | None = None) -> np.ndarray:
    """(C,2,K) bool: some angle of the bin may keep every vertex rigid with the TCP (fingers
    at the cell's width) at least ``margin`` from every obstacle, the object at ``oMobj``
    (module docstring); axis 1 is the closing sign (+, -). False: at every angle of the bin
    some vertex is nearer than ``margin`` to an obstacle (or inside it).

    ``candidates``: anything with ``contacts_body``, ``axis`` and ``width`` (a
    :class:`metric.candidates.Candidates` or moved contact pairs); ``need`` (C,2) bool: only
    those rows are computed (the others are left True)."""
    th = bin_angles(step_deg)
    cs = np.stack([np.cos(th), np.sin(th)]).astype(np.float32)  # (2,K)
    half = np.radians(step_deg) / 2 if half is None else half
    cells = np.asarray(cells, dtype=int)
    out = np.ones((len(cells), 2, len(th)), dtype=bool)
    if not len(cells) or not obstacles:
        return out
    need = np.ones((len(cells), 2), dtype=bool) if need is None else np.asarray(need, bool)
    mid, y0, eb, ec = pair_frames(candidates, cells)
    R, t = np.asarray(oMobj)[:3, :3], np.asarray(oMobj)[:3, 3]
    mid_w = mid @ R.T + t
    widths = np.round(np.asarray(candidates.width, dtype=float)[cells], 4)
    for w in np.unique(widths):
        pts, r = rigid_points(robot, float(w))
        if not len(pts):
            continue
        reach = float(np.linalg.norm(pts, axis=1).max())
        tol = (r * half + SLACK).astype(np.float32)  # (V,) how far a vertex moves in a bin
        idx = np.flatnonzero(widths == w)
        obs = [ob for ob in obstacles if ob.kind != "mesh"]  # a mesh: a surface, no inside
        # the contact pairs whose hand can come near some obstacle
        near = np.zeros((len(obs), len(idx)), dtype=bool)
        for j, ob in enumerate(obs):
            near[j] = (np.linalg.norm(mid_w[idx] - ob.centre, axis=1)
                       <= reach + ob.radius + margin)
        for s, sign in enumerate((1.0, -1.0)):
            rows_all = np.flatnonzero(near.any(axis=0) & need[idx, s])
            for b0 in range(0, len(rows_all), _ROWS):
                sel = rows_all[b0:b0 + _ROWS]
                k = idx[sel]
                a, b, c = sinusoids(mid[k], sign * y0[k], eb[k], ec[k], pts)  # (k,V,3)
                a, b, c = a @ R.T + t, b @ R.T, c @ R.T  # world
                for j, ob in enumerate(obs):
                    on = np.flatnonzero(near[j, sel] & out[k, s].any(axis=1))
                    if len(on):
                        out[k[on], s] &= ~_blocked(ob, a[on], b[on], c[on], tol, margin,
                                                   cs, out[k[on], s])
    return out


def _blocked(ob, a, b, c, tol, margin: float, cs, open_bins) -> np.ndarray:
    """(k,K) bool: the bins at whose every angle some vertex ``a + b cos + c sin`` (world,
    each (k,V,3)) is nearer than ``margin`` to obstacle ``ob`` (``tol`` (V,): how far each
    vertex moves within a bin); only ``open_bins`` (k,K) are looked at."""
    lo, hi = ob.local_bounds
    lo, hi = lo - margin, hi + margin
    Ro, to = ob.oMo[:3, :3], ob.oMo[:3, 3]
    # in the obstacle's frame: each coordinate is a + b cos + c sin
    a, b, c = (a - to) @ Ro, b @ Ro, c @ Ro
    amp = np.sqrt(b * b + c * c)
    # a vertex whose coordinate range misses the obstacle's box (grown by the margin) on
    # some axis is never near it
    close = np.all((a + amp > lo) & (a - amp < hi), axis=2)  # (k,V)
    blocked = np.zeros(open_bins.shape, dtype=bool)
    if not close.any():
        return blocked
    rows, verts = np.nonzero(close)
    a, b, c = (v[rows, verts].astype(np.float32) for v in (a, b, c))
    P = a[:, None, :] + b[:, None, :] * cs[0, :, None] + c[:, None, :] * cs[1, :, None]
    need = (margin - tol[verts])[:, None]  # (n,1): a hit is a bound below this
    # first a lower bound of the distance, the largest excess over the obstacle's own box
    # (the obstacle lies inside it), so only the points it leaves get the bound proper
    mid_b, half_b = (0.5 * (hi + lo)).astype(np.float32), (0.5 * (hi - lo)).astype(np.float32)
    low = (np.abs(P - mid_b) - (half_b - margin)).max(axis=2)  # (n,K)
    maybe = np.flatnonzero(((low < need) & open_bins[rows]).ravel())
    if not len(maybe):
        return blocked
    d = ob.local_distance_bound(P.reshape(-1, 3)[maybe])
    hit = d < np.broadcast_to(need, low.shape).ravel()[maybe]
    blocked[rows[maybe[hit] // cs.shape[1]], maybe[hit] % cs.shape[1]] = True
    return blocked
