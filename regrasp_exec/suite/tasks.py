"""Random task suites: seeded plan skeletons on the shipped object kinds.

A task is a plan (the dict a plan YAML file holds) that a new user could have
written: one of the shipped objects (CheezIt, Domino and Ritz boxes, the
Pringles cylinder, the Spam can) with every extent scaled by its own factor in
[0.85, 1.15] (mass scaled with volume), as a full primitive or a synthetic
partial scan (about 1/3), or one of the real partial scans in
``plans/data/partial_point_cloud/`` when that folder exists (their pose is the
scan's). The object stands upright anywhere in the band in front of the robot
(x 0.35-0.70 m, |y| <= 0.30 m, any yaw). The skeleton is one of
:data:`SKELETONS` with random pivot edges, slide directions, angles (45-90 deg),
distances and lift heights (0.05-0.12 m); a pour is a rotation of 60-110 deg
about a horizontal axis through the top edge (rim) of the lifted object.

With ``clutter`` K > 0 (``regrasp sweep --random-tasks N --clutter K``), each task gets K
obstacles on the table (``environment.obstacles``, :func:`draw_clutter`): boxes and
cylinders of random sizes (sides 4-12 cm, radii 2-5 cm, heights 5-25 cm), each either
near the object's start (2-20 cm from its footprint, and clear of the object's whole
motion at 5 mm samples, :func:`collision.object_sweep.object_sweep_hit`: the arm has to mind
it) or, with
probability :data:`IN_THE_WAY`, by a later pose of the object (where it is likely in the
object's way: such a task is certified infeasible), never overlapping the object's start
footprint or each other, and at least :data:`BASE_CLEARANCE` from the robot's base axis. They are drawn from their own stream ``default_rng([s, i, 1])``
after the task itself, so the task is the same with any K (``--clutter 0`` is the suite
without obstacles).

Task ``i`` of seed ``s`` draws from ``np.random.default_rng([s, i])`` only, so a
suite is reproducible byte for byte and a task does not depend on how many
were asked for. A draw is rejected and redrawn from the same stream when it is
not a sensible task (:func:`rejection`): it fails
:func:`regrasp_exec.executive.check_plan` (a motion into the table, a pivot of an
object that is not resting on a face), an object centre leaves the robot's
reach (:data:`REACH_R`), or the object rests on the table with no grip-face
pair that the fingers can reach from the side (:data:`GRIP_MAX_VERTICAL`).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

logger = logging.getLogger(__name__)

__all__ = ["SKELETONS", "Task", "make_tasks", "random_tasks", "rejection", "save_tasks",
           "write_tasks"]


@dataclass(frozen=True)
class ObjectKind:
    """A shipped object: ``shape`` box (x, y, z extents) or cylinder (radius, height), kg."""

    shape: str
    size: tuple[float, ...]
    mass: float


#: The shipped objects (plans/*.yaml): size as shipped (m), mass (kg).
KINDS = {
    "cheezit": ObjectKind("box", (0.158, 0.06, 0.21), 0.411),
    "domino": ObjectKind("box", (0.089, 0.038, 0.175), 0.514),
    "ritz": ObjectKind("box", (0.19, 0.05, 0.14), 0.39),
    "pringles": ObjectKind("cylinder", (0.0375, 0.25), 0.205),
    "spam": ObjectKind("box", (0.097, 0.050, 0.082), 0.370),
}
#: Real partial scans (file in REAL_SCANS_DIR -> kind, mass in kg).
REAL_SCANS = {"cheezit_cracker_box.ply": ("cheezit", 0.411), "domino_sugar_box.ply": ("domino", 0.514)}
REAL_SCANS_DIR = Path(__file__).resolve().parents[2] / "plans" / "data" / "partial_point_cloud"

SKELETONS = ("pivot3", "slide-pivot-slide", "slide-pivot-pickup", "pickup-pour", "mix4", "mix5")
X_RANGE = (0.35, 0.70)  # m, initial object centre
Y_MAX = 0.30  # m
SIZE_SCALE = (0.85, 1.15)  # per extent
MAX_GRIP = 0.075  # m: at least one face pair (cylinder: the diameter) this thin
SCAN_FRACTION = 1.0 / 3.0
REAL_FRACTION = 0.1  # of the tasks, when the real scans are there
PIVOT_DEG = (45.0, 90.0)
DISTANCE = (0.05, 0.12)  # m, slides and lifts
POUR_DEG = (60.0, 110.0)
#: Horizontal distance of the object centre from the robot's base axis at every
#: segment start and end (m): closer, the arm folds onto itself; farther, it cannot reach.
REACH_R = (0.30, 0.80)
#: A grip axis whose world z component exceeds this (cos 25 deg) cannot be grasped while
#: the object rests on the table (one finger would go between the object and the table).
GRIP_MAX_VERTICAL = math.cos(math.radians(25.0))
MAX_ATTEMPTS = 200
#: Clutter (``--clutter K``): obstacle sizes (m), where they go, how far apart.
CLUTTER_BOX_SIDE = (0.04, 0.12)
CLUTTER_RADIUS = (0.02, 0.05)
CLUTTER_HEIGHT = (0.05, 0.25)
CLUTTER_NEAR = (0.02, 0.20)  # m from the object's start footprint
IN_THE_WAY = 0.1  # probability that an obstacle is put by a later object pose
CLUTTER_GAP = 0.01  # m between obstacles, and from the object's start footprint
BASE_CLEARANCE = 0.25  # m from the robot's base axis
CLUTTER_TRIES = 100
RESTING_TOL = 0.005  # m, as screws.RESTING_TOL: the object touches the table
EZ = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True, eq=False)
class Task:
    """One generated task.

    Attributes:
        index: Index in the suite.
        name: ``t0007-domino-box-slide-pivot-pickup`` (the plan's name).
        kind: Object kind and how it is known, e.g. ``domino box``, ``pringles cylinder scan``,
            ``cheezit real scan``.
        skeleton: One of :data:`SKELETONS`.
        motions: The motion kinds in order.
        plan: The plan dict (valid for :func:`regrasp_exec.plan.parse.parse_plan`).
        x, y, yaw_deg: Initial object centre (m) and yaw (deg), world.
        attempts: Draws until this one was accepted.
    """

    index: int
    name: str
    kind: str
    skeleton: str
    motions: tuple[str, ...]
    plan: dict = field(repr=False)
    x: float
    y: float
    yaw_deg: float
    attempts: int

    @property
    def file_name(self) -> str:
        """``t0007_domino_box_slide_pivot_pickup.yaml``."""
        return self.name.replace("-", "_") + ".yaml"


def _r(v, nd: int = 4):
    return [round(float(a), nd) for a in v] if np.ndim(v) else round(float(v), nd)


def _sequence(skeleton: str, rng: np.random.Generator) -> list[str]:
    """The motion kinds of a skeleton (mixes drawn: table motions, then maybe pickup [, pour])."""
    fixed = {"pivot3": ["pivot"] * 3, "slide-pivot-slide": ["slide", "pivot", "slide"],
             "slide-pivot-pickup": ["slide", "pivot", "pickup"], "pickup-pour": ["pickup", "pour"]}
    if skeleton in fixed:
        return fixed[skeleton]
    n = int(skeleton[3:])
    tail = [[], ["pickup"], ["pickup", "pour"]][int(rng.choice(3, p=[0.25, 0.35, 0.4]))]
    while True:
        body = [str(k) for k in rng.choice(["pivot", "slide"], n - len(tail))]
        if "pivot" in body and (len(body) < 3 or "slide" in body):
            return body + tail


def _draw_object(kind: str, real: str | None, scan: bool, rng: np.random.Generator) -> dict:
    if real is not None:
        return {"shape": "cloud", "cloud": str(REAL_SCANS_DIR / real), "mass": REAL_SCANS[real][1]}
    k = KINDS[kind]
    lo, hi = SIZE_SCALE
    if k.shape == "cylinder":
        s_r = rng.uniform(lo, min(hi, MAX_GRIP / (2 * k.size[0])))
        size = [k.size[0] * s_r, k.size[1] * rng.uniform(lo, hi)]
        volume = size[0] ** 2 * size[1] / (k.size[0] ** 2 * k.size[1])
        height = size[1]
    else:
        scale = rng.uniform(lo, hi, 3)
        thin = int(np.argmin(k.size))
        scale[thin] = min(scale[thin], MAX_GRIP / k.size[thin])
        size = [a * s for a, s in zip(k.size, scale)]
        volume = float(np.prod(scale))
        height = size[2]
    x, y = rng.uniform(*X_RANGE), rng.uniform(-Y_MAX, Y_MAX)
    yaw = rng.uniform(0.0, 360.0)
    obj = {"shape": k.shape, "size": _r(size, 4), "mass": round(k.mass * volume, 3),
           "pose": {"xyz": [_r(x, 3), _r(y, 3), _r(0.5 * round(height, 4), 5)],
                    "rpy_deg": [0, 0, _r(yaw, 1)]}}
    if scan:
        # A fixed-mount depth camera in front of and above the table, looking at the object.
        cam = [rng.uniform(0.10, 0.30), rng.uniform(-0.25, 0.25), rng.uniform(0.50, 0.70)]
        obj["scan"] = {"camera": _r(cam, 3), "resolution": [160, 120], "noise": 0.001,
                       "seed": int(rng.integers(0, 2**31))}
    return obj


def _draw_motion(kind: str, nxt: list[str], rng: np.random.Generator) -> dict:
    if kind == "pivot":
        # Below 90 deg the object is left on an edge: only a lift (and no pour) may follow.
        tilt_ok = not nxt or nxt == ["pickup"]
        angle = round(float(rng.uniform(*PIVOT_DEG)), 0) if tilt_ok else 90.0
        return {"pivot": {"edge": str(rng.choice(["+x", "-x", "+y", "-y"])), "angle_deg": angle}}
    if kind == "slide":
        a = rng.uniform(0.0, 2 * math.pi)
        return {"slide": {"direction": [_r(math.cos(a)), _r(math.sin(a)), 0.0],
                          "distance": _r(rng.uniform(*DISTANCE), 3)}}
    if kind == "pickup":
        return {"pickup": {"height": _r(rng.uniform(*DISTANCE), 3)}}
    raise ValueError(kind)


def _pour(oMc: np.ndarray, extents: np.ndarray, cylinder: bool, rng: np.random.Generator) -> dict | None:
    """A pour: a rotation about the horizontal line through a top edge (rim point) of the
    object at ``oMc``, tipping the top away from the centre. None when no face is up."""
    R, c = oMc[:3, :3], oMc[:3, 3]
    k = int(np.argmax(np.abs(R[2])))
    if abs(R[2, k]) < 0.99 or (cylinder and k != 2):
        return None
    if cylinder:
        a = rng.uniform(0.0, 2 * math.pi)
        n = np.array([math.cos(a), math.sin(a), 0.0])
        reach = 0.25 * (extents[0] + extents[1])
    else:
        j = int(rng.choice([i for i in range(3) if i != k]))
        n = R[:, j] * float(rng.choice([-1.0, 1.0]))
        n[2] = 0.0
        n /= np.linalg.norm(n)
        reach = 0.5 * extents[j]
    point = c + 0.5 * extents[k] * EZ + reach * n
    return {"screw": {"axis": _r(np.cross(EZ, n)), "point": _r(point), "pitch": 0.0,
                      "angle_deg": round(float(rng.uniform(*POUR_DEG)), 0)}}


def _geometry(plan_dict: dict, template=None, models: dict | None = None):
    """(plan, object model, segments) of a plan dict; raises InputError when invalid.

    With a ``template`` (a parsed plan of the same suite) the plan is built from the dict
    directly, without parse_plan's reading of the robot file: for the draws that may be
    rejected. An accepted draw is checked again through parse_plan (:func:`_check`).
    ``models`` caches the object models by object spec (a real scan is the same every draw)."""
    from ..perception.point_cloud import build_object
    from ..plan.parse import parse_plan
    from ..plan.screws import plan_segments

    path = Path(f"{plan_dict['name']}.yaml")
    plan = parse_plan(plan_dict, path) if template is None else _quick_plan(plan_dict, template)
    key = (plan.object, plan.environment.table_height)
    obj = None if models is None else models.get(key)
    if obj is None:
        obj = build_object(plan.object, plan.environment.table_height)
        if models is not None:
            models[key] = obj
    segments = plan_segments(plan.motions, obj.box.oMb, obj.box.extents, obj.table_height,
                             file=str(plan.path))
    return plan, obj, segments


def _quick_plan(d: dict, template):
    """The plan of a generated dict (only the keys this module writes), robot from ``template``."""
    import dataclasses

    from ..plan.parse import Motion, ObjectSpec, PoseSpec, ScanSpec

    o = d["object"]
    if o["shape"] == "cloud":
        spec = ObjectSpec("cloud", o["mass"], cloud=Path(o["cloud"]))
    else:
        sc = o.get("scan")
        scan = None if sc is None else ScanSpec(tuple(sc["camera"]), tuple(sc["resolution"]),
                                                sc["noise"], sc["seed"])
        pose = PoseSpec(tuple(o["pose"]["xyz"]), tuple(math.radians(a) for a in o["pose"]["rpy_deg"]))
        spec = ObjectSpec(o["shape"], o["mass"], size=tuple(o["size"]), scan=scan, pose=pose)
    motions = []
    for i, entry in enumerate(d["motions"]):
        ((kind, p),) = entry.items()
        kp = f"motions[{i}].{kind}"
        if kind == "pivot":
            motions.append(Motion(kind, kp, edge=p["edge"], angle=math.radians(p["angle_deg"])))
        elif kind == "slide":
            u = np.asarray(p["direction"], float)
            motions.append(Motion(kind, kp, direction=tuple(u / np.linalg.norm(u)),
                                  distance=p["distance"]))
        elif kind == "pickup":
            motions.append(Motion(kind, kp, height=p["height"]))
        else:
            u = np.asarray(p["axis"], float)
            motions.append(Motion(kind, kp, axis=tuple(u / np.linalg.norm(u)),
                                  point=tuple(p["point"]), pitch=p["pitch"],
                                  angle=math.radians(p["angle_deg"])))
    env = dataclasses.replace(template.environment,
                              table_height=(d.get("environment") or {}).get("table_height"))
    return dataclasses.replace(template, name=d["name"], object=spec, environment=env,
                               motions=tuple(motions))


def rejection(plan_dict: dict) -> str | None:
    """Why a generated plan is not a sensible task (None: it is one). See the module docstring."""
    return _check(plan_dict)[0]


def _check(plan_dict: dict, template=None, models: dict | None = None):
    """(why or None, object model or None): the geometric rules, then check_plan.

    With a ``template``, a draw that passes the rules is parsed and checked again for real."""
    from ..exceptions import InputError
    from ..executive import check_plan

    try:
        plan, obj, segments = _geometry(plan_dict, template, models)
    except InputError as e:
        return f"check_plan: {e}", None
    grip = [a for a in range(3) if obj.box.extents[a] <= plan.robot.gripper.max_opening]
    if not grip:
        return "no face pair fits the gripper", None
    poses = [segments[0].start_pose] + [s.end_pose for s in segments]
    for i, M in enumerate(poses):
        r = float(np.hypot(M[0, 3], M[1, 3]))
        if not REACH_R[0] <= r <= REACH_R[1]:
            return f"out of reach: centre {r:.3f} m from the base axis after motion {i}", None
        low = float(np.min(_box_z(M, obj.box.extents)))
        on_table = low <= obj.table_height + RESTING_TOL
        if on_table and min(abs(M[2, a]) for a in grip) > GRIP_MAX_VERTICAL:
            return f"no grip faces reachable from the side on the table after motion {i}", None
    if template is not None:
        return _check(plan_dict, None, models)
    try:
        check_plan(plan)
    except InputError as e:
        return f"check_plan: {e}", None
    return None, obj


def _box_z(M: np.ndarray, extents) -> np.ndarray:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return (0.5 * signs * np.asarray(extents)) @ M[2, :3] + M[2, 3]


def _template():
    """A parsed plan whose robot, environment defaults and thresholds the draws share."""
    from ..plan.parse import parse_plan

    d = {"name": "template", "robot": "panda", "motions": [{"pickup": {"height": 0.1}}],
         "object": {"shape": "box", "size": [0.05] * 3, "mass": 0.1, "pose": {"xyz": [0.5, 0, 0]}}}
    return parse_plan(d, Path("template.yaml"))


def _draw_task(index: int, seed: int, reals: list[str], template, models: dict,
               clutter: int = 0) -> Task:
    rng = np.random.default_rng([seed, index])
    skeleton = str(rng.choice(SKELETONS))
    u_real = rng.random()
    real = str(rng.choice(reals)) if reals and u_real < REAL_FRACTION else None
    if real is not None:
        kind, label = REAL_SCANS[real][0], "real scan"
    else:
        kind = str(rng.choice(list(KINDS)))
        scan = bool(rng.random() < SCAN_FRACTION)
        label = KINDS[kind].shape + (" scan" if scan else "")
    for attempt in range(1, MAX_ATTEMPTS + 1):
        seq = _sequence(skeleton, rng)
        obj = _draw_object(kind, real, label.endswith(" scan") and real is None, rng)
        name = "-".join([f"t{index:04d}", kind, label.replace(" ", "-"), skeleton])
        if skeleton.startswith("mix"):
            name += "-" + "-".join(seq)
        plan = {"name": name, "robot": "panda", "object": obj}
        if real is None:
            plan["environment"] = {"table_height": 0.0}
        plan["motions"] = []
        for i, m in enumerate(seq):
            if m != "pour":
                plan["motions"].append(_draw_motion(m, seq[i + 1:], rng))
                continue
            _, model, segments = _geometry(plan, template, models)
            pour = _pour(segments[-1].end_pose, model.box.extents, obj["shape"] == "cylinder", rng)
            if pour is None:
                break
            plan["motions"].append(pour)
        if len(plan["motions"]) < len(seq):
            logger.debug("task %d attempt %d: no face up for the pour", index, attempt)
            continue
        why, model = _check(plan, template, models)
        if why is None:
            if clutter:
                _, _, segments = _geometry(plan, template, models)
                obstacles = draw_clutter(model, segments, clutter,
                                         np.random.default_rng([seed, index, 1]))
                plan.setdefault("environment", {})["obstacles"] = obstacles
            M = model.box.oMb
            return Task(index, name, f"{kind} {label}", skeleton, tuple(seq), plan,
                        _r(M[0, 3], 4), _r(M[1, 3], 4),
                        _r(math.degrees(math.atan2(M[1, 0], M[0, 0])) % 360.0, 1), attempt)
        logger.debug("task %d attempt %d rejected: %s", index, attempt, why)
    raise RuntimeError(f"task {index} of seed {seed}: no valid {kind} {label} {skeleton} task "
                       f"in {MAX_ATTEMPTS} draws")


def draw_clutter(model, segments, k: int, rng: np.random.Generator) -> list[dict]:
    """``k`` obstacles (``environment.obstacles`` entries) around the object (see the
    module docstring); fewer when no free place is found in :data:`CLUTTER_TRIES` draws."""
    table = float(model.table_height)
    ext = np.asarray(model.box.extents, dtype=float)

    def footprint(M):
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        xy = (0.5 * corners * ext) @ M[:3, :3].T[:, :2] + M[:2, 3]
        c = xy.mean(axis=0)
        return c, float(np.linalg.norm(xy - c, axis=1).max())

    c0, r0 = footprint(segments[0].start_pose)
    later = [footprint(s.end_pose) for s in segments]
    placed: list[tuple[np.ndarray, float]] = []
    out = []
    for _ in range(k):
        box = bool(rng.random() < 0.5)
        h = float(rng.uniform(*CLUTTER_HEIGHT))
        if box:
            sx, sy = rng.uniform(*CLUTTER_BOX_SIDE, 2)
            yaw = float(rng.uniform(0.0, 180.0))
            r = 0.5 * float(np.hypot(sx, sy))
        else:
            rad = float(rng.uniform(*CLUTTER_RADIUS))
            r = rad
        for _try in range(CLUTTER_TRIES):
            in_the_way = bool(rng.random() < IN_THE_WAY)
            if in_the_way:
                cp, rp = later[int(rng.integers(len(later)))]
                a, d = rng.uniform(0.0, 2 * math.pi), rng.uniform(0.0, rp + r)
            else:
                cp, rp = c0, r0
                a, d = rng.uniform(0.0, 2 * math.pi), r0 + r + rng.uniform(*CLUTTER_NEAR)
            c = cp + d * np.array([math.cos(a), math.sin(a)])
            if (np.linalg.norm(c - c0) < r0 + r + CLUTTER_GAP
                    or np.hypot(*c) < BASE_CLEARANCE + r
                    or any(np.linalg.norm(c - q) < r + rq + CLUTTER_GAP for q, rq in placed)):
                continue
            pose = {"xyz": _r([c[0], c[1], table + 0.5 * h], 4)}
            if box:
                entry = {"box": {"size": _r([sx, sy, h], 4),
                                 "pose": {**pose, "rpy_deg": [0, 0, _r(yaw, 1)]}}}
            else:
                entry = {"cylinder": {"radius": _r(rad, 4), "height": _r(h, 4), "pose": pose}}
            if not in_the_way and _in_the_way(entry, segments, ext):
                continue
            placed.append((c, r))
            out.append(entry)
            break
    return out


def _in_the_way(entry: dict, segments, extents) -> bool:
    """Whether the object's box, along the segments, runs into the obstacle ``entry``."""
    from ..collision.object_sweep import object_sweep_hit
    from ..perception.obstacles import plan_obstacles
    from ..plan.plan_types import ObstacleSpec, PoseSpec

    ((kind, p),) = entry.items()
    size = tuple(p["size"]) if kind == "box" else (p["radius"], p["height"])
    rpy = tuple(math.radians(a) for a in p["pose"].get("rpy_deg", (0, 0, 0)))
    spec = ObstacleSpec(kind, kind, PoseSpec(tuple(p["pose"]["xyz"]), rpy), size)
    return object_sweep_hit(segments, extents, plan_obstacles([spec], ""), box_object=True,
                            resolution=0.005) is not None


def _real_scans() -> list[str]:
    return [f for f in REAL_SCANS if (REAL_SCANS_DIR / f).is_file()]


def make_tasks(n: int, seed: int, clutter: int = 0) -> list[Task]:
    """The first ``n`` tasks of suite ``seed`` (deterministic; task i does not depend on n),
    each with ``clutter`` obstacles (:func:`draw_clutter`)."""
    if n < 0:
        raise ValueError(f"a non-negative number of tasks (got {n})")
    if clutter < 0:
        raise ValueError(f"a non-negative number of obstacles (got {clutter})")
    reals, template = _real_scans(), _template()
    models: dict = {}
    tasks = []
    for i in range(n):
        tasks.append(_draw_task(i, int(seed), reals, template, models, int(clutter)))
        models = {k: v for k, v in models.items() if k[0].shape == "cloud"}  # keep the real scans
    return tasks


def random_tasks(n: int, seed: int, clutter: int = 0) -> list[dict]:
    """The plan dicts of :func:`make_tasks` (each valid for :func:`regrasp_exec.plan.parse.parse_plan`)."""
    return [t.plan for t in make_tasks(n, seed, clutter)]


def task_yaml(task: Task, seed: int | None = None) -> str:
    """The plan file text of a task, with a comment saying what it is."""
    head = (f"# Random task {task.index}{'' if seed is None else f' of seed {seed}'} "
            f"(regrasp tasks): {task.kind}, {task.skeleton} ({', '.join(task.motions)}).\n"
            f"# Object centre ({task.x}, {task.y}) m, yaw {task.yaw_deg} deg"
            + (f", {len(task.plan['environment']['obstacles'])} obstacles"
               if (task.plan.get("environment") or {}).get("obstacles") else "")
            + ". Generated; regenerate rather than edit.\n")
    return head + yaml.safe_dump(task.plan, sort_keys=False, default_flow_style=None, width=100)


#: Where :func:`save_tasks` puts the real scans its tasks use, relative to the task files.
SCANS_SUBDIR = Path("data") / "partial_point_cloud"


def _portable(task: Task, out: Path) -> Task:
    """``task`` with a real scan's cloud copied to ``out/SCANS_SUBDIR`` (with the scans'
    licence and readme) and named relative to the task file, so the folder of task files
    runs wherever it is moved (the generator's scans are in the installed package)."""
    obj = task.plan.get("object") or {}
    src = Path(str(obj.get("cloud", "")))
    if obj.get("shape") != "cloud" or not src.is_absolute() or src.parent != REAL_SCANS_DIR:
        return task
    dst_dir = out / SCANS_SUBDIR
    dst_dir.mkdir(parents=True, exist_ok=True)
    for f in (src, *(REAL_SCANS_DIR / n for n in ("LICENSE", "README.md"))):
        dst = dst_dir / f.name
        if f.is_file() and (not dst.is_file() or dst.read_bytes() != f.read_bytes()):
            shutil.copyfile(f, dst)
    plan = {**task.plan, "object": {**obj, "cloud": (SCANS_SUBDIR / src.name).as_posix()}}
    return dataclasses.replace(task, plan=plan)


def save_tasks(tasks: list[Task], out_dir: str | Path, seed: int | None = None) -> list[Path]:
    """Write each task as ``out_dir/<task.file_name>`` (a real scan's cloud copied beside
    them, :func:`_portable`); returns the paths in task order."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for t in tasks:
        p = out / t.file_name
        text = task_yaml(_portable(t, out), seed)
        if not p.exists() or p.read_text() != text:
            p.write_text(text)
        paths.append(p)
    return paths


def write_tasks(n: int, seed: int, out_dir: str | Path, clutter: int = 0) -> list[Path]:
    """Generate ``n`` tasks of suite ``seed`` (``clutter`` obstacles each) and write them as
    plan files in ``out_dir``."""
    return save_tasks(make_tasks(n, seed, clutter), out_dir, seed)
