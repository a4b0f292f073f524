"""Tests of regrasp_exec.physics.simulate / sim_model: the MuJoCo physics check of a planned run.

One shipped plan is planned once (cheezit_slide_pivot_pickup: a slide, a pivot and a
pickup under one grasp, 5.9 s of motion) and simulated as planned, with a gripper
friction too low to hold the box, with the gripper opened mid-carry, and cut before
the robot reaches the box.
"""

from __future__ import annotations

import json
import math

import meshcat
import numpy as np
import pytest

from regrasp_exec import visualization as V
from regrasp_exec.cli import main
from regrasp_exec.exceptions import InputError
from regrasp_exec.physics.simulate import SimParams, grasp_commands, simulate, simulate_dir

from ..conftest import REPO

PLAN = REPO / "plans" / "cheezit_slide_pivot_pickup.yaml"
KEYS = {"ok", "cause", "segments", "max_slip_m", "max_slip_rad", "dropped", "final_object_pose"}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from regrasp_exec.executive import RunOptions, run_plan, write_outputs

    result = run_plan(PLAN, RunOptions())
    assert result.feasible and result.trajectory is not None
    out = tmp_path_factory.mktemp("sim") / "run"
    write_outputs(result, out)
    return result, out


def _traj(result) -> dict:
    return {k: np.array(result.trajectory[k]) for k in ("t", "q", "gripper", "phase", "object_pose")}


def _carry(result) -> np.ndarray:
    phases = result.report["motion"]["phases"]
    (i,) = [i for i, p in enumerate(phases) if p["name"] == "carry"]
    return np.flatnonzero(np.asarray(result.trajectory["phase"]) == i)


def test_shipped_plan_with_a_pivot_passes(run):
    result, out = run
    sim = simulate_dir(out)
    assert sim.ok and sim.cause is None and not sim.dropped, sim.detail
    assert sim.end_errors.shape == (3, 2)
    assert (sim.end_errors[:, 0] < 0.005).all() and (sim.end_errors[:, 1] < math.radians(2)).all()
    assert sim.max_slip_m < 0.005 and sim.max_slip_rad < math.radians(2)
    assert sim.tracking_error_m < 1e-3  # the arm follows the plan well under a millimetre
    assert sim.contacts[_carry(result)].all()  # both fingers hold the box all along the carry
    rep = json.loads((out / "report.json").read_text())["simulation"]
    assert set(rep) == KEYS
    assert rep["ok"] is True and rep["cause"] is None and rep["dropped"] is False
    assert [set(s) for s in rep["segments"]] == [{"end_error_m", "end_error_rad"}] * 3
    final = np.array(rep["final_object_pose"])
    assert final.shape == (4, 4) and np.allclose(final[3], [0, 0, 0, 1])
    planned = np.asarray(result.trajectory["object_pose"])[-1]
    assert np.linalg.norm(final[:3, 3] - planned[:3, 3]) < 0.005
    assert (out / "simulation.png").stat().st_size > 10_000
    with np.load(out / "simulation.npz") as z:
        assert z["object_pose"].shape == planned.shape[:0] + np.asarray(
            result.trajectory["object_pose"]).shape
    simulate_dir(out)  # a second check replaces the report section, it does not add one
    for name in ("report.html", "report.md"):
        text = (out / name).read_text()
        assert text.count("<!-- simulation -->") == 1 and "Physics simulation (MuJoCo)" in text
    assert "</body></html>" in (out / "report.html").read_text().rsplit("<!-- /simulation -->")[1]


def test_low_gripper_friction_slips(run):
    result, _ = run
    sim = simulate(result.report, _traj(result), plan=result.plan,
                   params=SimParams(gripper_friction=0.02))
    assert not sim.ok and sim.cause == "slip", sim.detail
    assert sim.max_slip_m > 0.01
    assert sim.friction[0] == 0.02 and sim.to_report()["ok"] is False


def test_gripper_opened_mid_carry_drops_the_object(run):
    result, _ = run
    traj = _traj(result)
    carry = _carry(result)
    z = traj["object_pose"][carry, 2, 3]
    low = int(np.argmin(z))  # after the pivot, the box stands on its narrow end; then the pickup
    lifted = carry[low + int(np.flatnonzero(z[low:] > z[low] + 0.04)[0])]  # 4 cm in the air
    assert traj["t"][carry[-1]] - traj["t"][lifted] > 0.15
    traj["gripper"][lifted:] = 0.08
    width, grasp = grasp_commands(result.report, traj)
    assert grasp[carry[0]] and not grasp[lifted:].any()
    sim = simulate(result.report, traj, plan=result.plan)
    assert sim.dropped and sim.cause == "drop" and not sim.ok, sim.detail
    assert not sim.contacts[-1].any()
    planned = traj["object_pose"][-1]
    assert planned[2, 3] - sim.final_object_pose[2, 3] > 0.02  # it fell toward the table
    assert sim.final_object_pose[2, 3] > result.report["table_height"]  # onto it, not through


def test_untouched_object_stays_put(run):
    """The first transit only (the hand stays away), then 1 s at rest: the box sits still."""
    result, _ = run
    traj = _traj(result)
    end = int(np.flatnonzero(traj["phase"] == 0)[-1]) + 1
    hold = 1000
    cut = {k: np.concatenate([v[:end], np.repeat(v[end - 1:end], hold, axis=0)])
           for k, v in traj.items() if k != "t"}
    cut["t"] = np.arange(end + hold) * 1e-3
    report = dict(result.report, motion=dict(result.report["motion"],
                                             phases=result.report["motion"]["phases"][:1]))
    sim = simulate(report, cut, plan=result.plan)
    assert sim.ok and not sim.contacts.any(), sim.detail
    M0, M1 = traj["object_pose"][0], sim.final_object_pose
    assert np.linalg.norm(M1[:3, 3] - M0[:3, 3]) < 5e-4
    assert np.arccos(np.clip((np.trace(M0[:3, :3].T @ M1[:3, :3]) - 1) / 2, -1, 1)) < 1e-3
    assert np.abs(np.diff(sim.object_pose[-hold:, :3, 3], axis=0)).max() < 1e-6  # at rest


def test_cli_simulate_exit_codes(run, capsys):
    _, out = run
    assert main(["simulate", str(out), "--sim-friction", "0.02"]) == 1
    assert "FAILED (slip)" in capsys.readouterr().out
    assert json.loads((out / "report.json").read_text())["simulation"]["cause"] == "slip"
    assert main(["simulate", str(out)]) == 0
    assert "physics (MuJoCo): ok" in capsys.readouterr().out
    assert main(["simulate", str(out / "missing")]) == 2
    assert main(["simulate", str(out), "--sim-friction", "-1"]) == 2


def test_missing_trajectory_is_bad_input(run, tmp_path):
    _, out = run
    (tmp_path / "report.json").write_text((out / "report.json").read_text())
    with pytest.raises(InputError, match="trajectory.npz"):
        simulate_dir(tmp_path)


def test_meshcat_replays_the_simulated_object(run):
    result, _ = run
    poses = np.asarray(result.trajectory["object_pose"]).copy()
    poses[:, 2, 3] += 0.05
    rec = V.SceneRecorder()
    info = V.build_scene(meshcat.Visualizer(window=rec), result.artifacts, fps=2,
                         simulated=poses)
    assert "object_simulated" in info["paths"] and info["frames"] > 2
