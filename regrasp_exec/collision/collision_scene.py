"""The collision scene: the robot's link hulls, the table and the object, and their pairs.

The scene is a copy of the robot's collision model (SRDF pairs already
removed) plus a table box and the object (convex hull of its body-frame
vertices). The robot's link meshes are replaced by their convex hulls in the
copy: the Panda's collision meshes are convex already (the hulls keep every
vertex), and GJK on convex shapes is about 60 times faster than the mesh (BVH)
distance. The hull contains the mesh, so the replacement is conservative.

Pairs (all registered once; :mod:`.collision` activates them per check):

- ``self``: the robot's own pairs (SRDF-filtered);
- ``robot-table``: every robot link except the base link (robot file
  ``links.base``, always in contact) and the shoulder (``links.shoulder``) when it
  touches the table at build time (a table above the base);
- ``robot-object``: every robot link with the object; the hand and finger
  links (``links.held``) are allowed while the object is held;
- ``object-table``: allowed during pivot/slide and while the object rests on
  the table (the caller says so with ``object_table_allowed``); otherwise the
  object may touch the table within ``object_table_tolerance`` (lift-off).
- ``robot-obstacle``: every robot link except the base link (it never moves: an
  obstacle in it is refused as input, :func:`base_overlap`) with every obstacle
  (:mod:`.obstacles`: the plan's and the camera's clutter), always checked, with the
  robot's clearance margin like the table;
- ``object-obstacle``: the object with every obstacle, always checked (held or not).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin

from ..kinematics.robots import Robot

logger = logging.getLogger(__name__)

__all__ = ["OBJECT_NAME", "TABLE_NAME", "CollisionScene", "base_overlap", "build_scene",
           "link_overlaps", "obstacle_name", "points_near_links"]

TABLE_NAME = "table"
OBJECT_NAME = "object"


def obstacle_name(index: int) -> str:
    """The geometry name of obstacle ``index`` in the scene: ``obstacle1``."""
    return f"obstacle{index}"


def _link_name(geom_name: str) -> str:
    """``fr3_link5_0`` -> ``fr3_link5`` (Pinocchio appends the geometry index)."""
    head, _, tail = geom_name.rpartition("_")
    return head if tail.isdigit() else geom_name


def _vec3s(points: np.ndarray) -> coal.StdVec_Vec3s:
    out = coal.StdVec_Vec3s()
    out.extend([np.asarray(p, dtype=float) for p in points])
    return out


# (id(collision model), geometry id) -> (collision model, hull); the model is
# kept alive so that its id is never reused.
_HULL_CACHE: dict[tuple[int, int], tuple[pin.GeometryModel, coal.CollisionGeometry]] = {}


def _robot_hull(cm: pin.GeometryModel, gid: int) -> coal.CollisionGeometry:
    """The convex hull of a link mesh of ``cm`` (cached); primitives are returned unchanged."""
    key = (id(cm), gid)
    hit = _HULL_CACHE.get(key)
    if hit is None:
        g = cm.geometryObjects[gid].geometry
        if isinstance(g, coal.BVHModelBase):
            g = coal.Convex.convexHull(_vec3s(np.asarray(g.vertices())), False, None)
        hit = _HULL_CACHE[key] = (cm, g)
    return hit[1]


@dataclass(frozen=True, eq=False)
class CollisionScene:
    """Robot + table + object, with the pair bookkeeping.

    Attributes:
        robot: The robot.
        table_height: Height of the table top in the world (m).
        object_vertices_body: Object vertices in its body frame (V,3), m.
        geom_model: Robot geometry (link hulls) plus ``table`` and ``object``.
        pair_names: Names of the two geometries of each collision pair.
        table_id: Geometry id of the table.
        object_id: Geometry id of the object (attached to the universe; its
            placement is set per configuration).
        self_pairs: Pair indices of the robot's self-collision pairs.
        robot_table_pairs: Pair indices robot link vs table.
        robot_object_pairs: Pair indices robot link vs object.
        held_pairs: Subset of ``robot_object_pairs`` allowed while held (hand, fingers).
        object_table_pair: Pair index object vs table.
        table_allowed_links: Links whose contact with the table is always allowed.
        build_time_s: Time to build the scene (s).
        obstacles: The :class:`obstacles.Obstacle` s in the scene.
        obstacle_ids: Their geometry ids (attached to the universe at their placement).
        robot_obstacle_pairs: Pair indices robot link vs obstacle (always checked).
        object_obstacle_pairs: Pair indices object vs obstacle (always checked).
        distance_rows: The pair distances computed so far (see :func:`check.check_path`).
    """

    robot: Robot
    table_height: float
    object_vertices_body: np.ndarray
    geom_model: pin.GeometryModel
    pair_names: tuple[tuple[str, str], ...]
    table_id: int
    object_id: int
    self_pairs: np.ndarray
    robot_table_pairs: np.ndarray
    robot_object_pairs: np.ndarray
    held_pairs: np.ndarray
    object_table_pair: int
    table_allowed_links: tuple[str, ...]
    build_time_s: float = 0.0
    _robot_geom_ids: tuple[int, ...] = field(default=(), repr=False)
    obstacles: tuple = ()
    obstacle_ids: tuple[int, ...] = ()
    robot_obstacle_pairs: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    object_obstacle_pairs: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    #: the pair distances :func:`check.check_path` computed, by the pairs checked and the
    #: configuration (the planner checks many configurations again: a path with another
    #: deviation, the same approach for another transit)
    distance_rows: dict = field(default_factory=dict, repr=False, compare=False)
    #: what :meth:`pair_geometries`, :meth:`active_pairs` and :meth:`object_radius` read
    #: once (the geometry model, its pairs and the object's vertices do not change)
    _memo: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def pair_geometries(self) -> np.ndarray:
        """(pairs, 2) the geometry ids of each collision pair (first, second), read from the
        geometry model once (each read of ``collisionPairs[k]`` costs about 2 us)."""
        got = self._memo.get("pair_geometries")
        if got is None:
            pairs = self.geom_model.collisionPairs
            got = np.array([(c.first, c.second) for c in pairs], dtype=int).reshape(-1, 2)
            got.flags.writeable = False
            self._memo["pair_geometries"] = got
        return got

    def object_radius(self) -> float:
        """Largest distance of an object vertex from the object's origin (m)."""
        got = self._memo.get("object_radius")
        if got is None:
            got = self._memo["object_radius"] = float(
                np.linalg.norm(self.object_vertices_body, axis=1).max())
        return got

    def active_pairs(self, held: bool, object_table_allowed: bool) -> np.ndarray:
        """Indices of the pairs that must not touch in this situation (sorted; read-only,
        computed once per situation)."""
        key = ("active_pairs", bool(held), bool(object_table_allowed))
        got = self._memo.get(key)
        if got is None:
            got = self._active_pairs(held, object_table_allowed)
            got.flags.writeable = False
            self._memo[key] = got
        return got

    def _active_pairs(self, held: bool, object_table_allowed: bool) -> np.ndarray:
        robot_object = self.robot_object_pairs
        if held:
            robot_object = np.setdiff1d(robot_object, self.held_pairs)
        parts = [self.self_pairs, self.robot_table_pairs, robot_object,
                 self.robot_obstacle_pairs, self.object_obstacle_pairs]
        if not object_table_allowed:
            parts.append(np.array([self.object_table_pair]))
        return np.sort(np.concatenate(parts)).astype(int)



def build_scene(
    robot: Robot,
    table_height: float,
    object_vertices_body: np.ndarray,
    table_size: tuple[float, float, float] = (1.6, 1.6, 0.1),
    table_center_xy: tuple[float, float] | None = None,
    obstacles: tuple = (),
) -> CollisionScene:
    """Build the collision scene.

    Args:
        robot: The robot (its collision model is copied, never mutated).
        table_height: Height of the table top in the world (m).
        object_vertices_body: Object vertices in the object's body frame (V,3), m,
            e.g. the bounding-box corners or the cloud's points; the object is
            their convex hull.
        table_size: Table box extents x, y, z (m).
        table_center_xy: Table centre in the world (m); default 0.3 m in front of
            the robot base (along the base's x axis), so that the table lies
            under the workspace.
        obstacles: :class:`obstacles.Obstacle` s (their coal shapes as they are).

    Returns:
        The scene.

    Raises:
        ValueError: When fewer than 4 finite vertices are given.
    """
    t0 = time.perf_counter()
    verts = np.asarray(object_vertices_body, dtype=float).reshape(-1, 3)
    if len(verts) < 4 or not np.all(np.isfinite(verts)):
        raise ValueError(f"object_vertices_body: at least 4 finite points (V,3) expected, got {verts.shape}")
    gm = pin.GeometryModel(robot.collision_model)
    robot_ids = tuple(range(gm.ngeoms))
    for gid in robot_ids:
        gm.geometryObjects[gid].geometry = _robot_hull(robot.collision_model, gid)

    if table_center_xy is None:
        c = robot.oMbase[:3, :3] @ np.array([0.3, 0.0, 0.0]) + robot.oMbase[:3, 3]
        table_center_xy = (float(c[0]), float(c[1]))
    sx, sy, sz = (float(v) for v in table_size)
    oMtable = pin.SE3(np.eye(3), np.array([table_center_xy[0], table_center_xy[1], table_height - sz / 2]))
    table_id = gm.addGeometryObject(pin.GeometryObject(TABLE_NAME, 0, oMtable, coal.Box(sx, sy, sz)))
    hull = coal.Convex.convexHull(_vec3s(verts), False, None)
    object_id = gm.addGeometryObject(pin.GeometryObject(OBJECT_NAME, 0, pin.SE3.Identity(), hull))
    obstacle_ids = tuple(
        gm.addGeometryObject(pin.GeometryObject(obstacle_name(ob.index), 0, pin.SE3(ob.oMo),
                                                ob.geometry))
        for ob in obstacles)

    n_self = len(gm.collisionPairs)
    # Links whose contact with the table is always allowed: the base, and the
    # first link when it touches the table (it only turns about the vertical).
    data = robot.model.createData()
    gd = pin.GeometryData(gm)
    pin.updateGeometryPlacements(robot.model, data, gm, gd, pin.neutral(robot.model))
    allowed: list[str] = []
    robot_table: list[int] = []
    links = robot.spec.links
    for gid in robot_ids:
        name = gm.geometryObjects[gid].name
        link = _link_name(name)
        if link == links.base:
            allowed.append(link)
            continue
        if link == links.shoulder and _distance(gm, gd, gid, table_id) <= 0.0:
            allowed.append(link)
            continue
        robot_table.append(gid)
    pairs_rt = []
    for gid in robot_table:
        gm.addCollisionPair(pin.CollisionPair(gid, table_id))
        pairs_rt.append(len(gm.collisionPairs) - 1)
    pairs_ro, pairs_held = [], []
    for gid in robot_ids:
        gm.addCollisionPair(pin.CollisionPair(gid, object_id))
        k = len(gm.collisionPairs) - 1
        pairs_ro.append(k)
        if _link_name(gm.geometryObjects[gid].name) in links.held:
            pairs_held.append(k)
    gm.addCollisionPair(pin.CollisionPair(table_id, object_id))
    pair_ot = len(gm.collisionPairs) - 1
    pairs_rob, pairs_oob = [], []
    for oid_ in obstacle_ids:
        for gid in robot_ids:
            if _link_name(gm.geometryObjects[gid].name) == links.base:
                continue  # never moves: see base_overlap
            gm.addCollisionPair(pin.CollisionPair(gid, oid_))
            pairs_rob.append(len(gm.collisionPairs) - 1)
        gm.addCollisionPair(pin.CollisionPair(object_id, oid_))
        pairs_oob.append(len(gm.collisionPairs) - 1)
    names = tuple(
        (gm.geometryObjects[p.first].name, gm.geometryObjects[p.second].name)
        for p in gm.collisionPairs
    )
    scene = CollisionScene(
        robot=robot,
        table_height=float(table_height),
        object_vertices_body=verts,
        geom_model=gm,
        pair_names=names,
        table_id=table_id,
        object_id=object_id,
        self_pairs=np.arange(n_self),
        robot_table_pairs=np.array(pairs_rt, dtype=int),
        robot_object_pairs=np.array(pairs_ro, dtype=int),
        held_pairs=np.array(pairs_held, dtype=int),
        object_table_pair=pair_ot,
        table_allowed_links=tuple(dict.fromkeys(allowed)),
        build_time_s=time.perf_counter() - t0,
        _robot_geom_ids=robot_ids,
        obstacles=tuple(obstacles),
        obstacle_ids=obstacle_ids,
        robot_obstacle_pairs=np.array(pairs_rob, dtype=int),
        object_obstacle_pairs=np.array(pairs_oob, dtype=int),
    )
    logger.debug(
        "scene: %d geometries, %d pairs, table at %.3f m (allowed: %s), object hull of %d points",
        gm.ngeoms, len(names), table_height, scene.table_allowed_links, len(verts),
    )
    return scene


def link_overlaps(robot: Robot, obstacles, q: np.ndarray, links=None) -> list:
    """``(obstacle, link name, depth m)`` of every obstacle that overlaps one of the robot's
    links (their convex hulls, as the scene checks them) at the full configuration ``q``,
    deepest link per obstacle; ``links`` restricts the links looked at (names)."""
    cm = robot.collision_model
    data = robot.model.createData()
    gd = pin.GeometryData(cm)
    pin.updateGeometryPlacements(robot.model, data, cm, gd, np.asarray(q, dtype=float))
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    out = []
    for ob in obstacles:
        worst = None
        for gid, go in enumerate(cm.geometryObjects):
            name = _link_name(go.name)
            if links is not None and name not in links:
                continue
            M = gd.oMg[gid]
            res.clear()
            d = coal.distance(_robot_hull(cm, gid), coal.Transform3s(M.rotation, M.translation),
                              ob.geometry, ob.transform, req, res)
            if d < 0.0 and (worst is None or -d > worst[2]):
                worst = (ob, name, -float(d))
        if worst is not None:
            out.append(worst)
    return out


def points_near_links(robot: Robot, q: np.ndarray, points: np.ndarray, radius: float) -> np.ndarray:
    """(N,) bool: the world point lies within ``radius`` (m) of a robot link (its convex hull)
    at the full configuration ``q``."""
    cm = robot.collision_model
    data = robot.model.createData()
    gd = pin.GeometryData(cm)
    pin.updateGeometryPlacements(robot.model, data, cm, gd, np.asarray(q, dtype=float))
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    near = np.zeros(len(P), dtype=bool)
    point = coal.Sphere(1e-6)
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    eye = np.eye(3)
    for gid in range(len(cm.geometryObjects)):
        M = gd.oMg[gid]
        hull = _robot_hull(cm, gid)
        tf = coal.Transform3s(M.rotation, M.translation)
        for k in np.flatnonzero(~near):
            res.clear()
            near[k] = coal.distance(hull, tf, point, coal.Transform3s(eye, P[k]), req, res) < radius
    return near


def base_overlap(robot: Robot, obstacles) -> tuple[object, float] | None:
    """``(obstacle, depth m)`` of the first obstacle that overlaps the robot's base link (it
    never moves, so no motion could avoid it: bad input), or None."""
    hits = link_overlaps(robot, obstacles, pin.neutral(robot.model), {robot.spec.links.base})
    return (hits[0][0], hits[0][2]) if hits else None


def _distance(gm: pin.GeometryModel, gd: pin.GeometryData, a: int, b: int) -> float:
    """Signed distance between geometries a and b at the placements in ``gd`` (m)."""
    Ma, Mb = gd.oMg[a], gd.oMg[b]
    return float(
        coal.distance(
            gm.geometryObjects[a].geometry, coal.Transform3s(Ma.rotation, Ma.translation),
            gm.geometryObjects[b].geometry, coal.Transform3s(Mb.rotation, Mb.translation),
            coal.DistanceRequest(), coal.DistanceResult(),
        )
    )
