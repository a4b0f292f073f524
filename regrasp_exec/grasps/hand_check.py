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

A pair is handed to coal only where it could miss its requirement: a lower bound on its
distance (:func:`_distance_bounds`: the hand geometry's bounding sphere against a box's
slabs, or against the other's bounding sphere) that clears the requirement by
:data:`BOUND_GAP_M` rules it out without a distance query, so the result (the first pose
and pair that miss) is the one of querying every pair, and an obstacle away from the hand
costs a few arithmetic operations instead of a GJK run.
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from ..exceptions import MotionFailure

__all__ = ["HAND_SLACK_M", "hand_pairs", "hand_path_hit", "hand_points", "rigid_with_tcp",
           "tcp_placements"]

HAND_SLACK_M = 0.0003
"""How far (m) a pair must miss its requirement at a path pose to reject the path."""

BOUND_GAP_M = 0.001
"""How far (m) a pair's distance bound must clear its requirement for the pair to be left
unqueried (coal's distances of separated convex shapes are exact to far less)."""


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
                  slack: float = HAND_SLACK_M) -> MotionFailure | None:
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

    Returns:
        A :class:`MotionFailure` (cause ``collision``) naming the pair, the sample and the
        depth (or the distance and the requirement), or None when no pose is certain to
        collide.
    """
    checks = _hand_checks(scene, opening)
    if not checks.rows:
        return None
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    oMobj = np.asarray(oMobj, dtype=float)
    obj_tf = coal.Transform3s(oMobj[:3, :3].copy(), oMobj[:3, 3].copy())
    poses = np.asarray(oMtcp, dtype=float).reshape(-1, 4, 4)
    # the (pose, pair) that could miss the requirement, in pose order, then pair order
    needs = np.where(checks.is_obj, 0.0, margin)
    maybe = _distance_bounds(poses, checks, oMobj) < needs - slack + BOUND_GAP_M
    for i, n in zip(*np.nonzero(maybe)):
        k, geom, tcpMg, other, other_tf = checks.rows[n]
        need = float(needs[n])
        other_tf = obj_tf if other_tf is None else other_tf
        oMg = poses[i] @ tcpMg
        res.clear()
        d = coal.distance(geom, coal.Transform3s(oMg[:3, :3].copy(), oMg[:3, 3].copy()),
                          other, other_tf, req, res)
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


_SPHERES: dict[int, tuple] = {}


def _bounding_sphere(geom) -> tuple[np.ndarray, float] | None:
    """``(centre (3,), radius)`` in the geometry's frame of a sphere holding ``geom`` (its
    swept-sphere radius included), or None for a kind without one here (an octree: its
    pairs are always queried)."""
    hit = _SPHERES.get(id(geom))
    if hit is not None and hit[0] is geom:
        return hit[1]
    if isinstance(geom, coal.Box):
        c, r = np.zeros(3), float(np.linalg.norm(geom.halfSide))
    elif isinstance(geom, coal.Cylinder):
        c, r = np.zeros(3), float(np.hypot(geom.radius, geom.halfLength))
    elif isinstance(geom, coal.Sphere):
        c, r = np.zeros(3), float(geom.radius)
    elif isinstance(geom, (coal.ConvexBase, coal.BVHModelBase)):
        v = np.asarray(geom.points() if isinstance(geom, coal.ConvexBase) else geom.vertices(),
                       dtype=float).reshape(-1, 3)
        if not len(v):
            return None
        c = 0.5 * (v.min(axis=0) + v.max(axis=0))
        r = float(np.linalg.norm(v - c, axis=1).max())
    else:
        return None
    if isinstance(geom, coal.ShapeBase):
        r += float(geom.getSweptSphereRadius())
    _SPHERES[id(geom)] = (geom, (c, r))  # the geometry kept alive, so its id is not reused
    return c, r


@dataclass(frozen=True, eq=False)
class _HandChecks:
    """The pairs of :func:`hand_pairs` at one opening as :func:`hand_path_hit` checks them,
    with what their distance bounds need (:func:`_distance_bounds`).

    Attributes:
        rows: Per pair: its index, the hand geometry, its ``tcpMgeom``, the other geometry
            and its placement (a ``coal.Transform3s``; None for the object, placed per call).
        is_obj: (P,) bool: the other is the object (its requirement is > 0, not the margin).
        box, ball: The bounded pairs with the table or an obstacle whose other is a box
            (``pair indices, hand sphere centres in the TCP frame (B,3), radii (B,), box
            rotations (B,3,3), translations (B,3), half sides (B,3)``) or has a bounding
            sphere (``pair indices, centres (S,3), radii of both spheres summed (S,), the
            other's centres (S,3)``).
        obj_ball: The same as ``ball`` for the object's pairs, its sphere's centre in its own
            frame (its pose is applied per call).
    """

    rows: tuple
    is_obj: np.ndarray
    box: tuple | None
    ball: tuple | None
    obj_ball: tuple | None


def _hand_checks(scene, opening: float) -> _HandChecks:
    """:class:`_HandChecks` of ``scene`` at ``opening`` (cached on the scene per opening)."""
    key = round(float(opening), 5)
    cache = scene.__dict__.setdefault("_hand_checks", {})
    if key in cache:
        return cache[key]
    gm = scene.geom_model
    rows, is_obj = [], []
    parts: dict[str, list] = {"box": [], "ball": [], "obj_ball": []}
    for n, (k, o, tcpMg) in enumerate(hand_pairs(scene, opening)):
        cp = gm.collisionPairs[k]
        g = cp.first if cp.second == o else cp.second
        geom, other = gm.geometryObjects[g].geometry, gm.geometryObjects[o].geometry
        obj = o == scene.object_id
        P = gm.geometryObjects[o].placement  # the table or an obstacle, where it stands
        tf = None if obj else coal.Transform3s(P.rotation, P.translation)
        rows.append((k, geom, tcpMg, other, tf))
        is_obj.append(obj)
        sphere = _bounding_sphere(geom)
        if sphere is None:
            continue
        p_tcp = tcpMg[:3, :3] @ sphere[0] + tcpMg[:3, 3]  # the sphere's centre, TCP frame
        held = _bounding_sphere(other)
        if obj:  # placed per call: its bounding sphere, in its own frame
            if held is not None:
                parts["obj_ball"].append((n, p_tcp, sphere[1] + held[1], held[0]))
            continue
        R, t = np.asarray(tf.getRotation()), np.asarray(tf.getTranslation())
        if isinstance(other, coal.Box) and float(other.getSweptSphereRadius()) == 0.0:
            parts["box"].append((n, p_tcp, sphere[1], R, t,
                                 np.asarray(other.halfSide, dtype=float)))
        elif held is not None:
            parts["ball"].append((n, p_tcp, sphere[1] + held[1], R @ held[0] + t))
    arrays = {name: tuple(np.array(x) for x in zip(*rows_)) if rows_ else None
              for name, rows_ in parts.items()}
    cache[key] = _HandChecks(tuple(rows), np.array(is_obj, dtype=bool), **arrays)
    return cache[key]


def _distance_bounds(oMtcp: np.ndarray, checks: _HandChecks, oMobj: np.ndarray) -> np.ndarray:
    """(T, P) lower bounds (m) on the distance of each pair of ``checks`` at the TCP poses
    ``oMtcp`` (T,4,4), the object at ``oMobj``: the hand geometry's bounding sphere against a
    box, the largest of its distances to the box's three slabs; against another shape with a
    bounding sphere, the distance between the spheres; else -inf (always queried)."""
    out = np.full((len(oMtcp), len(checks.rows)), -np.inf)
    rot, pos = oMtcp[:, :3, :3], oMtcp[:, :3, 3]
    if checks.box is not None:
        n, p_tcp, r, R, t, h = checks.box
        centres = np.einsum("tij,bj->tbi", rot, p_tcp) + pos[:, None]  # (T,B,3), world
        local = np.abs(np.einsum("tbi,bij->tbj", centres - t, R))  # in each box's frame
        out[:, n] = (local - h).max(axis=2) - r
    for part, obj in ((checks.ball, False), (checks.obj_ball, True)):
        if part is not None:
            n, p_tcp, r, c = part
            if obj:
                c = c @ oMobj[:3, :3].T + oMobj[:3, 3]
            centres = np.einsum("tij,bj->tbi", rot, p_tcp) + pos[:, None]
            out[:, n] = np.linalg.norm(centres - c, axis=2) - r
    return out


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
