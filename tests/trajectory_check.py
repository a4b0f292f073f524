"""Independent verification of a ``regrasp run`` trajectory (test support).

This module does NOT reuse the planner's bookkeeping (``collision.py``,
``ik.py``, ``retiming.py``, the phase reports). From the robot file's numbers
(``regrasp_exec.plan.parse.load_robot_spec``) it builds its own Pinocchio model and
its own coal world from the URDF/SRDF of example-robot-data, adds a table box
and the object box, and checks ``trajectory.npz`` against ``report.json``:

(a) ``limits``: joint positions within ``[q_min, q_max]``; velocity, acceleration
    and jerk (the third difference, the robot at rest before the first and after the
    last sample) by finite differences of ``q`` (1 ms steps) within the robot file's
    limits times ``1 + DERIVATIVE_SLACK``. The k-th finite difference divided by
    ``dt**k`` is a weighted mean of the k-th derivative, so a profile that keeps
    its limits keeps them sample-wise too; the slack only covers rounding. The finger
    opening changes at most at the gripper's ``speed`` from sample to sample (it never
    jumps, between phases either).
(b) ``collision``: signed distance > 0 for every pair that is not allowed, at
    samples chosen so that between two checked samples the TCP moves at most
    1 cm and 0.02 rad, every arm joint at most 0.02 rad, the fingers at most
    5 mm and the object at most 1 cm / 0.02 rad (plus every phase's first and
    last sample). Allowed: SRDF-disabled self pairs, the base link with the
    table, the hand/fingers with the object in carry/close/open, the object with
    the table while it rests on the table (lowest corner within 1 mm of the
    table plane) or during a pivot/slide carry. The object must never sink more
    than 1 mm into the table.
    Obstacles (``environment.obstacles`` of the plan file, read here with
    ``yaml.safe_load``: boxes, cylinders, meshes read with open3d; and the camera clusters'
    hulls that ``report.json`` ``scene.obstacles`` lists with their vertices): every robot
    link except the base and the object (held or not) must keep a signed distance > 0 to
    each, at the same samples; the report must list every obstacle of the plan.
(c) ``screw``: every carry sample's object pose lies on the constant screw of
    one of the phase's segments (from ``segments[i].start_pose``): the screw
    parameter is estimated in closed form and refined by a golden-section
    search; the distance must be <= 1 mm and 0.01 rad; segments are visited in
    order, the carry starts at the first segment's start pose and ends at the
    last one's end pose, and the carry phases together perform every segment
    once, in order.
(d) ``rigid``: during carry the TCP-to-object transform (TCP from this module's
    own forward kinematics) is constant and the finger opening equals the
    object's extent along the closing direction; outside carry the object does
    not move, and it starts at the first segment's start pose.
(e) ``phases``: the report's per-phase time-law figures agree with the trajectory: its
    ``stops`` (how often the arm comes to rest in the phase, its end included: a run of
    samples whose central-difference velocity is below ``REST_VELOCITY``) and its peak fractions
    of the velocity, acceleration and jerk limits (the report may not understate the
    finite-difference peaks by more than ``FRACTION_SLACK``).

``check_trajectory(..., resolution=DENSE)`` re-checks collisions at 1 mm / 0.005 rad
(TCP and object), 0.005 rad per joint and 1 mm of the fingers.

The Panda's collision meshes are convex (their convex hulls keep every vertex
and have the mesh's volume); a link whose mesh is not convex within 1 % keeps
its triangle mesh.

Entry points: :func:`load_run`, :func:`check_trajectory` (returns a frozen
:class:`TrajectoryCheck` with the worst numbers and every failure), and
:func:`config_clearance` (the clearances of one arm configuration in the same world, for
tests of a planner's path that is not a run's trajectory).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import logging
import math
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from regrasp_exec.kinematics.robots import share_dir
from regrasp_exec.plan.parse import RobotSpec, load_plan

logger = logging.getLogger(__name__)

__all__ = [
    "PARTS",
    "Clearance",
    "TrajectoryCheck",
    "World",
    "arm_world",
    "build_world",
    "check_trajectory",
    "config_clearance",
    "load_run",
    "tcp_poses",
]

PARTS = ("limits", "collision", "screw", "rigid", "phases")
DT = 0.001
"""Sample period of ``trajectory.npz`` (s)."""
DERIVATIVE_SLACK = 0.02
"""Allowed excess of finite-difference velocity/acceleration/jerk over the limits (fraction)."""
POSITION_SLACK = 1e-9
"""Allowed excess of a joint position over its limit (rad)."""
SCREW_TOL_M, SCREW_TOL_RAD = 1e-3, 0.01
"""Largest distance of a carried object pose from its segment's screw (m, rad)."""
RIGID_TOL_M, RIGID_TOL_RAD = 1e-4, 1e-3
"""Largest change of the TCP-to-object transform during a carry (m, rad)."""
STATIC_TOL_M, STATIC_TOL_RAD = 1e-6, 1e-6
"""Largest object motion between two samples outside carry (m, rad)."""
GRIP_TOL_M = 1e-3
"""Largest difference between the carry opening and the object's extent along the closing axis (m)."""
REST_TOL_M = 1e-3
"""The object rests on the table when its lowest corner is this close to the table plane (m)."""
PENETRATION_TOL_M = 1e-3
"""Largest depth of the object's lowest corner below the table plane (m)."""
STEP_M, STEP_RAD, STEP_JOINT, STEP_GRIPPER = 0.01, 0.02, 0.02, 0.005
"""Largest TCP/object translation, rotation, joint change and opening change between checks."""
DEFAULT = (STEP_M, STEP_RAD, STEP_JOINT, STEP_GRIPPER)
DENSE = (0.001, 0.005, 0.005, 0.001)
"""The dense re-check's steps (m, rad, rad, m)."""
REST_VELOCITY = 5e-3
"""A sample is at rest when every joint's central-difference velocity is below this (rad/s): a
jerk-limited arm is this slow only within about a millisecond of a stop."""
FRACTION_SLACK = 0.02
"""How far a reported peak limit fraction may fall below the finite-difference one."""
HELD_PHASES = ("carry", "close", "open")
TABLE_SIZE = (3.0, 3.0, 0.1)
"""Table box (m): x, y around the robot base, thickness below the table plane."""


# ----------------------------------------------------------------- result


@dataclass(frozen=True)
class TrajectoryCheck:
    """What :func:`check_trajectory` found (worst numbers over the trajectory).

    Attributes:
        failures: One message per violated requirement (empty: all good).
        parts: The parts that were checked (subset of :data:`PARTS`).
        samples: Number of trajectory samples.
        duration_s: Trajectory duration (s).
        min_joint_margin: Smallest distance to a position limit (rad); negative beyond it.
        margin_joint: The joint of ``min_joint_margin``.
        max_velocity_ratio: Largest ``|qd| / v_max`` (finite differences).
        max_acceleration_ratio: Largest ``|qdd| / a_max``.
        max_jerk_ratio: Largest ``|qddd| / j_max``.
        worst_derivative: ``(quantity, joint, time s)`` of the largest ratio.
        max_finger_speed_ratio: Largest rate of change of the opening (finite differences)
            over the gripper's ``speed``.
        collision_checks: Number of samples checked for collision.
        max_check_step_m: Largest TCP translation between two checked samples (m).
        min_clearance: Smallest signed distance of a pair that is not allowed to touch (m).
        closest_pair: Its two geometry names.
        closest_time_s: When it happens (s).
        max_table_penetration: Largest depth of the object below the table plane (m).
        obstacles: Number of obstacles checked.
        min_obstacle_clearance: Smallest signed distance of a robot link or the object to
            an obstacle (m); ``closest_obstacle`` the two names.
        carry_samples: Number of carry samples checked against the screws.
        max_screw_error_m: Largest distance of a carried object pose from its screw (m).
        max_screw_error_rad: Same, rotation (rad).
        max_rigid_error_m: Largest change of the TCP-to-object transform in a carry (m).
        max_rigid_error_rad: Same, rotation (rad).
        max_grip_error_m: Largest |opening - object extent along the closing axis| in carry (m).
        max_static_motion_m: Largest object motion between two samples outside carry (m).
        max_static_motion_rad: Same, rotation (rad).
        max_release_jump_m: Largest object displacement from the last carry sample to the
            next one (m): the planned end pose versus the tracked one.
        max_release_jump_rad: Same, rotation (rad).
        phase_stops: Per phase, how often the arm comes to rest (its end included).
        time_s: Time the check took (s).
    """

    failures: tuple[str, ...]
    parts: tuple[str, ...]
    samples: int
    duration_s: float
    min_joint_margin: float = math.inf
    margin_joint: str = ""
    max_velocity_ratio: float = 0.0
    max_acceleration_ratio: float = 0.0
    max_jerk_ratio: float = 0.0
    worst_derivative: tuple[str, str, float] = ("", "", 0.0)
    max_finger_speed_ratio: float = 0.0
    collision_checks: int = 0
    max_check_step_m: float = 0.0
    min_clearance: float = math.inf
    closest_pair: tuple[str, str] = ("", "")
    closest_time_s: float = 0.0
    max_table_penetration: float = 0.0
    obstacles: int = 0
    min_obstacle_clearance: float = math.inf
    closest_obstacle: tuple[str, str] = ("", "")
    carry_samples: int = 0
    max_screw_error_m: float = 0.0
    max_screw_error_rad: float = 0.0
    max_rigid_error_m: float = 0.0
    max_rigid_error_rad: float = 0.0
    max_grip_error_m: float = 0.0
    max_static_motion_m: float = 0.0
    max_static_motion_rad: float = 0.0
    max_release_jump_m: float = 0.0
    max_release_jump_rad: float = 0.0
    phase_stops: tuple[int, ...] = ()
    time_s: float = 0.0

    @property
    def ok(self) -> bool:
        """True when nothing was violated."""
        return not self.failures

    def summary(self) -> str:
        """One line per figure, then the failures (for assertion messages)."""
        lines = [
            f"samples {self.samples} ({self.duration_s:.3f} s), parts {','.join(self.parts)}",
            f"joint margin {self.min_joint_margin:.4f} rad ({self.margin_joint}); ratios v "
            f"{self.max_velocity_ratio:.3f} a {self.max_acceleration_ratio:.3f} j "
            f"{self.max_jerk_ratio:.3f} (worst {self.worst_derivative}), fingers "
            f"{self.max_finger_speed_ratio:.3f} of their speed",
            f"collision: {self.collision_checks} checks (max TCP step {self.max_check_step_m:.4f} m), "
            f"min clearance {self.min_clearance:.4f} m {self.closest_pair} at "
            f"{self.closest_time_s:.3f} s, table penetration {self.max_table_penetration:.5f} m",
            f"obstacles: {self.obstacles}, min clearance {self.min_obstacle_clearance:.4f} m "
            f"{self.closest_obstacle}",
            f"screw: {self.carry_samples} carry samples, error {self.max_screw_error_m:.2e} m "
            f"{self.max_screw_error_rad:.2e} rad",
            f"rigid: {self.max_rigid_error_m:.2e} m {self.max_rigid_error_rad:.2e} rad, grip "
            f"{self.max_grip_error_m:.2e} m, static motion {self.max_static_motion_m:.2e} m "
            f"{self.max_static_motion_rad:.2e} rad, release jump {self.max_release_jump_m:.2e} m "
            f"{self.max_release_jump_rad:.2e} rad",
        ]
        return "\n".join(lines + [f"FAIL: {f}" for f in self.failures])


# ----------------------------------------------------------------- loading


def load_run(out_dir: str | Path) -> tuple[dict, dict[str, np.ndarray]]:
    """Read ``report.json`` and ``trajectory.npz`` of a run.

    Args:
        out_dir: The ``--out`` folder of ``regrasp run``.

    Returns:
        The report and the trajectory arrays (copies, writable).
    """
    out = Path(out_dir)
    report = json.loads((out / "report.json").read_text())
    with np.load(out / "trajectory.npz") as z:
        traj = {k: np.array(z[k]) for k in z.files}
    return report, traj


# ----------------------------------------------------------------- the world


@dataclass(frozen=True, eq=False)
class World:
    """This module's own robot model and collision world.

    Attributes:
        spec: Robot file numbers.
        model: Pinocchio model with the base placed at ``oMbase``.
        geom: Pinocchio collision model of the robot (as loaded from the URDF).
        shapes: Per robot geometry, the coal shape used (convex hull or mesh).
        links: Per robot geometry, its link name.
        arm_q, finger_q: Indices of the arm and finger joints in ``q``.
        tcp_frame: Frame id of the TCP.
        q_min, q_max, v_max, a_max, j_max: Arm limits (7,) (strictest of robot file and URDF).
        self_pairs: Robot geometry index pairs that must keep a clearance.
        table_geoms: Robot geometries that must not touch the table.
        table: Table box and its placement.
        table_height: Table plane height (m).
        obj: Object box.
        extents: Object box extents (3,) (m).
        convex: Names of the geometries replaced by their convex hull.
    """

    spec: RobotSpec
    model: pin.Model
    geom: pin.GeometryModel
    shapes: tuple
    links: tuple[str, ...]
    arm_q: np.ndarray
    finger_q: np.ndarray
    tcp_frame: int
    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    j_max: np.ndarray
    self_pairs: tuple[tuple[int, int], ...]
    table_geoms: tuple[int, ...]
    table: coal.Box
    table_tf: coal.Transform3s
    table_height: float
    obj: coal.Box
    extents: np.ndarray
    convex: tuple[str, ...] = field(default_factory=tuple)
    #: (name, coal shape, coal.Transform3s) per obstacle of the plan and of the report
    obstacles: tuple = ()


def _srdf_disabled(path: Path) -> set[frozenset[str]]:
    root = ET.parse(path).getroot()
    return {frozenset((e.get("link1"), e.get("link2"))) for e in root.iter("disable_collisions")}


def _hull_or_mesh(geometry) -> tuple[object, bool]:
    """The convex hull of a mesh when the mesh is convex (volume within 1 %), else the mesh."""
    if not isinstance(geometry, coal.BVHModelBase):
        return geometry, False
    geometry.buildConvexHull(True, "Qt")
    hull = geometry.convex
    v_mesh = abs(float(geometry.computeVolume()))
    v_hull = abs(float(hull.computeVolume()))
    if v_hull > 0 and v_mesh >= 0.99 * v_hull:
        return hull, True
    logger.info("mesh not convex (volume %.3g vs hull %.3g): kept as a mesh", v_mesh, v_hull)
    return geometry, False


@functools.lru_cache(maxsize=8)
def _world_cached(spec: RobotSpec, base_key: tuple, table_height: float,
                  extents_key: tuple) -> World:
    # the robot file's files (example-robot-data's share folder, or the robot file's own)
    share = share_dir() if spec.files_root is None else Path(spec.files_root)
    urdf, srdf = share / spec.urdf, share / spec.srdf
    model = pin.buildModelFromUrdf(str(urdf))
    geom = pin.buildGeomFromUrdf(model, str(urdf), pin.COLLISION,
                                 package_dirs=[str(share), str(urdf.parent)])
    oMbase = pin.SE3(np.array(base_key, dtype=float).reshape(4, 4))
    for j in range(1, model.njoints):
        if model.parents[j] == 0:
            model.jointPlacements[j] = oMbase * model.jointPlacements[j]
    for f in model.frames:
        if f.parentJoint == 0 and f.name != "universe":
            f.placement = oMbase * f.placement
    for g in geom.geometryObjects:
        if g.parentJoint == 0:
            g.placement = oMbase * g.placement

    links, shapes, convex = [], [], []
    for g in geom.geometryObjects:
        links.append(model.frames[g.parentFrame].name)
        shape, is_hull = _hull_or_mesh(g.geometry)
        shapes.append(shape)
        if is_hull:
            convex.append(g.name)
    disabled = _srdf_disabled(srdf)
    n = len(links)
    self_pairs = tuple(
        (a, b) for a in range(n) for b in range(a + 1, n)
        if links[a] != links[b] and frozenset((links[a], links[b])) not in disabled
    )
    table_geoms = tuple(i for i in range(n) if links[i] != spec.links.base)

    arm_q = np.array([model.idx_qs[model.getJointId(j)] for j in spec.arm_joints])
    finger_q = np.array([model.idx_qs[model.getJointId(j)] for j in spec.finger_joints])
    arm_v = np.array([model.idx_vs[model.getJointId(j)] for j in spec.arm_joints])
    q_min = np.maximum(np.array(spec.q_min), model.lowerPositionLimit[arm_q])
    q_max = np.minimum(np.array(spec.q_max), model.upperPositionLimit[arm_q])
    v_max = np.minimum(np.array(spec.v_max), model.velocityLimit[arm_v])

    tx, ty, tz = TABLE_SIZE
    centre = np.array([oMbase.translation[0], oMbase.translation[1], table_height - tz / 2])
    # the shoulder (panda_link1, fr3_link1: the robot file's links.shoulder) only turns about
    # the base's vertical axis: where the table top is above
    # the base, it is in the table whatever the arm does (the robot is mounted in it), so
    # its contact is allowed like the base's
    data, gdata = model.createData(), pin.GeometryData(geom)
    pin.updateGeometryPlacements(model, data, geom, gdata, pin.neutral(model))
    table_box, table_tf = coal.Box(tx, ty, tz), coal.Transform3s(np.eye(3), centre)
    mounted = set()
    for i in table_geoms:
        if links[i] == spec.links.shoulder:
            M = gdata.oMg[i]
            req, res = coal.DistanceRequest(), coal.DistanceResult()
            d = coal.distance(shapes[i], coal.Transform3s(M.rotation, M.translation), table_box,
                              table_tf, req, res)
            if d <= 0.0:
                mounted.add(i)
    table_geoms = tuple(i for i in table_geoms if i not in mounted)
    return World(
        spec=spec, model=model, geom=geom, shapes=tuple(shapes), links=tuple(links),
        arm_q=arm_q, finger_q=finger_q, tcp_frame=model.getFrameId(spec.tcp_frame),
        q_min=q_min, q_max=q_max, v_max=v_max, a_max=np.array(spec.a_max),
        j_max=np.array(spec.j_max), self_pairs=self_pairs, table_geoms=table_geoms,
        table=coal.Box(tx, ty, tz), table_tf=coal.Transform3s(np.eye(3), centre),
        table_height=float(table_height), obj=coal.Box(*extents_key),
        extents=np.array(extents_key, dtype=float), convex=tuple(convex),
    )


def build_world(report: dict, spec: RobotSpec | None = None,
                oMbase: np.ndarray | None = None) -> World:
    """The robot, table and object of a run, built from the URDF/SRDF (cached).

    Args:
        report: ``report.json`` content (``plan_file``, ``table_height``, ``object.box_extents``).
        spec: Robot numbers; default: the plan file's robot.
        oMbase: Robot base in the world (4x4); default: the plan file's ``robot_base``.
    """
    if spec is None or oMbase is None:
        plan = load_plan(report["plan_file"])
        spec = spec or plan.robot
        oMbase = plan.robot_base.matrix() if oMbase is None else oMbase
    base_key = tuple(np.round(np.asarray(oMbase, float), 12).ravel().tolist())
    extents = tuple(float(e) for e in report["object"]["box_extents"])
    world = _world_cached(spec, base_key, float(report["table_height"]), extents)
    return dataclasses.replace(world, obstacles=build_obstacles(report))


def _rotation_deg(rpy_deg) -> np.ndarray:
    """Fixed-axis x, y, z rotation (degrees), as the plan files write it (scipy's)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("xyz", np.asarray(rpy_deg, float), degrees=True).as_matrix()


def _pose_tf(pose: dict) -> coal.Transform3s:
    return coal.Transform3s(np.ascontiguousarray(_rotation_deg(pose.get("rpy_deg", [0, 0, 0]))),
                            np.asarray(pose["xyz"], float))


def build_obstacles(report: dict) -> tuple:
    """The run's obstacles, built here: the plan file's ``environment.obstacles`` (its YAML
    read again) and the camera clusters' hulls listed in ``report.json`` (a report without a
    ``plan_file``, the world of a test, has only the latter).

    Raises:
        ValueError: The report does not list every obstacle of the plan file.
    """
    import yaml

    plan_file = Path(report["plan_file"]) if report.get("plan_file") else None  # a bare world: none
    data = yaml.safe_load(plan_file.read_text()) if plan_file and plan_file.is_file() else {}
    entries = ((data or {}).get("environment") or {}).get("obstacles") or []
    out = []
    for i, entry in enumerate(entries):
        ((kind, p),) = entry.items()
        tf = _pose_tf(p["pose"])
        if kind == "box":
            shape = coal.Box(*[float(v) for v in p["size"]])
        elif kind == "cylinder":
            shape = coal.Cylinder(float(p["radius"]), float(p["height"]))
        else:
            import open3d as o3d

            mesh = o3d.io.read_triangle_mesh(str(plan_file.parent / p["path"]))
            shape = coal.BVHModelOBBRSS()
            V = np.asarray(mesh.vertices, float) * float(p.get("scale", 1.0))
            F = np.asarray(mesh.triangles, np.int64)
            shape.beginModel(len(F), len(V))
            shape.addVertices(V)
            shape.addTriangles(F)
            shape.endModel()
        out.append((f"plan obstacle {i} ({kind})", shape, tf))
    listed = (report.get("scene") or {}).get("obstacles") or []
    n_plan = sum(str(o.get("source", "")).startswith("plan") for o in listed)
    if n_plan != len(entries):
        raise ValueError(f"report.json lists {n_plan} plan obstacles, the plan file has "
                         f"{len(entries)}")
    for o in listed:
        if o["kind"] == "hull":
            pts = coal.StdVec_Vec3s()
            pts.extend([np.asarray(v, float) for v in o["vertices"]])
            out.append((f"{o['source']} (hull)", coal.Convex.convexHull(pts, False, None),
                        _pose_tf(o["pose"])))
        elif o["kind"] == "octree":  # the camera's stray points: one mesh of its cells' cubes
            cells = np.asarray(o["cells"], float)
            corner = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5)
                               for z in (-0.5, 0.5)])
            V = (cells[:, None, :3] + cells[:, None, 3:] * corner[None]).reshape(-1, 3)
            # each cube as its 12 triangles (corner index bits: x 4, y 2, z 1)
            quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4),
                     (1, 5, 7, 3)]
            tri = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
            F = (tri[None] + 8 * np.arange(len(cells))[:, None, None]).reshape(-1, 3)
            shape = coal.BVHModelOBBRSS()
            shape.beginModel(len(F), len(V))
            shape.addVertices(np.ascontiguousarray(V))
            shape.addTriangles(np.ascontiguousarray(F, dtype=np.int64))
            shape.endModel()
            out.append((f"{o['source']} (cells)", shape, _pose_tf(o["pose"])))
    return tuple(out)


def arm_world(spec: RobotSpec, oMbase: np.ndarray | None = None) -> World:
    """The world of :func:`build_world` for a robot alone (its kinematics, limits and
    self pairs; a table at z = 0 and a 5 cm object box that the caller places)."""
    base = spec.base.matrix() if oMbase is None else oMbase
    base_key = tuple(np.round(np.asarray(base, float), 12).ravel().tolist())
    return _world_cached(spec, base_key, 0.0, (0.05, 0.05, 0.05))  # no obstacles


# ----------------------------------------------------------------- geometry helpers


def _rot_angle(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Angle (rad) of ``Ra^T Rb`` for stacks (..., 3, 3)."""
    c = (np.einsum("...ij,...ij->...", Ra, Rb) - 1.0) / 2.0
    s = np.linalg.norm(_vee(np.swapaxes(Ra, -1, -2) @ Rb), axis=-1)
    return np.arctan2(s, c)


def _vee(R: np.ndarray) -> np.ndarray:
    """Half the axial vector of ``R - R^T`` (sin(angle) * axis), for stacks."""
    return 0.5 * np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                           R[..., 1, 0] - R[..., 0, 1]], axis=-1)


def _rodrigues(u: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Rotations (N,3,3) by angles ``phi`` (N,) about the unit axis ``u``."""
    K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    s, c = np.sin(phi)[:, None, None], np.cos(phi)[:, None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def _inv(M: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms (...,4,4)."""
    out = np.zeros_like(M)
    Rt = np.swapaxes(M[..., :3, :3], -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, M[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def _full_q(world: World, q_arm: np.ndarray, opening: float) -> np.ndarray:
    q = pin.neutral(world.model)
    q[world.arm_q] = q_arm
    q[world.finger_q] = 0.5 * opening
    return q


def tcp_poses(world: World, q: np.ndarray) -> np.ndarray:
    """TCP placements (N,4,4) at arm configurations ``q`` (N,7) by this module's own model."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    model, data = world.model, world.model.createData()
    out = np.empty((len(q), 4, 4))
    for k in range(len(q)):
        pin.forwardKinematics(model, data, _full_q(world, q[k], 0.0))
        out[k] = pin.updateFramePlacement(model, data, world.tcp_frame).homogeneous
    return out


def _screw_of(seg: dict) -> tuple[bool, np.ndarray, np.ndarray, float, float, float]:
    s = seg["screw"]
    translation = s["pitch"] == "inf" or s["pitch"] is None
    u = np.asarray(s["axis"], float)
    u = u / np.linalg.norm(u)
    point = np.zeros(3) if s.get("point") is None else np.asarray(s["point"], float)
    pitch = 0.0 if translation else float(s["pitch"])
    return translation, u, point, pitch, float(s.get("angle") or 0.0), float(s.get("distance") or 0.0)


def _screw_poses(seg: dict, tau: np.ndarray) -> np.ndarray:
    """Object poses (N,4,4) at screw parameters ``tau`` (N,) in [0, 1] from the segment's start."""
    translation, u, r, h, angle, dist = _screw_of(seg)
    M0 = np.asarray(seg["start_pose"], float)
    out = np.tile(M0, (len(tau), 1, 1))
    if translation:
        out[:, :3, 3] = M0[:3, 3] + (tau * dist)[:, None] * u
        return out
    phi = tau * angle
    R = _rodrigues(u, phi)
    out[:, :3, :3] = R @ M0[:3, :3]
    out[:, :3, 3] = np.einsum("nij,j->ni", R, M0[:3, 3] - r) + r + (h * phi)[:, None] * u
    return out


def _pose_error(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return (np.linalg.norm(A[:, :3, 3] - B[:, :3, 3], axis=1),
            _rot_angle(A[:, :3, :3], B[:, :3, :3]))


def _screw_fit(seg: dict, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest screw parameter (in [0, 1]) of each pose and the distance (m, rad) there.

    "Closest" in the tolerance-normalized max norm ``max(dm / 1 mm, dr / 0.01 rad)``: a pose
    is within both tolerances of some point of the screw when it is at its best fit (up to
    the 1-D search in a window around the closed-form estimate).
    """
    translation, u, r, h, angle, dist = _screw_of(seg)
    M0 = np.asarray(seg["start_pose"], float)
    n = len(poses)
    if translation:
        tau0 = (poses[:, :3, 3] - M0[:3, 3]) @ u / dist if abs(dist) > 1e-12 else np.zeros(n)
    elif abs(angle) > 1e-12:
        dR = poses[:, :3, :3] @ M0[:3, :3].T
        s = _vee(dR) @ u
        c = 0.5 * (np.trace(dR, axis1=1, axis2=2) - np.einsum("i,nij,j->n", u, dR, u))
        phi = np.unwrap(np.arctan2(s, c))
        tau0 = phi / angle
    else:
        tau0 = np.zeros(n)

    def cost(tau: np.ndarray) -> np.ndarray:
        em, er = _pose_error(_screw_poses(seg, tau), poses)
        return np.maximum(em / SCREW_TOL_M, er / SCREW_TOL_RAD)

    lo = np.clip(tau0 - 0.02, 0.0, 1.0)
    hi = np.clip(tau0 + 0.02, 0.0, 1.0)
    g = (math.sqrt(5) - 1) / 2
    a, b = lo, hi
    c1, c2 = b - g * (b - a), a + g * (b - a)
    f1, f2 = cost(c1), cost(c2)
    for _ in range(40):
        left = f1 < f2
        b = np.where(left, c2, b)
        a = np.where(left, a, c1)
        c1n, c2n = b - g * (b - a), a + g * (b - a)
        c1, c2 = c1n, c2n
        f1, f2 = cost(c1), cost(c2)
    tau = 0.5 * (a + b)
    # the ends of the interval too (a pose just past the segment's end)
    cands = np.stack([tau, lo, hi, np.clip(tau0, 0, 1)])
    costs = np.stack([cost(t) for t in cands])
    best = np.argmin(costs, axis=0)
    tau = cands[best, np.arange(n)]
    em, er = _pose_error(_screw_poses(seg, tau), poses)
    return tau, em, er


# ----------------------------------------------------------------- the parts


def _check_limits(world: World, q: np.ndarray, t: np.ndarray, out: dict, fails: list,
                  grip: np.ndarray | None = None) -> None:
    names = world.spec.arm_joints
    margin = np.minimum(q - world.q_min, world.q_max - q)
    k, j = np.unravel_index(np.argmin(margin), margin.shape)
    out["min_joint_margin"], out["margin_joint"] = float(margin[k, j]), names[j]
    if margin[k, j] < -POSITION_SLACK:
        fails.append(f"limits: {names[j]} beyond its position limit by {-margin[k, j]:.4g} rad "
                     f"at t={t[k]:.3f} s")
    worst = ("", "", 0.0, 0.0)
    # The robot is at rest before the first and after the last sample.
    qp = np.concatenate([np.repeat(q[:1], 3, axis=0), q, np.repeat(q[-1:], 3, axis=0)])
    tp = np.concatenate([t[0] - DT * np.arange(3, 0, -1), t, t[-1] + DT * np.arange(1, 4)])
    for order, key, lim in ((1, "velocity", world.v_max), (2, "acceleration", world.a_max),
                            (3, "jerk", world.j_max)):
        d = np.diff(qp, n=order, axis=0) / DT**order
        ratio = np.abs(d) / lim
        k, j = np.unravel_index(np.argmax(ratio), ratio.shape)
        r = float(ratio[k, j])
        k = int(k) + order  # the last sample of the difference's stencil
        out[f"max_{key}_ratio"] = r
        if r > worst[3]:
            worst = (key, names[j], float(tp[k]), r)
        if r > 1.0 + DERIVATIVE_SLACK:
            n_over = int(np.count_nonzero(ratio > 1.0 + DERIVATIVE_SLACK))
            fails.append(f"limits: {key} of {names[j]} is {r:.3f} x its limit at "
                         f"t={tp[k]:.3f} s ({n_over} samples over the limit)")
    out["worst_derivative"] = worst[:3]
    if grip is not None and len(grip) > 1:
        # the fingers: their opening changes at most at the gripper's speed (no jumps)
        rate = np.abs(np.diff(np.asarray(grip, dtype=float))) / DT
        k = int(np.argmax(rate))
        r = float(rate[k]) / world.spec.gripper.speed
        out["max_finger_speed_ratio"] = r
        if r > 1.0 + DERIVATIVE_SLACK:
            fails.append(f"limits: the finger opening changes at {rate[k]:.4g} m/s at "
                         f"t={t[k + 1]:.3f} s ({r:.3f} x the gripper's speed "
                         f"{world.spec.gripper.speed} m/s)")


def _check_indices(tcp: np.ndarray, q: np.ndarray, grip: np.ndarray, obj: np.ndarray,
                   phase: np.ndarray, resolution: tuple = DEFAULT) -> np.ndarray:
    """Samples to check: every phase's ends, and enough in between to bound the motion.

    The motion from sample to sample is measured against the step bounds (the largest
    ratio of TCP translation, TCP rotation, joint change, opening change, object
    translation and rotation to its bound); the sum of these ratios over the samples
    between two checks is at most 1, so the path (not only the displacement) between
    two checks stays within every bound. A single step beyond them is checked anyway
    (the velocity limits catch such jumps).
    """
    T = len(q)
    if T == 1:
        return np.zeros(1, dtype=int)
    step_m, step_rad, step_joint, step_gripper = resolution
    inc = np.max(np.stack([
        np.linalg.norm(np.diff(tcp[:, :3, 3], axis=0), axis=1) / step_m,
        _rot_angle(tcp[:-1, :3, :3], tcp[1:, :3, :3]) / step_rad,
        np.max(np.abs(np.diff(q, axis=0)), axis=1) / step_joint,
        np.abs(np.diff(grip)) / step_gripper,
        np.linalg.norm(np.diff(obj[:, :3, 3], axis=0), axis=1) / step_m,
        _rot_angle(obj[:-1, :3, :3], obj[1:, :3, :3]) / step_rad,
    ]), axis=0)
    C = np.concatenate([[0.0], np.cumsum(inc)])
    ends = np.flatnonzero(np.diff(phase) != 0)
    bounds = np.unique(np.concatenate([ends, ends + 1, [T - 1]]))
    idx, a = [0], 0
    while a < T - 1:
        j = int(np.searchsorted(C, C[a] + 1.0 + 1e-12, side="right")) - 1
        j = max(j, a + 1)
        nb = bounds[np.searchsorted(bounds, a, side="right")]
        j = min(j, int(nb))
        idx.append(j)
        a = j
    return np.array(idx)


def _tf(M: np.ndarray) -> coal.Transform3s:
    return coal.Transform3s(np.ascontiguousarray(M[:3, :3]), np.ascontiguousarray(M[:3, 3]))


@dataclass(frozen=True)
class Clearance:
    """Smallest signed distances of one arm configuration (m; negative: penetration depth).

    Attributes:
        self_m: Over the robot's own pairs (SRDF-filtered).
        table_m: Robot links (base and a mounted first link excepted) with the table.
        object_m: Robot links with the object (the hand and fingers left out when held).
        object_table_m: Object with the table (``inf`` when the contact is allowed).
        closest: The two geometry names of the smallest of them.
    """

    self_m: float
    table_m: float
    object_m: float
    object_table_m: float
    closest: tuple[str, str]

    @property
    def min_m(self) -> float:
        """The smallest of the four."""
        return min(self.self_m, self.table_m, self.object_m, self.object_table_m)


def config_clearance(world: World, q_arm: np.ndarray, opening: float, oMobj: np.ndarray,
                     held: bool = False, object_table_allowed: bool = True) -> Clearance:
    """The clearances of one configuration in this module's own world (no planner code).

    Args:
        world: From :func:`build_world` (its table and object box).
        q_arm: Arm joint positions (7,) (rad).
        opening: Finger opening (m).
        oMobj: Object pose in the world (4x4).
        held: The object is in the hand: the hand and fingers may touch it.
        object_table_allowed: The object may touch the table (it rests on it).
    """
    model, data = world.model, world.model.createData()
    gdata = pin.GeometryData(world.geom)
    pin.updateGeometryPlacements(model, data, world.geom, gdata,
                                 _full_q(world, np.asarray(q_arm, float), float(opening)))
    names = [g.name for g in world.geom.geometryObjects]
    tfs = [_tf(gdata.oMg[i].homogeneous) for i in range(len(names))]
    otf = _tf(np.asarray(oMobj, float))
    req, res = coal.DistanceRequest(), coal.DistanceResult()

    def dist(s1, t1, s2, t2) -> float:
        res.clear()
        return float(coal.distance(s1, t1, s2, t2, req, res))

    def worst(pairs) -> tuple[float, tuple[str, str]]:
        return min(pairs, default=(math.inf, ("", "")), key=lambda p: p[0])

    self_ = worst((dist(world.shapes[a], tfs[a], world.shapes[b], tfs[b]), (names[a], names[b]))
                  for a, b in world.self_pairs)
    table = worst((dist(world.shapes[a], tfs[a], world.table, world.table_tf), (names[a], "table"))
                  for a in world.table_geoms)
    obj = worst((dist(world.shapes[a], tfs[a], world.obj, otf), (names[a], "object"))
                for a in range(len(names)) if not (held and world.links[a] in world.spec.links.held))
    ot = (math.inf, ("", "")) if object_table_allowed else (
        dist(world.obj, otf, world.table, world.table_tf), ("object", "table"))
    closest = min((self_, table, obj, ot), key=lambda p: p[0])[1]
    return Clearance(self_[0], table[0], obj[0], ot[0], closest)


def _check_collisions(world: World, report: dict, traj: dict, tcp: np.ndarray,
                      carry_kind: np.ndarray, out: dict, fails: list,
                      resolution: tuple = DEFAULT) -> None:
    q, grip, obj, phase, t = traj["q"], traj["gripper"], traj["object_pose"], traj["phase"], traj["t"]
    names_ph = [p["name"] for p in report["motion"]["phases"]]
    idx = _check_indices(tcp, q, grip, obj, phase, resolution)
    steps = np.linalg.norm(np.diff(tcp[idx, :3, 3], axis=0), axis=1)
    out["collision_checks"] = len(idx)
    out["max_check_step_m"] = float(steps.max()) if len(steps) else 0.0

    model, data = world.model, world.model.createData()
    gdata = pin.GeometryData(world.geom)
    gnames = [g.name for g in world.geom.geometryObjects]
    held = [i for i, link in enumerate(world.links) if link in world.spec.links.held]
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) \
        * world.extents / 2
    req, res = coal.DistanceRequest(), coal.DistanceResult()

    def dist(s1, t1, s2, t2) -> float:
        res.clear()
        return float(coal.distance(s1, t1, s2, t2, req, res))

    best = (math.inf, ("", ""), 0.0)
    best_obstacle = (math.inf, ("", ""), 0.0)
    max_pen = 0.0
    reported: set[tuple[str, str, str]] = set()
    for k in idx:
        pin.updateGeometryPlacements(model, data, world.geom, gdata,
                                     _full_q(world, q[k], float(grip[k])))
        tfs = [_tf(gdata.oMg[i].homogeneous) for i in range(len(gnames))]
        oMo = obj[k]
        otf = _tf(oMo)
        pname = names_ph[int(phase[k])]
        checks = [(a, b, dist(world.shapes[a], tfs[a], world.shapes[b], tfs[b]))
                  for a, b in world.self_pairs]
        checks += [(a, "table", dist(world.shapes[a], tfs[a], world.table, world.table_tf))
                   for a in world.table_geoms]
        checks += [(a, "object", dist(world.shapes[a], tfs[a], world.obj, otf))
                   for a in range(len(gnames)) if not (pname in HELD_PHASES and a in held)]
        low = float(np.min(corners @ oMo[:3, :3].T[:, 2] + oMo[2, 3])) - world.table_height
        max_pen = max(max_pen, -low)
        if -low > PENETRATION_TOL_M:
            key = ("object", "table-penetration", pname)
            if key not in reported:
                reported.add(key)
                fails.append(f"collision: the object is {-low * 1000:.1f} mm below the table at "
                             f"t={t[k]:.3f} s ({pname})")
        robot_geoms = [a for a in range(len(gnames)) if world.links[a] != world.spec.links.base]
        for name, shape, tf in world.obstacles:
            near = [(a, name, dist(world.shapes[a], tfs[a], shape, tf)) for a in robot_geoms]
            near.append(("object", name, dist(world.obj, otf, shape, tf)))
            checks += near
            for a, b, d in near:
                if d < best_obstacle[0]:
                    best_obstacle = (d, (a if isinstance(a, str) else gnames[a], b), float(t[k]))
        resting = abs(low) <= REST_TOL_M
        table_ok = pname != "carry" or carry_kind[k] in ("pivot", "slide") or resting
        if not table_ok:
            checks.append(("object", "table", dist(world.obj, otf, world.table, world.table_tf)))
        for a, b, d in checks:
            na = a if isinstance(a, str) else gnames[a]
            nb = b if isinstance(b, str) else gnames[b]
            if d < best[0]:
                best = (d, (na, nb), float(t[k]))
            if d <= 0.0:
                key = (na, nb, pname)
                if key not in reported:
                    reported.add(key)
                    fails.append(f"collision: {na} with {nb} at t={t[k]:.3f} s ({pname}, "
                                 f"distance {d * 1000:.2f} mm)")
    out["min_clearance"], out["closest_pair"], out["closest_time_s"] = best
    out["obstacles"] = len(world.obstacles)
    out["min_obstacle_clearance"], out["closest_obstacle"], _ = best_obstacle
    out["max_table_penetration"] = max_pen


def _in_order(cost: np.ndarray, taus: np.ndarray, eps: float = 1e-3) -> np.ndarray:
    """Which segment of a carry each sample belongs to, segments taken in order.

    Time orders the samples: the segment index never decreases and, within a segment,
    the screw parameter never goes back (a segment that retraces the previous one, e.g.
    a pivot back up about the same edge, fits both screws). Among such assignments the
    one with the least total misfit (Viterbi over the segments); argmin when none fits.
    """
    G, N = cost.shape
    acc = np.full((G, N), np.inf)
    back = np.zeros((G, N), dtype=int)
    acc[0, 0] = cost[0, 0]
    for i in range(1, N):
        for w in range(G):
            best, arg = np.inf, -1
            if np.isfinite(acc[w, i - 1]) and taus[w, i] >= taus[w, i - 1] - eps:
                best, arg = acc[w, i - 1], w
            if w > 0 and acc[w - 1, i - 1] < best:
                best, arg = acc[w - 1, i - 1], w - 1
            if arg >= 0:
                acc[w, i] = best + cost[w, i]
                back[w, i] = arg
    if not np.isfinite(acc[G - 1, N - 1]):
        return np.argmin(cost, axis=0)
    which = np.empty(N, dtype=int)
    w = G - 1
    for i in range(N - 1, -1, -1):
        which[i] = w
        w = back[w, i]
    return which


def _all_segments(report: dict) -> list[dict]:
    """The plan's segments followed by those the executive inserted (put down, lift again),
    whose indices in ``motion.inserted_segments`` come after the plan's."""
    segs = list(report["segments"])
    for ins in report["motion"].get("inserted_segments") or []:
        assert ins["index"] == len(segs), "inserted segments must be numbered after the plan's"
        segs.append(ins)
    return segs


def _carry_segments(report: dict, traj: dict, out: dict, fails: list) -> np.ndarray:
    """Check (c); returns per sample the kind of the segment being carried ('' outside carry)."""
    segs, phases = _all_segments(report), report["motion"]["phases"]
    n_plan = len(report["segments"])
    obj, phase, t = traj["object_pose"], traj["phase"], traj["t"]
    kind = np.full(len(phase), "", dtype=object)
    done: list[int] = []
    em_max = er_max = 0.0
    n_carry = 0
    for p, ph in enumerate(phases):
        if ph["name"] != "carry":
            continue
        k = np.flatnonzero(phase == p)
        if len(k) == 0:
            fails.append(f"screw: carry phase {p} has no samples")
            continue
        n_carry += len(k)
        group = list(ph["segments"])
        fits = [_screw_fit(segs[s], obj[k]) for s in group]
        cost = np.stack([np.maximum(em / SCREW_TOL_M, er / SCREW_TOL_RAD) for _, em, er in fits])
        taus = np.stack([tau for tau, _, _ in fits])
        which = _in_order(cost, taus)
        em = np.array([fits[w][1][i] for i, w in enumerate(which)])
        er = np.array([fits[w][2][i] for i, w in enumerate(which)])
        em_max, er_max = max(em_max, float(em.max())), max(er_max, float(er.max()))
        bad = np.flatnonzero((em > SCREW_TOL_M) | (er > SCREW_TOL_RAD))
        if len(bad):
            b = bad[np.argmax(em[bad] / SCREW_TOL_M + er[bad] / SCREW_TOL_RAD)]
            fails.append(f"screw: carry phase {p} leaves the screws of segments {group}: "
                         f"{len(bad)} samples, worst {em[b] * 1000:.2f} mm / {er[b]:.4f} rad at "
                         f"t={t[k[b]]:.3f} s")
        if np.any(np.diff(which) < 0):
            fails.append(f"screw: carry phase {p} goes back to an earlier segment of {group}")
        missing = [group[i] for i in range(len(group)) if not np.any(which == i)]
        if missing:
            fails.append(f"screw: carry phase {p} never follows segments {missing}")
        for name, pose, ref in (("start", obj[k[0]], segs[group[0]]["start_pose"]),
                                ("end", obj[k[-1]], segs[group[-1]]["end_pose"])):
            dm, dr = _pose_error(pose[None], np.asarray(ref, float)[None])
            if dm[0] > SCREW_TOL_M or dr[0] > SCREW_TOL_RAD:
                fails.append(f"screw: carry phase {p} {name}s {dm[0] * 1000:.2f} mm / "
                             f"{dr[0]:.4f} rad from segment {group[0 if name == 'start' else -1]}'s "
                             f"{name} pose")
        kind[k] = [segs[group[w]]["kind"] for w in which]
        done += group
    plan_done = [s for s in done if s < n_plan]
    if plan_done != list(range(n_plan)) or sorted(done) != list(range(len(segs))):
        fails.append(f"screw: the carry phases perform segments {done}, expected the plan's "
                     f"{list(range(n_plan))} in order and every inserted one once")
    out["carry_samples"] = n_carry
    out["max_screw_error_m"], out["max_screw_error_rad"] = em_max, er_max
    return kind


def _check_rigid(world: World, report: dict, traj: dict, tcp: np.ndarray, out: dict,
                 fails: list) -> None:
    phases, segs = report["motion"]["phases"], _all_segments(report)
    obj, phase, grip, t = traj["object_pose"], traj["phase"], traj["gripper"], traj["t"]
    is_carry = np.array([phases[int(p)]["name"] == "carry" for p in phase])
    rm = rr = gm = 0.0
    for p, ph in enumerate(phases):
        if ph["name"] != "carry":
            continue
        k = np.flatnonzero(phase == p)
        if len(k) == 0:
            continue
        tMo = _inv(tcp[k]) @ obj[k]
        dm, dr = _pose_error(tMo, np.broadcast_to(tMo[0], tMo.shape))
        rm, rr = max(rm, float(dm.max())), max(rr, float(dr.max()))
        if dm.max() > RIGID_TOL_M or dr.max() > RIGID_TOL_RAD:
            b = int(np.argmax(dm / RIGID_TOL_M + dr / RIGID_TOL_RAD))
            fails.append(f"rigid: the object moves in the hand in carry phase {p}: "
                         f"{dm[b] * 1000:.3f} mm / {dr[b]:.4f} rad at t={t[k[b]]:.3f} s")
        # the fingers' closing direction (TCP y) in the object frame picks the gripped extent
        y_obj = tMo[0, :3, :3].T @ np.array([0.0, 1.0, 0.0])
        ax = int(np.argmax(np.abs(y_obj)))
        err = np.abs(grip[k] - world.extents[ax])
        if abs(y_obj[ax]) < math.cos(0.01):
            err = np.maximum(err, 1.0)  # a grip not square to a face pair
            fails.append(f"rigid: carry phase {p}: the closing direction is not along a box axis "
                         f"({np.round(y_obj, 3).tolist()})")
        gm = max(gm, float(err.max()))
        if err.max() > GRIP_TOL_M:
            fails.append(f"rigid: carry phase {p}: opening {grip[k][np.argmax(err)]:.4f} m, object "
                         f"extent along the closing axis {world.extents[ax]:.4f} m")
    out["max_rigid_error_m"], out["max_rigid_error_rad"], out["max_grip_error_m"] = rm, rr, gm

    dm0, dr0 = _pose_error(obj[:1], np.asarray(segs[0]["start_pose"], float)[None])
    if dm0[0] > SCREW_TOL_M or dr0[0] > SCREW_TOL_RAD:
        fails.append(f"rigid: the object starts {dm0[0] * 1000:.2f} mm / {dr0[0]:.4f} rad from "
                     f"segment 0's start pose")
    # Release: the first sample after a carry may differ from the last carried one by the
    # tracking error (the object is left where the plan puts it), within the rigid tolerance.
    k = np.flatnonzero(~is_carry[1:] & is_carry[:-1]) + 1
    if len(k):
        dm, dr = _pose_error(obj[k], obj[k - 1])
        out["max_release_jump_m"], out["max_release_jump_rad"] = float(dm.max()), float(dr.max())
        if dm.max() > RIGID_TOL_M or dr.max() > RIGID_TOL_RAD:
            b = int(np.argmax(dm / RIGID_TOL_M + dr / RIGID_TOL_RAD))
            fails.append(f"rigid: the object jumps {dm[b] * 1000:.3f} mm / {dr[b]:.4f} rad when "
                         f"it is released at t={t[k[b]]:.3f} s")
    k = np.flatnonzero(~is_carry[1:] & ~is_carry[:-1]) + 1
    if len(k):
        dm, dr = _pose_error(obj[k], obj[k - 1])
        sm, sr = float(dm.max()), float(dr.max())
        out["max_static_motion_m"], out["max_static_motion_rad"] = sm, sr
        if sm > STATIC_TOL_M or sr > STATIC_TOL_RAD:
            b = int(np.argmax(dm / STATIC_TOL_M + dr / STATIC_TOL_RAD))
            name = phases[int(phase[k[b]])]["name"]
            fails.append(f"rigid: the object moves outside carry ({name}): {dm[b] * 1000:.3f} mm "
                         f"/ {dr[b]:.4f} rad at t={t[k[b]]:.3f} s")


def _check_shapes(report: dict, traj: dict, fails: list) -> bool:
    T = len(traj.get("t", ()))
    want = {"t": (T,), "q": (T, 7), "gripper": (T,), "phase": (T,), "object_pose": (T, 4, 4)}
    for key, shape in want.items():
        if key not in traj or traj[key].shape != shape:
            fails.append(f"format: trajectory.npz[{key!r}] has shape "
                         f"{getattr(traj.get(key), 'shape', None)}, expected {shape}")
    if fails:
        return False
    if T < 2:
        fails.append("format: fewer than 2 samples")
        return False
    dt = np.diff(traj["t"])
    if np.max(np.abs(dt - DT)) > 1e-9:
        fails.append(f"format: time steps {dt.min():.6f}..{dt.max():.6f} s, expected {DT} s")
    n_ph = len(report["motion"]["phases"])
    ph = traj["phase"]
    if ph.min() < 0 or ph.max() >= n_ph or np.any(np.diff(ph) < 0):
        fails.append(f"format: phase indices must be non-decreasing in [0, {n_ph})")
        return False
    for name in ("q", "gripper", "object_pose"):
        if not np.all(np.isfinite(traj[name])):
            fails.append(f"format: {name} holds NaN or inf")
            return False
    return True


def _check_phases(world: World, report: dict, traj: dict, out: dict, fails: list) -> None:
    """Check (e): the report's ``stops`` and peak limit fractions per phase."""
    q, phase = traj["q"], traj["phase"]
    phases = report["motion"]["phases"]
    qp = np.concatenate([np.repeat(q[:1], 3, axis=0), q, np.repeat(q[-1:], 3, axis=0)])
    speed = np.abs(qp[2:] - qp[:-2]).max(axis=1) / (2 * DT)  # at each padded sample 1..
    rest = (speed < REST_VELOCITY)[2:-2]  # back to the trajectory's samples
    found = []
    for p, ph in enumerate(phases):
        k = np.flatnonzero(phase == p)
        if len(k) == 0:
            found.append(0)
            continue
        k = np.concatenate([[k[0] - 1], k]) if k[0] > 0 else k  # the phase starts where the last ended
        moving = np.ptp(q[k], axis=0).max() > 1e-9
        r = rest[k]
        runs = np.flatnonzero(np.diff(np.r_[0, r.astype(int)]) == 1)
        n = int(len(runs) - (1 if r[0] else 0)) if moving else 0
        found.append(n)
        want = ph.get("stops")
        if want is not None and want != n:
            fails.append(f"phases: phase {p} ({ph['name']}) reports {want} stops, the trajectory "
                         f"comes to rest {n} times")
        for order, key, lim in ((1, "velocity", world.v_max), (2, "acceleration", world.a_max),
                                (3, "jerk", world.j_max)):
            rep = ph.get(f"peak_{key}_fraction")
            if rep is None or len(k) <= order:
                continue
            fd = float((np.abs(np.diff(q[k], n=order, axis=0)) / DT**order / lim).max())
            if rep < fd - FRACTION_SLACK:
                fails.append(f"phases: phase {p} ({ph['name']}) reports a peak {key} fraction of "
                             f"{rep:.3f}, its samples reach {fd:.3f}")
    out["phase_stops"] = tuple(found)


def check_trajectory(report: dict, traj: dict[str, np.ndarray], world: World | None = None,
                     parts: tuple[str, ...] = PARTS,
                     resolution: tuple = DEFAULT) -> TrajectoryCheck:
    """Check a run's trajectory independently of the planner.

    Args:
        report: ``report.json`` content of a feasible run.
        traj: ``trajectory.npz`` arrays (``t, q, gripper, phase, object_pose``).
        world: The robot/collision world (default: :func:`build_world` of the report).
        parts: Which checks to run (subset of :data:`PARTS`).
        resolution: Largest TCP/object translation, rotation, joint and opening change
            between two collision checks (:data:`DEFAULT`, or :data:`DENSE`).

    Returns:
        The worst numbers and every failure found.
    """
    t0 = time.perf_counter()
    unknown = set(parts) - set(PARTS)
    if unknown:
        raise ValueError(f"parts {sorted(unknown)} not in {list(PARTS)}")
    fails: list[str] = []
    out: dict = {}
    T = len(traj.get("t", ()))
    dur = float(traj["t"][-1] - traj["t"][0]) if T else 0.0
    if _check_shapes(report, traj, fails):
        world = world or build_world(report)
        tcp = tcp_poses(world, traj["q"]) if {"collision", "rigid"} & set(parts) else None
        if "limits" in parts:
            _check_limits(world, traj["q"], traj["t"], out, fails, traj.get("gripper"))
        kind = np.full(T, "", dtype=object)
        if "screw" in parts or "collision" in parts:
            sub: list[str] = []
            kind = _carry_segments(report, traj, out, sub)
            if "screw" in parts:
                fails += sub
            else:
                out = {k: v for k, v in out.items() if not k.startswith(("carry", "max_screw"))}
        if "collision" in parts:
            _check_collisions(world, report, traj, tcp, kind, out, fails, resolution)
        if "rigid" in parts:
            _check_rigid(world, report, traj, tcp, out, fails)
        if "phases" in parts:
            _check_phases(world, report, traj, out, fails)
    result = TrajectoryCheck(failures=tuple(fails), parts=tuple(parts), samples=T, duration_s=dur,
                             time_s=time.perf_counter() - t0, **out)
    logger.debug("trajectory check:\n%s", result.summary())
    return result
