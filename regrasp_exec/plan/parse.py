"""Plan skeleton YAML -> validated, frozen :class:`Plan` (DESIGN.md section 3).

Stage 1 of the pipeline. The plan's types are in :mod:`.plan_types`, the YAML reading
and the value checks in :mod:`.yaml_input`, the robot description file
(``robots/<name>.yaml`` -> :class:`RobotSpec`) in :mod:`.robot_file`; they are
re-exported here, so ``from regrasp_exec.plan.parse import Motion`` keeps working.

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

import functools
import math
from pathlib import Path

from ..exceptions import PlanError
from .plan_types import (
    EDGES,
    MOTION_KINDS,
    SHAPES,
    CropSpec,
    DepthImageSpec,
    Environment,
    Friction,
    GripperSpec,
    Motion,
    ObjectSpec,
    ObstacleSpec,
    Plan,
    PoseSpec,
    RobotSpec,
    ScanSpec,
    Thresholds,
    matrix_to_rpy,
    rpy_to_matrix,
)
from .robot_file import ROBOTS_DIR, available_robots, load_robot_spec
from .yaml_input import Checker as _Checker
from .yaml_input import join_key as _join
from .yaml_input import read_yaml as _read_yaml
from .yaml_input import suggest as _suggest

__all__ = [
    "CLOUD_EXTENSIONS",
    "MESH_EXTENSIONS",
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
    "ObstacleSpec",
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
               "depth_image", "camera_pose", "near", "crop", "voxel", "clutter")
#: Keys of a shape-cloud object about the camera and the raw scene (DESIGN.md section 3).
SCENE_KEYS = ("depth_image", "camera_pose", "near", "crop", "voxel", "clutter")
#: What a raw scene's clusters other than the object are (``object.clutter``).
CLUTTER = ("obstacles", "ignore")
SCAN_KEYS = ("camera", "resolution", "noise", "seed")
DEPTH_IMAGE_KEYS = ("path", "fx", "fy", "cx", "cy", "depth_scale", "rgb")
MAX_VOXEL = 0.05  # m: a coarser voxel would erase the object
ENVIRONMENT_KEYS = ("table_height", "friction", "obstacles")
#: Obstacle kinds of ``environment.obstacles`` and their keys: (required, optional).
OBSTACLE_KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "box": (("size", "pose"), ()),
    "cylinder": (("radius", "height", "pose"), ()),
    "mesh": (("path", "pose"), ("scale",)),
}
MESH_EXTENSIONS = (".stl", ".obj", ".ply")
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
    names_ = available_robots(ROBOTS_DIR)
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
    clutter = c.choice(node.get("clutter", CLUTTER[0]), "object.clutter", CLUTTER,
                       "what the raw scene's other clusters are")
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
                      gripper_opening=gripper_opening, clutter=clutter)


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
    obstacles = _obstacles(c, node.get("obstacles"))
    return Environment(table_height=table_height, friction=friction, obstacles=obstacles)


def _obstacles(c: _Checker, node: object) -> tuple[ObstacleSpec, ...]:
    """``environment.obstacles``: a list of one-key mappings ``{box|cylinder|mesh: {...}}``."""
    kp = "environment.obstacles"
    if node is None:
        return ()
    kinds = tuple(OBSTACLE_KEYS)
    what = (f"a list of obstacles, each a one-key mapping {{kind: {{parameters}}}} with kind "
            f"one of {', '.join(kinds)}, e.g. [{{box: {{size: [0.1, 0.1, 0.2], pose: "
            f"{{xyz: [0.6, 0.2, 0.1]}}}}}}]")
    if not isinstance(node, list):
        c.fail(kp, what, node)
    out = []
    for i, entry in enumerate(node):
        ekp = f"{kp}[{i}]"
        if not isinstance(entry, dict) or len(entry) != 1:
            c.fail(ekp, what.replace("a list of obstacles, each ", ""), entry)
        (kind,) = entry
        if not isinstance(kind, str) or kind not in OBSTACLE_KEYS:
            hint = _suggest(str(kind), kinds)
            c.fail(_join(ekp, str(kind)), f"unknown obstacle kind: one of {', '.join(kinds)}"
                   + (f"; {hint}" if hint else ""))
        okp = _join(ekp, kind)
        required, optional = OBSTACLE_KEYS[kind]
        p = c.mapping(entry[kind], okp, required + optional, f"the {kind}'s parameters")
        pose = c.pose(c.required(p, okp, "pose", "its pose {xyz: [..], rpy_deg: [..]} in the "
                                 "robot base frame (a box's or cylinder's centre, a mesh's "
                                 "origin)"), _join(okp, "pose"))
        size = mesh = None
        scale = 1.0
        if kind == "box":
            w = "box extents [x, y, z] (m), all positive"
            size = c.vector(c.required(p, okp, "size", w), _join(okp, "size"), 3, w,
                            "positive", "m")
        elif kind == "cylinder":
            size = tuple(c.number(c.required(p, okp, key, f"the cylinder's {key} (m)"),
                                  _join(okp, key), "positive", "m")
                         for key in ("radius", "height"))
        else:
            w = (f"a mesh file ({', '.join(MESH_EXTENSIONS)}), path relative to the plan "
                 "file")
            scale = c.number(p.get("scale", 1.0), _join(okp, "scale"), "positive",
                             "the mesh's units times scale are metres")
            mesh = _existing_file(c, c.required(p, okp, "path", w), _join(okp, "path"), w,
                                  MESH_EXTENSIONS, "mesh file")
        out.append(ObstacleSpec(kind, okp, pose, size, mesh, scale))
    return tuple(out)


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
