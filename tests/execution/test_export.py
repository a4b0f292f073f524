"""Tests of regrasp_exec.execution.export: the ROS 2 and CSV exports, read back against trajectory.npz.

The files are read here as a robot's controller would (the CSV by its column names, the
YAML as ROS messages), not only with the module's own readers.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from regrasp_exec.cli import main
from regrasp_exec.exceptions import InputError
from regrasp_exec.execution.export import export_dir, read_csv, read_ros2
from regrasp_exec.report.write import json_safe

from ..conftest import REPO

PLAN = REPO / "plans" / "cheezit_pivot3.yaml"  # two grasps: close, open, close again


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from regrasp_exec.executive import RunOptions, run_plan

    result = run_plan(PLAN, RunOptions())
    assert result.feasible
    out = tmp_path_factory.mktemp("export")
    (out / "report.json").write_text(json.dumps(json_safe(result.report)))
    np.savez_compressed(out / "trajectory.npz", **{k: result.trajectory[k] for k in
                                                    ("t", "q", "gripper", "phase", "object_pose")})
    with np.load(out / "trajectory.npz") as z:
        return result, out, {k: z[k] for k in z.files}


def _csv_columns(path) -> dict:
    """The CSV export read as a control loop would, by its header names (the module
    docstring's format), with this file's own reader, not export.read_csv."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    names = [f"panda_joint{j}" for j in range(1, 8)]

    def col(key, kind=float):
        return np.array([kind(r[key]) for r in rows])

    return {"t": col("t"), "q": np.stack([col(n) for n in names], axis=1),
            "qd": np.stack([col(f"d_{n}") for n in names], axis=1),
            "qdd": np.stack([col(f"dd_{n}") for n in names], axis=1),
            "gripper": col("gripper_width"), "gripper_force": col("gripper_force"),
            "phase": col("phase", int), "phase_name": [r["phase_name"] for r in rows],
            "joint_names": [k for k in rows[0] if k in names]}


def _ros2_points(path) -> dict:
    """The arm's points of the ROS 2 export, read as a trajectory_msgs/JointTrajectory
    (time_from_start = sec + nanosec * 1e-9 after the step's start), with this file's own
    reader, not export.read_ros2."""
    doc = yaml.safe_load(Path(path).read_text())
    out = {"t": [], "q": [], "qd": [], "qdd": [], "phase": [], "stretch": []}
    for step in doc["steps"]:
        if step["kind"] != "trajectory":
            continue
        assert step["trajectory"]["joint_names"] == doc["joint_names"]
        for p, pid in zip(step["trajectory"]["points"], step["point_phase_indices"]):
            d = p["time_from_start"]
            assert 0 <= d["nanosec"] < 1_000_000_000
            out["t"].append(step["start_time_s"] + d["sec"] + d["nanosec"] / 1e9)
            out["q"].append(p["positions"])
            out["qd"].append(p["velocities"])
            out["qdd"].append(p["accelerations"])
            out["phase"].append(pid)
            out["stretch"].append(step["step"])
    return {k: np.array(v) for k, v in out.items()} | {"joint_names": doc["joint_names"],
                                                         "steps": doc["steps"]}


def _spans(phase):
    cut = np.concatenate([[0], np.flatnonzero(np.diff(phase)) + 1, [len(phase)]])
    return list(zip(phase[cut[:-1]], cut[:-1], cut[1:]))


def test_csv_reads_back_as_the_trajectory(run, panda_spec):
    result, out, npz = run
    path = export_dir(out, "csv")
    back = _csv_columns(path)
    api = read_csv(path)  # the module's reader gives the same
    for key in ("t", "q", "qd", "qdd", "gripper", "gripper_force", "phase"):
        np.testing.assert_array_equal(api[key], back[key], err_msg=key)
    assert api["phase_name"] == back["phase_name"] and api["joint_names"] == back["joint_names"]
    for key in ("t", "q", "gripper", "phase"):
        assert np.array_equal(back[key], npz[key]), key  # exact: shortest round-trip floats
    assert back["joint_names"] == list(panda_spec.arm_joints)
    names = [p["name"] for p in result.report["motion"]["phases"]]
    assert back["phase_name"] == [names[i] for i in npz["phase"]]
    inner = slice(1, -1)
    assert np.allclose(back["qd"][inner], np.gradient(npz["q"], 1e-3, axis=0)[inner])
    assert not back["qd"][[0, -1]].any() and not back["qdd"][[0, -1]].any()  # at rest
    grasp = back["gripper_force"] > 0
    assert set(back["gripper_force"][grasp]) == {panda_spec.gripper.grasp_force}
    carry = np.isin(npz["phase"], [i for i, n in enumerate(names) if n == "carry"])
    assert grasp[carry].all() and not grasp[npz["phase"] == 0].any()


def test_ros2_reads_back_as_the_trajectory(run, panda_spec):
    """One JointTrajectory per stretch of arm motion between gripper steps (not per
    phase), each starting and ending at rest; the gripper steps as franka_msgs goals; the
    move to the start first. Read back with PyYAML."""
    result, out, npz = run
    path = export_dir(out, "ros2")
    back = _ros2_points(path)
    api = read_ros2(path)  # the module's reader gives the same
    assert yaml.safe_load(path.read_text()) == api["doc"]
    np.testing.assert_allclose(api["t"], back["t"], rtol=0, atol=1e-12)
    for key in ("q", "qd", "qdd", "phase", "stretch"):
        np.testing.assert_array_equal(api[key], back[key], err_msg=key)
    phases = result.report["motion"]["phases"]
    names = [p["name"] for p in phases]
    assert back["joint_names"] == list(panda_spec.arm_joints)
    steps = back["steps"]
    assert steps[0]["kind"] == "move_to_start"
    assert steps[0]["joint_positions"] == npz["q"][0].tolist()
    # trajectories and gripper steps alternate; every phase is in exactly one step
    kinds = [s["kind"] for s in steps[1:]]
    assert all(a != b for a, b in zip(kinds, kinds[1:])) and kinds[0] == "trajectory"
    covered = [i for s in steps[1:] for i in (s["phase_indices"] if s["kind"] == "trajectory"
                                               else [s["phase_index"]])]
    assert covered == list(range(len(phases)))
    gripper = [s for s in steps if s["kind"] == "gripper"]
    assert [names[s["phase_index"]] for s in gripper] == [n for n in names if n in ("close", "open")]
    assert any(len(s["phases"]) > 1 for s in steps if s["kind"] == "trajectory")  # not per phase
    for s in steps:
        if s["kind"] != "trajectory":
            continue
        pts = s["trajectory"]["points"]
        assert s["trajectory"]["joint_names"] == list(panda_spec.arm_joints)
        for p in (pts[0], pts[-1]):  # at rest at both ends: the controller's default takes it
            assert not any(p["velocities"]) and not any(p["accelerations"])
        assert s["ends_at_rest"] and s["allow_nonzero_velocity_at_trajectory_end"] is False
    for s, g in zip([s for s in gripper if s["action"] == "franka_msgs/action/Grasp"],
                    result.report["motion"]["grasps_executed"]):
        goal = s["goal"]
        assert goal["width"] == pytest.approx(g["width"]) and goal["force"] == panda_spec.gripper.grasp_force
        assert goal["epsilon"]["inner"] > 0 and goal["epsilon"]["outer"] > 0
    for s in gripper:
        if s["action"] == "franka_msgs/action/Move":
            assert set(s["goal"]) == {"width", "speed"}
    k = np.round(back["t"] * 1000).astype(int)
    assert np.allclose(back["t"], npz["t"][k], atol=1e-9)
    assert np.array_equal(back["q"], npz["q"][k]) and np.array_equal(back["phase"], npz["phase"][k])
    for st in np.unique(back["stretch"]):  # each stretch's points: every 10 samples, to its end
        mine = k[back["stretch"] == st]
        assert (np.diff(mine) <= 10).all() and (np.diff(mine) > 0).all()
    # what a joint_trajectory_controller executes (quintic through position, velocity and
    # acceleration at each 10 ms point) is the 1 kHz trajectory within 0.1 mrad
    worst = 0.0
    for i in np.flatnonzero(back["stretch"][1:] == back["stretch"][:-1]):
        h = back["t"][i + 1] - back["t"][i]
        ks = np.arange(k[i], k[i + 1] + 1)
        s = ((npz["t"][ks] - back["t"][i]) / h)[:, None]
        p0, v0, a0 = back["q"][i], back["qd"][i] * h, back["qdd"][i] * h * h
        p1, v1, a1 = back["q"][i + 1], back["qd"][i + 1] * h, back["qdd"][i + 1] * h * h
        q = ((1 - 10 * s**3 + 15 * s**4 - 6 * s**5) * p0 + (s - 6 * s**3 + 8 * s**4 - 3 * s**5) * v0
             + (0.5 * s**2 - 1.5 * s**3 + 1.5 * s**4 - 0.5 * s**5) * a0
             + (10 * s**3 - 15 * s**4 + 6 * s**5) * p1 + (-4 * s**3 + 7 * s**4 - 3 * s**5) * v1
             + (0.5 * s**3 - s**4 + 0.5 * s**5) * a1)
        worst = max(worst, float(np.abs(q - npz["q"][ks]).max()))
    assert worst < 1e-4


def test_cli_export_and_bad_input(run, tmp_path, capsys):
    _, out, _ = run
    target = tmp_path / "franka.csv"
    assert main(["export", str(out), "--format", "csv", "-o", str(target)]) == 0
    assert target.is_file() and "csv export" in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        main(["export", str(out), "--format", "urdf"])
    assert e.value.code == 2
    assert main(["export", str(tmp_path), "--format", "ros2"]) == 2
    with pytest.raises(InputError, match="stride"):
        export_dir(out, "ros2", tmp_path / "x.yaml", stride=0)


def test_ros2_gripper_moves_alongside_the_trajectory(run):
    """The fingers close most of the way while approaching and open on while retreating:
    the stretch carries such a move (a Move goal sent at its time in the trajectory, to
    where the opening comes to rest), and the close that follows an approach starts
    within 2 mm of the grasp width."""
    result, out, npz = run
    back = _ros2_points(export_dir(out, "ros2"))
    phases = result.report["motion"]["phases"]
    w = npz["gripper"]
    moves = [(s, m) for s in back["steps"] if s["kind"] == "trajectory" for m in s["gripper_moves"]]
    assert len(moves) >= 2
    static = np.isin(npz["phase"], [i for i, p in enumerate(phases) if p["name"] in ("close", "open")])
    for s, m in moves:
        assert m["action"] == "franka_msgs/action/Move" and 0.0 < m["goal"]["speed"] <= 0.1 + 1e-9
        k = int(round((s["start_time_s"] + m["time_from_start_s"]) * 1000))
        assert w[k + 1] != w[k]  # the fingers start moving there
        stop = (np.diff(w) == 0.0) | static[1:]
        end = k + 1 + int(np.flatnonzero(stop[k + 1:])[0])
        # (within 1 um: the stretch's move ends at its last sample, the gripper step's
        # first, where the planned opening may still change by a micrometre)
        assert m["goal"]["width"] == pytest.approx(w[end], abs=2e-6)
    for i, p in enumerate(phases):
        if p["name"] == "close":
            first = int(np.flatnonzero(npz["phase"] == i)[0])
            width = next(s for s in back["steps"] if s.get("phase_index") == i)["goal"]["width"]
            assert w[first] - width <= 0.002 + 1e-9


def test_ros2_export_of_an_fr3_plan_has_the_fr3_joint_names(tmp_path):
    """robot: fr3 -> the FR3's joint names in every trajectory (from its robot file)."""
    from regrasp_exec.execution.export import export_ros2

    plan = REPO / "plans" / "cheezit_pivot3_fr3.yaml"
    t = np.arange(0.0, 0.2, 0.001)
    q = np.tile(np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398]), (len(t), 1))
    q[:, 0] = 0.1 * (t / t[-1]) ** 3
    report = {"plan": "fr3", "plan_file": str(plan),
              "motion": {"phases": [{"name": "transit", "group": 0, "segments": [0]}],
                         "grasps_executed": []}}
    traj = {"t": t, "q": q, "gripper": np.full(len(t), 0.08), "phase": np.zeros(len(t), int)}
    doc = yaml.safe_load(export_ros2(report, traj, tmp_path / "x.yaml").read_text())
    names = [f"fr3_joint{i}" for i in range(1, 8)]
    assert doc["robot"] == "fr3" and doc["joint_names"] == names
    assert [s["trajectory"]["joint_names"] for s in doc["steps"] if s["kind"] == "trajectory"] == [names]
