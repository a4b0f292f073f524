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
    out = {"t": [], "q": [], "qd": [], "qdd": [], "phase": []}
    for step in doc["steps"]:
        if step["kind"] != "trajectory":
            continue
        assert step["trajectory"]["joint_names"] == doc["joint_names"]
        for p in step["trajectory"]["points"]:
            d = p["time_from_start"]
            assert 0 <= d["nanosec"] < 1_000_000_000
            out["t"].append(step["start_time_s"] + d["sec"] + d["nanosec"] / 1e9)
            out["q"].append(p["positions"])
            out["qd"].append(p["velocities"])
            out["qdd"].append(p["accelerations"])
            out["phase"].append(step["phase_index"])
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
    result, out, npz = run
    path = export_dir(out, "ros2")
    back = _ros2_points(path)
    api = read_ros2(path)  # the module's reader gives the same
    np.testing.assert_allclose(api["t"], back["t"], rtol=0, atol=1e-12)
    for key in ("q", "qd", "qdd", "phase"):
        np.testing.assert_array_equal(api[key], back[key], err_msg=key)
    phases = result.report["motion"]["phases"]
    assert back["joint_names"] == list(panda_spec.arm_joints)
    assert [s["phase_index"] for s in back["steps"]] == list(range(len(phases)))
    kinds = [(s["phase"], s["kind"], s.get("command")) for s in back["steps"]]
    assert kinds == [(p["name"], "gripper", "grasp" if p["name"] == "close" else "move")
                     if p["name"] in ("close", "open") else (p["name"], "trajectory", None)
                     for p in phases]
    k = np.round(back["t"] * 1000).astype(int)
    assert np.allclose(back["t"], npz["t"][k], atol=1e-9)
    assert np.array_equal(back["q"], npz["q"][k]) and np.array_equal(back["phase"], npz["phase"][k])
    for pid, a, b in _spans(npz["phase"]):
        if phases[pid]["name"] in ("close", "open"):
            continue
        mine = k[back["phase"] == pid]
        assert mine[0] == a and mine[-1] == b - 1 and (np.diff(mine) <= 10).all()
    for s, g in zip([s for s in back["steps"] if s.get("command") == "grasp"],
                    result.report["motion"]["grasps_executed"]):
        assert s["width"] == pytest.approx(g["width"]) and s["force"] == panda_spec.gripper.grasp_force
    # what a joint_trajectory_controller executes (quintic through position, velocity and
    # acceleration at each 10 ms point) is the 1 kHz trajectory within 0.1 mrad
    worst = 0.0
    for i in np.flatnonzero(back["phase"][1:] == back["phase"][:-1]):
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
    the trajectory step where such a move starts carries it (a gripper move sent at its
    start time, to where the opening comes to rest), and replaying every step's gripper
    commands gives the planned opening where each move ends."""
    result, out, npz = run
    back = _ros2_points(export_dir(out, "ros2"))
    phases = result.report["motion"]["phases"]
    w = npz["gripper"]
    along = [(s["phase"], s["gripper"]) for s in back["steps"] if "gripper" in s]
    assert {"approach", "retreat"} <= {p for p, _ in along} or {"transit", "retreat"} <= {
        p for p, _ in along}, along
    for _, g in along:
        assert g["command"] == "move" and 0.0 < g["speed"] <= 0.1 + 1e-9
        k = int(round(g["start_time_s"] * 1000))
        assert w[k + 1] != w[k]  # the fingers start moving there
        # it ends where the opening stops changing or a gripper step (close, open) takes over
        static = np.isin(npz["phase"], [i for i, p in enumerate(phases)
                                        if p["name"] in ("close", "open")])
        stop = (np.diff(w) == 0.0) | static[1:]
        end = k + 1 + int(np.flatnonzero(stop[k + 1:])[0])
        assert g["width"] == pytest.approx(w[end], abs=1e-12)
    # the close that follows an approach starts within 2 mm of the grasp width
    for i, p in enumerate(phases):
        if p["name"] == "close":
            first = int(np.flatnonzero(npz["phase"] == i)[0])
            width = next(s for s in back["steps"] if s["phase_index"] == i)["width"]
            assert w[first] - width <= 0.002 + 1e-9
