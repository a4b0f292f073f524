"""Obstacles: the plan's (environment.obstacles) and the camera's clutter, and the checks that
mind them: the collision scene, the hand check, the reach screen's hand test, the plan's own
object motion (object_sweep), the report and the independent trajectory check."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from regrasp_exec.exceptions import PlanError
from regrasp_exec.plan import load_plan, parse_plan

from ..conftest import REPO

CELL_PLAN = REPO / "plans" / "cell_cheezit_pivot3.yaml"
_BOX = "object: {shape: box, size: [0.1, 0.06, 0.1], mass: 0.3, pose: {xyz: [0.5, 0.0, 0.05]}}\n"


def _plan(tmp_path: Path, obstacles: str, motions: str = "  - slide: {direction: [1, 0, 0], "
          "distance: 0.1}\n", obj: str = _BOX) -> Path:
    p = tmp_path / "plan.yaml"
    p.write_text(obj + "environment:\n  table_height: 0.0\n  obstacles:\n" + obstacles
                 + "motions:\n" + motions)
    return p


def test_plan_obstacles_parse_to_their_shapes(tmp_path):
    import shutil

    shutil.copy(REPO / "plans" / "data" / "bin.stl", tmp_path / "bin.stl")
    p = _plan(tmp_path, "    - box: {size: [0.1, 0.08, 0.2], pose: {xyz: [0.7, 0.2, 0.1], "
              "rpy_deg: [0, 0, 30]}}\n"
              "    - cylinder: {radius: 0.04, height: 0.22, pose: {xyz: [0.45, -0.3, 0.11]}}\n"
              "    - mesh: {path: bin.stl, scale: 2.0, pose: {xyz: [0.3, 0.4, 0.0]}}\n")
    plan = load_plan(p)
    kinds = [o.kind for o in plan.environment.obstacles]
    assert kinds == ["box", "cylinder", "mesh"]
    box, cyl, mesh = plan.environment.obstacles
    assert box.size == (0.1, 0.08, 0.2) and math.isclose(box.pose.rpy[2], math.radians(30))
    assert cyl.size == (0.04, 0.22)
    assert mesh.mesh == (tmp_path / "bin.stl").resolve() and mesh.scale == 2.0
    from regrasp_exec.perception.obstacles import plan_obstacles

    obs = plan_obstacles(plan.environment.obstacles, str(p))
    import coal

    assert isinstance(obs[0].geometry, coal.Box) and isinstance(obs[1].geometry, coal.Cylinder)
    assert isinstance(obs[2].geometry, coal.BVHModelBase)
    # the bin is 0.16 x 0.12 x 0.08 m; scaled twice
    assert np.allclose(obs[2].size, (0.32, 0.24, 0.16), atol=1e-6)
    # containment: the box's centre is inside, a point 6 cm off along its rotated x is not
    c = np.array([0.7, 0.2, 0.1])
    x = np.array([math.cos(math.radians(30)), math.sin(math.radians(30)), 0.0])
    assert obs[0].contains(np.array([c, c + 0.04 * x, c + 0.06 * x])).tolist() == [True, True,
                                                                                      False]


def test_obstacle_overlapping_the_object_is_bad_input(tmp_path):
    from regrasp_exec.executive import check_plan

    p = _plan(tmp_path, "    - box: {size: [0.1, 0.1, 0.1], pose: {xyz: [0.58, 0.0, 0.05]}}\n")
    with pytest.raises(PlanError) as e:
        check_plan(p)
    assert "environment.obstacles[0].box" in str(e.value) and "overlap by 20.0 mm" in str(e.value)
    p = _plan(tmp_path, "    - cylinder: {radius: 0.1, height: 0.2, pose: {xyz: [0.0, 0.0, 0.1]}}\n")
    with pytest.raises(PlanError, match=r"environment.obstacles\[0\].cylinder.*base link"):
        check_plan(p)


def test_clutter_key_only_obstacles_or_ignore(tmp_path):
    text = ("object: {shape: cloud, cloud: scan.npy, mass: 0.3, clutter: walls}\n"
            "motions:\n  - pickup: {height: 0.1}\n")
    np.save(tmp_path / "scan.npy", np.random.default_rng(0).random((50, 3)))
    with pytest.raises(PlanError, match=r"object.clutter: one of obstacles, ignore"):
        parse_plan(__import__("yaml").safe_load(text), tmp_path / "plan.yaml")
    text = text.replace("walls", "ignore")
    assert parse_plan(__import__("yaml").safe_load(text),
                      tmp_path / "plan.yaml").object.clutter == "ignore"


def _stages(path):
    from regrasp_exec.executive import RunOptions
    from regrasp_exec.executive.grasp_stages import grasp_stages

    return grasp_stages(load_plan(path), RunOptions(), {})


def test_object_sweep_finds_where_a_slide_runs_into_a_box(tmp_path):
    """A 10 cm slide along +x of a box whose face is 5 cm from an obstacle: the first
    sample that overlaps by more than 0.1 mm is at 5.1 cm (1 mm samples), 51 %."""
    from regrasp_exec.collision.object_sweep import object_sweep_hit

    # object x in [0.45, 0.55]; obstacle x from 0.60
    st = _stages(_plan(tmp_path, "    - box: {size: [0.1, 0.3, 0.05], pose: {xyz: [0.65, 0.0, "
                                 "0.025]}}\n"))
    hit = object_sweep_hit(st.segments, st.obj.box.extents, st.obstacles, box_object=True)
    assert hit is not None and hit.segment == 0 and hit.obstacle.index == 0
    assert hit.samples == 100 and hit.fraction == pytest.approx(0.51, abs=1e-9)
    assert "segment 0 (slide) moves the object into obstacle 0 (box at [0.65, 0.00, 0.03])" \
        in hit.text and "at 51 %" in hit.text
    # the points of the object (its hull's vertices) find the same place
    pts = object_sweep_hit(st.segments, st.obj.box.extents, st.obstacles, box_object=False,
                           points_body=st.obj.points_body)
    assert pts is not None and pts.fraction == pytest.approx(0.51, abs=0.011)
    # 6 cm away instead of 5: it stops 1 cm short
    st = _stages(_plan(tmp_path, "    - box: {size: [0.1, 0.3, 0.05], pose: {xyz: [0.76, 0.0, "
                                 "0.025]}}\n"))
    assert object_sweep_hit(st.segments, st.obj.box.extents, st.obstacles,
                            box_object=True) is None


def test_pivot_into_an_obstacle_is_certified_with_exit_1(tmp_path, capsys):
    from regrasp_exec.cli import main

    plan = (REPO / "plans" / "cheezit_pivot3.yaml").read_text().replace(
        "  friction: {gripper: 0.4, table: 0.3}",
        "  friction: {gripper: 0.4, table: 0.3}\n  obstacles:\n"
        "    - box: {size: [0.10, 0.05, 0.10], pose: {xyz: [0.50, 0.14, 0.05]}}")
    p = tmp_path / "blocked.yaml"
    p.write_text(plan)
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out), "--no-motion"]) == 1
    rep = json.loads((out / "report.json").read_text())
    assert rep["feasible"] is False and rep["certified"] is True
    assert rep["certificate"].startswith("segment 0 (pivot) moves the object into obstacle 0 "
                                         "(box at [0.50, 0.14, 0.05])")
    assert rep["scene"]["obstacles"][0]["source"] == "plan environment.obstacles[0].box"


def test_scene_checks_mind_an_obstacle(panda):
    """A path through a pillar fails the dense check and the one-configuration check, naming
    the obstacle; the hand check finds the hand in it at the TCP pose alone."""
    import coal

    from regrasp_exec.collision import build_scene, check_path, config_checker
    from regrasp_exec.grasps.hand_check import hand_path_hit
    from regrasp_exec.perception.obstacles import Obstacle
    from regrasp_exec.plan.screws import box_vertices

    q = np.asarray(panda.spec.q_home, dtype=float)
    oMt = panda.tcp_pose(q)
    oMo = np.eye(4)
    oMo[:3, 3] = [oMt[0, 3], oMt[1, 3], 0.3]
    pillar = Obstacle(0, "box", oMo, (0.05, 0.05, 0.6), "test", coal.Box(0.05, 0.05, 0.6),
                      np.zeros((8, 3)))
    away = np.eye(4)
    away[:3, 3] = [0.5, -0.4, 0.05]
    corners = box_vertices(np.eye(4), [0.05, 0.05, 0.1])
    free = build_scene(panda, 0.0, corners)
    blocked = build_scene(panda, 0.0, corners, obstacles=(pillar,))
    assert check_path(free, q, 0.08, away, held=False, object_table_allowed=True).ok
    rep = check_path(blocked, q, 0.08, away, held=False, object_table_allowed=True)
    assert not rep.ok and "obstacle0" in rep.failure.detail
    assert config_checker(free, 0.08, away, False, True)(q)
    assert not config_checker(blocked, 0.08, away, False, True)(q)
    assert hand_path_hit(free, oMt[None], 0.08, away, 0.003, "approach") is None
    hit = hand_path_hit(blocked, oMt[None], 0.08, away, 0.003, "approach")
    assert hit is not None and "obstacle0" in hit.detail


def test_reach_screen_hand_inside_an_obstacle(panda):
    from regrasp_exec.grasps.grasp_screen import hand_clears_obstacles
    from regrasp_exec.grasps.reach import hand_points
    from regrasp_exec.perception.obstacles import plan_obstacles
    from regrasp_exec.plan import ObstacleSpec, PoseSpec

    hand = hand_points(panda, 0.06)
    ob = plan_obstacles([ObstacleSpec("box", "x", PoseSpec((0.5, 0.0, 0.1)), (0.1, 0.1, 0.04))],
                        "x")
    poses = np.tile(np.eye(4), (2, 1, 1))
    poses[0, :3, 3] = [0.5, 0.0, 0.1]  # the TCP in the box: the fingers are in it
    poses[1, :3, 3] = [0.5, 0.5, 0.1]
    assert hand_clears_obstacles(hand, poses, ob).tolist() == [False, True]


@pytest.fixture(scope="module")
def cell_run(tmp_path_factory):
    from regrasp_exec.executive import run_plan, write_outputs

    out = tmp_path_factory.mktemp("cell")
    result = run_plan(CELL_PLAN)
    write_outputs(result, out)
    return result, out


def test_cell_plan_is_feasible_and_clear_by_the_independent_check(cell_run):
    from ..trajectory_check import check_trajectory, load_run

    result, out = cell_run
    assert result.feasible, result.report["reason"]
    report, traj = load_run(out)
    n = len(load_plan(CELL_PLAN).environment.obstacles)
    assert len(report["scene"]["obstacles"]) == n >= 3
    check = check_trajectory(report, traj, parts=("collision",))
    assert check.ok, check.summary()
    assert check.obstacles == n and check.min_obstacle_clearance > 0.0
    # the report's figure (every 10th sample) is no smaller than the check's (denser)
    assert report["scene"]["min_clearance"]["distance"] >= check.min_obstacle_clearance - 1e-3
    phases = report["motion"]["phases"]
    assert all(p["obstacle_clearance"]["distance"] > 0 for p in phases)


def test_trajectory_check_sees_an_obstacle_in_the_way(cell_run):
    """The independent check fails the same trajectory when the plan file puts a box where
    the arm passes (the check reads the plan again, it does not trust the report)."""
    from ..trajectory_check import build_world, check_trajectory, load_run

    _, out = cell_run
    report, traj = load_run(out)
    world = build_world(report)
    import coal

    from ..trajectory_check import _tf, tcp_poses

    M = tcp_poses(world, traj["q"][len(traj["q"]) // 2][None])[0]
    wall = ("test wall", coal.Box(0.05, 0.05, 0.05), _tf(M))
    import dataclasses

    check = check_trajectory(report, traj, world=dataclasses.replace(
        world, obstacles=world.obstacles + (wall,)), parts=("collision",))
    assert not check.ok and any("test wall" in f for f in check.failures)


def test_physics_check_includes_the_obstacles(cell_run):
    """MuJoCo gets the obstacles as static bodies: the planned run touches none of them; a
    box added where the hand passes mid-run is touched, and the run fails (cause
    ``obstacle``, or another failure first with the contact in its detail)."""
    import copy

    from regrasp_exec.physics.simulate import simulate

    from ..trajectory_check import build_world, load_run, tcp_poses

    _, out = cell_run
    report, traj = load_run(out)
    sim = simulate(report, traj)
    assert sim.ok, sim.detail
    M = tcp_poses(build_world(report), traj["q"][len(traj["q"]) // 3][None])[0]
    blocked = copy.deepcopy(report)
    blocked["scene"]["obstacles"].append(
        {"index": 9, "kind": "box", "name": "test box", "source": "test",
         "pose": {"xyz": M[:3, 3].tolist(), "rpy_deg": [0, 0, 0]}, "size": [0.06, 0.06, 0.06]})
    hit = simulate(blocked, traj)
    assert not hit.ok
    assert hit.cause == "obstacle" or "test box" in hit.detail, hit.detail


def test_plan_obstacle_at_the_robots_home_is_bad_input(tmp_path, panda):
    """The motion starts at the robot's home configuration: a plan obstacle where the hand is
    there is an error naming the obstacle and the link, before any planning."""
    from regrasp_exec.executive import check_plan

    c = panda.tcp_pose(np.asarray(panda.spec.q_home, dtype=float))[:3, 3]
    xyz = ", ".join(f"{v:.3f}" for v in c)
    p = _plan(tmp_path, f"    - box: {{size: [0.12, 0.12, 0.12], pose: {{xyz: [{xyz}]}}}}\n"
              "    - box: {size: [0.05, 0.05, 0.05], pose: {xyz: [0.8, 0.4, 0.025]}}\n")
    with pytest.raises(PlanError) as e:
        check_plan(p)
    msg = str(e.value)
    assert "environment.obstacles[0].box" in msg and "home configuration" in msg
    assert "link panda_" in msg
    # 15 cm in front of the fingers it is clear of the robot
    p = _plan(tmp_path, f"    - box: {{size: [0.12, 0.12, 0.12], pose: {{xyz: [{c[0] + 0.15:.3f}, "
              f"{c[1]:.3f}, {c[2]:.3f}]}}}}\n")
    check_plan(p)


def test_stray_points_flying_pixels_and_the_objects_edge_are_not_obstacles():
    from regrasp_exec.perception.scene import STRAY_CELL, STRAY_OBJECT_MARGIN, stray_points

    rng = np.random.default_rng(3)
    obj = rng.uniform([0.45, -0.03, 0.0], [0.55, 0.03, 0.1], (500, 3))
    pole = np.column_stack([np.full(150, 0.705), np.full(150, 0.205),
                            (np.arange(150) + 0.5) * 0.002])  # 5 points per 1 cm cell
    lone = np.array([[0.3, 0.3, 0.2], [0.3, -0.3, 0.25], [0.8, 0.0, 0.1]])  # one per cell
    edge = obj[:20] + [0.0, 0.0, 0.5 * STRAY_OBJECT_MARGIN]  # within the margin of the object
    pts, counts = stray_points(np.vstack([pole, lone, edge]), obj)
    assert counts["near_object"] >= 20 and counts["sparse"] == 3
    assert len(pts) == 150 and np.allclose(np.sort(pts[:, 2]), np.sort(pole[:, 2]))
    assert counts["cells"] == len(np.unique(np.floor(pole / STRAY_CELL), axis=0))


@pytest.fixture(scope="module")
def stray_scene(tmp_path_factory, panda):
    """A camera scene with the object, a box standing beside it, a shelf board above the table
    (35 cm up) and a box where the robot's hand is at home (as a camera sees the arm)."""
    import importlib.util
    import sys

    import yaml

    from regrasp_exec.executive.grasp_stages import cell_obstacles, object_geometry
    from regrasp_exec.perception import camera
    from regrasp_exec.plan.parse import matrix_to_rpy

    spec = importlib.util.spec_from_file_location("make_scene", REPO / "tools" / "make_scene.py")
    ms = importlib.util.module_from_spec(spec)
    sys.modules["make_scene"] = ms
    spec.loader.exec_module(ms)
    hand = panda.tcp_pose(np.asarray(panda.spec.q_home, dtype=float))[:3, 3] + [0, 0, 0.05]
    parts = {"standing": ((0.10, 0.08, 0.12), ms.pose((0.52, -0.42, 0.06), 25.0)),
             "shelf": ((0.30, 0.20, 0.01), ms.pose((0.55, 0.40, 0.35), 0.0)),
             "at_hand": ((0.06, 0.06, 0.06), ms.pose(tuple(hand), 0.0))}
    centre = (0.5, -0.15, 0.105)
    sc = ms.Scene("box", (0.158, 0.06, 0.21), ms.pose(centre, 90.0),
                  clutter=tuple(parts.values()))
    raw = ms.raw_scene(sc, (1.15, 0.2, 0.75), (0.42, -0.05, 0.25), noise=0.001, seed=1)
    assert min(int((raw.mesh == i).sum()) for i in range(5)) > 300  # all in view
    world = camera.backproject(raw.depth, raw.intr) @ raw.oMcam[:3, :3].T + raw.oMcam[:3, 3]
    seen = {name: world.reshape(-1, 3)[raw.mesh.ravel() == 2 + k]
            for k, name in enumerate(parts)}
    tmp = tmp_path_factory.mktemp("stray")
    np.save(tmp / "raw.npy", raw.points_cam)
    rpy = np.degrees(matrix_to_rpy(raw.oMcam[:3, :3]))
    doc = {"name": "stray", "robot": "panda",
           "object": {"shape": "cloud", "mass": 0.4, "cloud": "raw.npy", "near": list(centre),
                      "camera_pose": {"xyz": [float(v) for v in raw.oMcam[:3, 3]],
                                      "rpy_deg": [float(v) for v in rpy]}},
           "motions": [{"pivot": {"edge": "+y"}}]}
    (tmp / "plan.yaml").write_text(yaml.safe_dump(doc))
    plan = load_plan(tmp / "plan.yaml")
    obj, _ = object_geometry(plan)
    removed: list = []
    return parts, seen, obj, cell_obstacles(plan, obj, removed), removed, tmp / "plan.yaml"


def test_camera_clutter_standing_floating_and_the_robot_itself(stray_scene):
    """A cluster standing on the table is its hull from the table up; a shelf board above the
    table is no hull down to the table but cells of its points (the octree); what the camera
    saw of the robot at its home configuration is left out, and the report says why."""
    parts, seen, obj, obs, removed, _ = stray_scene
    kinds = [o.kind for o in obs]
    assert kinds.count("hull") == 1 and kinds.count("octree") == 1
    hull, tree = obs[kinds.index("hull")], obs[kinds.index("octree")]
    assert hull.contains(parts["standing"][1][:3, 3][None]).all()
    # the shelf's points are in the octree's cells, the space under the shelf is not
    assert tree.contains(seen["shelf"]).mean() > 0.95
    below = seen["shelf"] - [0.0, 0.0, 0.1]
    assert not tree.contains(below).any() and not hull.contains(below).any()
    # the object's own points are in no obstacle
    assert not any(o.contains(obj.points_world).any() for o in obs)
    # the box at the hand: left out as the robot itself
    assert not any(o.contains(seen["at_hand"]).any() for o in obs)
    assert len(removed) == 1 and "the robot itself" in removed[0]["reason"]
    assert [o.index for o in obs] == list(range(len(obs)))


def test_camera_octree_run_is_clear_by_the_independent_check_and_in_physics(stray_scene,
                                                                            tmp_path):
    """The plan of that scene: feasible, its trajectory clear of the standing box's hull and of
    the shelf's cells by the independent check (its own coal mesh of the report's cells), and
    MuJoCo (one box per cell) sees no contact with them."""
    from regrasp_exec.executive import run_plan, write_outputs
    from regrasp_exec.physics.simulate import simulate

    from ..trajectory_check import check_trajectory, load_run

    result = run_plan(stray_scene[-1])
    assert result.feasible, result.report["reason"]
    write_outputs(result, tmp_path)
    report, traj = load_run(tmp_path)
    assert [o["kind"] for o in report["scene"]["obstacles"]] == ["hull", "octree"]
    assert len(report["scene"]["removed"]) == 1
    check = check_trajectory(report, traj, parts=("collision",))
    assert check.ok, check.summary()
    assert check.obstacles == 2 and check.min_obstacle_clearance > 0.0
    sim = simulate(report, traj)
    assert sim.cause != "obstacle", sim.detail


_TUNNEL = ("    - box: {size: [0.4, 0.05, 0.16], pose: {xyz: [0.55, 0.06, 0.08]}}\n"
           "    - box: {size: [0.4, 0.05, 0.16], pose: {xyz: [0.55, -0.06, 0.08]}}\n"
           "    - box: {size: [0.4, 0.17, 0.05], pose: {xyz: [0.55, 0.0, 0.13]}}\n")


def test_a_slide_through_a_tunnel_no_hand_fits_is_certified_by_the_obstacles(tmp_path):
    """The box slides 10 cm along a tunnel 5 mm wider than it on each side and 5 mm above it:
    the object is clear (no object-sweep certificate), but no hand fits. The free-angle check
    rules every contact pair, sign and bin out by the bounds (the hand within the margin of
    a wall or the roof at every angle of the bin), and says which obstacles; the same slide
    without the tunnel is not certified (grasps follow it)."""
    from regrasp_exec.executive.pipeline import object_sweep
    from regrasp_exec.motion.certificates import certify_run

    st = _stages(_plan(tmp_path, _TUNNEL))
    assert len(st.obstacles) == 3 and object_sweep(st) is None
    out = certify_run(st, None)
    assert out.text is not None and out.text.startswith("no grasp can follow segment 0 (slide)")
    assert "within 3 mm of one of the 3 obstacles (obstacle 0 (box at [0.55, 0.06, 0.08])" \
        in out.text
    search = out.check["searches"][0]
    assert search["left"] == 0 and search["ruled_out_by_bounds"] == 2 * search["contact_pairs"]
    bare = tmp_path / "bare.yaml"
    bare.write_text(_BOX + "environment: {table_height: 0.0}\nmotions:\n"
                    "  - slide: {direction: [1, 0, 0], distance: 0.1}\n")
    out = certify_run(_stages(bare), None)
    assert out.text is None
