"""What rules a window of approach angles out as a whole, computed at its centre: the palm in
the object (by its depth), the hand in the table (every vertex), the hand at an obstacle
(every vertex) and the wrist out of the arm's reach. Nothing else rules a window out (the inverse kinematics not converging leaves
it undecided: :mod:`.angle_windows`).

The palm is the geometry on the TCP's joint (the hand and the last link; not the fingers,
which touch the object), as the collision scene checks it: the convex hull of each
collision mesh (the scene replaces the meshes by their hulls). Against the object's
bounding box (centred on the object's origin, in its frame) coal gives the signed distance
of two convex sets (negative: minus the penetration depth).

The signed distance of two convex sets is ``max_u (min_b u.b - max_a u.a)`` over unit
directions ``u``: when every point of one set moves by at most ``d`` it changes by at most
``d``. Turning the hand by ``t`` about the closing line moves a point at distance ``r``
from the line by at most ``r |t|``, so a hull whose signed distance at a window's centre
is below ``-(r_max half + SLACK)`` (``r_max`` its farthest vertex from the line, ``half``
the window's half width) is in the box at every angle of the window: no grasp there
clears the object, whatever the arm does.

The table (:func:`table_in_window`): every vertex rigid with the TCP (:func:`hand_points`,
all of them, not the subset :func:`free_angle.table_admissible` bounds by) at the window's
centre, at each object pose; a vertex's height moves by at most its amplitude ``rho``
times ``half`` over the window, as in :func:`free_angle.table_admissible`.

The obstacles (:func:`obstacle_in_window`): as :func:`obstacle_bins.obstacle_admissible`
bounds a bin, every vertex rigid with the TCP at the window's centre, at each object pose,
against each obstacle's 1-Lipschitz distance bound (:meth:`Obstacle.distance_bound`): a
vertex whose bound is below ``margin - rho half - SLACK`` is nearer than the planner's
clearance margin to the obstacle (or in it) at every angle of the window, on every
inverse-kinematics branch (the vertex is rigid with the TCP).

The reach (:func:`reach_out_of_window`): the last joint's origin is rigid with the TCP, on
a circle of radius ``rho`` about the closing line, so over the window it moves by at most
``rho half``; the arm reaches it from the shoulder only within
:attr:`ArmChain.wrist_reach` (:func:`axis_ik.arm_reaches`), as
:func:`free_angle.wrist_admissible` bounds a bin.

The joint limits (:func:`limits_out_of_window`, only for windows the inverse kinematics
failed at a sample: it costs a search per window): at that sample no configuration with the
elbow's and the wrist's angles within their limits holds the grasp at any angle of the window
(:func:`reach_proof.prove_unreachable`: the shoulder seen from the last joint, which over the
window moves by at most its distance from the closing line times ``half``); a window not
proven whole is cut into thirds, each proven at a third of the width, down to a least width.

Units: m, rad.
"""

from __future__ import annotations

import numpy as np

from ..kinematics.axis_ik import arm_chain, circle_out_of_reach, wrist_circle
from ..kinematics.reach_proof import pose_slack, prove_unreachable
from .angle_bins import SLACK, pair_frames
from .free_angle import TableBox, grasp_pose
from .hand_check import hand_points

__all__ = ["limits_before_solving", "limits_out_of_window", "obstacle_in_window", "palm_hulls",
           "palm_in_box", "reach_out_of_window", "table_in_window"]

_HULLS: dict[int, tuple] = {}  # id(robot) -> (robot, hulls): the robot kept, its id never reused


def palm_hulls(robot) -> list[tuple[object, np.ndarray, float]]:
    """``(hull, tcpMgeom (4,4), r_max)`` of each collision mesh on the TCP's joint: its
    convex hull (coal), its placement in the TCP frame and its farthest vertex's distance
    from the closing line (the TCP's y axis)."""
    key = id(robot)
    if key not in _HULLS:
        import coal

        from .hand_check import tcp_placements

        cm = robot.collision_model
        j = robot.model.frames[robot.tcp_frame_id].parentJoint
        out = []
        for k, tcpMg in tcp_placements(robot, cm, 0.0).items():
            go = cm.geometryObjects[k]
            if go.parentJoint != j:
                continue
            g = go.geometry
            if hasattr(g, "vertices") and not isinstance(g, coal.ConvexBase):
                v = np.asarray(g.vertices(), dtype=float)
                pts = coal.StdVec_Vec3s()
                pts.extend([np.asarray(x, dtype=float) for x in v])
                g = coal.Convex.convexHull(pts, False, None)
                verts = v
            elif hasattr(g, "points"):
                verts = np.asarray(g.points(), dtype=float)
            else:  # a primitive: bound it by its bounding sphere about its centre
                g.computeLocalAABB()
                rad = float(g.aabb_radius)
                verts = rad * np.vstack([np.eye(3), -np.eye(3)]) + np.asarray(g.aabb_center)
            p = verts @ tcpMg[:3, :3].T + tcpMg[:3, 3]
            r = float(np.sqrt(p[:, 0] ** 2 + p[:, 2] ** 2).max())
            out.append((g, tcpMg, r))
        _HULLS[key] = (robot, out)
    return _HULLS[key][1]


def _window_frames(candidates, cells, signs, angles):
    """Per window: the pair's width (rounded to 0.1 mm, to group the hands), the pair's
    body-frame midpoint, its closing line times the window's sign, the axes ``e_b``, ``e_c``
    of :func:`angle_bins.pair_frames` and the window's centre angle."""
    widths = np.round(np.asarray(candidates.width, dtype=float)[cells], 4)
    mid, y0, eb, ec = pair_frames(candidates, cells)
    y = y0 * np.asarray(signs, dtype=float)[:, None]
    return widths, mid, y, eb, ec, np.asarray(angles, dtype=float)


def palm_in_box(robot, candidates, cells, signs, angles, half: float, extents) -> np.ndarray:
    """(W,) bool: for window ``w`` (contact pair ``cells[w]``, closing sign ``signs[w]``, the
    angles ``angles[w] +- half``) some palm hull is inside the object's box by more than its
    ``r_max * half + SLACK`` at the centre: in the box at every angle of the window."""
    import coal

    box = coal.Box(*np.asarray(extents, dtype=float))
    I3 = coal.Transform3s()
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    hulls = palm_hulls(robot)
    out = np.zeros(len(cells), dtype=bool)
    for w, (c, s, a) in enumerate(zip(cells, signs, angles)):
        objMtcp = grasp_pose(candidates, int(c), float(s), float(a))
        for g, tcpMg, r in hulls:
            M = objMtcp @ tcpMg
            res.clear()
            d = coal.distance(g, coal.Transform3s(M[:3, :3].copy(), M[:3, 3].copy()), box, I3,
                              req, res)
            if d < -(r * half + SLACK):
                out[w] = True
                break
    return out


def table_in_window(robot, candidates, cells, signs, angles, half: float, poses,
                    table: TableBox, margin: float) -> np.ndarray:
    """(W,) bool: at some object pose of ``poses`` (F,4,4), with the hand over the table's
    footprint (the whole hand, as :func:`free_angle.table_admissible` asks), some vertex of
    the hand is within ``margin`` of the table box's top (less :data:`SLACK`) and above its
    bottom at every angle of the window ``angles[w] +- half`` of contact pair ``cells[w]``,
    sign ``signs[w]``: every grasp of the window is in the table there."""
    cells = np.asarray(cells, dtype=int)
    out = np.zeros(len(cells), dtype=bool)
    if not len(cells):
        return out
    c0, h = np.asarray(table.center, dtype=float), np.asarray(table.half, dtype=float)
    top, bottom = c0[2] + h[2] + margin - SLACK, c0[2] - h[2]
    widths, mid, y, eb, ec, th = _window_frames(candidates, cells, signs, angles)
    for w in np.unique(widths):
        pts = hand_points(robot, float(w))
        reach = float(np.linalg.norm(pts, axis=1).max())
        k = np.flatnonzero(widths == w)
        for oMobj in np.asarray(poses, dtype=float).reshape(-1, 4, 4):
            R, t = oMobj[:3, :3], oMobj[:3, 3]
            m_w = mid[k] @ R.T + t
            over = np.all(np.abs(m_w[:, :2] - c0[:2]) < h[:2] - reach, axis=1)
            kk = k[over & ~out[k] & (m_w[:, 2] - reach < top)]
            if not len(kk):
                continue
            yw, bw, cw = y[kk] @ R.T, eb[kk] @ R.T, ec[kk] @ R.T
            yb, yc = np.cross(yw, bw)[:, 2], np.cross(yw, cw)[:, 2]
            a = (mid[kk] @ R.T + t)[:, 2][:, None] + yw[:, 2][:, None] * pts[None, :, 1]
            b = pts[None, :, 0] * yb[:, None] + pts[None, :, 2] * bw[:, 2][:, None]
            c = pts[None, :, 0] * yc[:, None] + pts[None, :, 2] * cw[:, 2][:, None]
            z = a + b * np.cos(th[kk])[:, None] + c * np.sin(th[kk])[:, None]
            dz = np.sqrt(b * b + c * c) * half
            out[kk] = ((z + dz < top) & (z - dz > bottom)).any(axis=1)
    return out


def obstacle_in_window(robot, candidates, cells, signs, angles, half: float, poses,
                       obstacles, margin: float) -> np.ndarray:
    """(W,) bool: at some object pose of ``poses`` (F,4,4) some vertex rigid with the TCP
    (fingers at the pair's width) is nearer than ``margin`` to some obstacle (or inside it)
    at every angle of the window ``angles[w] +- half`` of contact pair ``cells[w]``, sign
    ``signs[w]`` (module docstring): the planner's collision check rejects every grasp of
    the window there. A mesh (a surface) and the outside of a hull bound nothing."""
    cells = np.asarray(cells, dtype=int)
    out = np.zeros(len(cells), dtype=bool)
    obs = [ob for ob in obstacles if ob.kind != "mesh"]
    if not len(cells) or not obs:
        return out
    widths, mid, y, eb, ec, th = _window_frames(candidates, cells, signs, angles)
    for w in np.unique(widths):
        pts = hand_points(robot, float(w))
        if not len(pts):
            continue
        rho = np.sqrt(pts[:, 0] ** 2 + pts[:, 2] ** 2)
        need = margin - (rho * half + SLACK)  # (V,): a vertex bound below this is a hit
        reach = float(np.linalg.norm(pts, axis=1).max())
        k = np.flatnonzero(widths == w)
        # the TCP frame of each window at its centre angle (object frame)
        z = np.cos(th[k])[:, None] * eb[k] + np.sin(th[k])[:, None] * ec[k]
        x = np.cross(y[k], z)
        P_obj = (mid[k][:, None, :] + pts[None, :, 0, None] * x[:, None, :]
                 + pts[None, :, 1, None] * y[k][:, None, :]
                 + pts[None, :, 2, None] * z[:, None, :])  # (n,V,3)
        for oMobj in np.asarray(poses, dtype=float).reshape(-1, 4, 4):
            R, t = oMobj[:3, :3], oMobj[:3, 3]
            m_w = mid[k] @ R.T + t
            for ob in obs:
                kk = np.flatnonzero(~out[k] & (np.linalg.norm(m_w - ob.centre, axis=1)
                                               <= reach + ob.radius + margin))
                if not len(kk):
                    continue
                Ro, to = ob.oMo[:3, :3], ob.oMo[:3, 3]
                p = ((P_obj[kk] @ R.T + t) - to) @ Ro  # (n,V,3) in the obstacle's frame
                lo, hi = ob.local_bounds
                # a vertex farther than the margin from the obstacle's own box is no hit
                close = np.all((p > lo - margin) & (p < hi + margin), axis=2)
                r_, v_ = np.nonzero(close)
                if not len(r_):
                    continue
                d = ob.local_distance_bound(p[r_, v_])
                hit = np.zeros(len(kk), dtype=bool)
                hit[r_[d < need[v_]]] = True
                out[k[kk[hit]]] = True
    return out


def reach_out_of_window(robot, candidates, cells, signs, angles, half: float,
                        poses) -> np.ndarray:
    """(W,) bool: at some object pose of ``poses`` (F,4,4) the last joint's origin is farther
    from the shoulder than the arm's reach to it (:func:`axis_ik.arm_reaches`) at every
    angle of the window ``angles[w] +- half`` of contact pair ``cells[w]``, sign
    ``signs[w]``: no configuration within the joint limits holds it. Or the circle the
    joint before the last lies on (:func:`axis_ik.wrist_circle`) is beyond that joint's
    reach (:func:`axis_ik.circle_out_of_reach`) at every angle of the window: each of its
    points is rigid with the TCP for a given last-joint angle, at most ``rho + |c| + r``
    from the closing line, so it moves by at most that times ``half``."""
    cells = np.asarray(cells, dtype=int)
    out = np.zeros(len(cells), dtype=bool)
    if not len(cells):
        return out
    chain = arm_chain(robot)
    o, a_t, c, r = wrist_circle(chain)  # the last joint's origin and axis in the TCP frame
    reach7 = chain.wrist_reach
    rho = float(np.hypot(o[0], o[2]))
    slack = (rho + abs(c) + r) * half
    mid, y0, eb, ec = pair_frames(candidates, cells)
    y = y0 * np.asarray(signs, dtype=float)[:, None]
    th = np.asarray(angles, dtype=float)[:, None]
    z = np.cos(th) * eb + np.sin(th) * ec
    x = np.cross(y, z)
    origin = mid + o[0] * x + o[1] * y + o[2] * z  # (W,3) object frame
    axis = a_t[0] * x + a_t[1] * y + a_t[2] * z
    for oMobj in np.asarray(poses, dtype=float).reshape(-1, 4, 4):
        p = origin @ oMobj[:3, :3].T + oMobj[:3, 3]
        out |= np.linalg.norm(p - chain.shoulder, axis=1) - rho * half > reach7 + 1e-9
        out |= circle_out_of_reach(chain, p, axis @ oMobj[:3, :3].T, slack)
    return out


def _window_tcp(candidates, cells, signs, angles, poses) -> np.ndarray:
    """(W,4,4) world TCP poses of grasps ``(cells, signs, angles)`` at object poses
    ``poses`` (W,4,4), one each."""
    mid, y0, eb, ec = pair_frames(candidates, np.asarray(cells, dtype=int))
    y = y0 * np.asarray(signs, dtype=float)[:, None]
    th = np.asarray(angles, dtype=float)[:, None]
    z = np.cos(th) * eb + np.sin(th) * ec
    M = np.tile(np.eye(4), (len(mid), 1, 1))
    M[:, :3, 0], M[:, :3, 1], M[:, :3, 2], M[:, :3, 3] = np.cross(y, z), y, z, mid
    return np.asarray(poses, dtype=float) @ M


def _prove_grasps(chain, candidates, cells, signs, angles, poses, half_width: float,
                  tolerance: tuple[float, float]):
    """:func:`reach_proof.prove_unreachable` of grasps ``(cells, signs, angles)`` at object
    poses ``poses`` (W,4,4), one each, for every angle within ``half_width`` of theirs: the
    shoulder's slack its distance from the closing line times ``half_width``, plus
    :data:`SLACK`, plus what the inverse kinematics' ``tolerance`` (m, rad) allows
    (:func:`reach_proof.pose_slack`)."""
    T = _window_tcp(candidates, cells, signs, angles, poses)
    line = np.cross(chain.shoulder - T[:, :3, 3], T[:, :3, 1])
    tol = pose_slack(chain, T, *tolerance)
    return prove_unreachable(chain, T, np.linalg.norm(line, axis=1) * half_width + SLACK + tol)


#: The rounds of :func:`limits_out_of_window`'s search of the other samples: the distances
#: from the sample tried first, nearest first (each round one batch, only for the pieces the
#: rounds before did not prove); a last round takes every distance beyond them.
_ROUNDS = ((1,), (2, 3))


def limits_out_of_window(robot, candidates, cells, signs, angles, half: float, poses,
                         first, least_half: float, budget: int | None = None,
                         tolerance: tuple[float, float] = (0.0, 0.0)
                         ) -> tuple[np.ndarray, int]:
    """``(out, boxes)``: (W,) bool, at some object pose of ``poses`` (F,4,4) no configuration
    with the elbow's and the wrist's joints within their limits holds the grasp of contact
    pair ``cells[w]``, sign ``signs[w]`` at any angle of ``angles[w] +- half``
    (:func:`reach_proof.prove_unreachable`, the shoulder's slack its distance from the closing
    line times the half width, plus :data:`SLACK`, plus what the planner's inverse
    kinematics tolerates, ``tolerance`` (m, rad): :func:`reach_proof.pose_slack`). Each
    window is tried at its sample ``first[w]`` (where the inverse kinematics failed), then
    at the others (the nearest first, :data:`_ROUNDS`, each piece until one proves it); a
    window no sample proves whole is cut into three thirds, each proven alone (at any
    sample), down to the half width ``least_half``; it is out only when every piece is. A
    piece whose centre angle no sample proves out leaves its window undecided at once (no
    piece holding that angle can be proven). ``budget``: once this many boxes are spent, the
    windows not proven yet are left (not out). ``boxes``: the proof's cost (boxes
    evaluated)."""
    chain = arm_chain(robot)
    cells = np.asarray(cells, dtype=int)
    W = len(cells)
    out = np.zeros(W, dtype=bool)
    if not W:
        return out, 0
    signs = np.asarray(signs, dtype=float)
    poses = np.asarray(poses, dtype=float).reshape(-1, 4, 4)
    F = len(poses)
    first = np.asarray(first, dtype=int)
    owner = np.arange(W)  # the pieces: their window, centre angle and half width
    ang = np.asarray(angles, dtype=float).copy()
    h = float(half)
    failed = np.zeros(W, dtype=bool)  # some piece of the window was not proven
    boxes = 0

    def prove(own, a, samples, half_width):
        nonlocal boxes
        proof = _prove_grasps(chain, candidates, cells[own], signs[own], a, poses[samples],
                              half_width, tolerance)
        boxes += int(proof.boxes.sum())
        return proof

    def anywhere(own, a, half_width) -> np.ndarray:
        """Whether some sample (other than ``first``) proves each piece: the samples
        nearest ``first`` first (a pose out of reach mostly has neighbours out of reach),
        each piece only until one proves it."""
        found = np.zeros(len(own), dtype=bool)
        f0 = first[own]
        last = max(max(r) for r in _ROUNDS) + 1
        for ds in _ROUNDS + (range(last, F),):  # one batch per round of distances
            k = np.flatnonzero(~found)
            if not len(k):
                break
            d = np.array([s * d for d in ds if d < F for s in (-1, 1)])
            f = f0[k][:, None] + d[None, :]
            ok = (f >= 0) & (f < F)
            r, c = np.nonzero(ok)
            if len(r):
                hit = prove(own[k][r], a[k][r], f[r, c], half_width).proven
                found[k[np.unique(r[hit])]] = True
        return found

    while len(owner):
        if budget is not None and boxes >= budget:
            failed[owner] = True
            break
        proof = prove(owner, ang, first[owner], h)
        if not proof.applies:
            return out, boxes
        bad = np.flatnonzero(~proof.proven)
        if len(bad) and F > 1:  # the pieces left: at every other sample
            bad = bad[~anywhere(owner[bad], ang[bad], h)]
        if h / 3 < least_half - 1e-12:
            failed[owner[bad]] = True
            break
        owner, ang = owner[bad], ang[bad]
        if len(owner):
            # a piece whose centre angle alone no sample proves out holds an angle that no
            # piece of it will rule out: its window is undecided, its other pieces need not
            # be cut further
            at_first = prove(owner, ang, first[owner], 0.0).proven
            centre = at_first.copy()
            if F > 1 and (~at_first).any():
                centre[~at_first] = anywhere(owner[~at_first], ang[~at_first], 0.0)
            failed[owner[~centre]] = True
        keep = ~failed[owner]
        owner, ang = owner[keep], ang[keep]
        h /= 3
        owner = np.repeat(owner, 3)
        ang = (ang[:, None] + 2 * h * np.array([-1.0, 0.0, 1.0])[None, :]).reshape(-1)
    out[:] = ~failed
    return out, boxes


def limits_before_solving(robot, candidates, cells, signs, angles, half: float, poses,
                          least_half: float, budget: int, chunk: int,
                          tolerance: tuple[float, float] = (0.0, 0.0),
                          min_yield: float = 0.0) -> tuple[np.ndarray, np.ndarray, int]:
    """``(out, tried, boxes)``: :func:`limits_out_of_window` for windows no inverse kinematics
    has tried yet, at no known failing sample. First the centre angle of each window, pose
    by pose of ``poses`` up to the first that rules it out (a window whose centre no pose
    rules out cannot be ruled out whole, nor cut into pieces: the piece holding the centre
    stays), then the whole window (cut as :func:`limits_out_of_window` cuts it) from the
    first pose that ruled its centre out. ``chunk`` windows first, then twice as many at a
    time (one batch of many costs less than many small ones), while the boxes spent stay
    below ``budget`` and the windows ruled out are at least ``min_yield`` of those tried
    (where most windows are in reach, the inverse kinematics decides them for less).
    ``out`` (W,): ruled out; ``tried`` (W,): settled by this (ruled out, or not provable
    at any pose); the windows of the chunks not reached are neither. ``boxes``: the cost."""
    W = len(cells)
    out, tried = np.zeros(W, dtype=bool), np.zeros(W, dtype=bool)
    boxes = 0
    if not W or budget <= 0:
        return out, tried, 0
    chain = arm_chain(robot)
    poses = np.asarray(poses, dtype=float).reshape(-1, 4, 4)
    F = len(poses)
    cells, signs = np.asarray(cells, dtype=int), np.asarray(signs, dtype=float)
    angles = np.asarray(angles, dtype=float)
    k0, size = 0, int(chunk)
    while k0 < W:
        if boxes >= budget or out.sum() < min_yield * tried.sum():
            break
        k = np.arange(k0, min(W, k0 + size))
        k0, size = k0 + size, 2 * size
        # the centres pose by pose, each window up to the first pose that rules it out
        at = np.full(len(k), -1)
        for f in range(F):
            w = np.flatnonzero(at < 0)
            if not len(w):
                break
            proof = _prove_grasps(chain, candidates, cells[k[w]], signs[k[w]], angles[k[w]],
                                  poses[np.full(len(w), f)], 0.0, tolerance)
            boxes += int(proof.boxes.sum())
            if not proof.applies:
                return out, tried, boxes
            at[w[proof.proven]] = f
        tried[k] = True
        w = np.flatnonzero(at >= 0)
        if not len(w):
            continue
        res, b = limits_out_of_window(robot, candidates, cells[k[w]], signs[k[w]],
                                      angles[k[w]], half, poses, at[w], least_half,
                                      max(budget - boxes, 1), tolerance)
        boxes += b
        out[k[w]] = res
        if boxes >= budget:  # the budget may have stopped the proof of the others
            tried[k[w[~res]]] = False
    return out, tried, boxes
