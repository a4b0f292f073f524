"""Plan skeleton YAML -> validated, frozen :class:`Plan` (DESIGN.md section 3).

Stage 1 of the pipeline. Also loads the robot description file
(``robots/<name>.yaml``) into a :class:`RobotSpec` of plain numbers; the
Pinocchio model itself is built later by :mod:`regrasp_exec.robots`.

Units: SI everywhere (m, rad, kg, N, s). YAML keys ending in ``_deg`` are
degrees and are converted to radians here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .exceptions import PlanError, RobotFileError  # noqa: F401  (used by the loaders)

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
    """

    shape: str
    mass: float
    size: tuple[float, ...] | None = None
    cloud: Path | None = None
    scan: ScanSpec | None = None
    pose: PoseSpec | None = None


@dataclass(frozen=True)
class Friction:
    """Coulomb friction coefficients: gripper pads and table."""

    gripper: float = 0.4
    table: float = 0.3


@dataclass(frozen=True)
class Environment:
    """The table (``environment``).

    Attributes:
        table_height: Height of the table plane (m); None: the bottom of the object's box.
        friction: Friction coefficients.
    """

    table_height: float | None = None
    friction: Friction = field(default_factory=Friction)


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


@dataclass(frozen=True)
class GripperSpec:
    """Parallel gripper and soft-finger contact model (robot file ``gripper``).

    Attributes:
        max_opening: Largest finger opening (m).
        e_r: Characteristic length of the torsion term (m): ``||(fx, fy, mz/e_r)|| <= mu fz``.
        sigma: Torsional friction coefficient (m): ``|mz| <= sigma fz``.
        f_max: Largest normal force of one finger (N).
        finger_depth: Usable finger pad depth from the TCP (m).
    """

    max_opening: float = 0.08
    e_r: float = 0.2
    sigma: float = 0.6
    f_max: float = 30.0
    finger_depth: float = 0.02


@dataclass(frozen=True)
class RobotSpec:
    """A robot description file (``robots/<name>.yaml``), as plain numbers.

    Attributes:
        name: Robot name (file stem).
        path: The YAML file.
        urdf: URDF path relative to example-robot-data's ``share`` folder.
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


def load_robot_spec(path: str | Path) -> RobotSpec:
    """Load and validate a robot description file (``robots/<name>.yaml``).

    Raises:
        RobotFileError: With the file, key path and what is expected.
    """
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise RobotFileError(path, "", "an existing robot file") from None
    except yaml.YAMLError as e:
        raise RobotFileError(path, "", f"valid YAML ({e})") from None
    if not isinstance(data, dict):
        raise RobotFileError(path, "", "a mapping at the top level", type(data).__name__)
    lim = data.get("limits", {})
    grip = data.get("gripper", {})
    base = data.get("base", {})
    deg = np.pi / 180.0

    def vec(d: dict, key: str, prefix: str) -> tuple[float, ...]:
        v = d.get(key)
        if not isinstance(v, list) or len(v) != len(data.get("arm_joints", [])):
            raise RobotFileError(path, prefix + key, "a list with one number per arm joint", v)
        return tuple(float(x) for x in v)

    return RobotSpec(
        name=str(data.get("name", path.stem)),
        path=path.resolve(),
        urdf=str(data["urdf"]),
        srdf=str(data["srdf"]),
        tcp_frame=str(data["tcp_frame"]),
        hand_frame=str(data["hand_frame"]),
        arm_joints=tuple(data["arm_joints"]),
        finger_joints=tuple(data["finger_joints"]),
        q_min=vec(lim, "q_min", "limits."),
        q_max=vec(lim, "q_max", "limits."),
        v_max=vec(lim, "v_max", "limits."),
        a_max=vec(lim, "a_max", "limits."),
        j_max=vec(lim, "j_max", "limits."),
        q_home=vec(data, "q_home", ""),
        base=PoseSpec(
            xyz=tuple(float(x) for x in base.get("xyz", (0, 0, 0))),
            rpy=tuple(float(x) * deg for x in base.get("rpy_deg", (0, 0, 0))),
        ),
        gripper=GripperSpec(**{k: float(v) for k, v in grip.items()}),
    )
