"""The run's scene in meshcat: table, clouds, grasping regions, grasp groups, grippers,
the camera, and the Panda and the object animated along the trajectory
(:func:`build_scene`); :func:`write_static_html` records it (:mod:`.recorder`) into one page.
"""

from __future__ import annotations

import logging
import math
import warnings
from pathlib import Path

import meshcat
import meshcat.geometry as mg
import numpy as np
from meshcat.animation import Animation

from ..report.write import GROUP_COLORS, REGION_COLOR, RunArtifacts
from .recorder import SceneRecorder

logger = logging.getLogger(__name__)

__all__ = ["build_scene", "camera_view", "write_static_html"]

#: Frames per second of the animation (sampled from the 1 kHz trajectory).
FPS = 25
CLOUD_GREY = 0xBFBFBF
OBJECT_COLOR = 0xD08C4A
OBSTACLE_COLOR = 0xB05A3C  # brick: what else stands on the table
TABLE_COLOR = 0xC9B38F
#: The object as simulated in MuJoCo (a wire box beside the planned one).
SIMULATED_COLOR = 0xD62728
CAMERA_FOV_DEG = 75.0  # meshcat's default perspective camera
VIEW_DIRECTION = (1.0, 0.45, 0.65)  # from the object/robot centre toward the camera (world)
OBJECT_BIAS = 0.3
FILL = 1.1
FINGER = (0.02, 0.012, 0.05)  # finger box x, y (thickness), z (length) in the TCP frame (m)


def _hex(color: str) -> int:
    return int(color.lstrip("#"), 16)


def _translation(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _transform_points(M: np.ndarray, P: np.ndarray) -> np.ndarray:
    return P @ M[:3, :3].T + M[:3, 3]


# -------------------------------------------------------------------- scene


def _face_quads(art: RunArtifacts, mask: np.ndarray, offset: float, shrink: float = 0.9):
    """Vertices (4K,3) and faces (2K,3) of small squares on the grip faces of the masked cells.

    Each candidate gets a square on both of its faces, ``offset`` (m) outside the
    box surface, ``shrink`` times the cell size, in the body frame.
    """
    verts, faces = [], []
    idx = np.flatnonzero(mask)
    for i in idx:
        a = int(art.axis[i])
        b, c = art.face_axes(a)
        db, dc = art.cell_size(a)
        hb, hc = 0.5 * shrink * db, 0.5 * shrink * dc
        for k in range(2):
            centre = np.array(art.contacts_body[i, k], dtype=float)
            sgn = 1.0 if centre[a] >= 0 else -1.0
            centre[a] = sgn * (0.5 * float(art.extents[a]) + offset)
            n0 = len(verts)
            for ub, uc in ((-hb, -hc), (hb, -hc), (hb, hc), (-hb, hc)):
                v = centre.copy()
                v[b] += ub
                v[c] += uc
                verts.append(v)
            faces.extend([[n0, n0 + 1, n0 + 2], [n0, n0 + 2, n0 + 3]])
    return np.array(verts, dtype=float).reshape(-1, 3), np.array(faces, dtype=np.uint32).reshape(-1, 3)


def _set_patches(node, art: RunArtifacts, mask: np.ndarray, oMobj: np.ndarray, color: int,
                 offset: float, shrink: float = 0.9) -> int:
    verts, faces = _face_quads(art, mask, offset, shrink)
    if len(faces) == 0:
        return 0
    node.set_object(mg.TriangularMeshGeometry(_transform_points(oMobj, verts), faces),
                    mg.MeshLambertMaterial(color=color))
    return int(np.count_nonzero(mask))


def _cloud(points: np.ndarray, grey: float, size: float) -> mg.Points:
    P = np.asarray(points, dtype=np.float32).T
    C = np.full_like(P, grey)
    return mg.PointCloud(P, C, size=size)


def _gripper(node, width: float, color: int) -> None:
    """Two finger boxes and a palm in the TCP frame (y closing, z approach)."""
    fx, fy, fz = FINGER
    mat = mg.MeshLambertMaterial(color=color, opacity=0.6)
    for name, sgn in (("finger_left", 1.0), ("finger_right", -1.0)):
        node[name].set_object(mg.Box([fx, fy, fz]), mat)
        node[name].set_transform(_translation([0.0, sgn * (0.5 * width + 0.5 * fy), -0.5 * fz + 0.01]))
    span = width + 2 * fy
    node["palm"].set_object(mg.Box([fx, span + 0.01, 0.015]), mat)
    node["palm"].set_transform(_translation([0.0, 0.0, -fz + 0.01 - 0.0075]))


def camera_view(art: RunArtifacts, extra_points: np.ndarray | None = None,
                direction=None, fov_deg: float | None = None, object_bias: float | None = None,
                fill: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Orbit centre and camera position (world, m) framing the object, grasps and robot.

    The centre is the middle of everything to show (object poses, grasps, robot
    base and top, ``extra_points``), pulled by ``object_bias`` toward the object;
    the distance makes that bounding sphere fill about ``fill`` of the view height.

    Args:
        art: The run.
        extra_points: (K,3) more points to keep in view (e.g. the hand along the trajectory).
        direction: World direction from the centre toward the camera (default
            :data:`VIEW_DIRECTION`).
        fov_deg: Vertical field of view of the camera (default meshcat's, 75 deg).
        object_bias: 0: centre of everything, 1: centre of the object's poses
            (default :data:`OBJECT_BIAS`).
        fill: Bounding-sphere diameter over the view height (default :data:`FILL`).

    Returns:
        (target (3,), camera position (3,)).
    """
    direction = VIEW_DIRECTION if direction is None else direction
    fov_deg = CAMERA_FOV_DEG if fov_deg is None else fov_deg
    object_bias = OBJECT_BIAS if object_bias is None else object_bias
    fill = FILL if fill is None else fill
    pts = [np.asarray(art.object_poses)[:, :3, 3]]
    h = 0.5 * float(np.linalg.norm(art.extents))
    pts.append(pts[0] + h)
    pts.append(pts[0] - h)
    pts += [np.asarray(M)[None, :3, 3] for M in art.grasp_poses if M is not None]
    if art.oMbase is not None:
        base = np.asarray(art.oMbase)[:3, 3]
        pts.append(np.array([base, base + [0.0, 0.0, 0.85]]))
    if extra_points is not None and len(extra_points):
        pts.append(np.asarray(extra_points))
    P = np.concatenate(pts)
    lo, hi = P.min(axis=0), P.max(axis=0)
    focus = np.asarray(art.object_poses)[:, :3, 3].mean(axis=0)
    target = (1.0 - object_bias) * 0.5 * (lo + hi) + object_bias * focus
    radius = max(0.15, 0.5 * float(np.linalg.norm(hi - lo)))
    d = np.asarray(direction, dtype=float)
    d /= np.linalg.norm(d)
    dist = radius / (fill * math.sin(math.radians(fov_deg) / 2))
    return target, target + dist * d


def _legend_html(art: RunArtifacts) -> str:
    import html as _html

    rows = [f"<b>{_html.escape(art.plan_name)}</b>: {art.n_segments} segments "
            f"({', '.join(art.segment_kinds)}), {len(art.groups)} grasp(s)",
            '<span class="sw" style="background:#bfbfbf"></span>object cloud at each segment\'s start',
            f'<span class="sw" style="background:{REGION_COLOR}"></span>grasping region of each segment']
    for g, members in enumerate(art.groups):
        col = GROUP_COLORS[g % len(GROUP_COLORS)]
        rows.append(f'<span class="sw" style="background:{col}"></span>grasp {g}: segments '
                    f"{list(members)} (intersection, gripper, TCP frame)")
    if art.obstacles:
        sources = sorted({"camera" if o["source"].startswith("camera") else "plan"
                          for o in art.obstacles})
        rows.append(f'<span class="sw" style="background:#{OBSTACLE_COLOR:06x}"></span>'
                    f"{len(art.obstacles)} obstacle(s) ({', '.join(sources)})")
    if art.trajectory is not None:
        dur = float(art.trajectory["t"][-1] - art.trajectory["t"][0])
        rows.append(f"robot: the whole task, {dur:.1f} s (Open Controls / Animations to replay)")
    return "<br>".join(rows)


def _robot_points(robot, q: np.ndarray, step: int) -> np.ndarray:
    """Joint origins and the TCP every ``step`` samples of ``q`` (world, m), for the framing."""
    import pinocchio as pin

    data = robot.model.createData()
    pts = []
    for qi in q[::step]:
        pin.forwardKinematics(robot.model, data, robot.full_q(qi, 0.0))
        pts.extend(data.oMi[j].translation.copy() for j in range(1, robot.model.njoints))
        pts.append(pin.updateFramePlacement(robot.model, data, robot.tcp_frame_id).translation.copy())
    return np.array(pts)


def build_scene(vis, art: RunArtifacts, fps: int = FPS, animate: bool = True,
                autoplay: bool = True, simulated: np.ndarray | None = None) -> dict:
    """Put the run into a meshcat ``Visualizer``.

    Args:
        vis: A ``meshcat.Visualizer`` (live, or on a :class:`SceneRecorder`).
        art: The run.
        fps: Animation frame rate (frames sampled from the trajectory).
        animate: Add the robot and the animation when a trajectory exists.
        autoplay: Start playing the animation when the page opens (else: paused at 0,
            play it from Open Controls / Animations).
        simulated: (T,4,4) the object as MuJoCo simulated it, one pose per trajectory
            sample (:mod:`regrasp_exec.physics.simulate`): replayed as a red wire box
            (``object_simulated``) beside the planned one.

    Returns:
        What was drawn: ``paths`` (scene paths), ``region_cells`` per segment,
        ``group_cells`` per group, ``frames`` (animation frames), ``target`` and
        ``camera`` (world, m).
    """
    S = art.n_segments
    poses = np.asarray(art.object_poses, dtype=float)
    info: dict = {"paths": [], "region_cells": [], "group_cells": [], "frames": 0}

    robot = None
    hand = None
    traj = art.trajectory if animate else None
    if traj is not None and art.robot_spec is not None:
        from ..kinematics.robots import load_robot

        robot = load_robot(art.robot_spec, art.oMbase)
        step = max(1, len(traj["q"]) // 100)
        hand = _robot_points(robot, np.asarray(traj["q"]), step)
    target, cam = camera_view(art, hand)
    info["target"], info["camera"] = target, cam

    # Camera, background, grid and axes first: a live page receives the scene tree in
    # insertion order, so the view is right before the (large) robot meshes arrive.
    d = cam - target  # meshcat's camera frame is y-up: world (x, y, z) is (x, z, -y) there
    vis["/Cameras/default/rotated/<object>"].set_property(
        "position", [float(d[0]), float(d[2]), float(-d[1])])
    # meshcat's Background takes RGB in 0..1 over the websocket/commands (it scales by 255)
    vis["/Background"].set_property("top_color", [0.93, 0.95, 0.97])
    vis["/Background"].set_property("bottom_color", [0.62, 0.66, 0.72])
    # meshcat's 20 m grid only shows as a band at the horizon at this scale: the table is the floor
    vis["/Grid"].set_property("visible", False)
    # The scene is shifted so that meshcat's orbit centre (the origin) is the target.
    vis["/Axes"].set_transform(_translation(-target))  # the world frame (robot base) stays marked
    vis.set_transform(_translation(-target))

    # table
    xy = poses[:, :2, 3]
    lo, hi = xy.min(axis=0) - 0.25, xy.max(axis=0) + 0.25
    if art.oMbase is not None and abs(float(art.oMbase[2, 3]) - art.table_height) < 0.05:
        lo = np.minimum(lo, np.asarray(art.oMbase)[:2, 3] - 0.2)
        hi = np.maximum(hi, np.asarray(art.oMbase)[:2, 3] + 0.2)
    thick = 0.02
    vis["table"].set_object(mg.Box([hi[0] - lo[0], hi[1] - lo[1], thick]),
                            mg.MeshLambertMaterial(color=TABLE_COLOR))
    vis["table"].set_transform(_translation([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]),
                                             art.table_height - 0.5 * thick - 0.0005]))
    info["paths"].append("table")

    # obstacles (the plan's and the camera's clutter)
    for ob in art.obstacles:
        path = f"obstacles/{ob['index']}"
        mat = mg.MeshLambertMaterial(color=OBSTACLE_COLOR, opacity=0.8, transparent=True)
        M = np.asarray(ob["oMo"], dtype=float)
        if ob["kind"] == "box":
            vis[path].set_object(mg.Box([float(v) for v in ob["size"]]), mat)
        elif ob["kind"] == "cylinder":  # meshcat's cylinder stands along its y axis
            r, h = (float(v) for v in ob["size"])
            vis[path].set_object(mg.Cylinder(h, r), mat)
            M = M @ np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
        else:
            vis[path].set_object(mg.TriangularMeshGeometry(
                np.asarray(ob["vertices"], dtype=float), np.asarray(ob["faces"], dtype=int)),
                mat)
        vis[path].set_transform(M)
        info["paths"].append(path)

    # clouds at each segment's start pose and at the end
    size = 0.004
    for i in range(S + 1):
        name = f"clouds/seg{i}" if i < S else "clouds/final"
        vis[name].set_object(_cloud(art.points_body, 0.78 if i < S else 0.6, size))
        vis[name].set_transform(poses[i])
        info["paths"].append(name)

    # grasping regions (yellow) at each segment's start pose
    for i in range(S):
        n = _set_patches(vis[f"regions/seg{i}"], art, np.asarray(art.regions[i], bool), poses[i],
                         _hex(REGION_COLOR), 0.0015)
        info["region_cells"].append(n)
        if n:
            info["paths"].append(f"regions/seg{i}")

    # groups: intersection, TCP triad, gripper at the group's start pose
    for g, members in enumerate(art.groups):
        color = _hex(GROUP_COLORS[g % len(GROUP_COLORS)])
        node = vis[f"groups/grasp{g}"]
        start = poses[members[0]] if members else poses[0]
        # smaller squares over the yellow ones: a region cell in the intersection shows both colours
        n = _set_patches(node["intersection"], art, np.asarray(art.intersections[g], bool), start,
                         color, 0.003, shrink=0.55)
        info["group_cells"].append(n)
        oMtcp = art.grasp_poses[g] if g < len(art.grasp_poses) else None
        if oMtcp is not None:
            width = art.grasp_widths[g] if g < len(art.grasp_widths) else None
            node["tcp"].set_transform(np.asarray(oMtcp, dtype=float))
            node["tcp/frame"].set_object(mg.triad(0.06))
            _gripper(node["tcp/gripper"], float(width or 0.08), color)
        info["paths"].append(f"groups/grasp{g}")

    if traj is not None:
        info["frames"] = _add_motion(vis, art, robot, traj, fps, autoplay, simulated)
        info["paths"] += ["object", "robot"] + (["object_simulated"] if simulated is not None
                                                else [])
    logger.debug("scene: %s, target %s, camera %s", info["paths"], target, cam)
    return info


def _add_motion(vis, art: RunArtifacts, robot, traj: dict, fps: int, autoplay: bool,
                simulated: np.ndarray | None = None) -> int:
    """The carried object and the Panda, animated over the whole trajectory (and the
    simulated object, when given)."""
    import pinocchio as pin
    from pinocchio.visualize import MeshcatVisualizer

    t = np.asarray(traj["t"], dtype=float)
    q = np.asarray(traj["q"], dtype=float)
    grip = np.asarray(traj["gripper"], dtype=float)
    oMobj = np.asarray(traj["object_pose"], dtype=float)

    # carried object: box (semi-transparent) and its cloud, in the body frame
    vis["object/box"].set_object(mg.Box([float(e) for e in art.extents]),
                                 mg.MeshLambertMaterial(color=OBJECT_COLOR, opacity=0.55))
    vis["object/cloud"].set_object(_cloud(art.points_body, 0.35, 0.003))
    vis["object"].set_transform(oMobj[0])
    if simulated is not None:
        simulated = np.asarray(simulated, dtype=float)
        vis["object_simulated"].set_object(
            mg.Box([float(e) for e in art.extents]),
            mg.MeshBasicMaterial(color=SIMULATED_COLOR, wireframe=True))
        vis["object_simulated"].set_transform(simulated[0])

    viz = MeshcatVisualizer(robot.model, None, robot.visual_model)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        viz.initViewer(viewer=vis)
        viz.loadViewerModel(rootNodeName="robot")
    viz.display(robot.full_q(q[0], grip[0]))

    times = np.arange(t[0], t[-1] + 1e-9, 1.0 / fps)
    if times[-1] < t[-1] - 1e-9:
        times = np.append(times, t[-1])
    idx = np.clip(np.searchsorted(t, times), 0, len(t) - 1)
    anim = Animation(default_framerate=fps)
    data = robot.model.createData()
    gdata = pin.GeometryData(robot.visual_model)
    geoms = list(robot.visual_model.geometryObjects)
    names = [viz.getViewerNodeName(go, pin.GeometryType.VISUAL) for go in geoms]
    scales = [np.asarray(go.meshScale, dtype=float) for go in geoms]
    for k, i in enumerate(idx):
        pin.forwardKinematics(robot.model, data, robot.full_q(q[i], grip[i]))
        pin.updateGeometryPlacements(robot.model, data, robot.visual_model, gdata)
        with anim.at_frame(vis, k) as frame:
            for gid, name in enumerate(names):
                T = gdata.oMg[gid].homogeneous.copy()
                T[:3, :3] = T[:3, :3] * scales[gid]
                frame[name].set_transform(T)
            frame["object"].set_transform(oMobj[i])
            if simulated is not None:
                frame["object_simulated"].set_transform(simulated[min(i, len(simulated) - 1)])
    vis.set_animation(anim, play=autoplay, repetitions=1)
    return len(idx)


# ----------------------------------------------------------- static / live


def write_static_html(path: str | Path, artifacts: RunArtifacts, fps: int = FPS,
                      autoplay: bool = True, simulated: np.ndarray | None = None) -> Path:
    """Write a self-contained page of the scene and its animation (opens offline).

    The scene is recorded in memory (:class:`SceneRecorder`) and the page is
    ``Visualizer.static_html()`` of that recording. ``page.html#t=2.5`` opens it
    paused at 2.5 s of the task. ``simulated`` (T,4,4): the object as simulated, replayed
    beside the planned one (:func:`build_scene`).

    Returns:
        The path written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = SceneRecorder(title=f"{artifacts.plan_name} - regrasp-exec",
                        legend_html=_legend_html(artifacts))
    vis = meshcat.Visualizer(window=rec)
    build_scene(vis, artifacts, fps=fps, autoplay=autoplay, simulated=simulated)
    path.write_text(vis.static_html(), encoding="utf-8")
    logger.info("wrote %s (%d commands, %.1f MB)", path, rec.n_commands, path.stat().st_size / 1e6)
    return path

