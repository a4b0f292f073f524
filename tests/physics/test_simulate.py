"""Tests of regrasp_exec.physics: the MuJoCo physics check of a planned run, with the
Franka Hand's own contact parameters.

Two plans are planned once each: a small box picked up (one pickup segment, the grasp
near its centre) and the shipped cheezit_slide_pivot_pickup (a slide, a pivot and a
pickup under one grasp). Each test changes one thing (a friction, a force, an edited
trajectory) and asserts the mechanism that makes the check fail, not only its label:
the contacts, the object's motion in the hand, the time and segment of the failure.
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
from regrasp_exec.physics.sensitivity import VARIATIONS
from regrasp_exec.physics.simulate import SimParams, grasp_commands, simulate, simulate_dir
from regrasp_exec.plan.plan_types import pad_mean_radius

from ..conftest import REPO

SHIPPED = REPO / "plans" / "cheezit_slide_pivot_pickup.yaml"
PICKUP = """name: box-pickup
robot: panda
object:
  shape: box
  size: [0.06, 0.05, 0.12]
  mass: 0.3
  pose: {xyz: [0.5, 0.0, 0.06], rpy_deg: [0, 0, 0]}
environment: {table_height: 0.0}
motions:
  - pickup: {height: 0.10}
"""
KEYS = {"ok", "cause", "detail", "failure", "segments", "max_slip_m", "max_slip_rad", "dropped",
        "tracking_error_m", "max_torque_ratio", "torque_saturated_samples",
        "robot_table_force_n", "final_object_pose", "params", "overridden"}
PARAM_KEYS = {"friction_gripper", "friction_table", "torsion_m", "rolling_m", "pad_size_m",
              "grasp_force_n", "timestep_s", "solver", "iterations", "noslip_iterations",
              "slip_tol_m", "slip_tol_rad", "end_tol", "rest_tol_m", "rest_tol_rad"}


def _plan(path, out):
    from regrasp_exec.executive import RunOptions, run_plan, write_outputs

    result = run_plan(path, RunOptions())
    assert result.feasible and result.trajectory is not None
    write_outputs(result, out)
    return result, out


@pytest.fixture(scope="module")
def pickup(tmp_path_factory):
    d = tmp_path_factory.mktemp("pickup")
    (d / "pickup.yaml").write_text(PICKUP)
    return _plan(d / "pickup.yaml", d / "run")


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    return _plan(SHIPPED, tmp_path_factory.mktemp("sim") / "run")


def _traj(result) -> dict:
    return {k: np.array(result.trajectory[k]) for k in ("t", "q", "gripper", "phase", "object_pose")}


def _carry(result) -> np.ndarray:
    phases = result.report["motion"]["phases"]
    i = [i for i, p in enumerate(phases) if p["name"] == "carry"][0]
    return np.flatnonzero(np.asarray(result.trajectory["phase"]) == i)


def _hold(traj: dict, at: int, n: int) -> dict:
    """The trajectory with its sample ``at`` held for ``n`` more samples (1 ms each)."""
    out = {k: np.concatenate([v[:at], np.repeat(v[at:at + 1], n, axis=0), v[at:]])
           for k, v in traj.items() if k != "t"}
    out["t"] = np.arange(len(out["q"])) * 1e-3
    return out


def test_pad_parameters_are_the_hands(panda_spec):
    g = panda_spec.gripper
    assert (g.pad_width, g.pad_length) == (0.0175, 0.0185)  # the URDF's rubber tip box
    assert 0.0068 < pad_mean_radius(g.pad_width, g.pad_length) < 0.0070
    assert pad_mean_radius(0.02, 0.02) == pytest.approx(0.02 * 0.3826, rel=1e-3)  # a square's
    assert g.grasp_force <= 70.0  # the Franka Hand's continuous force


def test_pickup_passes_and_records_its_parameters(pickup):
    result, out = pickup
    sim = simulate_dir(out)
    assert sim.ok and sim.cause is None and not sim.dropped, sim.detail
    carry = _carry(result)
    assert sim.contacts[carry].all()  # both fingers hold the box all along the lift
    lifted = sim.object_pose[carry[-1], 2, 3] - sim.object_pose[carry[0], 2, 3]
    assert lifted > 0.09  # it went up with the hand (0.10 m planned)
    assert sim.max_slip_m < 0.003 and sim.tracking_error_m < 1e-3
    rep = json.loads((out / "report.json").read_text())["simulation"]
    assert set(rep) == KEYS and PARAM_KEYS <= set(rep["params"])
    p = rep["params"]
    mu = result.plan.environment.friction.gripper
    assert p["friction_gripper"] == mu and p["torsion_m"] == pytest.approx(mu * 0.0069, rel=0.01)
    assert p["grasp_force_n"] == result.plan.robot.gripper.grasp_force
    assert p["slip_tol_m"] == 0.003 and p["slip_tol_rad"] == pytest.approx(math.radians(2))
    assert rep["overridden"] == [] and rep["failure"] is None
    assert [s["tol_m"] for s in rep["segments"]] == [0.01]
    assert (out / "simulation.png").stat().st_size > 10_000
    simulate_dir(out)  # a second check replaces the report section, it does not add one
    for name in ("report.html", "report.md"):
        text = (out / name).read_text()
        assert text.count("<!-- simulation -->") == 1 and "Physics simulation (MuJoCo)" in text


def test_low_friction_slip_is_bracketed_by_mg_against_2_mu_f(pickup):
    """Sliding friction alone (the pads' torsion made large): the box held with a force F
    per finger slips when 2 mu F < m g, and holds above m (g + a) / 2F."""
    result, _ = pickup
    m, F = result.plan.object.mass, result.plan.robot.gripper.grasp_force
    mu_static = m * 9.81 / (2 * F)
    z = np.asarray(result.trajectory["object_pose"])[:, 2, 3]
    a_up = float(np.max(np.gradient(np.gradient(z, 1e-3), 1e-3)))
    mu_lifted = m * (9.81 + a_up) / (2 * F)
    traj, carry = _traj(result), _carry(result)
    hold = simulate(result.report, traj, plan=result.plan,
                    params=SimParams(gripper_friction=1.2 * mu_lifted, torsion=0.05))
    assert hold.ok, hold.detail
    slip = simulate(result.report, traj, plan=result.plan,
                    params=SimParams(gripper_friction=0.6 * mu_static, torsion=0.05))
    assert not slip.ok and slip.cause in ("slip", "drop"), slip.detail  # slid out: dropped
    assert set(slip.overridden) == {"friction_gripper", "torsion"}
    assert "overridden: friction_gripper, torsion" in slip.detail
    k = carry[0] + int(np.flatnonzero(slip.slip_m[carry] > 0.003)[0])  # it slipped here
    assert carry[0] < k <= carry[-1] and slip.failure_segments == (0,)
    assert slip.t[carry[0]] < slip.failure_time <= slip.t[k]  # timed from its onset
    assert slip.contacts[carry[0]:k].all()  # both fingers touched it until it slipped
    assert slip.max_slip_m > 0.01  # it slid down between the pads
    rise = [s.object_pose[carry[-1], 2, 3] - s.object_pose[carry[0], 2, 3] for s in (hold, slip)]
    assert rise[0] > 0.09 and rise[1] < rise[0] - 0.01  # held, it rose with the hand (0.10 m)


def test_gripper_opened_mid_lift_drops_the_object(pickup):
    result, _ = pickup
    traj, carry = _traj(result), _carry(result)
    z = traj["object_pose"][carry, 2, 3]
    lifted = carry[int(np.flatnonzero(z > z[0] + 0.04)[0])]  # 4 cm in the air
    traj["gripper"][lifted:] = 0.08
    width, grasp = grasp_commands(result.report, traj)
    assert grasp[carry[0]] and not grasp[lifted:].any()
    sim = simulate(result.report, traj, plan=result.plan)
    assert sim.dropped and sim.cause == "drop" and not sim.ok, sim.detail
    assert sim.contacts[carry[0]:lifted].all() and not sim.contacts[-1].any()
    assert traj["object_pose"][-1][2, 3] - sim.final_object_pose[2, 3] > 0.02  # it fell
    assert sim.final_object_pose[2, 3] > result.report["table_height"]  # onto the table


def test_fingers_opened_at_rest_lose_contact(pickup):
    """At the start of the lift the box still stands on the table: 100 ms of open fingers
    there lose the contact without dropping anything."""
    result, _ = pickup
    carry = _carry(result)
    traj = _hold(_traj(result), carry[0], 400)
    width = result.report["motion"]["grasps_executed"][0]["width"]
    traj["gripper"][carry[0] + 100:carry[0] + 200] = width + 0.01
    sim = simulate(result.report, traj, plan=result.plan)
    assert sim.cause == "lost_contact" and not sim.dropped, sim.detail
    k = int(np.searchsorted(sim.t, sim.failure_time))
    assert carry[0] + 100 <= k < carry[0] + 250
    assert sim.contacts[carry[0]:carry[0] + 100].all() and not sim.contacts[k:k + 50].all(axis=1).any()
    assert sim.pos_error[carry[0]:carry[0] + 300].max() < 0.003  # the box stayed on the table


def test_too_fast_motion_saturates_the_joint_torques(pickup):
    """The trajectory played four times faster: 16 times the planned accelerations."""
    result, _ = pickup
    traj = {k: v[::4] for k, v in _traj(result).items()}
    traj["t"] = np.arange(len(traj["q"])) * 1e-3
    sim = simulate(result.report, traj, plan=result.plan)
    assert sim.cause == "torque_limit" and not sim.ok, sim.detail
    assert sim.max_torque_ratio > 1.0 and sim.torque_saturated > 10
    normal = simulate(result.report, _traj(result), plan=result.plan)
    assert normal.torque_saturated == 0 and normal.max_torque_ratio < 1.0


def test_arm_pushed_onto_the_table_touches_it(pickup):
    """Before the motion, 3 s of the arm turned aside and bent down to the table (joints 1,
    2, 4, 6 by 1.5, 1.1, -0.65, 1.4 rad at the deepest) and back: its fingers meet the table."""
    result, _ = pickup
    n = 3000
    traj = _hold(_traj(result), 0, n)
    bump = np.sin(np.pi * np.arange(n) / n)[:, None] ** 2
    traj["q"][:n, [0, 1, 3, 5]] += bump * np.array([1.5, 1.1, -0.65, 1.4])
    sim = simulate(result.report, traj, plan=result.plan)
    assert sim.cause == "robot_table" and not sim.ok, sim.detail
    assert sim.robot_table_n > 1.0 and sim.failure_time < n * 1e-3
    assert simulate(result.report, _traj(result), plan=result.plan).robot_table_n == 0.0


def test_a_table_above_the_base_does_not_touch_the_mounted_first_link(pickup):
    """A real scan's table is 18 cm above the robot's base: the first link, turning at the
    base, passes through it as mounted; nothing else of the arm at rest touches it."""
    result, _ = pickup
    traj = {k: v[:200] for k, v in _traj(result).items()}
    report = dict(result.report, motion=dict(result.report["motion"],
                                             phases=result.report["motion"]["phases"][:1]))
    sim = simulate(report, traj, plan=result.plan, params=SimParams(table_offset=0.18))
    assert sim.robot_table_n == 0.0 and sim.cause != "robot_table", sim.detail


def test_released_mid_pivot_the_box_falls_on_the_table(shipped):
    """The gripper opened half-way through the pivot (the samples after it relabelled as
    the group's opening): not held, the box falls over on the table."""
    result, _ = shipped
    traj, carry = _traj(result), _carry(result)
    R = traj["object_pose"][carry, :3, :3]  # the box's z axis against where it starts
    tilt = np.degrees(np.arccos(np.clip(R[:, :, 2] @ R[0][:, 2], -1.0, 1.0)))
    k0 = carry[int(np.flatnonzero(tilt > 45.0)[0])]
    phases = result.report["motion"]["phases"]
    i_open = [i for i, p in enumerate(phases) if p["name"] == "close"][0]  # not a carry
    traj["phase"][k0:] = i_open
    traj["gripper"][k0:] = result.plan.robot.gripper.max_opening
    sim = simulate(result.report, traj, plan=result.plan)
    assert sim.cause == "table" and not sim.ok, sim.detail
    assert sim.failure_time > traj["t"][k0]
    assert not sim.contacts[-1].any()
    assert sim.pos_error[-1] > 0.02  # it fell away from where the plan has it


def test_untouched_object_stays_put(shipped):
    """1 s at rest, then the first transit only (the hand stays away): the box sits still."""
    result, _ = shipped
    traj = _traj(result)
    end = int(np.flatnonzero(traj["phase"] == 0)[-1]) + 1
    hold = 1000
    cut = _hold({k: v[:end] for k, v in traj.items()}, 0, hold)
    report = dict(result.report, motion=dict(result.report["motion"],
                                             phases=result.report["motion"]["phases"][:1]))
    sim = simulate(report, cut, plan=result.plan)
    assert sim.ok and not sim.contacts.any(), sim.detail
    M0, M1 = traj["object_pose"][0], sim.final_object_pose
    assert np.linalg.norm(M1[:3, 3] - M0[:3, 3]) < 5e-4
    assert np.abs(np.diff(sim.object_pose[hold // 2:hold, :3, 3], axis=0)).max() < 1e-6  # at rest


def test_sensitivity_reports_each_variation(pickup, capsys):
    _, out = pickup
    assert main(["simulate", str(out), "--sensitivity"]) in (0, 1)
    text = capsys.readouterr().out
    rep = json.loads((out / "report.json").read_text())["simulation"]
    sens = rep["sensitivity"]
    assert sens["total"] == len(VARIATIONS) == len(sens["runs"])
    assert f"{sens['passed']}/{sens['total']}" in text
    by = {r["variation"]: r for r in sens["runs"]}
    p = rep["params"]
    assert by["mu x0.7"]["friction_gripper"] == pytest.approx(0.7 * p["friction_gripper"])
    assert by["mass x1.2"]["object_mass_kg"] == pytest.approx(1.2 * p["object_mass_kg"])
    assert by["table +2 mm"]["table_offset_m"] == pytest.approx(0.002)
    assert by["mass x0.8"]["ok"]  # a lighter box is held as well


def test_cli_simulate_exit_codes(pickup, capsys):
    _, out = pickup
    assert main(["simulate", str(out), "--sim-friction", "0.01"]) == 1
    assert "FAILED (drop)" in capsys.readouterr().out  # it slides out between the pads
    rep = json.loads((out / "report.json").read_text())["simulation"]
    assert rep["cause"] == "drop" and rep["overridden"] == ["friction_gripper"]
    assert rep["params"]["friction_gripper"] == 0.01
    assert main(["simulate", str(out)]) == 0
    assert "physics (MuJoCo): ok" in capsys.readouterr().out
    assert main(["simulate", str(out / "missing")]) == 2
    assert main(["simulate", str(out), "--sim-friction", "-1"]) == 2


def test_missing_trajectory_is_bad_input(pickup, tmp_path):
    _, out = pickup
    (tmp_path / "report.json").write_text((out / "report.json").read_text())
    with pytest.raises(InputError, match="trajectory.npz"):
        simulate_dir(tmp_path)


def test_meshcat_replays_the_simulated_object(pickup):
    result, _ = pickup
    poses = np.asarray(result.trajectory["object_pose"]).copy()
    poses[:, 2, 3] += 0.05
    rec = V.SceneRecorder()
    info = V.build_scene(meshcat.Visualizer(window=rec), result.artifacts, fps=2,
                         simulated=poses)
    assert "object_simulated" in info["paths"] and info["frames"] > 2
