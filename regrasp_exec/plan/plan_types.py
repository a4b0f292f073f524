"""The validated plan as frozen data: poses, the object, the environment, the motions, the
robot (DESIGN.md section 3), and the roll-pitch-yaw conversions of its poses.

Everything here is already checked and in SI units (m, rad, kg, N, s): :mod:`.plan` builds
these from a plan file, :mod:`.robot_file` the :class:`RobotSpec` from a robot file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

MOTION_KINDS = ("pivot", "slide", "pickup", "screw", "translate", "pose")
SHAPES = ("box", "cylinder", "cloud")
EDGES = ("+x", "-x", "+y", "-y")


def rpy_to_matrix(rpy: tuple[float, float, float]) -> np.ndarray:
    """Rotation matrix of roll, pitch, yaw (rad) about fixed x, y, z: R = Rz(y) Ry(p) Rx(r)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_to_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad) of a rotation matrix, the inverse of :func:`rpy_to_matrix`.

    At pitch +-90 deg (gimbal lock) the roll is set to 0 and the rotation put in the yaw.
    """
    p = float(np.arcsin(-np.clip(R[2, 0], -1.0, 1.0)))
    if abs(np.cos(p)) > 1e-9:
        return (float(np.arctan2(R[2, 1], R[2, 2])), p, float(np.arctan2(R[1, 0], R[0, 0])))
    return (0.0, p, float(np.arctan2(-R[0, 1], R[1, 1])))


@dataclass(frozen=True)
class PoseSpec:
    """A pose given in YAML as ``{xyz: [..], rpy_deg: [..]}``.

    Attributes:
        xyz: Position (m).
        rpy: Roll, pitch, yaw (rad) about fixed x, y, z.
    """

    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def matrix(self) -> np.ndarray:
        """Homogeneous 4x4 transform."""
        M = np.eye(4)
        M[:3, :3] = rpy_to_matrix(self.rpy)
        M[:3, 3] = self.xyz
        return M


@dataclass(frozen=True)
class ScanSpec:
    """Synthetic partial scan of a primitive (``object.scan``).

    Attributes:
        camera: Camera position in the robot base frame (m); it looks at the object centre.
        resolution: Image width, height (pixels).
        noise: Standard deviation of the depth noise (m).
        seed: Random seed of the noise.
    """

    camera: tuple[float, float, float]
    resolution: tuple[int, int] = (160, 120)
    noise: float = 0.001
    seed: int = 0


@dataclass(frozen=True)
class CropSpec:
    """An axis-aligned crop box in the world (``object.crop``): corners ``min``, ``max`` (m)."""

    min: tuple[float, float, float]
    max: tuple[float, float, float]


@dataclass(frozen=True)
class DepthImageSpec:
    """A depth image and its pinhole intrinsics (``object.depth_image``).

    Attributes:
        path: Absolute path of the 16-bit single-channel PNG (0 = no depth).
        fx, fy: Focal lengths (pixels).
        cx, cy: Principal point (pixels; the first pixel's centre is 0).
        depth_scale: Raw depth units per metre (1000: millimetres), as open3d.
        rgb: Absolute path of an 8-bit RGB PNG of the same size (colours only), or None.
    """

    path: Path
    fx: float
    fy: float
    cx: float
    cy: float
    depth_scale: float = 1000.0
    rgb: Path | None = None


@dataclass(frozen=True)
class ObjectSpec:
    """The manipulated object (``object``).

    Attributes:
        shape: ``box``, ``cylinder`` or ``cloud``.
        size: Box ``(x, y, z)`` extents or cylinder ``(radius, height)`` (m); None for a cloud.
        cloud: Absolute path of the cloud file (shape ``cloud``), else None.
        scan: Synthetic scan settings (box/cylinder only), or None for the full lattice surface.
        mass: Mass (kg).
        pose: Initial pose g1 of the object's frame (box/cylinder centre); None for a cloud
            (derived from its bounding box).
        depth_image: Shape ``cloud`` only: the points come from this depth image instead
            of a cloud file.
        camera_pose: Shape ``cloud`` only: the camera in the world (robot base frame): the
            cloud or depth image is in the camera frame (x right, y down, z forward).
            None: the cloud is in the world already.
        near: Shape ``cloud`` only: a world point (m) near the object: the cluster nearest
            to it is the object.
        crop: Shape ``cloud`` only: keep only the points in this box (world).
        voxel: Shape ``cloud`` only: voxel size (m) of the downsampling; 0 none; None the
            default (:data:`scene.VOXEL_DEFAULT` on clouds over :data:`scene.VOXEL_AUTO_POINTS`).
        gripper_opening: The plan robot's largest opening (m), so that a raw scene whose
            chosen cluster does not fit the gripper names that cluster; None: not checked.
        clutter: Shape ``cloud`` only: what a raw scene's other clusters are:
            ``obstacles`` (each its convex hull from the table up) or ``ignore``.
    """

    shape: str
    mass: float
    size: tuple[float, ...] | None = None
    cloud: Path | None = None
    scan: ScanSpec | None = None
    pose: PoseSpec | None = None
    depth_image: DepthImageSpec | None = None
    camera_pose: PoseSpec | None = None
    near: tuple[float, float, float] | None = None
    crop: CropSpec | None = None
    voxel: float | None = None
    gripper_opening: float | None = None
    clutter: str = "obstacles"


@dataclass(frozen=True)
class Friction:
    """Coulomb friction coefficients: gripper pads and table."""

    gripper: float = 0.4
    table: float = 0.3


@dataclass(frozen=True)
class ObstacleSpec:
    """One obstacle of ``environment.obstacles``, in the robot base frame.

    Attributes:
        kind: ``box``, ``cylinder`` or ``mesh``.
        key_path: Where it is in the YAML, e.g. ``environment.obstacles[1].box``.
        pose: The box's or cylinder's centre (the cylinder's axis along its z), a mesh's
            own origin.
        size: box ``(x, y, z)`` extents; cylinder ``(radius, height)`` (m); mesh None.
        mesh: Absolute path of the mesh file (STL, OBJ or PLY), kind mesh only.
        scale: The mesh's scale factor (its file's units times this are metres).
    """

    kind: str
    key_path: str
    pose: PoseSpec
    size: tuple[float, ...] | None = None
    mesh: Path | None = None
    scale: float = 1.0


@dataclass(frozen=True)
class Environment:
    """The table and what stands on it (``environment``).

    Attributes:
        table_height: Height of the table plane (m); None: the bottom of the object's box.
        friction: Friction coefficients.
        obstacles: The plan's obstacles (a raw scene's clutter comes on top, at run time).
    """

    table_height: float | None = None
    friction: Friction = field(default_factory=Friction)
    obstacles: tuple[ObstacleSpec, ...] = ()


@dataclass(frozen=True)
class Thresholds:
    """Region threshold on the normalized metric and group threshold on gamma."""

    eta: float = 0.75
    gamma: float = 0.25


@dataclass(frozen=True)
class Motion:
    """One constant-screw motion of the skeleton (``motions[i]``).

    Only the fields of its kind are set; the others are None.

    Attributes:
        kind: One of :data:`MOTION_KINDS`.
        key_path: Where it is in the YAML, e.g. ``motions[2].pivot`` (for error messages).
        edge: pivot: ``+x``, ``-x``, ``+y`` or ``-y`` (world direction of the edge's normal).
        angle: pivot/screw: rotation angle (rad).
        direction: slide/translate: unit direction (world).
        distance: slide/translate: distance (m).
        height: pickup: lift height (m).
        axis: screw: unit axis (world).
        point: screw: a point on the axis (world, m).
        pitch: screw: pitch (m/rad).
        pose: pose: the next object pose.
    """

    kind: str
    key_path: str
    edge: str | None = None
    angle: float | None = None
    direction: tuple[float, float, float] | None = None
    distance: float | None = None
    height: float | None = None
    axis: tuple[float, float, float] | None = None
    point: tuple[float, float, float] | None = None
    pitch: float | None = None
    pose: PoseSpec | None = None


def pad_mean_radius(width: float, length: float, n: int = 201) -> float:
    """Mean distance of a ``width`` x ``length`` rectangle's area from its centre (m): the
    torsion lever of a flat pad under uniform pressure (a square's: 0.3826 of its side)."""
    x = (np.arange(n) + 0.5) / n - 0.5
    X, Y = np.meshgrid(width * x, length * x)
    return float(np.hypot(X, Y).mean())


@dataclass(frozen=True)
class GripperSpec:
    """Parallel gripper and soft-finger contact model (robot file ``gripper``).

    Attributes:
        max_opening: Largest finger opening (m).
        e_r: Characteristic length of the torsion term (m): ``||(fx, fy, mz/e_r)|| <= mu fz``.
        sigma: Torsional friction coefficient (m): ``|mz| <= sigma fz``.
        f_max: Largest normal force of one finger (N).
        finger_depth: Usable finger pad depth from the TCP (m).
        speed: Largest rate of change of the opening (m/s) when the fingers close or open.
        acceleration: Rate at which that rate changes (m/s^2): the opening follows a
            trapezoidal velocity profile, at most ``speed``, reached at this acceleration.
        settle_s: Time the fingers rest after moving (s): at the object, for the grasp
            force to build; open, for it to vanish before the arm moves.
        grasp_force: Force each finger presses with when the hand grasps (N): what the
            execution commands (export) and the physics check simulates (``f_max`` is the
            grasp metric's bound).
        pad_width, pad_length: The finger pad's face (m), across the finger and along the
            approach: the simulated contact's torsion and rolling come from it.
    """

    max_opening: float = 0.08
    e_r: float = 0.2
    sigma: float = 0.6
    f_max: float = 30.0
    finger_depth: float = 0.02
    speed: float = 0.1
    acceleration: float = 2.0
    settle_s: float = 0.1
    grasp_force: float = 30.0
    pad_width: float = 0.0175
    pad_length: float = 0.0185

    @property
    def pad_radius(self) -> float:
        """The pads' torsion lever (m): the mean distance of the pad's face from its centre
        (:func:`pad_mean_radius`), 6.9 mm for the Franka Hand's 17.5 x 18.5 mm."""
        return pad_mean_radius(self.pad_width, self.pad_length)

    def move_time(self, w0: float, w1: float) -> float:
        """Seconds of a close or an open from opening ``w0`` to ``w1`` (m): the fingers'
        motion and then their rest."""
        return self.motion_time(w0, w1) + self.settle_s

    def motion_time(self, w0: float, w1: float) -> float:
        """Seconds the fingers move from opening ``w0`` to ``w1`` (m), trapezoidal profile."""
        d, v, a = abs(float(w1) - float(w0)), self.speed, self.acceleration
        return 2.0 * math.sqrt(d / a) if d <= v * v / a else d / v + v / a

    def opening_at(self, w0: float, w1: float, t) -> np.ndarray:
        """Openings (m) at times ``t`` (s, from the start of the motion) of the trapezoidal
        move from ``w0`` to ``w1``: ``w0`` before it, ``w1`` after it."""
        d, v, a = abs(float(w1) - float(w0)), self.speed, self.acceleration
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.motion_time(w0, w1))
        vp = min(v, math.sqrt(d * a))  # the peak rate (a triangle when the move is short)
        tr = vp / a  # ramp time
        T = self.motion_time(w0, w1)
        up = 0.5 * a * t * t
        cruise = 0.5 * a * tr * tr + vp * (t - tr)
        down = d - 0.5 * a * (T - t) ** 2
        s = np.where(t < tr, up, np.where(t <= T - tr, cruise, down))
        return float(w0) + np.sign(float(w1) - float(w0)) * np.clip(s, 0.0, d)


@dataclass(frozen=True)
class RobotLinks:
    """Links the planner and the simulator treat specially (robot file ``links``).

    Attributes:
        base: The link fixed to the world: it always touches what the robot stands on.
        shoulder: The first moving link: it may touch a table above the base (it only
            turns about the vertical there).
        held: Links that may touch the object while it is held (the hand, the fingers).
        fingers: The two finger links (left, right), whose pads grasp.
        flange: The frame of the arm's flange (the payload's centre is given in it).
    """

    base: str
    shoulder: str
    held: tuple[str, ...]
    fingers: tuple[str, str]
    flange: str


@dataclass(frozen=True)
class RobotSpec:
    """A robot description file (``robots/<name>.yaml``), as plain numbers.

    Attributes:
        name: Robot name (file stem).
        path: The YAML file.
        urdf: URDF path relative to ``files_root``.
        srdf: SRDF path relative to the same folder.
        tcp_frame: Tool centre point frame name.
        hand_frame: Hand frame name.
        arm_joints: Names of the arm joints, base to tip.
        finger_joints: Names of the finger joints.
        q_min, q_max: Joint position limits (rad), one per arm joint.
        v_max, a_max, j_max: Velocity (rad/s), acceleration (rad/s^2), jerk (rad/s^3) limits.
        q_home: A comfortable configuration (rad), used as the first IK seed.
        base: Default placement of the robot base in the world.
        gripper: Gripper and contact parameters.
        clearance_margin: Safety distance (m): robot links closer than this to the table, the
            object (when not held) or each other count as a collision.
        links: The links of :class:`RobotLinks`.
        files_root: Folder the URDF, the SRDF and their meshes are relative to; None:
            example-robot-data's ``share`` folder (robot file ``files``).
    """

    name: str
    path: Path
    urdf: str
    srdf: str
    tcp_frame: str
    hand_frame: str
    arm_joints: tuple[str, ...]
    finger_joints: tuple[str, ...]
    q_min: tuple[float, ...]
    q_max: tuple[float, ...]
    v_max: tuple[float, ...]
    a_max: tuple[float, ...]
    j_max: tuple[float, ...]
    q_home: tuple[float, ...]
    base: PoseSpec
    gripper: GripperSpec
    clearance_margin: float = 0.0
    links: RobotLinks | None = None
    files_root: Path | None = None


@dataclass(frozen=True)
class Plan:
    """A validated plan skeleton.

    Attributes:
        name: Plan name (``name`` key, default: file stem).
        path: The plan file.
        robot: The robot description.
        robot_base: Placement of the robot base in the world (default: the robot file's).
        object: The object.
        environment: Table and friction.
        thresholds: eta and gamma thresholds.
        grid: Candidate grid cell size on the grip faces (m).
        motions: The skeleton, one constant screw each.
    """

    name: str
    path: Path
    robot: RobotSpec
    robot_base: PoseSpec
    object: ObjectSpec
    environment: Environment
    thresholds: Thresholds
    grid: float
    motions: tuple[Motion, ...]
