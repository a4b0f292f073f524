"""The grasp's rotation about its closing line as a continuous choice.

A contact pair fixes the TCP position (the contacts' midpoint) and the direction of
``y_tcp`` (the closing line, either sign); the approach ``z_tcp = cos(theta) e_b +
sin(theta) e_c`` (:mod:`.approach_geometry`) is free on the whole circle. This module
treats ``theta`` as a variable instead of a handful of samples:

* :func:`admissible_angles`: for each contact pair, closing sign and bin of the circle
  (``STEP_DEG`` wide), whether some angle of the bin can keep every vertex of the
  geometry rigid with the TCP (:func:`reach.hand_points`: the last link, the hand, the
  fingers; vertices of the collision meshes, whose hulls the collision scene uses)
  outside the object's bounding box (the scene's object) and out of the collision
  scene's table box (its top raised by the robot's clearance margin). A vertex moves by
  at most ``r |dtheta|`` when the hand turns by ``dtheta`` about the closing line (``r``
  its distance from that line), so a bin is ruled out only when one vertex is inside by
  more than ``r`` times the half bin at the bin's centre: then it is inside at every
  angle of the bin, and the planner's collision check (the object must not be touched,
  the table kept at the margin) rejects every grasp there, on every inverse-kinematics
  branch. No finger-depth rule: the real hand decides whether the palm clears the object.
* :func:`solve_free_angle`: damped least squares on the TCP position and the closing
  axis (5-D, the angle free) whose angle is held to the admissible bins: while the
  current angle is in an admissible bin the error is the 5-D one, else the full 6-D error
  toward the nearest admissible bin's centre. A configuration counts as converged at
  1 mm / 0.01 rad in an admissible bin, and as a near miss within 5 mm / 0.05 rad of
  the admissible set.
* :func:`follow_free_angle`: each contact pair and sign followed along the samples of a
  segment (warm-started from its previous solution, then the home configuration and
  seeded random restarts); one that neither converges nor nearly does at some sample
  cannot hold the object there at any angle. The angle may change from sample to sample
  (a relaxation: a real grasp keeps it), so a pair that is left is a lead, not a motion.

Units: m, rad. Deterministic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics.axis_ik import (
    StallWatch,
    arm_chain,
    chain_fk,
    circle_out_of_reach,
    limited_step,
    wrist_circle,
)
from ..plan.screws import screw_displace
from .angle_bins import SLACK, STEP_DEG, bin_angles, pair_frames, rigid_points, sinusoids
from .obstacle_bins import obstacle_admissible
from .reach import CERT_FRACTIONS, follow_grasps, hand_clears_table, hand_points, rotation_error

__all__ = ["FreeFollow", "Leads", "TableBox", "follow_free_angle", "free_angle_leads",
           "grasp_pose", "holdable_cells", "lead_poses",
           "palm_admissible", "solve_free_angle", "table_admissible"]

#: Converged: TCP within POS_TOL, closing axis within AXIS_TOL, angle in an admissible bin.
POS_TOL = 1e-3
AXIS_TOL = 0.01
#: Near miss (undecided, never ruled out): within these of the admissible set.
NEAR_POS = 5e-3
NEAR_ROT = 0.05
AXIS_WEIGHT = 0.1
MAX_POS_STEP = 0.1
MAX_ROT_STEP = 0.5
NULL_GAIN = 0.1
STALL = 25
PROBE_ITERATIONS = 60
ITERATIONS = 120
RESTARTS = 16
CHUNK = 4096


@dataclass(frozen=True)
class TableBox:
    """The collision scene's table: an axis-aligned box (world frame, m)."""

    center: tuple[float, float, float]
    half: tuple[float, float, float]


def palm_admissible(candidates, cells, extents, robot, step_deg: float = STEP_DEG,
                    half: float | None = None) -> np.ndarray:
    """(C,2,K) bool: some angle of the bin keeps every vertex rigid with the TCP (fingers at
    the cell's width) out of the object's bounding box; axis 1 is the closing sign (+, -).

    The closing line is a body axis ``a`` through the box's faces, so a vertex's coordinate
    along ``a`` does not change with the angle: a vertex farther than the half extent along
    ``a`` is never inside; the others turn in the plane of the two other axes by at most
    ``r`` times the half bin (``r`` their distance from the closing line)."""
    th = bin_angles(step_deg)
    cos, sin = np.cos(th).astype(np.float32), np.sin(th).astype(np.float32)
    half = np.radians(step_deg) / 2 if half is None else half
    cells = np.asarray(cells, dtype=int)
    mid, y0, eb, ec = pair_frames(candidates, cells)
    widths = np.round(np.asarray(candidates.width, dtype=float)[cells], 4)
    axis = np.asarray(candidates.axis, dtype=int)[cells]
    ext = 0.5 * np.asarray(extents, dtype=float)
    out = np.ones((len(cells), 2, len(th)), dtype=bool)
    for w, ax in {(float(w_), int(a_)) for w_, a_ in zip(widths, axis)}:
        pts_all, r_all = rigid_points(robot, w)
        idx = np.flatnonzero((widths == w) & (axis == ax))
        for s, sign in enumerate((1.0, -1.0)):
            # the coordinate along the closing axis: mid_a + sign * p_y, whatever the angle
            along = mid[idx, ax][:, None] + sign * (y0[idx, ax][:, None] * pts_all[None, :, 1])
            can = np.abs(along) < ext[ax] - SLACK  # (C,V)
            keep = np.flatnonzero(can.any(axis=0))
            if not len(keep):
                continue
            pts, r = pts_all[keep], r_all[keep]
            inner = (ext[None, :] - (r * half + SLACK)[:, None]).astype(np.float32)  # (V,3)
            for a0 in range(0, len(idx), 32):
                k = idx[a0:a0 + 32]
                a, b, c = (v.astype(np.float32) for v in sinusoids(mid[k], sign * y0[k], eb[k],
                                                                      ec[k], pts))
                inside = can[a0:a0 + 32][:, keep][..., None]
                for d in range(3):
                    if d == ax:
                        continue
                    coord = (a[..., d, None] + b[..., d, None] * cos + c[..., d, None] * sin)
                    inside = inside & (np.abs(coord) < inner[None, :, d, None])
                out[k, s] &= ~inside.any(axis=1)
    return out


_LOW: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def _hull_vertices(robot, opening: float) -> tuple[np.ndarray, np.ndarray]:
    """The vertices of :func:`_hull_points` farthest along one of 500 directions (vertices of
    their convex hull; the lowest point at any orientation is one, or near one): a subset
    of the mesh vertices, each a point of the hand, so ruling a bin out by fewer points is
    only weaker. And their distance from the closing line."""
    key = (id(robot), round(float(opening), 4))
    if key not in _LOW:
        pts, r = rigid_points(robot, opening)
        d = np.random.default_rng(0).normal(size=(500, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        v = np.unique(np.argmax(pts @ d.T, axis=0)) if len(pts) else np.zeros(0, int)
        _LOW[key] = (pts[v], r[v])
    return _LOW[key]


def table_admissible(candidates, cells, oMobj, robot, table: TableBox, margin: float,
                     step_deg: float = STEP_DEG, half: float | None = None,
                     need: np.ndarray | None = None) -> np.ndarray:
    """(C,2,K) bool: some angle of the bin keeps every vertex rigid with the TCP out of the
    table box with its top raised by ``margin``, the object at ``oMobj``. A vertex's height
    is ``a + rho cos(theta - phi)``: it moves by at most ``rho`` times the half bin.
    ``need`` (C,2) bool: only those rows are computed (the others are left True)."""
    th = bin_angles(step_deg)
    cs = np.stack([np.cos(th), np.sin(th)]).astype(np.float32)  # (2,K)
    half = np.radians(step_deg) / 2 if half is None else half
    cells = np.asarray(cells, dtype=int)
    mid, y0, eb, ec = pair_frames(candidates, cells)
    R, t = np.asarray(oMobj)[:3, :3], np.asarray(oMobj)[:3, 3]
    mid_w, y_w, eb_w, ec_w = mid @ R.T + t, y0 @ R.T, eb @ R.T, ec @ R.T
    widths = np.round(np.asarray(candidates.width, dtype=float)[cells], 4)
    c0, h = np.asarray(table.center, dtype=float), np.asarray(table.half, dtype=float)
    top, bottom = c0[2] + h[2] + margin - SLACK, c0[2] - h[2]
    out = np.ones((len(cells), 2, len(th)), dtype=bool)
    need = np.ones((len(cells), 2), dtype=bool) if need is None else np.asarray(need, bool)
    for w in np.unique(widths):
        pts, _ = _hull_vertices(robot, float(w))
        idx = np.flatnonzero(widths == w)
        # only where the whole hand is above the table's footprint can a vertex be in the
        # table (elsewhere nothing is ruled out: sound, if weaker)
        reach = float(np.linalg.norm(pts, axis=1).max())
        over = np.all(np.abs(mid_w[idx, :2] - c0[:2]) < h[:2] - reach, axis=1)
        low = mid_w[idx, 2] - reach < top
        idx = idx[over & low]
        for s, sign in enumerate((1.0, -1.0)):
            k = idx[need[idx, s]]
            if not len(k):
                continue
            y = sign * y_w[k]
            # height of TCP-frame point p: mid_z + p_y y_z + cos (p_x (y x eb)_z + p_z eb_z)
            #                                             + sin (p_x (y x ec)_z + p_z ec_z)
            yb, yc = np.cross(y, eb_w[k])[:, 2], np.cross(y, ec_w[k])[:, 2]
            a = mid_w[k, 2][:, None] + y[:, 2][:, None] * pts[None, :, 1]
            b = pts[None, :, 0] * yb[:, None] + pts[None, :, 2] * eb_w[k, 2][:, None]
            c = pts[None, :, 0] * yc[:, None] + pts[None, :, 2] * ec_w[k, 2][:, None]
            dz = (np.sqrt(b * b + c * c) * half).astype(np.float32)[..., None]
            z = a.astype(np.float32)[..., None] + np.stack([b, c], -1).astype(np.float32) @ cs
            hit = ((z + dz < top) & (z - dz > bottom)).any(axis=1)
            out[k, s] &= ~hit
    return out


def wrist_admissible(chain, P, U, Eb, Ec, step_deg: float = STEP_DEG) -> np.ndarray:
    """(T,K) bool: some angle of the bin puts the last joint's origin within the arm's reach
    of it from the shoulder (:func:`axis_ik.arm_reaches`: the distance the shoulder's
    joints keep, the elbow's largest, the triangle inequality after it). That origin is
    rigid with the TCP at ``o`` (TCP frame), so it turns on a circle about the closing line
    and moves by at most its radius times the half bin. And the circle the joint before
    the last lies on must come within that joint's reach
    (:func:`axis_ik.circle_out_of_reach`, as :func:`window_bounds.reach_out_of_window`)."""
    th = bin_angles(step_deg)
    half = np.radians(step_deg) / 2
    o, a_t, c, r = wrist_circle(chain)  # the last joint's origin and axis in the TCP frame
    reach7 = chain.wrist_reach
    U = np.asarray(U, dtype=float)
    Eb, Ec = np.asarray(Eb, dtype=float), np.asarray(Ec, dtype=float)
    cos, sin = np.cos(th)[None, :, None], np.sin(th)[None, :, None]
    # origin(t) = P + o_y U + o_x x(t) + o_z z(t), z = cos eb + sin ec, x = U x z
    base = np.asarray(P, dtype=float) + o[1] * U - chain.shoulder
    vb = o[0] * np.cross(U, Eb) + o[2] * Eb
    vc = o[0] * np.cross(U, Ec) + o[2] * Ec
    pos = base[:, None, :] + cos * vb[:, None, :] + sin * vc[:, None, :]
    rho = float(np.hypot(o[0], o[2]))
    ok = np.linalg.norm(pos, axis=2) - rho * half <= reach7 + 1e-9
    # the last joint's axis likewise: a_y U + a_x x(t) + a_z z(t)
    ab = a_t[0] * np.cross(U, Eb) + a_t[2] * Eb
    ac = a_t[0] * np.cross(U, Ec) + a_t[2] * Ec
    axis = (a_t[1] * U)[:, None, :] + cos * ab[:, None, :] + sin * ac[:, None, :]
    ok &= ~circle_out_of_reach(chain, pos + chain.shoulder, axis, (rho + abs(c) + r) * half)
    return ok


def holdable_cells(candidates, cells, extents, robot, poses, table: TableBox, margin: float,
                   max_opening: float, step_deg: float = STEP_DEG,
                   palm: np.ndarray | None = None) -> np.ndarray:
    """(S,C) bool, a necessary condition for holding contact pair ``cells[c]`` with the object
    at ``poses[s]`` (S,4,4): the pair is no wider than ``max_opening`` and some closing sign
    and bin of approach angles about its closing line is admissible both for the object
    (:func:`palm_admissible`) and for the table at that pose (:func:`table_admissible`).
    Each bin is ruled out only as a whole, by a vertex of the hand's own collision meshes,
    so a False is a collision of every grasp of the pair there, at every angle; no
    finger-depth rule (the bounding-box depth is not a necessary condition: issue 26).
    ``palm``: :func:`palm_admissible` of ``cells`` at ``step_deg``, when already known."""
    cells = np.asarray(cells, dtype=int)
    poses = np.asarray(poses, dtype=float).reshape(-1, 4, 4)
    out = np.zeros((len(poses), len(cells)), dtype=bool)
    fits = np.asarray(candidates.width, dtype=float)[cells] <= max_opening + 1e-12
    if not fits.any():
        return out
    sel = np.flatnonzero(fits)
    adm = (palm_admissible(candidates, cells[sel], extents, robot, step_deg) if palm is None
           else np.asarray(palm, dtype=bool)[sel])
    for s, oMobj in enumerate(poses):
        out[s, sel] = (adm & table_admissible(candidates, cells[sel], oMobj, robot, table, margin,
                                              step_deg)).any(axis=(1, 2))
    return out


def _bin_lists(adm: np.ndarray) -> np.ndarray:
    """(B,M) the admissible bins of each row of ``adm`` (B,K), ascending, padded with -1
    (``M`` the most of any row): what :func:`_angle_state` scans instead of all ``K``."""
    adm = np.asarray(adm, dtype=bool)
    r, k = np.nonzero(adm)
    n = adm.sum(axis=1)
    out = np.full((len(adm), max(1, int(n.max(initial=0)))), -1, dtype=int)
    first = np.concatenate([[0], np.cumsum(n)[:-1]])
    out[r, np.arange(len(r)) - first[r]] = k
    return out


def _angle_state(R, u, eb, ec, bins, th, step):
    """Current angle's bin, whether admissible, the nearest admissible bin's centre and the
    rotation error toward it; ``bins`` (B,M) each row's admissible bins (:func:`_bin_lists`;
    rows with none: every angle counts as outside, toward bin 0)."""
    z = R[:, :, 2]
    cur = np.arctan2(np.einsum("bi,bi->b", z, ec), np.einsum("bi,bi->b", z, eb))
    K = len(th)
    k_cur = np.round(np.mod(cur, 2 * np.pi) / step).astype(int) % K
    valid = bins >= 0
    ok = ((bins == k_cur[:, None]) & valid).any(axis=1)
    d = np.abs(((bins - k_cur[:, None]) + K // 2) % K - K // 2)
    d = np.where(valid, d, K + 1)
    k_near = np.maximum(bins[np.arange(len(bins)), np.argmin(d, axis=1)], 0)
    tn = th[k_near]
    zt = np.cos(tn)[:, None] * eb + np.sin(tn)[:, None] * ec
    Rt = np.stack([np.cross(u, zt), u, zt], axis=2)
    e_rot = rotation_error(R, Rt)
    return ok, e_rot, np.linalg.norm(e_rot, axis=1)


def solve_free_angle(chain, p, u, eb, ec, adm, q0, step_deg: float = STEP_DEG,
                     iterations: int = ITERATIONS, groups: np.ndarray | None = None,
                     near_pos: float = NEAR_POS, near_rot: float = NEAR_ROT):
    """IK with the TCP at ``p``, ``y_tcp`` along ``u`` and ``z_tcp`` at an angle of an
    admissible bin (``adm`` (B,K)) about it, ``z_tcp = cos(theta) eb + sin(theta) ec``.

    Returns ``(q, pos_error, rot_error, converged, near)``: ``rot_error`` is the axis angle
    in an admissible bin, else the rotation to the nearest admissible bin's centre less
    half a bin (a lower bound of the distance to the admissible set). ``near``: within
    ``near_pos`` / ``near_rot`` of the admissible set without converging."""
    th = bin_angles(step_deg)
    step = 2 * np.pi / len(th)
    lo, hi = chain.q_min, chain.q_max
    midq, halfq = 0.5 * (hi + lo), 0.5 * (hi - lo)
    q_all = np.clip(np.array(q0, dtype=float, ndmin=2), lo, hi)
    B = len(q_all)
    pos_all, rot_all = np.full(B, np.inf), np.full(B, np.inf)
    conv_all = np.zeros(B, dtype=bool)
    alive = np.flatnonzero(np.asarray(adm).any(axis=1))
    lists = _bin_lists(adm)
    watch = StallWatch(B, STALL, groups)
    q = q_all[alive]
    for it in range(iterations + 1):
        if not len(alive):
            break
        R, pc, origins, axes = chain_fk(chain, q)
        P, U, Eb, Ec, A = p[alive], u[alive], eb[alive], ec[alive], lists[alive]
        y = R[:, :, 1]
        e_p = P - pc
        pos = np.linalg.norm(e_p, axis=1)
        cr = np.cross(y, U)
        ang = np.arctan2(np.linalg.norm(cr, axis=1), np.einsum("bi,bi->b", y, U))
        in_bin, e_rot, n_rot = _angle_state(R, U, Eb, Ec, A, th, step)
        rot = np.where(in_bin, ang, np.maximum(n_rot - step / 2, 0.0))
        conv = (pos < POS_TOL) & in_bin & (ang < AXIS_TOL)
        q_all[alive], pos_all[alive], rot_all[alive], conv_all[alive] = q, pos, rot, conv
        if it == iterations:
            break
        keep = watch.keep(alive, pos + AXIS_WEIGHT * rot, conv)
        if not keep.all():
            alive, q = alive[keep], q[keep]
            if not len(alive):
                break
            e_p, pos, y, U, in_bin, e_rot, n_rot = (e_p[keep], pos[keep], y[keep], U[keep],
                                                   in_bin[keep], e_rot[keep], n_rot[keep])
            cr, ang, pc, origins, axes = cr[keep], ang[keep], pc[keep], origins[keep], axes[keep]
        Jv = np.cross(axes, pc[:, None, :] - origins).transpose(0, 2, 1)
        Jw = axes.transpose(0, 2, 1)
        Jw5 = Jw - y[:, :, None] * np.einsum("bi,bij->bj", y, Jw)[:, None, :]
        Jr = np.where(in_bin[:, None, None], Jw5, Jw)
        sn = np.linalg.norm(cr, axis=1)
        e_a = cr / np.maximum(sn, 1e-12)[:, None] * ang[:, None]
        e_r = np.where(in_bin[:, None], e_a, e_rot)
        n_r = np.linalg.norm(e_r, axis=1)
        e_p = e_p * np.minimum(1.0, MAX_POS_STEP / np.maximum(pos, 1e-300))[:, None]
        e_r = e_r * np.minimum(1.0, MAX_ROT_STEP / np.maximum(n_r, 1e-300))[:, None]
        J = np.concatenate([Jv, AXIS_WEIGHT * Jr], axis=1)
        e = np.concatenate([e_p, AXIS_WEIGHT * e_r], axis=1)
        zq = NULL_GAIN * (midq - q) / halfq
        q = limited_step(J, e, zq, q, lo, hi)
    near = (pos_all < near_pos) & (rot_all < near_rot)
    return q_all, pos_all, rot_all, conv_all, near


def _random_starts(chain, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    span = chain.q_max - chain.q_min
    return chain.q_min + 0.02 * span + rng.random((n, 7)) * 0.96 * span


@dataclass(frozen=True, eq=False)
class FreeFollow:
    """Contact pairs and signs followed along a segment (:func:`follow_free_angle`).

    Attributes:
        cells: (T,) candidate index of each target; signs: (T,) its closing sign.
        alive: (T,) converged or nearly at every sample (not ruled out).
        exact: (T,) converged at every sample.
        angles: (T,F) the angle of each sample's solution (nan where none).
        q: (T,F,7) the solutions.
        last: Index of the last pose looked at (where the last targets were lost).
        restarts, step_deg: The resolution.
        solves: Starting configurations solved in all.
        by_bounds: (T,) ruled out by the bounds alone (the hand in the object or the table
            at every angle of every bin left, or the arm out of reach), before any
            inverse kinematics: a denser angle search would rule them out too.
        bins: (T,K) the bins the bounds left of each target (those the angle was held to).
    """

    cells: np.ndarray
    signs: np.ndarray
    alive: np.ndarray
    exact: np.ndarray
    angles: np.ndarray
    q: np.ndarray
    last: int
    restarts: int
    step_deg: float
    solves: int
    by_bounds: np.ndarray | None = None
    bins: np.ndarray | None = None


def follow_free_angle(robot, poses, candidates, cells, extents, table: TableBox,
                      margin: float, step_deg: float = STEP_DEG, restarts: int = RESTARTS,
                      seed: int = 0, palm: np.ndarray | None = None,
                      polish_near: bool = False, bounds_only: bool = False,
                      obstacles: tuple = (), near: tuple[float, float] = (NEAR_POS, NEAR_ROT),
                      polish: int = 0, hints: np.ndarray | None = None,
                      bounds: bool = True, staged: bool = False,
                      siblings: np.ndarray | None = None) -> FreeFollow:
    """Each contact pair of ``cells`` (candidate indices) and closing sign followed along the
    object poses ``poses`` (F,4,4) (the samples of the segments one grasp holds the object
    through), its angle about the closing line free in the bins admissible at every pose
    (module docstring): the angle is fixed in the object's frame while the object is held,
    so a bin must keep the hand out of the object and out of the table, and the last
    joint's origin within the arm's reach (:func:`wrist_admissible`), at every pose; the
    inverse kinematics may take a different angle of those bins at each pose (a relaxation).
    These bounds are checked at every pose first (the last pose first: a motion usually
    ends farthest from where a grasp began), so a target they rule out costs no inverse
    kinematics (``FreeFollow.by_bounds``). ``palm``: :func:`palm_admissible` of ``cells``
    at ``step_deg`` when already known. ``polish_near``: a target whose warm start or home
    ends only near (not converged) gets the random restarts too, which may converge
    (``exact``: leads); otherwise a near miss is enough to keep it (``alive``).
    ``bounds_only``: no inverse kinematics (``alive``: the targets the bounds leave,
    ``exact`` none). ``obstacles``: a bin must also keep the hand ``margin`` from each of
    them at every pose (:func:`obstacle_bins.obstacle_admissible`). ``near``: the near-miss
    margins (m, rad) of the solves. ``polish``: a target that at a sample ends only near,
    after every start, is solved again from its near miss for this many more iterations
    (until it converges or stalls). ``hints``: (T,F,7) further starts per target and pose
    (nan rows: none), solved with the warm start and home. ``bounds`` False: ``palm`` is
    taken as the bins to hold the angle to, without the table, obstacle and reach bounds
    (a caller that bounded them already). ``staged``: the warm start (else the hint) alone
    first, then home and the hints, then the restarts (the same starts, fewer solved when
    the warm start converges, as it mostly does along a segment). ``siblings`` (T,) ints,
    with ``staged``: targets of one id are one contact pair and sign held to different
    bins; after the warm starts, a target left gets the solution of the sibling that
    converged at this pose in the bin nearest its own as a start too (a continuation in
    the angle).
    """
    chain = arm_chain(robot)
    cells = np.asarray(cells, dtype=int)
    C = len(cells)
    K = len(bin_angles(step_deg))  # checks the step
    mid, y0, eb, ec = pair_frames(candidates, cells)
    poses = np.asarray(poses, dtype=float).reshape(-1, 4, 4)
    adm = (palm_admissible(candidates, cells, extents, robot, step_deg) if palm is None
           else np.array(palm, dtype=bool).reshape(C, 2, K))  # (C,2,K)
    T = 2 * C
    t_cell = np.repeat(cells, 2)
    t_sign = np.tile([1.0, -1.0], C)
    t_row = np.repeat(np.arange(C), 2)
    adm = adm.reshape(T, K)
    for j in [len(poses) - 1] + list(range(len(poses) - 1)) if bounds else ():
        need = adm.any(axis=1)
        if not need.any():
            break
        oMobj = poses[j]
        adm &= table_admissible(candidates, cells, oMobj, robot, table, margin, step_deg,
                                need=need.reshape(C, 2)).reshape(T, K)
        if obstacles:
            adm &= obstacle_admissible(candidates, cells, oMobj, robot, obstacles, margin,
                                       step_deg, need=adm.any(axis=1).reshape(C, 2)
                                       ).reshape(T, K)
        a = np.flatnonzero(adm.any(axis=1))
        R, t = oMobj[:3, :3], oMobj[:3, 3]
        P = mid[t_row[a]] @ R.T + t
        U = (y0[t_row[a]] * t_sign[a, None]) @ R.T
        far = np.linalg.norm(P - chain.shoulder, axis=1) > chain.reach
        adm[a[far]] = False
        ok = ~far
        adm[a[ok]] &= wrist_admissible(chain, P[ok], U[ok], eb[t_row[a[ok]]] @ R.T,
                                       ec[t_row[a[ok]]] @ R.T, step_deg)
    alive = adm.any(axis=1)
    by_bounds = ~alive
    bins_left = adm.copy()
    exact = alive.copy() & (not bounds_only)
    F = len(poses)
    angles = np.full((T, F), np.nan)
    qs = np.full((T, F, 7), np.nan)
    warm = np.full((T, 7), np.nan)
    rand = _random_starts(chain, restarts, seed)
    solves = 0
    last = 0
    for j, oMobj in enumerate(() if bounds_only else poses):
        last = j
        a = np.flatnonzero(alive)
        if not len(a):
            break
        R, t = oMobj[:3, :3], oMobj[:3, 3]
        P = mid[t_row[a]] @ R.T + t
        bins = adm[a]
        U = (y0[t_row[a]] * t_sign[a, None]) @ R.T
        Eb, Ec = eb[t_row[a]] @ R.T, ec[t_row[a]] @ R.T
        ok = np.zeros(len(a), dtype=bool)
        ex = np.zeros(len(a), dtype=bool)
        q_a = np.full((len(a), 7), np.nan)
        # first the warm start (each target's previous solution) and home, then restarts
        w = np.where(np.isnan(warm[a]), chain.q_home, warm[a])
        stages = ((None, PROBE_ITERATIONS), (rand, ITERATIONS), ("polish", polish))
        if staged:
            stages = (("warm", PROBE_ITERATIONS), ("siblings", PROBE_ITERATIONS)) + stages
        for starts, its in stages:
            if isinstance(starts, str) and starts == "warm":  # one start each: warm, else hint
                todo = np.flatnonzero(bins.any(axis=1))
                first = warm[a[todo]]
                if hints is not None:
                    first = np.where(np.isnan(first), hints[a[todo], j], first)
                has = ~np.isnan(first).any(axis=1)
                todo, Q0 = todo[has], first[has]
                rows = todo
                if not len(todo):
                    continue
            elif isinstance(starts, str) and starts == "siblings":
                todo = np.flatnonzero(~ex & bins.any(axis=1))
                if siblings is None or not len(todo) or not ex.any():
                    continue
                Q0, rows = _sibling_starts(siblings[a], bins, ex, q_a, todo)
                if not len(rows):
                    continue
            elif isinstance(starts, str):  # the near misses left, from where they ended
                todo = np.flatnonzero(ok & ~ex)
                if not its or not len(todo):
                    break
                Q0, rows = q_a[todo], todo
            elif not len(todo := np.flatnonzero(~(ex if polish_near else ok)
                                                & bins.any(axis=1))):
                continue  # (the polish may still have near misses to work on)
            elif starts is None:
                home = np.broadcast_to(chain.q_home, (len(todo), 7))
                Q0 = home if staged else np.concatenate([w[todo], home])
                rows = todo if staged else np.concatenate([todo, todo])
                if hints is not None:
                    h = hints[a[todo], j]
                    has = ~np.isnan(h).any(axis=1)
                    Q0 = np.concatenate([Q0, h[has]])
                    rows = np.concatenate([rows, todo[has]])
            else:
                Q0 = np.tile(starts, (len(todo), 1))
                rows = np.repeat(todo, len(starts))
            step_rows = CHUNK
            for b in range(0, len(rows), step_rows):
                r = rows[b:b + step_rows]
                q, pos, rot, conv, close = solve_free_angle(
                    chain, P[r], U[r], Eb[r], Ec[r], bins[r], Q0[b:b + step_rows], step_deg,
                    its, groups=r, near_pos=near[0], near_rot=near[1])
                solves += len(r)
                for k in np.flatnonzero(conv | close):
                    i = r[k]
                    if conv[k] and not ex[i]:
                        ex[i], ok[i], q_a[i] = True, True, q[k]
                    elif not ok[i]:
                        ok[i], q_a[i] = True, q[k]
        alive[a] = ok
        exact[a] &= ex
        exact[~alive] = False
        warm[a[ok]] = q_a[ok]
        if ok.any():
            Rf, _, _, _ = chain_fk(chain, q_a[ok])
            zt = Rf[:, :, 2]
            angles[a[ok], j] = np.mod(np.arctan2(np.einsum("bi,bi->b", zt, Ec[ok]),
                                                 np.einsum("bi,bi->b", zt, Eb[ok])), 2 * np.pi)
            qs[a[ok], j] = q_a[ok]
    return FreeFollow(t_cell, t_sign, alive, exact, angles, qs, last, restarts, step_deg, solves,
                      by_bounds, bins_left)


def _sibling_starts(groups, bins, done, q, todo):
    """Starts for the rows ``todo``: the solution ``q`` of the row of the same group that is
    ``done`` with its first bin nearest (circularly) the row's own first bin."""
    K = bins.shape[1]
    first = np.argmax(bins, axis=1)
    donors: dict[int, list[int]] = {}
    for d in np.flatnonzero(done):
        donors.setdefault(int(groups[d]), []).append(int(d))
    Q0, rows = [], []
    for i in todo:
        cand = donors.get(int(groups[i]))
        if not cand:
            continue
        dist = np.abs((first[cand] - first[i] + K // 2) % K - K // 2)
        Q0.append(q[cand[int(np.argmin(dist))]])
        rows.append(int(i))
    return (np.array(Q0).reshape(-1, 7), np.array(rows, dtype=int))


def grasp_pose(candidates, cell: int, sign: float, theta: float) -> np.ndarray:
    """``objMtcp`` (4,4) of contact pair ``cell`` with closing sign ``sign`` at approach
    angle ``theta`` (:mod:`.approach_geometry`'s convention)."""
    mid, y0, eb, ec = pair_frames(candidates, np.array([int(cell)]))
    z = np.cos(theta) * eb[0] + np.sin(theta) * ec[0]
    y = sign * y0[0]
    M = np.eye(4)
    M[:3, 0], M[:3, 1], M[:3, 2], M[:3, 3] = np.cross(y, z), y, z, mid[0]
    return M


#: Steps of the follow's bins by which :func:`lead_poses` ``around`` widens the arc of the
#: angles a target's solutions took.
AROUND_STEPS = 3


def lead_poses(candidates, ff: FreeFollow, per_target: int = 6, most: int = 400,
               around: bool = False, skip=()):
    """Fixed-angle grasps to try from a follow: for each target that converged at every
    sample (the steadiest angle first), the angles its solutions took (to 1 deg), the
    median first. ``around``: instead, the angles of a grid of the follow's bin width
    (``ff.step_deg``) over the arc those angles span widened by :data:`AROUND_STEPS` bins on
    both sides, nearest the median first, the ones taken left out: a relaxed solve stops
    at the edge of the angles that work at its sample (it starts elsewhere), so an angle
    that works at every sample may lie between or just beyond the ones taken. ``skip``:
    ``(cell, sign)`` of targets left out. Returns ``(objMtcp (G,4,4), cells (G,),
    signs (G,), angles (G,))``."""
    skip = set(skip)
    rows = np.array([t for t in np.flatnonzero(ff.exact)
                     if (int(ff.cells[t]), float(ff.signs[t])) not in skip], dtype=int)
    if not len(rows):
        return np.zeros((0, 4, 4)), np.zeros(0, int), np.zeros(0), np.zeros(0)
    ang = ff.angles[rows]
    c = np.exp(1j * ang)
    spread = 1.0 - np.abs(np.nanmean(c, axis=1))
    order = rows[np.argsort(spread, kind="stable")]
    out = []
    for t in order:
        a = ff.angles[t]
        a = a[np.isfinite(a)]
        centre = np.angle(np.mean(np.exp(1j * a))) % (2 * np.pi)
        taken = [np.round(np.degrees(x)) % 360 for x in [centre] + list(a)]
        if around:
            off = np.degrees(np.angle(np.exp(1j * (a - centre))))  # (-180, 180]
            step = float(ff.step_deg)
            lo, hi = off.min() - AROUND_STEPS * step, off.max() + AROUND_STEPS * step
            grid = np.arange(np.floor(lo / step), np.ceil(hi / step) + 1) * step
            grid = grid[(grid > -180.0) & (grid <= 180.0)]
            cand = [np.round(np.degrees(centre) + g) % 360
                    for g in sorted(grid, key=lambda g: (abs(g), g))]
            taken = set(taken)
            cand = [d for d in cand if d not in taken]
        else:
            cand = taken
        seen = []
        for d in cand:
            if d not in seen:
                seen.append(d)
            if len(seen) == per_target:
                break
        out += [(int(ff.cells[t]), float(ff.signs[t]), float(np.radians(d))) for d in seen]
        if len(out) >= most:
            break
    if not out:
        return np.zeros((0, 4, 4)), np.zeros(0, int), np.zeros(0), np.zeros(0)
    M = np.array([grasp_pose(candidates, c_, s_, a_) for c_, s_, a_ in out])
    return M, np.array([o[0] for o in out]), np.array([o[1] for o in out]), np.array([o[2] for o in out])


def _palm_clear(robot, objMtcp: np.ndarray, extents, opening: float) -> bool:
    """Whether the collision meshes on the TCP's joint (the hand, the last link; not the
    fingers, which touch the object) are apart from the object's bounding box (coal)."""
    import coal

    from .hand_check import tcp_placements

    cm = robot.collision_model
    j = robot.model.frames[robot.tcp_frame_id].parentJoint
    box = coal.Box(*np.asarray(extents, dtype=float))
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    for k, tcpMg in tcp_placements(robot, cm, opening).items():
        go = cm.geometryObjects[k]
        if go.parentJoint != j:
            continue
        M = objMtcp @ tcpMg
        res.clear()
        if coal.distance(go.geometry, coal.Transform3s(M[:3, :3].copy(), M[:3, 3].copy()), box,
                         coal.Transform3s(), req, res) <= 0.0:
            return False
    return True


@dataclass(frozen=True, eq=False)
class Leads:
    """Grasps at one fixed angle that follow a group pointwise (:func:`free_angle_leads`).

    Attributes:
        objMtcp: (G,4,4) TCP in the object's frame; cells: (G,) their contact pairs;
        angles: (G,) their approach angles (rad).
        q_along: (G,P,7) each grasp's solution at every sample of the group.
        cells_searched: Contact pairs looked at; solves: starting configurations solved.
    """

    objMtcp: np.ndarray
    cells: np.ndarray
    angles: np.ndarray
    q_along: np.ndarray
    cells_searched: int
    solves: int


def free_angle_leads(robot, segments, group, candidates, cells, extents, table: TableBox,
                     margin: float, want: int, fractions=CERT_FRACTIONS, chunk: int = 24,
                     restarts: int = RESTARTS, step_deg: float = STEP_DEG,
                     seed: int = 0, clear=None, obstacles: tuple = (), valid=None,
                     wide: bool = True) -> Leads:
    """Up to ``want`` grasps, each at one fixed approach angle, whose TCP the arm reaches
    within the joint limits at every sample of the segments ``group`` (the check of
    :func:`reach.follow_grasps`), with the hand out of the object and the table at every
    angle of its bin: the contact pairs ``cells`` (best first) are followed with the angle
    free (:func:`follow_free_angle`, ``chunk`` pairs at a time, stopping when enough are
    found) and the angles their solutions took are tried fixed, then, for the targets none
    of those serves, the angles around them (:func:`lead_poses`).
    ``clear(objMtcp, cell) -> bool``, optional: a further condition on a grasp (e.g. the
    planner's hand check of some way in), asked of the grasps that follow the group.
    ``obstacles``: the bins must keep the hand from them too (:func:`follow_free_angle`).
    ``valid(q_along (P,7), cell) -> bool``, optional: a grasp is kept only when its solutions
    along the group pass it (e.g. the arm clear of the obstacles at every sample).
    ``wide`` False: only the angles the solutions took, and a near miss is not restarted
    (the narrower search, before :func:`lead_poses` ``around`` and ``polish_near``)."""
    poses = np.array([screw_displace(segments[s].screw, segments[s].start_pose, float(f))
                      for s in group for f in fractions])
    cells = np.asarray(cells, dtype=int)
    Ms, cs, angs, qs = [], [], [], []
    solves, searched = 0, 0
    top = float(table.center[2] + table.half[2])
    for a in range(0, len(cells), chunk):
        part = cells[a:a + chunk]
        searched += len(part)
        ff = follow_free_angle(robot, poses, candidates, part, extents, table, margin,
                               step_deg=step_deg, restarts=restarts, seed=seed,
                               polish_near=wide, obstacles=obstacles)
        solves += ff.solves
        found: set = set()  # (cell, sign) handed over: one grasp each is enough
        # the angles the solutions took first, then those around them for the targets
        # with none (:func:`lead_poses`)
        for around, per_target in ((False, 6), (True, 24))[: 2 if wide else 1]:
            M, c, sg, ang = lead_poses(candidates, ff, per_target=per_target, around=around,
                                       skip=found)
            if len(M):  # the meshes out of the box (their vertices alone do not say it)
                keep = np.array([_palm_clear(robot, m, extents, float(candidates.width[k]))
                                 and hand_clears_table(hand_points(robot,
                                                                   float(candidates.width[k])),
                                                       poses @ m, top, margin).all()
                                 for m, k in zip(M, c)], dtype=bool)
                M, c, sg, ang = M[keep], c[keep], sg[keep], ang[keep]
            if not len(M):
                continue
            along: list = []
            ok = follow_grasps(robot, segments, group, M, fractions, solutions=along)
            if not ok.any():
                continue
            along = np.stack(along, axis=1)
            if valid is not None:
                ok &= np.array([bool(valid(q, int(k))) for q, k in zip(along, c)], dtype=bool)
            for k in np.flatnonzero(ok):
                key = (int(c[k]), float(sg[k]))
                if key in found or (clear is not None and not clear(M[k], int(c[k]))):
                    continue
                found.add(key)
                Ms.append(M[k]), cs.append(int(c[k])), angs.append(float(ang[k]))
                qs.append(along[k])
            if len(Ms) >= want:
                break
        if len(Ms) >= want:
            break
    n = min(len(Ms), want)
    q_along = np.array(qs[:n]) if n else np.zeros((0, len(poses), 7))
    return Leads(np.array(Ms[:n]).reshape(-1, 4, 4), np.array(cs[:n], dtype=int),
                 np.array(angs[:n]), q_along, searched, solves)
