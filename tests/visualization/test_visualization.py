"""Tests of regrasp_exec.visualization: the meshcat scene, the static page, the live server.

The browser tests open the pages in headless Chromium (tests/browser.py) and
check the rendered pixels (not blank, yellow regions, group colours, a robot
that moves with the animation) and the DOM after the viewer ran.
"""

from __future__ import annotations

import base64
import html
import json
import math
import re
import subprocess
from pathlib import Path

import meshcat
import numpy as np
import pytest
import umsgpack

from regrasp_exec import visualization as V
from regrasp_exec.report.write import REGION_COLOR
from regrasp_exec.visualization.scene import _face_quads

from .. import browser
from ..report.test_report import synthetic_run

needs_chromium = pytest.mark.skipif(browser.chromium() is None,
                                    reason="chromium not installed (make test installs it)")


@pytest.fixture(scope="module")
def run_nomotion():
    return synthetic_run()[1]


@pytest.fixture(scope="module")
def run_motion(panda):
    return synthetic_run(panda)[1]


def _record(art, **kw):
    rec = V.SceneRecorder()
    vis = meshcat.Visualizer(window=rec)
    info = V.build_scene(vis, art, **kw)
    return rec, info


def _decoded(commands: list[bytes]) -> list[dict]:
    return [umsgpack.unpackb(c) for c in commands]


def _page_commands(html: str) -> list[dict]:
    block = html.split("var regraspCommands = [", 1)[1].split("];", 1)[0]
    return [umsgpack.unpackb(base64.b64decode(s)) for s in re.findall(r'"([A-Za-z0-9+/=]+)"', block)]


def _yellow(img):
    return (img[..., 0] > 0.55) & (img[..., 1] > 0.45) & (img[..., 2] < 0.25) & (
        np.abs(img[..., 0] - img[..., 1]) < 0.25)


def _red(img):
    return (img[..., 0] > 0.45) & (img[..., 1] < 0.2) & (img[..., 2] < 0.2)


def _green(img):
    return (img[..., 1] > 0.35) & (img[..., 0] < 0.25) & (img[..., 2] < 0.25)


# --------------------------------------------------------------- no browser


def test_only_visualization_imports_meshcat():
    """meshcat is imported by the visualization package only (and it does import it)."""
    viz = Path(V.__file__).parent
    pkg = viz.parent
    uses = {str(p.relative_to(pkg)) for p in pkg.rglob("*.py")
            if re.search(r"^\s*(import|from)\s+meshcat", p.read_text(), re.M)}
    assert uses and all(u.startswith("visualization/") for u in uses), uses


def test_scene_content_without_motion(run_nomotion):
    art = run_nomotion
    rec, info = _record(art)
    cmds = _decoded(rec.commands())
    paths = {c["path"] for c in cmds if c["type"] == "set_object"}
    for p in ("/meshcat/table", "/meshcat/clouds/seg0", "/meshcat/clouds/seg1",
              "/meshcat/clouds/final", "/meshcat/regions/seg0", "/meshcat/regions/seg1",
              "/meshcat/groups/grasp0/intersection", "/meshcat/groups/grasp1/tcp/frame",
              "/meshcat/groups/grasp1/tcp/gripper/finger_left"):
        assert p in paths, p
    assert not any("robot" in p for p in paths)
    assert not any(c["type"] == "set_animation" for c in cmds)
    assert info["region_cells"] == [int(n) for n in art.regions.sum(axis=1)]
    assert info["group_cells"] == [int(n) for n in art.intersections.sum(axis=1)]
    # the region mesh has 2 squares (4 vertices, 2 triangles each) per region cell
    reg = next(c for c in cmds if c["path"] == "/meshcat/regions/seg0")
    geom = reg["object"]["geometries"][0]["data"]
    assert geom["attributes"]["position"]["itemSize"] == 3
    assert len(geom["index"]["array"].data) // 4 == 3 * 2 * 2 * art.regions[0].sum()
    mats = {m["uuid"]: m for m in reg["object"]["materials"]}
    assert next(iter(mats.values()))["color"] == int(REGION_COLOR.lstrip("#"), 16)


def test_region_squares_lie_on_the_grip_faces(run_nomotion):
    art = run_nomotion
    verts, faces = _face_quads(art, art.regions[0], offset=0.002)
    assert faces.shape == (2 * 2 * art.regions[0].sum(), 3)
    half = art.extents / 2 + 0.002
    # every vertex is on a face plane (offset outward) and inside the face's rectangle
    on_face = np.isclose(np.abs(verts), half, atol=1e-9)
    assert np.all(on_face.sum(axis=1) == 1)
    assert np.all(np.abs(verts) <= half + 1e-9)


def test_camera_frames_object_and_robot(run_motion):
    art = run_motion
    _, info = _record(art, fps=5)  # the view build_scene chose (robot included)
    target, cam = info["target"], info["camera"]
    view = (target - cam) / np.linalg.norm(target - cam)
    half_fov = math.radians(V.CAMERA_FOV_DEG) / 2
    for p in list(art.object_poses[:, :3, 3]) + [art.oMbase[:3, 3]]:
        ang = math.acos(np.clip(np.dot((p - cam) / np.linalg.norm(p - cam), view), -1, 1))
        assert ang < 0.8 * half_fov

    def angle(p, q):
        u, v = p - cam, q - cam
        return math.acos(np.clip(np.dot(u, v) / np.linalg.norm(u) / np.linalg.norm(v), -1, 1))

    # not a speck: the robot (base to 0.85 m up) spans at least 40% of the view height,
    # the object's bounding sphere (14 cm across here) at least 5%
    base = art.oMbase[:3, 3]
    assert angle(base, base + [0, 0, 0.85]) > 0.4 * 2 * half_fov
    g1 = art.object_poses[0][:3, 3]
    size = 2 * math.asin(0.5 * np.linalg.norm(art.extents) / np.linalg.norm(g1 - cam))
    assert size > 0.05 * 2 * half_fov


def test_recorder_keeps_the_server_semantics():
    rec = V.SceneRecorder()
    vis = meshcat.Visualizer(window=rec)
    vis["a/b"].set_object(meshcat.geometry.Box([1, 1, 1]))
    vis["a/b"].set_property("visible", False)
    vis["a/b"].set_object(meshcat.geometry.Box([2, 2, 2]))  # replaces, drops the property
    vis["a/c"].set_transform(np.eye(4))
    vis["a/c"].delete()
    cmds = _decoded(rec.commands())
    assert [(c["type"], c["path"]) for c in cmds] == [("set_object", "/meshcat/a/b")]
    assert cmds[0]["object"]["geometries"][0]["width"] == 2


def test_animation_follows_the_trajectory(run_motion):
    art = run_motion
    rec, info = _record(art, fps=25)
    tr = art.trajectory
    n_expected = math.floor((tr["t"][-1] - tr["t"][0]) * 25 + 1e-9) + 1
    assert info["frames"] in (n_expected, n_expected + 1)
    anim = next(c for c in _decoded(rec.commands()) if c["type"] == "set_animation")
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    robot_paths = [p for p in clips if p.startswith("/meshcat/robot/visuals/")]
    assert len(robot_paths) >= 10  # links, hand, fingers
    obj = clips["/meshcat/object"]
    pos = next(t for t in obj["tracks"] if t["name"] == ".position")["keys"]
    assert len(pos) == info["frames"] and obj["fps"] == 25
    k = len(pos) // 2
    i = int(np.searchsorted(tr["t"], pos[k]["time"] / 25.0))
    assert np.allclose(pos[k]["value"], tr["object_pose"][i][:3, 3], atol=1e-6)
    # the hand moves: the hand's track spans more than 20 cm
    hand = next(p for p in robot_paths if "hand" in p)
    hv = np.array([kk["value"] for kk in next(t for t in clips[hand]["tracks"]
                                               if t["name"] == ".position")["keys"]])
    assert np.ptp(hv, axis=0).max() > 0.2


def test_static_html_is_self_contained(tmp_path, run_nomotion):
    page = V.write_static_html(tmp_path / "scene.html", run_nomotion)
    html = page.read_text()
    assert "<script src=" not in html and "http://" not in html.split("<script>", 1)[0]
    cmds = _page_commands(html)
    assert {"/meshcat/regions/seg0", "/meshcat/groups/grasp1/intersection"} <= {
        c["path"] for c in cmds}
    cam = next(c for c in cmds if c["path"] == "/Cameras/default/rotated/<object>")
    target, eye = V.camera_view(run_nomotion)
    d = eye - target  # meshcat's camera frame is y-up: (x, y, z) world is (x, z, -y) there
    assert cam["property"] == "position" and np.allclose(cam["value"], [d[0], d[2], -d[1]])
    shift = next(c for c in cmds if c["path"] == "/meshcat" and c["type"] == "set_transform")
    assert np.allclose(np.reshape(shift["matrix"], (4, 4)).T[:3, 3], -target)


# ----------------------------------------------------------------- browser


@pytest.fixture(scope="module")
def motion_page(tmp_path_factory, run_motion):
    out = tmp_path_factory.mktemp("static")
    return V.write_static_html(out / "scene.html", run_motion), out


def _dark(img):
    """Dark neutral pixels: the Panda's black joint covers (nothing else in the scene is)."""
    return (img.max(axis=-1) < 0.25) & (np.ptp(img, axis=-1) < 0.06)


@needs_chromium
def test_static_page_renders_scene_and_robot(motion_page, run_motion):
    page, out = motion_page
    art = run_motion
    cmds = _page_commands(page.read_text())
    paths = {c["path"] for c in cmds}
    assert any(p.startswith("/meshcat/robot/visuals/panda_link") for p in paths)
    assert any(c["type"] == "set_animation" for c in cmds)

    # the viewer replayed every command, built the scene, and its animation put the
    # object where the trajectory has it in the middle of the first carry
    carry, i = _mid_carry(art)
    dom = browser.dump_dom(page.as_uri() + f"#t={carry:.3f}", out / "p0")
    attrs = dict(re.findall(r'data-regrasp-([a-z-]+)="([^"]*)"', dom))
    assert int(attrs["commands"]) == len(cmds) and attrs["failed"] == "0"
    assert set(attrs["nodes"].split(",")) >= {"table", "clouds", "regions", "groups", "object",
                                               "robot"}
    assert abs(float(attrs["animation-s"]) - art_duration(art)) < 0.1
    pos = np.array(json.loads(html.unescape(attrs["object-position"])))
    assert np.linalg.norm(pos - art.trajectory["object_pose"][i][:3, 3]) < 0.01
    assert np.linalg.norm(pos - art.object_poses[0][:3, 3]) > 0.02  # it did move

    img = browser.screenshot(page.as_uri() + "#t=0", out / "t0.png", out / "p1")
    assert img.shape == (800, 1280, 3)
    assert img.std() > 0.08                                     # not blank
    assert _yellow(img).mean() > 2e-4                           # grasping regions, yellow
    assert _red(img).mean() > 2e-4 and _green(img).mean() > 1e-4  # the two grasp groups
    assert _dark(img[140:]).mean() > 0.002                      # the robot (below the legend)


def art_duration(art):
    return art.trajectory["t"][-1] - art.trajectory["t"][0]


def _mid_carry(art):
    """Time (s) and sample index in the middle of the first carry phase."""
    tr = art.trajectory
    k = tr["phase_names"].index("carry")
    idx = np.flatnonzero(np.asarray(tr["phase"]) == k)
    i = int(idx[len(idx) // 2])
    return float(tr["t"][i]), i


def _listening(pid: int) -> list[str]:
    out = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True, check=True).stdout
    return [line.split()[3] for line in out.splitlines() if f"pid={pid}," in line]


@needs_chromium
def test_live_server_loopback_only_and_renders(tmp_path, run_motion):
    vis, url = V.serve(run_motion, port=7000, autoplay=False)
    proc = vis.window.server_proc
    try:
        assert url.startswith("http://127.0.0.1:") and url.endswith("/static/")
        addrs = _listening(proc.pid)
        assert len(addrs) == 2  # HTTP/websocket and ZMQ
        assert all(a.startswith("127.0.0.1:") for a in addrs), addrs
        # the server holds the whole scene (meshcat's own static export of its tree)
        served = vis.static_html()
        for p in ("/meshcat/regions/seg0", "/meshcat/groups/grasp1/intersection",
                  "/meshcat/robot/visuals/panda_link0_0"):
            assert base64.b64encode(p.encode()).decode()[:8] in served or p in served
        with browser.open_page(url, tmp_path / "p"):
            # meshcat renders the canvas after every earlier websocket message (the
            # scene, robot meshes included) was processed, and sends it back
            shot = vis.get_image().convert("RGB")
        shot.save(tmp_path / "live.png")
        img = np.asarray(shot, dtype=float) / 255.0
        assert img.shape[1] == browser.WINDOW[0] and img.std() > 0.08
        assert _yellow(img).mean() > 2e-4 and _red(img).mean() > 2e-4
        assert _dark(img).mean() > 0.002  # the robot
    finally:
        vis.close()
    assert proc.poll() is not None  # the server is gone
    assert _listening(proc.pid) == []


def test_static_page_of_a_real_run(tmp_path, repo):
    from regrasp_exec.executive import RunOptions, run_plan

    res = run_plan(repo / "plans" / "cheezit_pivot3.yaml", RunOptions(motion=False))
    art = res.artifacts
    page = V.write_static_html(tmp_path / "scene.html", art)
    cmds = _page_commands(page.read_text())
    paths = {c["path"] for c in cmds if c["type"] == "set_object"}
    assert {f"/meshcat/regions/seg{i}" for i in range(art.n_segments)} <= paths
    assert {f"/meshcat/groups/grasp{g}/intersection" for g in range(len(art.groups))} <= paths
    assert not any("/robot/" in p for p in paths)  # no motion, no robot
    cloud = next(c for c in cmds if c["path"] == "/meshcat/clouds/seg0")
    n_pts = len(cloud["object"]["geometries"][0]["data"]["attributes"]["position"]["array"].data) // 12
    assert n_pts == len(art.points_body)
