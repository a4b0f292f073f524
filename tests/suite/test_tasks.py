"""Random task suites (regrasp_exec.suite.tasks): deterministic, valid, within the stated ranges."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from regrasp_exec.executive import check_plan
from regrasp_exec.perception.point_cloud import build_object
from regrasp_exec.plan.parse import parse_plan
from regrasp_exec.plan.screws import plan_segments
from regrasp_exec.suite import tasks as T

TOL = 1e-3  # rounding of the written numbers (mm, 0.1 deg)


@pytest.fixture(scope="module")
def suite60():
    return T.make_tasks(60, seed=7)


@pytest.fixture(scope="module")
def suite200():
    return T.make_tasks(200, seed=1)


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.glob("*.yaml"))}


def test_same_seed_same_files_byte_for_byte(tmp_path):
    for name, seed in (("a", 5), ("b", 5), ("c", 6)):
        T.write_tasks(8, seed, tmp_path / name)
    a, b, c = (_files(tmp_path / name) for name in "abc")
    assert len(a) == 8 and a == b
    assert a != c and set(a.values()).isdisjoint(c.values())


def test_a_task_does_not_depend_on_the_suite_size(suite60):
    few = T.make_tasks(5, seed=7)
    assert [T.task_yaml(t) for t in few] == [T.task_yaml(t) for t in suite60[:5]]
    assert T.random_tasks(5, seed=7) == [t.plan for t in suite60[:5]]


def test_file_names_say_kind_shape_and_skeleton(tmp_path):
    paths = T.write_tasks(6, 2, tmp_path)
    for i, (p, t) in enumerate(zip(paths, T.make_tasks(6, 2))):
        assert p.name == t.file_name and p.name.startswith(f"t{i:04d}_")
        kind, shape = t.kind.split()[:2]
        assert f"_{kind}_{shape}_" in p.name and t.skeleton.replace("-", "_") in p.name


def test_every_generated_plan_passes_check_plan(suite60):
    for t in suite60:
        plan = check_plan(parse_plan(t.plan, Path(t.file_name)))
        assert plan.name == t.name and len(plan.motions) == len(t.motions)
        assert T.rejection(t.plan) is None


def test_rejected_draws_are_caught():
    good = T.make_tasks(1, seed=3)[0].plan
    far = {**good, "object": {**good["object"], "pose": {"xyz": [0.95, 0.0, 0.2],
                                                         "rpy_deg": [0, 0, 0]}}}
    assert "out of reach" in T.rejection(far) or "check_plan" in T.rejection(far)
    # A 90 deg pivot that puts the CheezIt's only grip faces (body y) on the table.
    onto_grip = {"name": "onto-grip-face", "robot": "panda",
                 "object": {"shape": "box", "size": [0.158, 0.06, 0.21], "mass": 0.411,
                            "pose": {"xyz": [0.5, 0.0, 0.105], "rpy_deg": [0, 0, 0]}},
                 "environment": {"table_height": 0.0},
                 "motions": [{"pivot": {"edge": "+y", "angle_deg": 90}}]}
    assert "no grip faces" in T.rejection(onto_grip)
    tilt = {**onto_grip, "motions": [{"pivot": {"edge": "+y", "angle_deg": 45}},
                                     {"slide": {"direction": [1, 0, 0], "distance": 0.05}},
                                     {"pivot": {"edge": "+x", "angle_deg": 90}}]}
    assert "check_plan" in T.rejection(tilt)  # a pivot of a box left on its edge


def _kind(t) -> T.ObjectKind | None:
    return None if "real scan" in t.kind else T.KINDS[t.kind.split()[0]]


def test_objects_sizes_and_masses(suite60):
    lo, hi = T.SIZE_SCALE
    for t in suite60:
        o, k = t.plan["object"], _kind(t)
        if k is None:
            assert o["shape"] == "cloud" and Path(o["cloud"]).is_file()
            assert "pose" not in o and "size" not in o
            continue
        assert o["shape"] == k.shape and ("scan" in o) == t.kind.endswith(" scan")
        scale = np.array(o["size"]) / np.array(k.size)
        assert np.all(scale >= lo - TOL) and np.all(scale <= hi + TOL), (t.name, scale)
        if k.shape == "cylinder":
            assert 2 * o["size"][0] <= T.MAX_GRIP + 1e-9
            volume = scale[0] ** 2 * scale[1]
        else:
            assert min(o["size"]) <= T.MAX_GRIP + 1e-9
            volume = np.prod(scale)
        assert o["mass"] == pytest.approx(k.mass * volume, abs=2e-3)


def test_poses_in_the_band_upright_any_yaw(suite200):
    yaws = []
    for t in suite200:
        o = t.plan["object"]
        if o["shape"] == "cloud":
            continue
        x, y, z = o["pose"]["xyz"]
        roll, pitch, yaw = o["pose"]["rpy_deg"]
        height = o["size"][-1]
        assert T.X_RANGE[0] <= x <= T.X_RANGE[1] and abs(y) <= T.Y_MAX
        assert roll == pitch == 0 and z == pytest.approx(height / 2, abs=1e-4)
        assert 0 <= yaw < 360
        yaws.append(yaw)
    # any yaw: every quadrant is used
    assert set(np.floor(np.array(yaws) / 90).astype(int)) == {0, 1, 2, 3}


def test_motion_parameters_in_range(suite60):
    for t in suite60:
        plan = parse_plan(t.plan, Path(t.file_name))
        obj = build_object(plan.object, plan.environment.table_height)
        segs = plan_segments(plan.motions, obj.box.oMb, obj.box.extents, obj.table_height)
        kinds = [m.kind for m in plan.motions]
        assert kinds == [k if k != "pour" else "screw" for k in t.motions]
        for i, (m, seg) in enumerate(zip(plan.motions, segs)):
            if m.kind == "pivot":
                assert m.edge in ("+x", "-x", "+y", "-y")
                assert math.radians(45) - 1e-9 <= m.angle <= math.radians(90) + 1e-9
                if m.angle < math.radians(89.5):  # left on an edge: only a lift may follow
                    assert kinds[i + 1:] in ([], ["pickup"])
            elif m.kind in ("slide", "pickup"):
                d = m.distance if m.kind == "slide" else m.height
                assert T.DISTANCE[0] - TOL <= d <= T.DISTANCE[1] + TOL
                if m.kind == "slide":
                    assert m.direction[2] == 0.0
            else:  # a pour: after a lift, about a horizontal line through the top edge
                assert kinds[i - 1] == "pickup" and i == len(kinds) - 1
                assert abs(m.axis[2]) < 1e-9 and m.pitch == 0.0
                assert 60 - 1e-6 <= math.degrees(m.angle) <= 110 + 1e-6
                M = seg.start_pose
                p_body = M[:3, :3].T @ (np.array(m.point) - M[:3, 3])
                up = int(np.argmax(np.abs(M[2, :3])))
                half = obj.box.extents / 2
                assert abs(p_body[up]) == pytest.approx(half[up], abs=2e-4)  # on the top face
                a, b = (k for k in range(3) if k != up)
                if t.kind.startswith("pringles"):  # on the rim
                    assert np.hypot(p_body[a], p_body[b]) == pytest.approx(
                        (half[a] + half[b]) / 2, abs=2e-4)
                else:  # at the middle of a top edge
                    edge = sorted([abs(p_body[a]) / half[a], abs(p_body[b]) / half[b]])
                    assert edge == pytest.approx([0.0, 1.0], abs=5e-3)


def test_every_skeleton_and_kind_appears_in_200_tasks(suite200):
    skeletons = Counter(t.skeleton for t in suite200)
    assert set(skeletons) == set(T.SKELETONS)
    kinds = Counter(t.kind.split()[0] for t in suite200)
    assert set(kinds) == set(T.KINDS)
    scans = sum(t.kind.endswith(" scan") and "real" not in t.kind for t in suite200)
    synthetic = sum("real" not in t.kind for t in suite200)
    assert 0.2 < scans / synthetic < 0.45  # about a third
    mixes = [t for t in suite200 if t.skeleton.startswith("mix")]
    assert {len(t.motions) for t in mixes} == {4, 5}
    assert {"pivot", "slide", "pickup", "pour"} <= {m for t in mixes for m in t.motions}
    if T._real_scans():
        assert any("real scan" in t.kind for t in suite200)


def test_without_the_real_scans_the_other_tasks_stay(monkeypatch, tmp_path, suite60):
    monkeypatch.setattr(T, "REAL_SCANS_DIR", tmp_path)
    alone = T.make_tasks(20, seed=7)
    assert all(t.plan["object"]["shape"] != "cloud" for t in alone)
    same = [a.plan == b.plan for a, b in zip(alone, suite60) if "real" not in b.kind]
    assert same and all(same)


def test_cli_writes_the_suite(tmp_path, capsys):
    from regrasp_exec.cli import main

    assert main(["tasks", "3", "--seed", "5", "-o", str(tmp_path / "s")]) == 0
    assert "3 tasks (seed 5)" in capsys.readouterr().out
    T.write_tasks(3, 5, tmp_path / "api")
    assert _files(tmp_path / "s") == _files(tmp_path / "api")
    assert main(["tasks", "0", "-o", str(tmp_path / "none")]) == 2


def test_clutter_is_seeded_around_the_object_and_leaves_the_task_as_it_was():
    """--clutter K: K obstacles per task, the same every time, the task itself unchanged;
    none overlaps the object's start footprint or another one (their footprint circles),
    none is nearer the robot's base axis than BASE_CLEARANCE; each parses as a plan."""
    plain = T.make_tasks(4, 3)
    a, b = T.make_tasks(4, 3, clutter=3), T.make_tasks(4, 3, clutter=3)
    assert [t.plan for t in a] == [t.plan for t in b]
    for t0, t in zip(plain, a):
        assert t.plan["motions"] == t0.plan["motions"] and t.plan["object"] == t0.plan["object"]
        obs = t.plan["environment"]["obstacles"]
        assert len(obs) == 3
        circles = []
        for entry in obs:
            ((kind, p),) = entry.items()
            r = 0.5 * float(np.hypot(*p["size"][:2])) if kind == "box" else p["radius"]
            c = np.array(p["pose"]["xyz"][:2])
            assert np.hypot(*c) >= T.BASE_CLEARANCE + r - 1e-9
            circles.append((c, r))
        for i, (c, r) in enumerate(circles):
            for q, rq in circles[:i]:
                assert np.linalg.norm(c - q) >= r + rq + T.CLUTTER_GAP - 1e-3
        check_plan(parse_plan(t.plan, Path(t.file_name)))


def test_a_folder_of_tasks_with_a_real_scan_runs_where_it_is_moved(tmp_path, suite60):
    import shutil

    from regrasp_exec.plan.parse import load_plan

    real = [t for t in suite60 if "real scan" in t.kind]
    if not T._real_scans():
        pytest.skip("the real scans are not in this checkout")
    assert real, "seed 7 draws a real scan among 60 tasks"
    (p,) = T.save_tasks(real[:1], tmp_path / "a", 7)
    text = p.read_text()
    assert str(T.REAL_SCANS_DIR) not in text  # no path into the generator's checkout
    shutil.move(str(tmp_path / "a"), str(tmp_path / "b"))
    plan = load_plan(tmp_path / "b" / p.name)
    cloud = Path(plan.object.cloud)
    assert cloud.is_relative_to(tmp_path / "b") and cloud.is_file()
    src = Path(real[0].plan["object"]["cloud"])
    assert cloud.read_bytes() == src.read_bytes()
    assert (cloud.parent / "LICENSE").is_file()  # the scans' licence travels with them
