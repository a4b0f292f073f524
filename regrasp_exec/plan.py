"""Plan skeleton YAML -> validated, frozen :class:`Plan` (DESIGN.md section 3).

Stage 1 of the pipeline. Also loads the robot description file
(``robots/<name>.yaml``) into a :class:`RobotSpec` of plain numbers; the
Pinocchio model itself is built later by :mod:`regrasp_exec.robots`.

Units: SI everywhere (m, rad, kg, N, s). YAML keys ending in ``_deg`` are
degrees and are converted to radians here.

Every bad input raises :class:`~regrasp_exec.exceptions.PlanError` (or
:class:`~regrasp_exec.exceptions.RobotFileError` for a robot file) with a
one-line message ``file: key.path: what is expected (got value)``, e.g.
``plan.yaml: motions[2].pivot.edge: one of +x, -x, +y, -y (...) (got 'x')``.
Unknown keys are errors (with the closest valid key suggested), so a typo
never silently falls back to a default.
"""

from __future__ import annotations

import difflib
import functools
import logging
import math
import numbers
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import NoReturn

import numpy as np
import yaml

from .exceptions import PlanError, RobotFileError

logger = logging.getLogger(__name__)

__all__ = [
    "CLOUD_EXTENSIONS",
    "CropSpec",
    "DepthImageSpec",
    "EDGES",
    "MOTION_KINDS",
    "ROBOTS_DIR",
    "SHAPES",
    "Environment",
    "Friction",
    "GripperSpec",
    "Motion",
    "ObjectSpec",
    "Plan",
    "PoseSpec",
    "RobotSpec",
    "ScanSpec",
    "Thresholds",
    "available_robots",
    "load_plan",
    "load_robot_spec",
    "matrix_to_rpy",
    "parse_plan",
    "rpy_to_matrix",
]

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
        speed: Rate of change of the opening (m/s) when the fingers close or open.
        settle_s: Time the fingers rest after moving (s): at the object, for the grasp
            force to build; open, for it to vanish before the arm moves.
    """

    max_opening: float = 0.08
    e_r: float = 0.2
    sigma: float = 0.6
    f_max: float = 30.0
    finger_depth: float = 0.02
    speed: float = 0.1
    settle_s: float = 0.1

    def move_time(self, w0: float, w1: float) -> float:
        """Seconds of a close or an open from opening ``w0`` to ``w1`` (m)."""
        return abs(float(w1) - float(w0)) / self.speed + self.settle_s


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
        clearance_margin: Safety distance (m): robot links closer than this to the table, the
            object (when not held) or each other count as a collision.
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


# ----------------------------------------------------------------------------- validation

_NUMBER_KINDS = {
    "any": "a number",
    "positive": "a positive number",
    "nonneg": "a non-negative number",
    "unit": "a number in [0, 1]",
}


def _join(key_path: str, key: str | int) -> str:
    """``a.b`` + ``c`` -> ``a.b.c``; ``a`` + 2 -> ``a[2]``."""
    if isinstance(key, int):
        return f"{key_path}[{key}]"
    return f"{key_path}.{key}" if key_path else key


class _Checker:
    """Turns loosely typed YAML nodes into checked Python values.

    Every failure raises ``error(file, key_path, expected, got)``.
    """

    def __init__(self, file: Path, error: type[PlanError] | type[RobotFileError]):
        self.file = file
        self.error = error

    def fail(self, key_path: str, expected: str, got: object = None) -> NoReturn:
        raise self.error(self.file, key_path, expected, got)

    # -- mappings and keys

    def mapping(self, node: object, key_path: str, keys: tuple[str, ...], what: str) -> dict:
        """Check that ``node`` is a mapping whose keys are all in ``keys``.

        ``None`` (a key given without a value) counts as an empty mapping, so that
        the missing keys are reported one by one.
        """
        if node is None:
            node = {}
        if not isinstance(node, dict):
            self.fail(key_path, f"{what}: a mapping with the keys {', '.join(keys)}", node)
        for k in node:
            if not isinstance(k, str):
                self.fail(_join(key_path, str(k)), f"a key among {', '.join(keys)}", k)
            if k not in keys:
                hint = _suggest(k, keys)
                hint = f"{hint} " if hint else ""
                self.fail(_join(key_path, k), f"unknown key; {hint}valid keys: {', '.join(keys)}")
        return node

    def required(self, node: dict, key_path: str, key: str, what: str) -> object:
        if key not in node or node[key] is None:
            self.fail(_join(key_path, key), f"required key missing: {what}")
        return node[key]

    # -- scalars

    def number(self, v: object, key_path: str, kind: str = "any", unit: str = "") -> float:
        """A finite real number (bools and numeric strings are refused)."""
        what = _NUMBER_KINDS[kind] + (f" ({unit})" if unit else "")
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            if isinstance(v, str) and _parses_as_float(v):
                what += "; write it with a decimal point, e.g. 1.0e-3: YAML reads 1e-3 as text"
            self.fail(key_path, what, v)
        x = float(v)
        if not math.isfinite(x):
            self.fail(key_path, what.replace("a ", "a finite ", 1), v)
        if (
            (kind == "positive" and not x > 0)
            or (kind == "nonneg" and not x >= 0)
            or (kind == "unit" and not 0 <= x <= 1)
        ):
            self.fail(key_path, what, v)
        return x

    def integer(self, v: object, key_path: str, minimum: int, maximum: int, what: str) -> int:
        if isinstance(v, bool) or not isinstance(v, numbers.Integral):
            self.fail(key_path, what, v)
        if not minimum <= int(v) <= maximum:
            self.fail(key_path, what, v)
        return int(v)

    def text(self, v: object, key_path: str, what: str) -> str:
        if not isinstance(v, str) or not v.strip():
            self.fail(key_path, what, v)
        return v

    def choice(self, v: object, key_path: str, options: tuple[str, ...], note: str = "") -> str:
        """One of ``options``; the message suggests the closest ones, plus ``note``."""
        if not isinstance(v, str) or v not in options:
            hint = _suggest(v, options, cutoff=0.5) if isinstance(v, str) else ""
            hint = "; ".join(h for h in (hint, note) if h)
            self.fail(key_path, f"one of {', '.join(options)}" + (f" ({hint})" if hint else ""), v)
        return v

    # -- vectors

    def vector(
        self, v: object, key_path: str, n: int, what: str, kind: str = "any", unit: str = ""
    ) -> tuple[float, ...]:
        """A list of ``n`` finite numbers; a bad element is reported as ``key_path[i]``."""
        if not isinstance(v, (list, tuple)) or len(v) != n:
            self.fail(key_path, what, v)
        return tuple(self.number(x, _join(key_path, i), kind, unit) for i, x in enumerate(v))

    def direction(self, v: object, key_path: str, horizontal: bool = False) -> tuple[float, ...]:
        """A non-zero 3-vector, normalized to unit length (optionally with no z component)."""
        what = "a direction [x, y, z]" + (" in the table plane (z = 0)" if horizontal else "")
        d = np.array(self.vector(v, key_path, 3, what))
        if horizontal and d[2] != 0.0:
            self.fail(
                _join(key_path, 2),
                "z = 0: a slide is horizontal (use translate to move up or down)",
                v[2],
            )
        norm = float(np.linalg.norm(d))
        if norm < 1e-9:
            self.fail(key_path, f"{what}, not the zero vector", v)
        if abs(norm - 1.0) > 1e-9:
            logger.debug("%s: %s: direction of length %.6g normalized", self.file, key_path, norm)
        return tuple(float(x) for x in d / norm)

    def pose(self, node: object, key_path: str, xyz_required: bool = True) -> PoseSpec:
        """``{xyz: [x, y, z] (m), rpy_deg: [roll, pitch, yaw] (deg)}`` -> :class:`PoseSpec` (rad)."""
        node = self.mapping(node, key_path, ("xyz", "rpy_deg"), "a pose")
        if xyz_required:
            self.required(node, key_path, "xyz", "a position [x, y, z] (m)")
        xyz = node.get("xyz", (0.0, 0.0, 0.0))
        rpy = node.get("rpy_deg", (0.0, 0.0, 0.0))
        return PoseSpec(
            xyz=self.vector(xyz, _join(key_path, "xyz"), 3, "a position [x, y, z] (m)", unit="m"),
            rpy=tuple(
                math.radians(a)
                for a in self.vector(
                    rpy,
                    _join(key_path, "rpy_deg"),
                    3,
                    "angles [roll, pitch, yaw] (deg)",
                    unit="deg",
                )
            ),
        )


def _suggest(word: str, options: tuple[str, ...], cutoff: float = 0.6) -> str:
    """``did you mean 'x'?`` for the closest option(s) (difflib ratio), or ``""``."""
    scored = sorted(
        ((difflib.SequenceMatcher(None, word, o).ratio(), o) for o in options), reverse=True
    )
    best = [o for r, o in scored if r >= cutoff and r == scored[0][0]]
    if not best:
        return ""
    return "did you mean " + " or ".join(f"'{o}'" for o in sorted(best)) + "?"


def _parses_as_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _read_yaml(path: Path, error: type[PlanError] | type[RobotFileError], what: str) -> dict:
    """Read a YAML file that must hold a mapping; duplicate keys are an error."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(path, "", f"an existing {what}") from None
    except IsADirectoryError:
        raise error(path, "", f"a {what}, not a folder") from None
    except (OSError, UnicodeDecodeError) as e:
        raise error(path, "", f"a readable UTF-8 {what} ({type(e).__name__}: {e})") from None
    try:
        data = yaml.load(text, Loader=_StrictLoader)  # a yaml.SafeLoader: safe_load semantics
    except _DuplicateKey as e:
        raise error(path, "", f"each key once (duplicate key '{e.key}' on line {e.line})") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        raise error(path, "", f"valid YAML ({where}{problem})") from None
    if data is None:
        raise error(path, "", f"a {what} with a mapping of keys (the file is empty)")
    if not isinstance(data, dict):
        raise error(path, "", f"a {what} with a mapping of keys at the top level", data)
    return data


class _DuplicateKey(Exception):
    def __init__(self, key: object, line: int):
        super().__init__(f"duplicate key {key!r} on line {line}")
        self.key = key
        self.line = line


class _StrictLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses duplicate keys (the last one would win silently)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                dup = key in seen
            except TypeError:  # unhashable key: SafeLoader reports it
                break
            if dup:
                raise _DuplicateKey(key, key_node.start_mark.line + 1)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


# ----------------------------------------------------------------------------- robot file

ROBOT_KEYS = (
    "name",
    "urdf",
    "srdf",
    "tcp_frame",
    "hand_frame",
    "arm_joints",
    "finger_joints",
    "limits",
    "q_home",
    "base",
    "gripper",
    "clearance_margin",
)
LIMIT_KEYS = ("q_min", "q_max", "v_max", "a_max", "j_max")
GRIPPER_KEYS = tuple(f.name for f in fields(GripperSpec))

#: Folder of the robot description files (``robots/<name>.yaml``), next to the package.
ROBOTS_DIR = Path(__file__).resolve().parents[1] / "robots"


def load_robot_spec(path: str | Path) -> RobotSpec:
    """Load and validate a robot description file (``robots/<name>.yaml``).

    Required keys: ``urdf``, ``srdf``, ``tcp_frame``, ``hand_frame``, ``arm_joints``,
    ``finger_joints``, ``limits`` (``q_min``, ``q_max`` in rad, ``v_max`` rad/s,
    ``a_max`` rad/s^2, ``j_max`` rad/s^3, one number per arm joint) and ``q_home``
    (rad, within the limits). Optional: ``name`` (default: the file stem), ``base``
    (``{xyz, rpy_deg}``, default the origin), ``gripper`` (fields of
    :class:`GripperSpec`, positive, in m / N; defaults as there) and
    ``clearance_margin`` (m, >= 0, default 0).

    Args:
        path: The robot YAML file.

    Returns:
        The robot description as plain numbers (angles in rad).

    Raises:
        RobotFileError: With the file, key path and what is expected.
    """
    path = Path(path)
    data = _read_yaml(path, RobotFileError, "robot file")
    c = _Checker(path, RobotFileError)
    c.mapping(data, "", ROBOT_KEYS, "a robot file")

    def names(key: str) -> tuple[str, ...]:
        v = c.required(data, "", key, "a list of joint names")
        if not isinstance(v, list) or not v:
            c.fail(key, "a non-empty list of joint names", v)
        for i, s in enumerate(v):
            c.text(s, _join(key, i), "a joint name")
        if len(set(v)) != len(v):
            c.fail(key, "distinct joint names", v)
        return tuple(v)

    def strings(key: str, what: str) -> str:
        return c.text(c.required(data, "", key, what), key, what)

    name = c.text(data.get("name", path.stem), "name", "a robot name")
    urdf = strings("urdf", "a URDF path relative to example-robot-data's share/ folder")
    srdf = strings("srdf", "an SRDF path relative to example-robot-data's share/ folder")
    tcp_frame = strings("tcp_frame", "a frame name")
    hand_frame = strings("hand_frame", "a frame name")
    arm = names("arm_joints")
    fingers = names("finger_joints")
    n = len(arm)
    lim = c.mapping(
        c.required(data, "", "limits", "the joint limits"), "limits", LIMIT_KEYS, "limits"
    )
    units = {
        "q_min": "rad",
        "q_max": "rad",
        "v_max": "rad/s",
        "a_max": "rad/s^2",
        "j_max": "rad/s^3",
    }
    vec = {}
    for key in LIMIT_KEYS:
        kp = _join("limits", key)
        what = f"a list of {n} numbers ({units[key]}), one per arm joint"
        kind = "any" if key.startswith("q_") else "positive"
        vec[key] = c.vector(c.required(lim, "limits", key, what), kp, n, what, kind, units[key])
    for i in range(n):
        if not vec["q_min"][i] < vec["q_max"][i]:
            c.fail(
                _join("limits.q_max", i),
                f"more than limits.q_min[{i}] = {vec['q_min'][i]}",
                vec["q_max"][i],
            )
    what = f"a list of {n} joint angles (rad) within the limits"
    q_home = c.vector(c.required(data, "", "q_home", what), "q_home", n, what, unit="rad")
    for i, q in enumerate(q_home):
        if not vec["q_min"][i] <= q <= vec["q_max"][i]:
            c.fail(_join("q_home", i), f"within [{vec['q_min'][i]}, {vec['q_max'][i]}] (rad)", q)
    base = c.pose(data.get("base"), "base", xyz_required=False)
    grip = c.mapping(data.get("gripper"), "gripper", GRIPPER_KEYS, "the gripper")
    gripper = GripperSpec(
        **{
            k: c.number(v, _join("gripper", k), "positive", "N" if k == "f_max" else "m")
            for k, v in grip.items()
        }
    )
    return RobotSpec(
        name=name,
        path=path.resolve(),
        urdf=urdf,
        srdf=srdf,
        tcp_frame=tcp_frame,
        hand_frame=hand_frame,
        arm_joints=arm,
        finger_joints=fingers,
        q_min=vec["q_min"],
        q_max=vec["q_max"],
        v_max=vec["v_max"],
        a_max=vec["a_max"],
        j_max=vec["j_max"],
        q_home=q_home,
        base=base,
        gripper=gripper,
        clearance_margin=c.number(data.get("clearance_margin", 0.0), "clearance_margin", "nonneg",
                                  "m"),
    )


def available_robots(robots_dir: Path | None = None) -> tuple[str, ...]:
    """Names of the robot description files (file stems, sorted).

    Args:
        robots_dir: Folder to list; default :data:`ROBOTS_DIR`.
    """
    return tuple(sorted(p.stem for p in (robots_dir or ROBOTS_DIR).glob("*.yaml")))


# ----------------------------------------------------------------------------- plan file

PLAN_KEYS = (
    "name",
    "robot",
    "robot_base",
    "object",
    "environment",
    "thresholds",
    "grid",
    "motions",
)
OBJECT_KEYS = ("shape", "size", "cloud", "scan", "mass", "pose",
               "depth_image", "camera_pose", "near", "crop", "voxel")
#: Keys of a shape-cloud object about the camera and the raw scene (DESIGN.md section 3).
SCENE_KEYS = ("depth_image", "camera_pose", "near", "crop", "voxel")
SCAN_KEYS = ("camera", "resolution", "noise", "seed")
DEPTH_IMAGE_KEYS = ("path", "fx", "fy", "cx", "cy", "depth_scale", "rgb")
MAX_VOXEL = 0.05  # m: a coarser voxel would erase the object
ENVIRONMENT_KEYS = ("table_height", "friction")
FRICTION_KEYS = ("gripper", "table")
THRESHOLD_KEYS = ("eta", "gamma")
CLOUD_EXTENSIONS = (".ply", ".pcd", ".xyz", ".npy")
#: Parameter keys of each motion kind: (required, optional).
MOTION_KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "pivot": (("edge",), ("angle_deg",)),
    "slide": (("direction", "distance"), ()),
    "pickup": (("height",), ()),
    "screw": (("axis", "point", "angle_deg"), ("pitch",)),
    "translate": (("direction", "distance"), ()),
    "pose": (("xyz",), ("rpy_deg",)),
}
DEFAULT_ROBOT = "panda"
DEFAULT_GRID = 0.01  # m
DEFAULT_PIVOT_ANGLE_DEG = 90.0
MAX_RESOLUTION = 4096  # pixels per image side of a synthetic scan


def load_plan(path: str | Path) -> Plan:
    """Load and validate a plan skeleton YAML file (DESIGN.md section 3).

    See :func:`parse_plan` for what is checked and the defaults.

    Args:
        path: The plan file.

    Returns:
        The validated plan (SI units, angles in rad, unit directions).

    Raises:
        PlanError: The file is missing, not valid YAML, not a mapping, or any value is
            bad; the message names the file, the key path and what is expected.
        RobotFileError: The plan's robot file is invalid.
    """
    path = Path(path)
    return parse_plan(_read_yaml(path, PlanError, "plan file"), path)


def parse_plan(data: dict, path: Path) -> Plan:
    """Validate the content of a plan file into a frozen :class:`Plan`.

    Checks every key (unknown keys are errors, with the closest valid key suggested),
    every type (a boolean is not a number), finiteness, signs and ranges. Keys ending in
    ``_deg`` are degrees and are converted to radians. Directions and axes must be
    non-zero; a non-unit one is normalized to unit length. A ``slide`` direction must
    be horizontal (z = 0).

    Defaults: ``name`` the file stem; ``robot`` ``panda``; ``robot_base`` the robot file's
    ``base``; ``environment.table_height`` None (the bottom of the object's box, resolved
    later); ``friction {gripper: 0.4, table: 0.3}``; ``thresholds {eta: 0.75, gamma: 0.25}``;
    ``grid`` 0.01 m; a pivot's ``angle_deg`` 90; a screw's ``pitch`` 0 (m/rad); a pose's
    ``rpy_deg`` [0, 0, 0]; ``scan`` ``resolution [160, 120]``, ``noise 0.001`` m, ``seed 0``.

    Geometry-dependent checks (the object too wide for the gripper, a motion into the
    table) are left to the later stages.

    Args:
        data: The YAML content (a mapping).
        path: The plan file: used in messages, for the default name and to resolve a
            relative ``object.cloud`` path.

    Returns:
        The validated plan.

    Raises:
        PlanError: On any bad value: ``file: key.path: expected (got value)``.
        RobotFileError: The plan's robot file is invalid.
    """
    path = Path(path)
    c = _Checker(path, PlanError)
    data = c.mapping(data, "", PLAN_KEYS, "a plan")

    name = c.text(data.get("name", path.stem), "name", "a plan name (text)")
    robot = _robot(c, data.get("robot", DEFAULT_ROBOT))
    robot_base = robot.base
    if "robot_base" in data:
        robot_base = c.pose(data["robot_base"], "robot_base", xyz_required=False)
    obj = _object(
        c, c.required(data, "", "object", "the object (shape, size or cloud, mass, pose)"),
        robot.gripper.max_opening,
    )
    env = _environment(c, data.get("environment"))
    th = c.mapping(data.get("thresholds"), "thresholds", THRESHOLD_KEYS, "the thresholds")
    d = Thresholds()
    thresholds = Thresholds(
        eta=c.number(th.get("eta", d.eta), "thresholds.eta", "unit"),
        gamma=c.number(th.get("gamma", d.gamma), "thresholds.gamma", "unit"),
    )
    grid = c.number(data.get("grid", DEFAULT_GRID), "grid", "positive", "m")
    motions = _motions(c, c.required(data, "", "motions", "a non-empty list of motions"))
    return Plan(
        name=name,
        path=path.resolve(),
        robot=robot,
        robot_base=robot_base,
        object=obj,
        environment=env,
        thresholds=thresholds,
        grid=grid,
        motions=motions,
    )


def _robot(c: _Checker, v: object) -> RobotSpec:
    names_ = available_robots()
    what = f"a robot name, one of {', '.join(names_) or '(none found)'} (robots/<name>.yaml)"
    if not isinstance(v, str) or not v or Path(v).name != v or v.startswith("."):
        c.fail("robot", what, v)
    f = ROBOTS_DIR / f"{v}.yaml"
    if not f.is_file():
        hint = _suggest(v, names_, cutoff=0.5)
        c.fail("robot", what + (f"; {hint}" if hint else ""), v)
    return load_robot_spec(f)


def _object(c: _Checker, node: object, gripper_opening: float | None = None) -> ObjectSpec:
    kp = "object"
    node = c.mapping(node, kp, OBJECT_KEYS, "the object")
    shape = c.choice(
        c.required(node, kp, "shape", f"one of {', '.join(SHAPES)}"), "object.shape", SHAPES
    )
    mass = c.number(
        c.required(node, kp, "mass", "a positive number (kg)"), "object.mass", "positive", "kg"
    )
    if shape == "cloud":
        for key, why in (
            ("size", "the size comes from the cloud's bounding box"),
            ("scan", "scan synthesizes a cloud of a box or cylinder"),
            ("pose", "the pose comes from the cloud's bounding box"),
        ):
            if key in node:
                c.fail(_join(kp, key), f"no '{key}' for shape cloud ({why})")
        return _cloud_object(c, node, mass, gripper_opening)
    for key in ("cloud", *SCENE_KEYS):
        if key in node:
            c.fail(_join(kp, key), f"no '{key}' for shape {shape} (only for shape cloud)")
    if shape == "box":
        what = "box extents [x, y, z] (m), all positive"
        size = c.vector(c.required(node, kp, "size", what), "object.size", 3, what, "positive", "m")
    else:
        what = "[radius, height] (m), both positive"
        size = c.vector(c.required(node, kp, "size", what), "object.size", 2, what, "positive", "m")
    pose = c.pose(
        c.required(node, kp, "pose", "the initial pose {xyz: [..], rpy_deg: [..]}"), "object.pose"
    )
    scan = _scan(c, node["scan"]) if "scan" in node else None
    return ObjectSpec(shape=shape, mass=mass, size=size, scan=scan, pose=pose)


def _cloud_object(c: _Checker, node: dict, mass: float, gripper_opening) -> ObjectSpec:
    """A shape-cloud object: a cloud file or a depth image, and the raw-scene keys."""
    if "cloud" in node and "depth_image" in node:
        c.fail("object.depth_image", "either cloud or depth_image, not both (one source of points)")
    depth = cloud = None
    if "depth_image" in node:
        depth = _depth_image(c, node["depth_image"])
        if node.get("camera_pose") is None:
            c.fail("object.camera_pose", "required key missing with depth_image: the camera in "
                   "the robot base frame {xyz: [..], rpy_deg: [..]} (a depth image is in the "
                   "camera frame)")
    else:
        cloud = _cloud_file(c, node)
    camera_pose = near = crop = voxel = None
    if "camera_pose" in node:
        camera_pose = c.pose(node["camera_pose"], "object.camera_pose")
    if "near" in node:
        what = "a point [x, y, z] (m, robot base frame) near the object"
        near = c.vector(node["near"], "object.near", 3, what, unit="m")
    if "crop" in node:
        crop = _crop(c, node["crop"])
    if "voxel" in node:
        voxel = c.number(node["voxel"], "object.voxel", "nonneg", "m; 0: no downsampling")
        if voxel > MAX_VOXEL:
            c.fail("object.voxel", f"a voxel size in [0, {MAX_VOXEL}] m (0: no downsampling)",
                   node["voxel"])
    return ObjectSpec(shape="cloud", mass=mass, cloud=cloud, depth_image=depth,
                      camera_pose=camera_pose, near=near, crop=crop, voxel=voxel,
                      gripper_opening=gripper_opening)


def _crop(c: _Checker, node: object) -> CropSpec:
    kp = "object.crop"
    node = c.mapping(node, kp, ("min", "max"), "the crop box (robot base frame)")
    what = "a corner [x, y, z] (m) of the crop box (robot base frame)"
    lo = c.vector(c.required(node, kp, "min", what), f"{kp}.min", 3, what, unit="m")
    hi = c.vector(c.required(node, kp, "max", what), f"{kp}.max", 3, what, unit="m")
    for i in range(3):
        if not hi[i] > lo[i]:
            c.fail(f"{kp}.max[{i}]", f"greater than object.crop.min[{i}] = {lo[i]:g}", hi[i])
    return CropSpec(min=lo, max=hi)


def _cloud_file(c: _Checker, node: dict) -> Path:
    what = (f"a cloud file ({', '.join(CLOUD_EXTENSIONS)}), path relative to the plan file "
            "(or a depth_image)")
    return _existing_file(c, c.required(node, "object", "cloud", what), "object.cloud", what,
                          CLOUD_EXTENSIONS, "cloud file")


def _existing_file(c: _Checker, v: object, key_path: str, what: str, suffixes,
                   kind: str = "file") -> Path:
    """An existing file with one of ``suffixes``; a relative path is relative to the plan."""
    rel = c.text(v, key_path, what)
    f = Path(rel).expanduser()
    if f.suffix.lower() not in suffixes:
        c.fail(key_path, f"a {kind} with extension one of {', '.join(suffixes)}", rel)
    if not f.is_absolute():
        f = c.file.resolve().parent / f
    f = f.resolve()
    if not f.is_file():
        c.fail(key_path, f"an existing {kind} (looked for {f})", rel)
    return f


def _depth_image(c: _Checker, node: object) -> DepthImageSpec:
    kp = "object.depth_image"
    node = c.mapping(node, kp, DEPTH_IMAGE_KEYS, "the depth image and its intrinsics")
    what = "a 16-bit PNG depth image, path relative to the plan file"
    path = _existing_file(c, c.required(node, kp, "path", what), f"{kp}.path", what, (".png",),
                          "PNG image")
    vals = {}
    for key, kind, what in (("fx", "positive", "focal length"), ("fy", "positive", "focal length"),
                            ("cx", "any", "principal point"), ("cy", "any", "principal point")):
        vals[key] = c.number(c.required(node, kp, key, f"the {what} {key} (pixels)"),
                             f"{kp}.{key}", kind, "pixels")
    scale = c.number(node.get("depth_scale", 1000.0), f"{kp}.depth_scale", "positive",
                     "raw depth units per metre, e.g. 1000 for millimetres")
    rgb = None
    if node.get("rgb") is not None:
        what = "an 8-bit RGB PNG of the depth image's size, path relative to the plan file"
        rgb = _existing_file(c, node["rgb"], f"{kp}.rgb", what, (".png",), "PNG image")
    return DepthImageSpec(path=path, depth_scale=scale, rgb=rgb, **vals)


def _scan(c: _Checker, node: object) -> ScanSpec:
    kp = "object.scan"
    node = c.mapping(node, kp, SCAN_KEYS, "the synthetic scan")
    d = ScanSpec(camera=(0.0, 0.0, 0.0))
    what = "the camera position [x, y, z] (m) in the robot base frame"
    camera = c.vector(c.required(node, kp, "camera", what), _join(kp, "camera"), 3, what, unit="m")
    res = node.get("resolution", list(d.resolution))
    what = f"two positive integers [width, height] (pixels, at most {MAX_RESOLUTION})"
    if not isinstance(res, (list, tuple)) or len(res) != 2:
        c.fail(_join(kp, "resolution"), what, res)
    resolution = tuple(
        c.integer(r, _join(_join(kp, "resolution"), i), 1, MAX_RESOLUTION, what)
        for i, r in enumerate(res)
    )
    noise = c.number(node.get("noise", d.noise), _join(kp, "noise"), "nonneg", "m")
    seed = c.integer(
        node.get("seed", d.seed), _join(kp, "seed"), 0, 2**32 - 1, "a non-negative integer"
    )
    return ScanSpec(camera=camera, resolution=resolution, noise=noise, seed=seed)


def _environment(c: _Checker, node: object) -> Environment:
    kp = "environment"
    node = c.mapping(node, kp, ENVIRONMENT_KEYS, "the environment")
    table_height = None
    if node.get("table_height") is not None:
        table_height = c.number(node["table_height"], _join(kp, "table_height"), "any", "m")
    fr = c.mapping(
        node.get("friction"), _join(kp, "friction"), FRICTION_KEYS, "the friction coefficients"
    )
    d = Friction()
    friction = Friction(
        gripper=c.number(fr.get("gripper", d.gripper), "environment.friction.gripper", "positive"),
        table=c.number(fr.get("table", d.table), "environment.friction.table", "nonneg"),
    )
    return Environment(table_height=table_height, friction=friction)


def _motions(c: _Checker, node: object) -> tuple[Motion, ...]:
    what = "a non-empty list of motions, e.g. [{pivot: {edge: +x}}, {pickup: {height: 0.1}}]"
    if not isinstance(node, list) or not node:
        c.fail("motions", what, node)
    return tuple(_motion(c, entry, f"motions[{i}]") for i, entry in enumerate(node))


def _motion(c: _Checker, entry: object, kp: str) -> Motion:
    what = f"a one-key mapping {{kind: {{parameters}}}} with kind one of {', '.join(MOTION_KINDS)}"
    if not isinstance(entry, dict) or len(entry) != 1:
        if isinstance(entry, str) and entry in MOTION_KINDS:
            what += f" (write '{entry}: {{...}}')"
        c.fail(kp, what, entry)
    (kind,) = entry
    if not isinstance(kind, str) or kind not in MOTION_KINDS:
        hint = _suggest(str(kind), MOTION_KINDS)
        hint = f"; {hint}" if hint else ""
        where = _join(kp, kind) if isinstance(kind, str) else kp
        c.fail(where, f"unknown motion kind: one of {', '.join(MOTION_KINDS)}{hint}")
    required, optional = MOTION_KEYS[kind]
    mkp = _join(kp, kind)
    p = c.mapping(entry[kind], mkp, required + optional, f"the {kind} parameters")
    for key in required:
        c.required(p, mkp, key, _MOTION_WHAT[key])
    at = functools.partial(_join, mkp)
    if kind == "pivot":
        edge = _edge(c, p["edge"], at("edge"))
        angle_deg = c.number(
            p.get("angle_deg", DEFAULT_PIVOT_ANGLE_DEG), at("angle_deg"), unit="deg"
        )
        if not 0.0 < angle_deg <= 90.0:
            c.fail(
                at("angle_deg"),
                "an angle in (0, 90] (deg): the top tips toward the named edge (name the "
                "opposite edge to tip the other way) and past 90 the box would turn into the table",
                angle_deg,
            )
        return Motion(kind, mkp, edge=edge, angle=math.radians(angle_deg))
    if kind in ("slide", "translate"):
        return Motion(
            kind,
            mkp,
            direction=c.direction(p["direction"], at("direction"), horizontal=kind == "slide"),
            distance=c.number(p["distance"], at("distance"), "positive", "m"),
        )
    if kind == "pickup":
        return Motion(kind, mkp, height=c.number(p["height"], at("height"), "positive", "m"))
    if kind == "screw":
        angle_deg = c.number(p["angle_deg"], at("angle_deg"), "any", "deg")
        if angle_deg == 0.0 or abs(angle_deg) > 360.0:
            c.fail(
                at("angle_deg"),
                "a non-zero angle within [-360, 360] (deg); use translate for a pure translation",
                angle_deg,
            )
        return Motion(
            kind,
            mkp,
            axis=c.direction(p["axis"], at("axis")),
            point=c.vector(p["point"], at("point"), 3, _MOTION_WHAT["point"], unit="m"),
            pitch=c.number(p.get("pitch", 0.0), at("pitch"), "any", "m/rad"),
            angle=math.radians(angle_deg),
        )
    return Motion(kind, mkp, pose=c.pose(p, mkp))  # pose


def _edge(c: _Checker, v: object, key_path: str) -> str:
    """A pivot edge name (no closest-name guess: ``+z`` is not "nearly" ``+x``)."""
    if isinstance(v, str) and v in EDGES:
        return v
    note = _EDGE_NOTE
    if isinstance(v, str) and v.lower() in ("x", "y"):
        note = f"a sign is needed: did you mean '+{v.lower()}' or '-{v.lower()}'?"
    c.fail(key_path, f"one of {', '.join(EDGES)} ({note})", v)


_EDGE_NOTE = "the horizontal world direction toward which the box tips"

_MOTION_WHAT = {
    "edge": f"the pivot edge, one of {', '.join(EDGES)}",
    "direction": "a direction [x, y, z]",
    "distance": "a positive distance (m)",
    "height": "a positive lift height (m)",
    "axis": "the screw axis direction [x, y, z]",
    "point": "a point [x, y, z] (m) on the screw axis",
    "angle_deg": "the rotation angle (deg)",
    "xyz": "the position [x, y, z] (m)",
}
