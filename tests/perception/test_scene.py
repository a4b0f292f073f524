"""Raw depth-camera scenes (issue 13): camera frame, NaN points, table and clutter removed,
depth images; the object recovered as from a clean scan, and the errors of bad scenes.

The scenes are ray cast with open3d (tools/make_scene.py: a table top, the object and two
other boxes, range noise) and given in the camera frame, as an organized cloud (NaN where
no depth) and as a 16-bit PNG depth image; the real CheezIt and Domino scans get a table
plane and a second box ray cast around them.
"""

from __future__ import annotations

import importlib.util
import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from regrasp_exec.cli import main
from regrasp_exec.executive import RunOptions, run_plan
from regrasp_exec.perception import camera, scene
from regrasp_exec.perception.point_cloud import fit_bounding_box, load_cloud, primitive_mesh
from regrasp_exec.plan.parse import load_plan, matrix_to_rpy

from ..conftest import CLOUDS, REPO


def _tool(name: str):
    spec = importlib.util.spec_from_file_location(name, REPO / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


ms = _tool("make_scene")


def camera_pose(oMcam: np.ndarray) -> dict:
    return {"xyz": [float(v) for v in oMcam[:3, 3]],
            "rpy_deg": [float(np.degrees(a)) for a in matrix_to_rpy(oMcam[:3, :3])]}


def motions_of(plan_file: str) -> list:
    return yaml.safe_load((REPO / plan_file).read_text())["motions"]


def write_plan(path: Path, obj: dict, motions: list, env: dict | None = None) -> Path:
    plan = {"name": path.stem, "object": obj, "motions": motions}
    if env:
        plan["environment"] = env
    path.write_text(yaml.safe_dump(plan, sort_keys=False))
    return path


def depth_spec(png: Path, intr: camera.Intrinsics) -> dict:
    return {"path": png.name, "fx": float(intr.fx), "fy": float(intr.fy),
            "cx": float(intr.cx), "cy": float(intr.cy), "depth_scale": 1000.0}


def rotation_deg(A: np.ndarray, B: np.ndarray) -> float:
    c = (np.trace(A[:3, :3].T @ B[:3, :3]) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1, 1))))


def assert_same_box(got, ref, tol_m: float, tol_deg: float) -> None:
    assert np.abs(got.oMb[:3, 3] - ref.oMb[:3, 3]).max() <= tol_m, (got.oMb, ref.oMb)
    assert np.abs(got.extents - ref.extents).max() <= tol_m, (got.extents, ref.extents)
    assert rotation_deg(got.oMb, ref.oMb) <= tol_deg


def clutter_around(c) -> tuple:
    """Two other boxes beside the object, seen by both cameras and hiding none of it."""
    x, y = c[0], c[1]
    return (((0.10, 0.08, 0.12), ms.pose((x + 0.02, y - 0.27, 0.06), 25.0)),
            ((0.09, 0.09, 0.07), ms.pose((x + 0.05, y + 0.25, 0.035), -10.0)))


#: object -> (shape, size, centre, yaw (deg), mass, the shipped plan whose motions it does)
OBJECTS = {
    "cheezit": ("box", (0.158, 0.06, 0.21), (0.50, -0.15, 0.105), 90.0, 0.411,
                "plans/cheezit_pivot3.yaml"),
    "domino": ("box", (0.089, 0.038, 0.175), (0.50, -0.13, 0.0875), 90.0, 0.514,
               "plans/domino_slide_pivot_pickup.yaml"),
    "spam": ("box", (0.097, 0.050, 0.082), (0.50, -0.05, 0.041), 0.0, 0.370,
             "plans/spam_pour.yaml"),
}
# (A cylinder is left out: the footprint of its scan is nearly square, and the fitted box's
# yaw is then arbitrary, with or without the scene around it.)
#: camera positions: across the table from the robot, and from the robot's left, higher
CAMERAS = {"across": (1.05, 0.20, 0.62), "side": (0.20, 0.45, 0.70)}


def _scene_case(name: str, cam: str):
    shape, size, centre, yaw, mass, plan_file = OBJECTS[name]
    sc = ms.Scene(shape, size, ms.pose(centre, yaw), clutter=clutter_around(centre))
    eye, target = CAMERAS[cam], (centre[0], centre[1], 0.7 * centre[2])
    raw = ms.raw_scene(sc, eye, target, noise=0.001, seed=1)
    clean = ms.object_scan(sc, eye, target, noise=0.001, seed=1)
    return sc, raw, clean, mass, motions_of(plan_file)


@pytest.mark.parametrize("cam", sorted(CAMERAS))
@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_raw_scene_gives_the_clean_scan_box_and_partition(tmp_path, name, cam):
    sc, raw, clean, mass, motions = _scene_case(name, cam)
    # the premise: the table and both other boxes are in view, and they hide none of the object
    pixels = [int((raw.mesh == i).sum()) for i in range(4)]
    assert min(pixels) > 500
    alone = ms.raw_scene(ms.Scene(sc.shape, sc.size, sc.oMobj), CAMERAS[cam],
                         (sc.oMobj[0, 3], sc.oMobj[1, 3], 0.7 * sc.oMobj[2, 3]))
    assert pixels[1] == int((alone.mesh == 1).sum())

    np.save(tmp_path / "clean.npy", clean)
    np.save(tmp_path / "raw.npy", raw.points_cam)  # organized: NaN where there is no depth
    camera.write_depth_png(tmp_path / "depth.png", raw.depth)
    # the object is not always the largest cluster: name a point a few cm from its centre
    near = [float(v) for v in sc.oMobj[:3, 3] + [0.03, -0.02, 0.01]]
    pose_ = camera_pose(raw.oMcam)
    plans = {
        "clean": write_plan(tmp_path / "clean.yaml", {"shape": "cloud", "cloud": "clean.npy",
                            "mass": mass}, motions, {"table_height": 0.0}),
        "cloud": write_plan(tmp_path / "cloud.yaml", {"shape": "cloud", "cloud": "raw.npy",
                            "mass": mass, "camera_pose": pose_, "near": near}, motions),
        "depth": write_plan(tmp_path / "depth.yaml", {"shape": "cloud", "mass": mass,
                            "camera_pose": pose_, "near": near,
                            "depth_image": depth_spec(tmp_path / "depth.png", raw.intr)},
                            motions),
    }
    runs = {k: run_plan(p, RunOptions(motion=False)) for k, p in plans.items()}
    ref = runs["clean"]
    assert ref.report["alpha"] is not None
    n_nan = int((~np.isfinite(raw.points_cam).all(axis=1)).sum())
    assert n_nan > 1000
    for kind in ("cloud", "depth"):
        run = runs[kind]
        obj = run.stages.obj
        assert_same_box(obj.box, ref.stages.obj.box, 0.005, 2.0)
        assert abs(obj.table_height) < 0.002  # the table plane found (the plan gives none)
        assert run.report["alpha"] == ref.report["alpha"]
        assert run.report["partition"] == ref.report["partition"]
        seg = run.report["object"]["segmentation"]
        assert seg["points_in"] == raw.depth.size
        assert seg["non_finite"] == n_nan  # dropped and counted, not rejected
        assert seg["table"]["inliers"] > 0.6 * pixels[0]
        assert seg["clusters"]["count"] == 3 and seg["clusters"]["chosen_by"] == "near"
        assert seg["points_kept"] == len(obj.points_world)
        assert inside(sc, obj.points_world, 0.004)  # the kept points are the object's


def inside(sc, points: np.ndarray, tol: float) -> bool:
    """All points within ``tol`` of the primitive of ``sc`` (its body frame: z = cylinder axis)."""
    body = (points - sc.oMobj[:3, 3]) @ sc.oMobj[:3, :3]
    if sc.shape == "box":
        return bool(np.all(np.abs(body) <= np.asarray(sc.size) / 2 + tol))
    r, h = sc.size
    return bool(np.all(np.hypot(body[:, 0], body[:, 1]) <= r + tol)
                and np.all(np.abs(body[:, 2]) <= h / 2 + tol))


# ---------------------------------------------------------------- the real scans in a scene


#: real scan -> camera position (the side its visible faces look to) and where a second box goes
REAL = {
    "cheezit_cracker_box.ply": ((-0.30, -0.13, 0.72), (0.30, -0.15)),
    "domino_sugar_box.ply": ((-0.14, -0.13, 0.72), (0.42, -0.10)),
}


def _real_scene(name: str):
    """The real scan with a table plane and a second box ray cast around it (camera frame)."""
    pts = load_cloud(CLOUDS / name)
    eye, other = REAL[name]
    ref = fit_bounding_box(pts)  # the clean scan's box: its bottom is the table
    th = ref.bottom
    oMcam = camera.look_at(eye, ref.oMb[:3, 3])
    intr = camera.Intrinsics.from_fov(320, 240)
    box2 = ms.pose((*other, th + 0.05), 30.0)
    slab = ms.pose((*ref.oMb[:2, 3], th - 0.015))
    meshes = [primitive_mesh("box", (1.0, 0.8, 0.03), slab),
              primitive_mesh("box", (0.09, 0.07, 0.10), box2),
              primitive_mesh("box", ref.extents, ref.oMb)]  # the object: it hides the table
    depth, mesh = camera.render_depth(meshes, oMcam, intr, noise=0.0015, seed=2)
    cam_pts = camera.backproject(depth, intr)
    extra = cam_pts[(mesh.ravel() < 2) & np.isfinite(cam_pts).all(axis=1)]
    assert (mesh == 1).sum() > 500  # the second box is in view
    real_cam = (pts - oMcam[:3, 3]) @ oMcam[:3, :3]
    return np.vstack([real_cam, extra]), oMcam, th


@pytest.mark.parametrize("name", sorted(REAL))
def test_real_scans_in_a_scene_keep_their_partitions(tmp_path, name):
    cloud, oMcam, th = _real_scene(name)
    np.save(tmp_path / "scene.npy", cloud)
    kind = name.split("_")[0]
    for plan_file in sorted((REPO / "tests" / "plans").glob(f"real_{kind}_*.yaml")):
        clean = run_plan(plan_file, RunOptions(motion=False))
        data = yaml.safe_load(plan_file.read_text())
        near = [float(v) for v in clean.stages.obj.box.oMb[:3, 3] + [-0.02, 0.03, 0.0]]
        obj = {"shape": "cloud", "cloud": "scene.npy", "mass": data["object"]["mass"],
               "camera_pose": camera_pose(oMcam), "near": near}
        run = run_plan(write_plan(tmp_path / plan_file.name, obj, data["motions"]),
                       RunOptions(motion=False))
        assert clean.report["alpha"] is not None
        assert run.report["alpha"] == clean.report["alpha"], plan_file.name
        assert run.report["partition"] == clean.report["partition"], plan_file.name
        assert abs(run.stages.obj.table_height - th) < 0.002
        assert_same_box(run.stages.obj.box, clean.stages.obj.box, 0.006, 2.0)
        seg = run.report["object"]["segmentation"]
        assert seg["clusters"]["count"] >= 2


# -------------------------------------------------------------------------- the steps alone


def test_drop_non_finite_counts_and_keeps_colours():
    pts = np.arange(30.0).reshape(10, 3)
    pts[[2, 7], 1] = np.nan
    pts[4, 0] = -np.inf
    cols = np.linspace(0, 1, 30).reshape(10, 3)
    out, c, n = scene.drop_non_finite(pts, cols)
    assert n == 3 and len(out) == 7 and np.isfinite(out).all()
    np.testing.assert_array_equal(c, np.delete(cols, [2, 4, 7], axis=0))
    assert scene.drop_non_finite(out)[2] == 0


def test_voxel_downsample_is_centroids_per_voxel():
    # open3d's grid starts half a voxel below the cloud's lowest corner: two 1 mm blobs
    # 11.5 mm apart lie each in one 3 mm voxel
    rng = np.random.default_rng(0)
    centres = np.array([[0.0, 0.0, 0.0], [0.0115, 0.0, 0.0]])
    pts = np.vstack([c + rng.uniform(-0.0005, 0.0005, (50, 3)) for c in centres])
    out, _ = scene.voxel_downsample(pts, 0.003)
    assert len(out) == 2
    means = np.array([pts[:50].mean(axis=0), pts[50:].mean(axis=0)])
    np.testing.assert_allclose(out[np.argsort(out[:, 0])], means, atol=1e-12)


def _plane_points(normal, n=4000, seed=0):
    rng = np.random.default_rng(seed)
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    u = np.cross(normal, [0.0, 1.0, 0.3])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    a, b = rng.uniform(-0.4, 0.4, (2, n))
    return np.outer(a, u) + np.outer(b, v) + rng.normal(0, 0.0005, (n, 1)) * normal


def test_find_table_takes_a_tilted_table_not_a_wall():
    tilt = np.radians(4.0)
    table = _plane_points([np.sin(tilt), 0, np.cos(tilt)])
    wall = _plane_points([1.0, 0, 0], n=8000, seed=1) + [0.6, 0, 0.3]  # larger, vertical
    plane, tried = scene.find_table(np.vstack([wall, table]))
    assert plane is not None and len(tried) == 2 and "90 deg" in tried[0]
    assert plane.tilt_deg == pytest.approx(4.0, abs=0.1)
    assert plane.normal[2] > 0 and set(range(8000, 12000)) <= set(plane.inliers.tolist())
    assert plane.z_at([0.0, 0.0]) == pytest.approx(0.0, abs=1e-3)


def test_find_table_at_the_plan_height_not_a_larger_box_top():
    table = _plane_points([0, 0, 1.0], n=3000)
    top = _plane_points([0, 0, 1.0], n=8000, seed=2) * [0.3, 0.3, 1] + [0, 0, 0.2]
    pts = np.vstack([top, table])
    plane, _ = scene.find_table(pts)
    assert plane.z_at([0, 0]) == pytest.approx(0.2, abs=1e-3)  # the largest one
    plane, tried = scene.find_table(pts, height=0.0)
    assert plane.z_at([0, 0]) == pytest.approx(0.0, abs=1e-3) and "z 0.200 m" in tried[0]


def test_find_table_none_when_steep():
    plane, tried = scene.find_table(_plane_points([np.sin(0.5), 0, np.cos(0.5)]))
    assert plane is None and "29 deg" in tried[0]


def test_clusters_of_separate_objects():
    g = np.arange(0.0, 0.0501, 0.005)
    a = np.stack(np.meshgrid(g, g, g), axis=-1).reshape(-1, 3)  # 5 mm lattice cubes
    b = a[: len(a) // 2] + [0.2, 0, 0]
    labels = scene.cluster_labels(np.vstack([a, b]))
    assert len(set(labels[: len(a)])) == 1 and len(set(labels[len(a):])) == 1
    assert labels[0] != labels[len(a)] and labels.min() >= 0


def test_depth_image_round_trip_through_open3d(tmp_path):
    sc = ms.Scene("box", (0.1, 0.06, 0.2), ms.pose((0.5, 0.0, 0.1), 20.0))
    eye, target = np.array([1.0, 0.3, 0.6]), np.array([0.5, 0.0, 0.05])
    raw = ms.raw_scene(sc, eye, target, resolution=(64, 48), noise=0.0)
    png = camera.write_depth_png(tmp_path / "d.png", raw.depth, 1000.0)
    spec = load_plan(write_plan(tmp_path / "p.yaml", {
        "shape": "cloud", "mass": 0.1, "camera_pose": camera_pose(raw.oMcam),
        "depth_image": depth_spec(png, raw.intr)}, [{"pickup": {"height": 0.1}}])).object
    pts, colors, pixels = camera.depth_image_points(spec.depth_image)
    assert pixels == 64 * 48 and colors is None
    ours = raw.points_cam[np.isfinite(raw.points_cam).all(axis=1)]
    assert len(pts) == len(ours)
    np.testing.assert_allclose(pts, ours, atol=0.0006)  # 1 mm depth steps
    # look_at: a right-handed camera at the eye whose optical axis points at the target,
    # image down (camera y) pointing down in the world
    R = raw.oMcam[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(raw.oMcam[:3, 3], eye, atol=1e-12)
    np.testing.assert_allclose(R[:, 2], (target - eye) / np.linalg.norm(target - eye), atol=1e-12)
    assert R[2, 1] < 0 and abs(R[2, 0]) < 1e-12  # image rows run down, image x level


# ------------------------------------------------------------------------ errors (exit 2)


def _bad_scene(tmp_path: Path, which: str) -> Path:
    """A scene plan that must be refused; its point files are written beside it."""
    wide = (0.20, 0.15, 0.12)
    small = ms.Scene("box", (0.08, 0.05, 0.15), ms.pose((0.45, -0.20, 0.075), 10.0),
                     clutter=((wide, ms.pose((0.55, 0.10, 0.06), 0.0)),))
    eye, target = (1.0, 0.3, 0.7), (0.5, -0.05, 0.05)
    if which == "empty_table":
        sc = ms.Scene("box", (0.001, 0.001, 0.001), ms.pose((5.0, 5.0, 5.0)))  # out of view
    else:
        sc = small
    raw = ms.raw_scene(sc, eye, target, resolution=(160, 120), noise=0.001)
    np.save(tmp_path / "raw.npy", raw.points_cam)
    oMcam = raw.oMcam.copy()
    env = None
    if which == "no_plane":  # the camera pose 40 deg off about world x: the table is not level
        Rx = np.array([[1, 0, 0], [0, np.cos(0.7), -np.sin(0.7)], [0, np.sin(0.7), np.cos(0.7)]])
        oMcam[:3, :3] = Rx @ oMcam[:3, :3]
    elif which == "upside_down":  # turned by pi about its own x axis: it looks up
        oMcam[:3, :3] = oMcam[:3, :3] @ np.diag([1.0, -1.0, -1.0])
    elif which == "table_height":  # the camera 30 cm too low for the plan's table
        oMcam[2, 3] -= 0.30
        env = {"table_height": 0.0}
    obj = {"shape": "cloud", "cloud": "raw.npy", "mass": 0.3, "camera_pose": camera_pose(oMcam)}
    if which == "near_small":
        obj["near"] = [0.45, -0.20, 0.10]
    return write_plan(tmp_path / f"{which}.yaml", obj, [{"pickup": {"height": 0.1}}], env)


@pytest.mark.parametrize("which, key_path, words", [
    ("no_plane", "object.cloud", "table in view"),
    ("empty_table", "object.cloud", "a cluster of at least 50 points"),
    ("too_wide", "object.cloud", "the gripper can hold"),
    ("upside_down", "object.camera_pose", "above the table"),
    ("table_height", "object.camera_pose", "environment.table_height"),
])
def test_bad_scenes_exit_2_with_one_line(tmp_path, capsys, which, key_path, words):
    plan = _bad_scene(tmp_path, which)
    assert main(["check", str(plan)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert f": {key_path}: " in err and words in err, err


def test_too_wide_names_the_cluster_that_fits_and_near_picks_it(tmp_path, capsys):
    assert main(["check", str(_bad_scene(tmp_path, "too_wide"))]) == 2
    err = capsys.readouterr().err
    assert "cluster 0 (largest" in err and "other clusters: 1 near" in err and "object.near" in err
    assert main(["check", str(_bad_scene(tmp_path, "near_small"))]) == 0


def test_non_finite_points_rejected_only_when_too_few_remain(tmp_path, capsys):
    pts = np.full((5000, 3), np.nan)
    pts[:40] = np.random.default_rng(0).uniform(0, 0.05, (40, 3))
    np.save(tmp_path / "few.npy", pts)
    plan = write_plan(tmp_path / "few.yaml", {"shape": "cloud", "cloud": "few.npy", "mass": 0.1},
                      [{"pickup": {"height": 0.1}}])
    assert main(["check", str(plan)]) == 2
    err = capsys.readouterr().err
    assert "object.cloud: at least 50 finite points" in err and "40 of 5000" in err
    pts[:400] = np.random.default_rng(1).uniform([0.4, 0, 0], [0.45, 0.05, 0.1], (400, 3))
    np.save(tmp_path / "few.npy", pts)
    assert main(["check", str(plan)]) == 0


BAD_KEYS = [
    ("object: {shape: box, size: [0.1, 0.05, 0.2], mass: 1, pose: {xyz: [0.5, 0, 0.1]}, "
     "near: [0.5, 0, 0.1]}", "object.near", "only for shape cloud"),
    ("object: {shape: cloud, cloud: c.npy, mass: 1, nera: [0, 0, 0]}", "object.nera",
     "did you mean 'near'?"),
    ("object: {shape: cloud, cloud: c.npy, mass: 1, near: [0, 0]}", "object.near", "a point"),
    ("object: {shape: cloud, cloud: c.npy, mass: 1, voxel: -0.001}", "object.voxel",
     "non-negative"),
    ("object: {shape: cloud, cloud: c.npy, mass: 1, voxel: 0.2}", "object.voxel", "[0, 0.05]"),
    ("object: {shape: cloud, cloud: c.npy, mass: 1, crop: {min: [0, 0, 0], max: [1, 0, 1]}}",
     "object.crop.max[1]", "greater than object.crop.min[1]"),
    ("object: {shape: cloud, cloud: c.npy, mass: 1, crop: {min: [0, 0, 0]}}", "object.crop.max",
     "required key missing"),
    ("object: {shape: cloud, cloud: c.npy, mass: 1, camera_pose: {rpy_deg: [0, 0, 0]}}",
     "object.camera_pose.xyz", "required key missing"),
    ("object: {shape: cloud, mass: 1, depth_image: {path: d.png, fx: 500, fy: 500, cx: 320, "
     "cy: 240}}", "object.camera_pose", "required key missing with depth_image"),
    ("object: {shape: cloud, cloud: c.npy, mass: 1, camera_pose: {xyz: [0, 0, 1]}, "
     "depth_image: {path: d.png, fx: 500, fy: 500, cx: 320, cy: 240}}", "object.depth_image",
     "not both"),
    ("object: {shape: cloud, mass: 1, camera_pose: {xyz: [0, 0, 1]}, depth_image: {path: d.png, "
     "fx: 0, fy: 500, cx: 320, cy: 240}}", "object.depth_image.fx", "positive"),
    ("object: {shape: cloud, mass: 1, camera_pose: {xyz: [0, 0, 1]}, depth_image: {path: d.png, "
     "fx: 500, fy: 500, cy: 240}}", "object.depth_image.cx", "required key missing"),
    ("object: {shape: cloud, mass: 1, camera_pose: {xyz: [0, 0, 1]}, depth_image: {path: x.png, "
     "fx: 500, fy: 500, cx: 320, cy: 240}}", "object.depth_image.path", "an existing PNG image"),
    ("object: {shape: cloud, mass: 1, camera_pose: {xyz: [0, 0, 1]}, depth_image: {path: d.png, "
     "fx: 500, fy: 500, cx: 320, cy: 240, scale: 1000}}", "object.depth_image.scale",
     "did you mean 'depth_scale'?"),
    ("object: {shape: cloud, mass: 1, camera_pose: {xyz: [0, 0, 1]}, depth_image: {path: rgb.png, "
     "fx: 500, fy: 500, cx: 320, cy: 240}}", "object.depth_image.path", "16-bit single-channel"),
    ("object: {shape: cloud, mass: 1, camera_pose: {xyz: [0, 0, 1]}, depth_image: {path: d.png, "
     "fx: 500, fy: 500, cx: 320, cy: 240, rgb: small.png}}", "object.depth_image.rgb",
     "of the depth image's size"),
]


#: errors found when the image is read: they name the image file
UNUSABLE = {"16-bit single-channel": "rgb.png", "of the depth image's size": "small.png"}


@pytest.mark.parametrize("text, key_path, words", BAD_KEYS, ids=[b[1] for b in BAD_KEYS])
def test_bad_scene_keys_exit_2(tmp_path, capsys, text, key_path, words):
    import open3d as o3d

    np.save(tmp_path / "c.npy", np.zeros((60, 3)))
    camera.write_depth_png(tmp_path / "d.png", np.full((6, 8), 0.5))
    o3d.io.write_image(str(tmp_path / "rgb.png"), o3d.geometry.Image(np.zeros((6, 8, 3), np.uint8)))
    o3d.io.write_image(str(tmp_path / "small.png"), o3d.geometry.Image(np.zeros((3, 4, 3), np.uint8)))
    plan = tmp_path / "p.yaml"
    plan.write_text(text + "\nmotions:\n  - pickup: {height: 0.1}\n")
    assert main(["check", str(plan)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    # an image that cannot be used is named (with the key path), as a bad cloud file is
    file = tmp_path / UNUSABLE[words] if words in UNUSABLE else plan
    assert f"{file}: {key_path}: " in err and words in err, err


# ------------------------------------------------------------- report, example, README, tool


EXAMPLE = REPO / "plans" / "camera_cheezit_pivot3.yaml"


def test_example_plan_report_and_picture(tmp_path):
    out = tmp_path / "o"
    assert main(["run", str(EXAMPLE), "--no-motion", "--out", str(out)]) == 0
    report = json.loads((out / "report.json").read_text())
    seg = report["object"]["segmentation"]
    for key in ("points_in", "non_finite", "table", "clusters", "points_kept"):
        assert seg[key] is not None
    assert seg["clusters"]["count"] == 3 and seg["table"]["inliers"] > 10000
    assert seg["points_kept"] == report["object"]["points"]
    assert report["object"]["source"].startswith("depth:")
    # same grasps as the primitive it was rendered from (plans/cheezit_pivot3.yaml)
    ref = run_plan(REPO / "plans" / "cheezit_pivot3.yaml", RunOptions(motion=False)).report
    assert report["alpha"] == ref["alpha"] and report["partition"] == ref["partition"]
    png = out / "segmentation.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "segmentation.png" in (out / "report.md").read_text()
    obj = run_plan(EXAMPLE, RunOptions(motion=False)).stages.obj
    assert obj.colors is not None and len(obj.colors) == len(obj.points_world)
    assert np.abs(obj.colors.mean(axis=0) - np.array(ms.COLOURS[1]) / 255).max() < 0.05


def test_make_scene_reproduces_the_shipped_images(tmp_path):
    assert ms.main(["--out", str(tmp_path)]) == 0
    # Ray casting (open3d/Embree) may differ in the last bits from one CPU to another: a
    # depth may round to the next millimetre, a pixel on an edge may see the other mesh.
    for name, tol in (("depth.png", 1), ("rgb.png", 0)):
        made = camera.read_png(tmp_path / name, "", name).astype(int)
        shipped = camera.read_png(REPO / "plans" / "data" / "camera_scene" / name, "", name)
        assert made.shape == shipped.shape
        assert np.mean(np.abs(made - shipped).reshape(made.shape[0], made.shape[1], -1)
                       .max(axis=2) > tol) < 0.002


def test_readme_camera_section_runs(tmp_path):
    text = (REPO / "README.md").read_text()
    body = text.split("## From your camera", 1)[1]
    block = re.search(r"```bash\n(.*?)```", body, re.S).group(1)
    commands = [line.split("#", 1)[0].strip() for line in block.splitlines() if line.strip()]
    assert commands
    for command in commands:
        argv = shlex.split(command)
        assert argv[0] == ".venv/bin/regrasp"
        args = [str(tmp_path / a[4:]) if a.startswith("out/") else a for a in argv[1:]]
        r = subprocess.run([sys.executable, "-m", "regrasp_exec.cli", *args], cwd=REPO,
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
