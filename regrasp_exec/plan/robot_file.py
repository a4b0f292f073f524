"""A robot description file (``robots/<name>.yaml``) -> :class:`~.plan_types.RobotSpec`.

Plain numbers only (joint names, limits, the home configuration, the gripper): the
Pinocchio model itself is built later by :mod:`regrasp_exec.kinematics.robots`.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

from ..exceptions import RobotFileError
from .plan_types import GripperSpec, RobotLinks, RobotSpec
from .yaml_input import Checker, join_key, read_yaml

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
    "links",
    "files",
)
LINK_KEYS = ("base", "shoulder", "held", "fingers", "flange")
#: Where a robot file's ``urdf`` and ``srdf`` (and the meshes they name) are found.
FILES = ("example-robot-data", "robot-file")
LIMIT_KEYS = ("q_min", "q_max", "v_max", "a_max", "j_max")
GRIPPER_KEYS = tuple(f.name for f in fields(GripperSpec))

#: Folder of the robot description files (``robots/<name>.yaml``), next to the package.
ROBOTS_DIR = Path(__file__).resolve().parents[2] / "robots"


def load_robot_spec(path: str | Path) -> RobotSpec:
    """Load and validate a robot description file (``robots/<name>.yaml``).

    Required keys: ``urdf``, ``srdf``, ``tcp_frame``, ``hand_frame``, ``arm_joints``,
    ``finger_joints``, ``links`` (``base``, ``shoulder``, ``flange``: link names;
    ``held``: link names; ``fingers``: the two finger links), ``limits`` (``q_min``, ``q_max`` in rad, ``v_max`` rad/s,
    ``a_max`` rad/s^2, ``j_max`` rad/s^3, one number per arm joint) and ``q_home``
    (rad, within the limits). Optional: ``name`` (default: the file stem), ``base``
    (``{xyz, rpy_deg}``, default the origin), ``gripper`` (fields of
    :class:`GripperSpec`, positive, in m / N; defaults as there) and
    ``clearance_margin`` (m, >= 0, default 0) and ``files``: ``example-robot-data``
    (default: ``urdf`` and ``srdf`` are relative to its ``share`` folder) or
    ``robot-file`` (relative to the robot file's folder, where its meshes are too).

    Args:
        path: The robot YAML file.

    Returns:
        The robot description as plain numbers (angles in rad).

    Raises:
        RobotFileError: With the file, key path and what is expected.
    """
    path = Path(path)
    data = read_yaml(path, RobotFileError, "robot file")
    c = Checker(path, RobotFileError)
    c.mapping(data, "", ROBOT_KEYS, "a robot file")

    def names(key: str) -> tuple[str, ...]:
        v = c.required(data, "", key, "a list of joint names")
        if not isinstance(v, list) or not v:
            c.fail(key, "a non-empty list of joint names", v)
        for i, s in enumerate(v):
            c.text(s, join_key(key, i), "a joint name")
        if len(set(v)) != len(v):
            c.fail(key, "distinct joint names", v)
        return tuple(v)

    def strings(key: str, what: str) -> str:
        return c.text(c.required(data, "", key, what), key, what)

    name = c.text(data.get("name", path.stem), "name", "a robot name")
    files = data.get("files", FILES[0])
    if files not in FILES:
        c.fail("files", f"one of {', '.join(FILES)}", files)
    rel = "example-robot-data's share/ folder" if files == FILES[0] else "the robot file's folder"
    urdf = strings("urdf", f"a URDF path relative to {rel}")
    srdf = strings("srdf", f"an SRDF path relative to {rel}")
    tcp_frame = strings("tcp_frame", "a frame name")
    hand_frame = strings("hand_frame", "a frame name")
    arm = names("arm_joints")
    fingers = names("finger_joints")
    lk = c.mapping(c.required(data, "", "links", "the special links"), "links", LINK_KEYS,
                   "links")
    link = {}
    for key in LINK_KEYS:
        kp = join_key("links", key)
        if key in ("held", "fingers"):
            what = "two link names (left, right)" if key == "fingers" else "a list of link names"
            v = c.required(lk, "links", key, what)
            if not isinstance(v, list) or not v or (key == "fingers" and len(v) != 2):
                c.fail(kp, what, v)
            link[key] = tuple(c.text(x, join_key(kp, i), "a link name") for i, x in enumerate(v))
        else:
            link[key] = c.text(c.required(lk, "links", key, "a link name"), kp, "a link name")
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
        kp = join_key("limits", key)
        what = f"a list of {n} numbers ({units[key]}), one per arm joint"
        kind = "any" if key.startswith("q_") else "positive"
        vec[key] = c.vector(c.required(lim, "limits", key, what), kp, n, what, kind, units[key])
    for i in range(n):
        if not vec["q_min"][i] < vec["q_max"][i]:
            c.fail(
                join_key("limits.q_max", i),
                f"more than limits.q_min[{i}] = {vec['q_min'][i]}",
                vec["q_max"][i],
            )
    what = f"a list of {n} joint angles (rad) within the limits"
    q_home = c.vector(c.required(data, "", "q_home", what), "q_home", n, what, unit="rad")
    for i, q in enumerate(q_home):
        if not vec["q_min"][i] <= q <= vec["q_max"][i]:
            c.fail(join_key("q_home", i), f"within [{vec['q_min'][i]}, {vec['q_max'][i]}] (rad)", q)
    base = c.pose(data.get("base"), "base", xyz_required=False)
    grip = c.mapping(data.get("gripper"), "gripper", GRIPPER_KEYS, "the gripper")
    gripper = GripperSpec(
        **{
            k: c.number(v, join_key("gripper", k), "positive", "N" if k in ("f_max", "grasp_force") else "m")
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
        links=RobotLinks(**link),
        files_root=None if files == FILES[0] else path.resolve().parent,
    )


def available_robots(robots_dir: Path | None = None) -> tuple[str, ...]:
    """Names of the robot description files (file stems, sorted).

    Args:
        robots_dir: Folder to list; default :data:`ROBOTS_DIR`.
    """
    return tuple(sorted(p.stem for p in (robots_dir or ROBOTS_DIR).glob("*.yaml")))
