"""Collision checking with coal through Pinocchio's GeometryModel.

The scene is a copy of the robot's collision model (SRDF pairs already
removed) plus a table box and the object (convex hull of its body-frame
vertices). The robot's link meshes are replaced by their convex hulls in the
copy: the Panda's collision meshes are convex already (the hulls keep every
vertex), and GJK on convex shapes is about 60 times faster than the mesh (BVH)
distance. The hull contains the mesh, so the replacement is conservative.

Pairs (all registered once, activated per call):

- ``self``: the robot's own pairs (SRDF-filtered);
- ``robot-table``: every robot link except the base link (``panda_link0``,
  always in contact) and ``panda_link1`` when it touches the table at build
  time (a table above the base);
- ``robot-object``: every robot link with the object; the hand and finger
  links are allowed while the object is held;
- ``object-table``: allowed during pivot/slide and while the object rests on
  the table (the caller says so with ``object_table_allowed``); otherwise the
  object may touch the table within ``object_table_tolerance`` (lift-off).

A path is checked at every sample and interpolated in joint space so that
consecutive checked configurations are at most 0.01 m / 0.02 rad apart in TCP
motion, at most 0.05 rad apart in any joint, and the object moves at most
0.01 m / 0.02 rad between them.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin

from .exceptions import MotionFailure
from .robots import Robot

logger = logging.getLogger(__name__)

__all__ = [
    "CollisionReport",
    "CollisionScene",
    "MAX_STEP_JOINT",
    "MAX_STEP_M",
    "MAX_STEP_RAD",
    "build_scene",
    "check_path",
    "config_checker",
    "densify",
]

MAX_STEP_M = 0.01
"""Largest TCP (and object) translation between two checked configurations (m)."""
MAX_STEP_RAD = 0.02
"""Largest TCP (and object) rotation between two checked configurations (rad)."""
MAX_STEP_JOINT = 0.05
"""Largest change of any joint between two checked configurations (rad)."""

TABLE_NAME = "table"
OBJECT_NAME = "object"
_HELD_LINK_PREFIXES = ("panda_hand", "panda_leftfinger", "panda_rightfinger")
_BASE_LINKS = ("panda_link0",)
_TOUCH_LINKS = ("panda_link1",)


def _link_name(geom_name: str) -> str:
    """``panda_link5_0`` -> ``panda_link5`` (Pinocchio appends the geometry index)."""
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

    def active_pairs(self, held: bool, object_table_allowed: bool) -> np.ndarray:
        """Indices of the pairs that must not touch in this situation."""
        robot_object = self.robot_object_pairs
        if held:
            robot_object = np.setdiff1d(robot_object, self.held_pairs)
        parts = [self.self_pairs, self.robot_table_pairs, robot_object]
        if not object_table_allowed:
            parts.append(np.array([self.object_table_pair]))
        return np.sort(np.concatenate(parts)).astype(int)


@dataclass(frozen=True, eq=False)
class CollisionReport:
    """Result of :func:`check_path`.

    Attributes:
        ok: No forbidden pair touches anywhere along the path.
        min_clearance: Smallest signed distance over the checked (non-allowed)
            pairs and configurations (m); negative: penetration depth.
        closest_pair: Geometry names of the pair at ``min_clearance``.
        first_collision: Index of the first input sample at or after the first
            colliding configuration (None when ok).
        failure: ``MotionFailure(phase, "collision", segments, detail=...)`` when not ok.
        checked: Number of configurations checked (input samples + interpolated).
        first_collision_at: Fractional sample index of the first collision
            (``k + fraction`` between samples k and k+1), None when ok.
        time_s: Wall time of the check (s).
    """

    ok: bool
    min_clearance: float
    closest_pair: tuple[str, str]
    first_collision: int | None
    failure: MotionFailure | None
    checked: int = 0
    first_collision_at: float | None = None
    time_s: float = 0.0


def build_scene(
    robot: Robot,
    table_height: float,
    object_vertices_body: np.ndarray,
    table_size: tuple[float, float, float] = (1.6, 1.6, 0.1),
    table_center_xy: tuple[float, float] | None = None,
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

    n_self = len(gm.collisionPairs)
    # Links whose contact with the table is always allowed: the base, and the
    # first link when it touches the table (it only turns about the vertical).
    data = robot.model.createData()
    gd = pin.GeometryData(gm)
    pin.updateGeometryPlacements(robot.model, data, gm, gd, pin.neutral(robot.model))
    allowed: list[str] = []
    robot_table: list[int] = []
    for gid in robot_ids:
        name = gm.geometryObjects[gid].name
        link = _link_name(name)
        if link in _BASE_LINKS:
            allowed.append(link)
            continue
        if link in _TOUCH_LINKS and _distance(gm, gd, gid, table_id) <= 0.0:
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
        if gm.geometryObjects[gid].name.startswith(_HELD_LINK_PREFIXES):
            pairs_held.append(k)
    gm.addCollisionPair(pin.CollisionPair(table_id, object_id))
    pair_ot = len(gm.collisionPairs) - 1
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
    )
    logger.debug(
        "scene: %d geometries, %d pairs, table at %.3f m (allowed: %s), object hull of %d points",
        gm.ngeoms, len(names), table_height, scene.table_allowed_links, len(verts),
    )
    return scene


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


def _rot_angle(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Rotation angle of ``Ra^T Rb`` for stacks of rotations (...,3,3), rad."""
    c = (np.einsum("...ji,...ji->...", Ra, Rb) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


def _tcp_poses(robot: Robot, data: pin.Data, q0: np.ndarray, q_arm: np.ndarray) -> np.ndarray:
    """World TCP poses (T,4,4) for arm configurations ``q_arm`` (T,7) (other joints at ``q0``)."""
    out = np.empty((len(q_arm), 4, 4))
    fid = robot.tcp_frame_id
    q = q0.copy()
    for i, qa in enumerate(q_arm):
        q[robot.arm_q_idx] = qa
        pin.forwardKinematics(robot.model, data, q)
        out[i] = pin.updateFramePlacement(robot.model, data, fid).homogeneous
    return out


def _steps(Ma: np.ndarray, Mb: np.ndarray) -> np.ndarray:
    """max(translation / MAX_STEP_M, rotation / MAX_STEP_RAD) between pose stacks."""
    dp = np.linalg.norm(Mb[..., :3, 3] - Ma[..., :3, 3], axis=-1) / MAX_STEP_M
    dr = _rot_angle(Ma[..., :3, :3], Mb[..., :3, :3]) / MAX_STEP_RAD
    return np.maximum(dp, dr)


def _fractions(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Segment index and fraction in (0, 1] of every interpolated configuration."""
    seg = np.repeat(np.arange(len(n)), n)
    start = np.concatenate([[0], np.cumsum(n)[:-1]])
    j = np.arange(len(seg)) - start[seg] + 1
    return seg, j / n[seg]


def _interp_poses(M: np.ndarray, seg: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Geodesic interpolation ``M[k] exp(f log(M[k]^-1 M[k+1]))`` (N,4,4) for k = seg."""
    out = M[seg + 1].copy()
    moving = np.abs(M[1:] - M[:-1]).max(axis=(1, 2)) > 1e-12
    lo = np.searchsorted(seg, np.arange(len(M) - 1), side="left")
    hi = np.searchsorted(seg, np.arange(len(M) - 1), side="right")
    for k in np.flatnonzero(moving):
        A = pin.SE3(M[k])
        xi = pin.log6(A.actInv(pin.SE3(M[k + 1]))).vector
        for i in range(lo[k], hi[k] - 1):  # the last one is sample k+1 itself
            out[i] = (A * pin.exp6(f[i] * xi)).homogeneous
    return out


def densify(
    robot: Robot,
    q_path: np.ndarray,
    opening: np.ndarray,
    oMobj: np.ndarray,
    held: bool,
    data: pin.Data | None = None,
    max_refine: int = 6,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Interpolate a joint path to the checking resolution.

    Consecutive output configurations are at most ``MAX_STEP_M`` / ``MAX_STEP_RAD``
    apart in TCP motion (verified on the interpolated configurations, refined
    where the joint-space interpolation bends), ``MAX_STEP_JOINT`` in any joint,
    and the object moves at most ``MAX_STEP_M`` / ``MAX_STEP_RAD``. A held object
    keeps its pose relative to the TCP (interpolated between samples); a free one
    is interpolated in the world.

    Args:
        robot: The robot.
        q_path: Arm joint path (T,7), rad.
        opening: Finger opening per sample (T,), m.
        oMobj: Object pose per sample (T,4,4).
        held: Whether the object moves with the hand.
        data: Pinocchio data to reuse.
        max_refine: Maximum number of refinement rounds.

    Returns:
        ``(q (N,7), opening (N,), oMobj (N,4,4), at (N,))`` where ``at`` is the
        fractional input-sample index of each configuration.
    """
    data = data or robot.model.createData()
    q_path = np.asarray(q_path, dtype=float)
    T = len(q_path)
    q0 = pin.neutral(robot.model)
    oMtcp = _tcp_poses(robot, data, q0, q_path)
    if T == 1:
        return q_path.copy(), opening.copy(), oMobj.copy(), np.zeros(1)
    dq = np.abs(np.diff(q_path, axis=0)).max(axis=1) / MAX_STEP_JOINT
    need = np.maximum(_steps(oMtcp[:-1], oMtcp[1:]), dq)
    need = np.maximum(need, _steps(oMobj[:-1], oMobj[1:]))
    n = np.maximum(1, np.ceil(need - 1e-9)).astype(int)
    for _ in range(max_refine + 1):
        seg, f = _fractions(n)
        q = q_path[seg] + f[:, None] * (q_path[seg + 1] - q_path[seg])
        # Dense TCP poses; the input samples' poses are reused (f == 1).
        Mk = np.empty((len(f), 4, 4))
        last = f >= 1.0
        Mk[last] = oMtcp[seg[last] + 1]
        if not np.all(last):
            Mk[~last] = _tcp_poses(robot, data, q0, q[~last])
        prev = np.concatenate([oMtcp[:1], Mk[:-1]])
        step = _steps(prev, Mk)
        worst = np.zeros(T - 1)
        np.maximum.at(worst, seg, step)
        bad = worst > 1.0 + 1e-9
        if not np.any(bad):
            break
        n[bad] = np.ceil(n[bad] * worst[bad] * 1.05).astype(int)
    else:  # pragma: no cover - smooth kinematics converge in one or two rounds
        logger.warning("densify: %d segments did not reach the resolution", int(bad.sum()))
    ops = opening[seg] + f * (opening[seg + 1] - opening[seg])
    if held:
        tcpMobj = np.linalg.inv(oMtcp) @ oMobj
        objs = Mk @ _interp_poses(tcpMobj, seg, f)
    else:
        objs = _interp_poses(oMobj, seg, f)
    return (
        np.concatenate([q_path[:1], q]),
        np.concatenate([opening[:1], ops]),
        np.concatenate([oMobj[:1], objs]),
        np.concatenate([[0.0], seg + f]),
    )


def check_path(
    scene: CollisionScene,
    q_path: np.ndarray,
    opening: np.ndarray | float,
    oMobj: np.ndarray,
    held: bool,
    object_table_allowed: bool,
    phase: str = "",
    segments: tuple[int, ...] = (),
    object_table_tolerance: float = 0.002,
    stop_at_first: bool = True,
    margin: float = 0.0,
) -> CollisionReport:
    """Check a joint path against self collision, the table and the object.

    Args:
        scene: The scene from :func:`build_scene`.
        q_path: Arm joint path (T,7) or a single configuration (7,), rad.
        opening: Finger opening (m), one value or one per sample (T,).
        oMobj: Object pose in the world, one 4x4 or one per sample (T,4,4).
        held: The object moves with the hand: hand/finger vs object allowed.
        object_table_allowed: Object vs table allowed (pivot, slide, object at rest).
        phase: Phase name for the failure.
        segments: Segment indices for the failure.
        object_table_tolerance: When object vs table is checked, a penetration up
            to this depth (m) is contact, not collision (the object leaves the
            table at the start of a pickup; its hull may dip slightly below).
        stop_at_first: Stop at the first colliding configuration.

    Returns:
        The report; ``min_clearance`` over the non-allowed pairs (m).
    """
    t0 = time.perf_counter()
    robot = scene.robot
    q_path = np.atleast_2d(np.asarray(q_path, dtype=float))
    T = len(q_path)
    if q_path.shape[1] != len(robot.arm_q_idx):
        raise ValueError(f"q_path: (T,{len(robot.arm_q_idx)}) expected, got {q_path.shape}")
    opening = np.broadcast_to(np.asarray(opening, dtype=float), (T,)).copy()
    oMobj = np.asarray(oMobj, dtype=float)
    oMobj = np.broadcast_to(oMobj, (T, 4, 4)).copy() if oMobj.ndim == 2 else oMobj
    if oMobj.shape != (T, 4, 4):
        raise ValueError(f"oMobj: 4x4 or ({T},4,4) expected, got {oMobj.shape}")

    model, gm = robot.model, scene.geom_model
    data = model.createData()
    gd = pin.GeometryData(gm)
    Qa, ops, objs, ats = densify(robot, q_path, opening, oMobj, held, data)
    N = len(Qa)
    Q = np.tile(pin.neutral(model), (N, 1))
    Q[:, robot.arm_q_idx] = Qa
    Q[:, robot.finger_q_idx] = 0.5 * np.clip(ops, 0.0, robot.spec.gripper.max_opening)[:, None]

    # The object-table pair is computed on its own (it may touch within the
    # tolerance); every other non-allowed pair goes to pin.computeDistances.
    ot = scene.object_table_pair
    ot_active = not object_table_allowed
    active = scene.active_pairs(held, True)
    gd.deactivateAllCollisionPairs()
    for k in active:
        gd.activateCollisionPair(int(k))
    n_pairs = len(gm.collisionPairs)
    oid, tid = scene.object_id, scene.table_id
    results = gd.distanceResults
    table_geom = gm.geometryObjects[tid].geometry
    object_geom = gm.geometryObjects[oid].geometry
    tMt = gm.geometryObjects[tid].placement
    table_tf = coal.Transform3s(tMt.rotation, tMt.translation)
    ot_req, ot_res = coal.DistanceRequest(), coal.DistanceResult()

    # (pair, margin) of the active pairs the safety margin applies to
    margin_of = [(int(j), margin) for j in active if oid not in (
        gm.collisionPairs[int(j)].first, gm.collisionPairs[int(j)].second)] if margin > 0 else []
    best = math.inf
    best_pair = -1
    hit: tuple[int, int, float] | None = None  # (config index, pair, distance)
    for i in range(N):
        pin.updateGeometryPlacements(model, data, gm, gd, Q[i])
        oMo = objs[i]
        gd.oMg[oid] = pin.SE3(oMo)
        k = pin.computeDistances(gm, gd)
        d = results[k].min_distance if k < n_pairs else math.inf
        if d < best:
            best, best_pair = d, k
        if ot_active:
            ot_res.clear()
            d_ot = coal.distance(
                object_geom, coal.Transform3s(oMo[:3, :3], oMo[:3, 3]), table_geom, table_tf,
                ot_req, ot_res,
            )
            if d_ot < best:
                best, best_pair = d_ot, ot
            if d_ot < -object_table_tolerance and d_ot < d:
                k, d = ot, d_ot
        if hit is None and d < 0.0:
            hit = (i, k, d)
        elif hit is None and d < margin:
            # the margin covers the table and the robot itself, not the fingers closing
            # on the object: look for a covered pair inside it
            for j, mj in margin_of:
                dj = results[j].min_distance
                if dj < mj:
                    hit = (i, j, dj)
                    break
        if hit is not None and stop_at_first:
            break

    closest = scene.pair_names[best_pair] if best_pair >= 0 else ("", "")
    if not math.isfinite(best):
        best = math.inf
    failure = None
    first = None
    first_at = None
    if hit is not None:
        i, k, dk = hit
        first_at = float(ats[i])
        first = int(math.ceil(first_at - 1e-9))
        a, b = scene.pair_names[k]
        where = f"sample {first}" if abs(first_at - first) < 1e-9 else f"between samples {first - 1} and {first}"
        detail = (f"{a} vs {b} at {where}, depth {-dk * 1000:.1f} mm" if dk < 0 else
                  f"{a} vs {b} at {where}, {dk * 1000:.1f} mm apart (safety margin "
                  f"{margin * 1000:.1f} mm)")
        failure = MotionFailure(phase, "collision", tuple(segments), detail=detail)
    dt = time.perf_counter() - t0
    logger.debug(
        "check_path %s: %d samples -> %d configurations in %.1f ms, min clearance %.4f m (%s)",
        phase, T, N, dt * 1e3, best, closest,
    )
    return CollisionReport(
        ok=hit is None,
        min_clearance=float(best),
        closest_pair=closest,
        first_collision=first,
        failure=failure,
        checked=N if hit is None or not stop_at_first else hit[0] + 1,
        first_collision_at=first_at,
        time_s=dt,
    )


def config_checker(
    scene: CollisionScene,
    opening: float,
    oMobj: np.ndarray,
    held: bool,
    object_table_allowed: bool,
    object_table_tolerance: float = 0.002,
    margin: float = 0.0,
):
    """A fast test of single configurations, with the rules of :func:`check_path`.

    For samplers (the transit's RRT-Connect) that test thousands of isolated
    configurations: the Pinocchio data are made once, the pairs activated once, and
    each call is a boolean coal collision query that stops at the first colliding
    pair (``security_margin`` = ``margin`` on the pairs the margin covers, 0 on the
    object pairs), about 10 times cheaper than ``check_path`` on one configuration.
    A path is still to be checked with :func:`check_path`.

    Args:
        scene, held, object_table_allowed, object_table_tolerance, margin: As
            :func:`check_path`.
        opening: Finger opening (m).
        oMobj: Object pose in the world (4x4), fixed.

    Returns:
        ``valid(q_arm (7,)) -> bool``: True when nothing forbidden touches (or comes
        within the margin) at that configuration. Not thread-safe (shared data).
    """
    robot = scene.robot
    model, gm = robot.model, scene.geom_model
    data = model.createData()
    gd = pin.GeometryData(gm)
    oid = scene.object_id
    gd.deactivateAllCollisionPairs()
    for k in scene.active_pairs(held, True):
        k = int(k)
        gd.activateCollisionPair(k)
        pair = gm.collisionPairs[k]
        req = gd.collisionRequests[k]
        req.security_margin = 0.0 if oid in (pair.first, pair.second) else float(margin)
        req.enable_contact = False
    q = robot.full_q(np.asarray(robot.spec.q_home, dtype=float), opening)
    oMo = pin.SE3(np.asarray(oMobj, dtype=float))
    ot_free = True
    if not object_table_allowed:  # the object does not move: one distance, once
        tid = scene.table_id
        tMt = gm.geometryObjects[tid].placement
        d_ot = coal.distance(
            gm.geometryObjects[oid].geometry, coal.Transform3s(oMo.rotation, oMo.translation),
            gm.geometryObjects[tid].geometry, coal.Transform3s(tMt.rotation, tMt.translation),
            coal.DistanceRequest(), coal.DistanceResult(),
        )
        ot_free = d_ot >= -object_table_tolerance
    arm = robot.arm_q_idx

    def valid(q_arm: np.ndarray) -> bool:
        if not ot_free:
            return False
        q[arm] = q_arm
        pin.updateGeometryPlacements(model, data, gm, gd, q)
        gd.oMg[oid] = oMo
        return not pin.computeCollisions(gm, gd, True)

    return valid
