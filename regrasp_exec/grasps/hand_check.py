"""Collisions that follow from the TCP pose alone: the hand, the fingers and the last link.

The collision geometry that moves rigidly with the TCP (``panda_link7``, the hand and the
fingers at a given opening: :func:`tcp_placements`) is where it is whatever the arm's
inverse kinematics: its distance to the object and to the table at a TCP pose needs no
joint configuration. So an approach (or a retreat) whose hand runs into the object at one
of its TCP poses fails for every branch the carry planner could choose, and for every way
in the executive could try with the same poses near the grasp. :func:`hand_path_hit`
finds that before the carry is planned, in a few milliseconds, where the dense check of the
planned joint path (:func:`collision.check_path`) comes only after it (a tenth of a second
to a second per try).

It checks the pairs that :func:`collision.check_path` checks with the object at rest (the
hand not holding it), with the same requirements: the object pairs must not touch, the
table pairs must keep the robot's clearance margin. A tracked configuration puts the TCP
within the IK tolerance of its pose: tracking stops at 0.05 mm / 0.0005 rad, and accepts at
most 0.5 mm / 0.005 rad; the tracked approach and retreat samples of the 17 shipped plans
stay within 0.049 mm and 0.00016 rad of their poses (0.03 mm at a hand point 0.2 m from the
TCP). So a pose is rejected only when a pair misses its requirement by more than ``slack``
(0.3 mm): what is rejected here, the dense check of the tracked path rejects too. A pose
that passes is not thereby clear (that is the dense check's to say).
"""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin

from ..exceptions import MotionFailure

__all__ = ["HAND_SLACK_M", "hand_pairs", "hand_path_hit", "hand_points", "rigid_with_tcp",
           "tcp_placements"]

HAND_SLACK_M = 0.0003
"""How far (m) a pair must miss its requirement at a path pose to reject the path."""


def rigid_with_tcp(model, tcp_frame_id: int, go) -> bool:
    """Whether a collision geometry moves rigidly with the TCP (given the finger opening):
    it hangs on the TCP's joint (the last arm link, the hand) or on a joint right after it
    (the fingers)."""
    j = model.frames[tcp_frame_id].parentJoint
    return go.parentJoint == j or (go.parentJoint > 0 and model.parents[go.parentJoint] == j)


def tcp_placements(robot, geom_model, opening: float) -> dict[int, np.ndarray]:
    """``tcpMgeom`` (4x4) of each geometry of ``geom_model`` rigid with the TCP (by id, in
    id order), the fingers at ``opening``: where it is follows from the TCP pose alone."""
    model = robot.model
    data, gdata = model.createData(), pin.GeometryData(geom_model)
    q = robot.full_q(np.asarray(robot.spec.q_home, dtype=float), opening)
    pin.forwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, geom_model, gdata)
    tcpMo = pin.updateFramePlacement(model, data, robot.tcp_frame_id).inverse()
    return {k: (tcpMo * gdata.oMg[k]).homogeneous.copy()
            for k, go in enumerate(geom_model.geometryObjects)
            if rigid_with_tcp(model, robot.tcp_frame_id, go)}


def hand_pairs(scene, opening: float) -> list[tuple[int, int, np.ndarray]]:
    """The pairs of the geometry rigid with the TCP with the object, the table or an obstacle.

    Args:
        scene: A :class:`collision_scene.CollisionScene`.
        opening: The finger opening (m).

    Returns:
        ``(pair index, geometry id of the other side, tcpMgeom (4,4))`` per pair that
        :func:`collision.check_path` checks with the object at rest.
    """
    key = round(float(opening), 5)
    cache = scene.__dict__.setdefault("_hand_pairs", {})
    if key in cache:
        return cache[key]
    gm = scene.geom_model
    rigid = tcp_placements(scene.robot, gm, opening)
    others = (scene.object_id, scene.table_id, *getattr(scene, "obstacle_ids", ()))
    out = []
    for k in scene.active_pairs(held=False, object_table_allowed=True):
        cp = gm.collisionPairs[int(k)]
        for g, o in ((cp.first, cp.second), (cp.second, cp.first)):
            if o in others and g in rigid:
                out.append((int(k), int(o), rigid[g]))
    cache[key] = out
    return out


def hand_path_hit(scene, oMtcp: np.ndarray, opening: float, oMobj: np.ndarray, margin: float,
                  phase: str, segments: tuple[int, ...] = (),
                  slack: float = HAND_SLACK_M, skip: bool = True) -> MotionFailure | None:
    """The collision of the hand at the first TCP pose of ``oMtcp`` where it is certain.

    Args:
        scene: A :class:`collision_scene.CollisionScene`.
        oMtcp: (T,4,4) TCP poses of the path (world).
        opening: The finger opening (m).
        oMobj: The object's pose (4x4, at rest).
        margin: The clearance the table and obstacle pairs must keep (m); the object pairs
            need > 0.
        phase, segments: Named in the failure.
        slack: A pair is a collision when it misses its requirement by more than this (m).
        skip: Leave out a pair at the poses where the motion since it was computed cannot
            bring it to its requirement (the same answer; False: every pair at every pose).

    Returns:
        A :class:`MotionFailure` (cause ``collision``) naming the pair, the sample and the
        depth (or the distance and the requirement), or None when no pose is certain to
        collide.
    """
    gm = scene.geom_model
    pairs = hand_pairs(scene, opening)
    if not pairs:
        return None
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    obj_tf = coal.Transform3s(np.asarray(oMobj)[:3, :3].copy(), np.asarray(oMobj)[:3, 3].copy())
    tab = gm.geometryObjects[scene.table_id].placement
    tab_tf = coal.Transform3s(tab.rotation, tab.translation)
    checks = []  # per pair: its index, the hand geometry, the other's geometry and pose, need
    for k, o, tcpMg in pairs:
        cp = gm.collisionPairs[k]
        g = cp.first if cp.second == o else cp.second
        is_obj = o == scene.object_id
        if is_obj or o == scene.table_id:
            other_tf = obj_tf if is_obj else tab_tf
        else:  # an obstacle, where it stands
            P = gm.geometryObjects[o].placement
            other_tf = coal.Transform3s(P.rotation, P.translation)
        checks.append((k, gm.geometryObjects[g].geometry, tcpMg, gm.geometryObjects[o].geometry,
                       other_tf, 0.0 if is_obj else margin))
    Ms = np.asarray(oMtcp, dtype=float)
    # Each geometry is rigid with the TCP and the others stand still: from one pose to the
    # next no point of it moves more than |dp| + angle * rho (rho: its farthest point from
    # the TCP), so a pair's distance falls by at most that sum. A pair that far clear of its
    # requirement is not computed at the poses between (coal's distances here do not depend
    # on the queries before them: the same failure, or none).
    reach = np.array([_reach(geom, tcpMg) for _, geom, tcpMg, *_ in checks])
    moved, turned = _travel(Ms)
    S = moved[:, None] + turned[:, None] * reach[None, :]  # (T, C): the bound from pose 0
    due = np.zeros(len(checks), dtype=int)
    for i, M in enumerate(Ms):
        for c, (k, geom, tcpMg, other, other_tf, need) in enumerate(checks):
            if due[c] > i:
                continue
            oMg = M @ tcpMg
            res.clear()
            d = coal.distance(geom, coal.Transform3s(oMg[:3, :3].copy(), oMg[:3, 3].copy()),
                              other, other_tf, req, res)
            # the next pose where the bound may reach the requirement
            room = d - (need - slack) - SKIP_EPS_M
            due[c] = (i + 1 if not (skip and room > 0 and np.isfinite(reach[c])) else
                      int(np.searchsorted(S[:, c], S[i, c] + room, side="left")))
            if d < need - slack:
                a, b = scene.pair_names[k]
                what = (f"depth {-d * 1000:.1f} mm" if d < 0 else
                        f"{d * 1000:.1f} mm apart (required {need * 1000:.1f} mm: safety "
                        f"margin {margin * 1000:.1f} mm)")
                return MotionFailure(phase, "collision", tuple(segments),
                                     detail=f"{a} vs {b} at sample {i} ({what}), at the TCP "
                                            "pose of the path: the hand is there on any "
                                            "inverse-kinematics branch")
    return None


SKIP_EPS_M = 1e-5
"""What :func:`hand_path_hit` keeps of a pair's room before it leaves it out (m; coal's
distances are exact to about 1e-6 m)."""


def _travel(Ms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """From the first pose of ``Ms`` (T,4,4) to each: the summed translations (m) and the
    summed rotation angles (rad) of the steps between poses (an angle from the chord of
    the two rotations, exact to rounding also when small)."""
    if len(Ms) < 2:
        return np.zeros(len(Ms)), np.zeros(len(Ms))
    dp = np.linalg.norm(np.diff(Ms[:, :3, 3], axis=0), axis=1)
    chord = np.linalg.norm(np.diff(Ms[:, :3, :3], axis=0), axis=(1, 2)) / (2.0 * np.sqrt(2.0))
    dth = 2.0 * np.arcsin(np.clip(chord, 0.0, 1.0)) * (1.0 + 1e-9)
    return np.concatenate([[0.0], np.cumsum(dp)]), np.concatenate([[0.0], np.cumsum(dth)])


def _reach(geometry, tcpMg: np.ndarray) -> float:
    """The largest distance (m) of the geometry's points from the TCP origin (inf: unknown)."""
    if isinstance(geometry, coal.BVHModelBase):
        V = np.asarray(geometry.vertices(), dtype=float)
    elif isinstance(geometry, coal.ConvexBase):
        V = np.asarray(geometry.points(), dtype=float)
    elif isinstance(geometry, coal.Box):
        h = np.asarray(geometry.halfSide, dtype=float)
        V = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h
    else:
        return np.inf
    M = np.asarray(tcpMg, dtype=float)
    return float(np.linalg.norm(V @ M[:3, :3].T + M[:3, 3], axis=1).max()) * (1.0 + 1e-9)


_HANDS: dict[tuple, np.ndarray] = {}


def hand_points(robot, opening: float) -> np.ndarray:
    """The vertices (mesh) and corners (box) of the collision geometry rigid with the TCP, in
    the TCP frame (V,3), m: the hand, the fingers at ``opening`` and the last arm link
    (``panda_link7``: it turns with the last joint, so with the hand).

    Where these are follows from the TCP pose alone, without any inverse kinematics; the
    lowest point of a mesh is one of its vertices, so a vertex nearer the table than the
    clearance margin is a collision the planner rejects, whatever the arm does.
    """
    key = (id(robot), round(float(opening), 4))
    if key in _HANDS:
        return _HANDS[key]
    cm = robot.collision_model
    pts = []
    signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], float)
    for k, M in tcp_placements(robot, cm, opening).items():
        g = cm.geometryObjects[k].geometry
        if isinstance(g, coal.BVHModelBase):
            v = np.asarray(g.vertices(), dtype=float)
        elif isinstance(g, coal.Box):
            v = signs * np.asarray(g.halfSide, dtype=float)
        else:
            continue
        pts.append(v @ M[:3, :3].T + M[:3, 3])
    _HANDS[key] = np.concatenate(pts) if pts else np.zeros((0, 3))
    return _HANDS[key]
