"""Independent verification of the trajectories that ``regrasp run`` writes.

Three shipped plans go through the CLI (the paper's CheezIt pivot x3 with a
regrasp, the Domino box with a regrasp, the Pringles pour); every trajectory
is then checked by :mod:`tests.trajectory_check`, which builds its own
Pinocchio model and coal world from the URDF/SRDF: joint limits by finite
differences, clearance of every pair that may not touch, the carried object on
the plan's screws, and a rigid grasp. The perturbation tests show that the
check fails when it should: a joint past its limit, a velocity spike, the
object shifted 5 mm, the arm driven into the table.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.trajectory_check import (
    DENSE,
    PARTS,
    _check_indices,
    _screw_fit,
    _screw_poses,
    build_world,
    check_trajectory,
    load_run,
    tcp_poses,
)

REPO = Path(__file__).resolve().parents[2]
PLANS = {
    "cheezit_pivot3": "plans/cheezit_pivot3.yaml",  # the paper's example, alpha 2
    "domino_pivot3": "plans/domino_pivot3.yaml",  # another box, alpha 2
    "pringles_pour": "plans/pringles_pour.yaml",  # a pour: pickup + screw, in the air
    "domino_slide_pivot_slide": "plans/domino_slide_pivot_slide.yaml",  # ends with a release
}
PERTURB_PLAN = "pringles_pour"
PHASE_NAMES = {"transit", "approach", "close", "carry", "open", "retreat"}


def regrasp_cmd() -> list[str]:
    """The ``regrasp`` console script of this interpreter's environment."""
    script = Path(sys.executable).with_name("regrasp")
    if script.exists():
        return [str(script)]
    return [sys.executable, "-c", "import sys; from regrasp_exec.cli import main; sys.exit(main())"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict:
    """Plan name -> (exit code, output folder, CLI output); each plan runs once, lazily."""
    cache: dict = {}

    def get(name: str):
        if name not in cache:
            out = tmp_path_factory.mktemp(name)
            proc = subprocess.run(
                regrasp_cmd() + ["run", PLANS[name], "--out", str(out)], cwd=REPO,
                capture_output=True, text=True, timeout=400,
            )
            cache[name] = (proc.returncode, out, proc.stdout + proc.stderr)
        return cache[name]

    return get


@pytest.fixture(scope="module")
def checked(runs) -> dict:
    """Plan name -> (report, trajectory, TrajectoryCheck of every part)."""
    cache: dict = {}

    def get(name: str):
        if name not in cache:
            code, out, log = runs(name)
            assert code == 0, f"regrasp run {PLANS[name]} exited {code}:\n{log[-3000:]}"
            report, traj = load_run(out)
            cache[name] = (report, traj, check_trajectory(report, traj))
        return cache[name]

    return get


def _failures(result, part: str) -> list[str]:
    return [f for f in result.failures if f.startswith(part) or f.startswith("format")]


# ------------------------------------------------------------ the shipped plans


@pytest.mark.parametrize("name", list(PLANS))
def test_run_writes_a_consistent_trajectory(runs, name):
    code, out, log = runs(name)
    assert code == 0, f"regrasp run {PLANS[name]} exited {code}:\n{log[-3000:]}"
    report, traj = load_run(out)
    motion = report["motion"]
    assert report["feasible"] and motion["feasible"]
    phases = motion["phases"]
    assert {p["name"] for p in phases} <= PHASE_NAMES
    assert all(p["ok"] for p in phases)
    assert np.array_equal(np.unique(traj["phase"]), np.arange(len(phases))), \
        "every phase has samples"
    assert motion["duration_s"] == pytest.approx(float(traj["t"][-1]), abs=1e-3)
    carry = [p for p in phases if p["name"] == "carry"]
    # one carry per executed group at least (alpha over the graspable cells; the paper's
    # alpha over all candidates may be larger)
    assert len(carry) >= report.get("alpha_executed", report["alpha"]) >= 1


@pytest.mark.parametrize("name", list(PLANS))
def test_every_moving_phase_is_covered_between_its_samples(runs, checked, name):
    """The collision check of every moving phase covers the timed spline itself (its
    deviation from the checked samples is in the swept bound), not only the samples: the
    report says so, and the independent check of the 1 kHz trajectory at its dense
    resolution (1 mm / 0.005 rad between checks) finds no contact."""
    code, out, log = runs(name)
    assert code == 0, log[-3000:]
    report, traj = load_run(out)
    for p in report["motion"]["phases"]:
        if p["name"] not in ("close", "open"):
            assert p["collision_coverage"] == "swept-bound", (p["name"], p["group"],
                                                              p["collision_coverage"])
    dense = check_trajectory(report, traj, parts=("collision",), resolution=DENSE)
    assert dense.ok, dense.summary()
    assert dense.collision_checks > 2 * checked(name)[2].collision_checks  # denser than usual


@pytest.mark.parametrize("part", PARTS)
@pytest.mark.parametrize("name", list(PLANS))
def test_trajectory_passes_the_independent_check(checked, name, part):
    report, traj, result = checked(name)
    assert not _failures(result, part), result.summary()


def test_regrasp_plans_regrasp(checked):
    for name in ("cheezit_pivot3", "domino_pivot3"):
        report, traj, result = checked(name)
        names = [p["name"] for p in report["motion"]["phases"]]
        assert names.count("carry") >= 2, names
        assert result.carry_samples > 0


def test_regrasp_retreat_runs_into_the_next_transit(checked):
    """Between two grasps the arm does not stop where the retreat ends: it leaves the
    retreat moving (one joint path through retreat and transit), and the only rests of the
    motion are where the fingers close or open and where the object's screw changes."""
    report, traj, result = checked("cheezit_pivot3")
    phases = report["motion"]["phases"]
    k = next(i for i, p in enumerate(phases)
             if p["name"] == "retreat" and i + 1 < len(phases) and phases[i + 1]["name"] == "transit")
    assert phases[k]["stops"] == 0
    t, q, idx = traj["t"], traj["q"], np.flatnonzero(traj["phase"] == k)
    end = idx[-1]
    speed = np.abs(q[end + 1] - q[end - 1]).max() / (t[end + 1] - t[end - 1])
    assert speed > 0.05, f"the arm rests ({speed:.4f} rad/s) where the retreat ends"


def test_the_fingers_close_while_approaching_and_open_while_retreating(checked):
    """The close starts within 2 mm of the grasp width (the fingers closed the rest of the
    way during the approach); every open opens the fingers by less than all the way (2 cm
    wider than the grasp) and they open on during the retreat, the last one included."""
    for name in ("cheezit_pivot3", "domino_slide_pivot_slide"):
        report, traj, _ = checked(name)
        phases, w = report["motion"]["phases"], traj["gripper"]
        assert phases[-1]["name"] == "retreat" or name == "cheezit_pivot3"
        for i, p in enumerate(phases):
            k = np.flatnonzero(traj["phase"] == i)
            if p["name"] == "close":
                assert 0.0 < w[k[0]] - w[k[-1]] <= 0.002 + 1e-9, (name, i)
            if p["name"] == "open":
                width = w[k[0]]
                assert 0.0 < w[k[-1]] - width < 0.02 - 1e-6, (name, i)
                after = np.flatnonzero(traj["phase"] == i + 1)
                assert phases[i + 1]["name"] == "retreat" and w[after[-1]] > w[after[0]], (name, i)


def test_checked_figures(checked):
    """The figures the check reports are within the requirements (and not vacuous)."""
    report, traj, r = checked(PERTURB_PLAN)
    assert r.collision_checks > 50
    assert r.max_check_step_m <= 0.01 + 1e-12
    assert 0.0 < r.min_clearance < 1.0
    assert r.max_velocity_ratio > 0.1  # the robot moves
    assert r.carry_samples > 100
    assert r.max_screw_error_m <= 1e-3 and r.max_screw_error_rad <= 0.01


# ------------------------------------------------------------ the check can fail


@pytest.fixture(scope="module")
def base(checked):
    report, traj, result = checked(PERTURB_PLAN)
    return report, traj, result


def _phase_samples(report, traj, name: str) -> np.ndarray:
    idx = [i for i, p in enumerate(report["motion"]["phases"]) if p["name"] == name]
    return np.flatnonzero(traj["phase"] == idx[0])


def _copy(traj: dict) -> dict:
    return {k: np.array(v, copy=True) for k, v in traj.items()}


def _bump(n: int) -> np.ndarray:
    """A smooth 0 -> 1 -> 0 bump over n samples."""
    return 0.5 * (1 - np.cos(np.linspace(0, 2 * math.pi, n)))


def test_catches_a_joint_past_its_limit(base):
    report, traj, r0 = base
    world = build_world(report)
    assert not any("position limit" in f for f in r0.failures)
    bad = _copy(traj)
    k = _phase_samples(report, traj, "transit")
    win = k[len(k) // 4: len(k) // 4 + 600]
    j = 3  # panda_joint4, upper limit -0.0698 rad
    peak = world.q_max[j] + 0.01
    bad["q"][win, j] += _bump(len(win)) * (peak - traj["q"][win, j])
    r = check_trajectory(report, bad, parts=("limits",))
    assert any("panda_joint4 beyond its position limit" in f for f in r.failures), r.summary()
    assert r.min_joint_margin < -0.005
    assert r.margin_joint == "panda_joint4"


def test_catches_a_velocity_spike(base):
    report, traj, r0 = base
    assert not any("velocity" in f for f in r0.failures), r0.summary()
    bad = _copy(traj)
    k = _phase_samples(report, traj, "carry")
    bad["q"][k[len(k) // 2], 0] += 0.01  # 10 rad/s for one millisecond
    r = check_trajectory(report, bad)
    assert any(f.startswith("limits: velocity of panda_joint1") for f in r.failures), r.summary()
    assert r.max_velocity_ratio > 4.0


def test_catches_the_fingers_jumping(base):
    """The opening may change only at the gripper's speed: a 2 mm jump of it in one
    millisecond where the arm moves (a transit) is caught."""
    report, traj, r0 = base
    assert not any("finger opening" in f for f in r0.failures), r0.summary()
    assert 0.5 < r0.max_finger_speed_ratio <= 1.02  # the fingers move, within their speed
    bad = _copy(traj)
    k = _phase_samples(report, traj, "transit")
    bad["gripper"][k[len(k) // 2]:k[-1] + 1] -= 0.002
    r = check_trajectory(report, bad, parts=("limits",))
    assert any(f.startswith("limits: the finger opening changes at 2 m/s") for f in r.failures), \
        r.summary()
    assert r.max_finger_speed_ratio > 19.0


def test_catches_the_object_shifted_5mm(base):
    report, traj, r0 = base
    assert not _failures(r0, "screw") and not _failures(r0, "rigid"), r0.summary()
    bad = _copy(traj)
    k = _phase_samples(report, traj, "carry")
    win = k[len(k) // 3: len(k) // 3 + 200]
    # 5 mm along world x: the pour's screw axis and normal to the pickup, so normal to the path
    bad["object_pose"][win, :3, 3] += np.array([0.005, 0.0, 0.0])
    r = check_trajectory(report, bad)
    assert any("leaves the screws" in f for f in r.failures), r.summary()
    assert any("moves in the hand" in f for f in r.failures), r.summary()
    assert r.max_screw_error_m == pytest.approx(0.005, abs=2e-4)
    assert f"{len(win)} samples" in next(f for f in r.failures if "leaves the screws" in f)
    assert r.max_rigid_error_m == pytest.approx(0.005, abs=1e-6)

    # outside carry (while the gripper approaches), the object must not move at all
    bad = _copy(traj)
    k = _phase_samples(report, traj, "approach")
    bad["object_pose"][k[10]:, :3, 3] += np.array([0.0, 0.003, 0.004])
    r = check_trajectory(report, bad, parts=("rigid",))
    assert any("moves outside carry (approach)" in f for f in r.failures), r.summary()


def test_catches_the_arm_driven_into_the_table(base):
    report, traj, r0 = base
    assert not _failures(r0, "collision"), r0.summary()
    world = build_world(report)
    k = _phase_samples(report, traj, "transit")
    mid = k[len(k) // 2]
    # shoulder (joint 2) and elbow (joint 4) changed until the TCP is 5 cm in the table
    grid = np.array([[a, b] for a in np.linspace(world.q_min[1], world.q_max[1], 15)
                     for b in np.linspace(world.q_min[3], world.q_max[3], 15)])
    cands = np.tile(traj["q"][mid], (len(grid), 1))
    cands[:, [1, 3]] = grid
    z = tcp_poses(world, cands)[:, 2, 3] - report["table_height"]
    inside = np.flatnonzero(z < -0.05)
    assert len(inside), f"no configuration below the table (lowest TCP z {z.min():.3f} m)"
    q_low = cands[inside[np.argmin(np.abs(cands[inside] - traj["q"][mid]).sum(axis=1))]]
    bad = _copy(traj)
    win = np.arange(mid - 400, mid + 400)
    w = _bump(len(win))[:, None]
    bad["q"][win] = (1 - w) * traj["q"][win] + w * q_low
    r = check_trajectory(report, bad, parts=("collision",))
    assert any("with table" in f for f in r.failures), r.summary()
    assert r.min_clearance < -0.01
    assert any(f.startswith("collision: panda_") and "with table" in f and "(transit" in f
               for f in r.failures)


# ------------------------------------------------------------ the check's own parts


def test_screw_fit_recovers_the_screw_parameter():
    seg = {
        "kind": "pivot",
        "screw": {"axis": [0.0, 1.0, 0.0], "point": [0.5, 0.0, 0.0], "pitch": 0.0,
                  "angle": 1.2, "distance": 0.0},
        "start_pose": np.eye(4).tolist(),
    }
    seg["start_pose"][0][3], seg["start_pose"][2][3] = 0.55, 0.1
    tau = np.linspace(0.0, 1.0, 37)
    poses = _screw_poses(seg, tau)
    fit, em, er = _screw_fit(seg, poses)
    assert np.allclose(fit, tau, atol=1e-6)
    assert em.max() < 1e-9 and er.max() < 1e-9
    poses[:, 1, 3] += 0.002  # 2 mm along the axis, normal to the path: off the screw
    fit, em, er = _screw_fit(seg, poses)
    assert np.allclose(em, 0.002, atol=1e-6) and np.all(fit == pytest.approx(tau, abs=1e-4))
    poses[:, 1, 3] -= 0.0015  # 0.5 mm off: within the tolerance
    fit, em, er = _screw_fit(seg, poses)
    assert em.max() <= 5e-4 + 1e-9 and er.max() < 1e-6
    # a translation (pitch "inf")
    seg_t = {"kind": "slide", "screw": {"axis": [0.0, 1.0, 0.0], "point": None, "pitch": "inf",
                                        "angle": 0.0, "distance": 0.1},
             "start_pose": np.eye(4).tolist()}
    fit, em, er = _screw_fit(seg_t, _screw_poses(seg_t, tau))
    assert np.allclose(fit, tau, atol=1e-6) and em.max() < 1e-9


def test_check_indices_bound_the_motion_between_checks():
    T = 2001
    tcp = np.tile(np.eye(4), (T, 1, 1))
    tcp[:, 0, 3] = np.linspace(0.0, 0.5, T)  # 0.25 mm per sample
    q = np.zeros((T, 7))
    grip = np.zeros(T)
    obj = np.tile(np.eye(4), (T, 1, 1))
    phase = np.zeros(T, dtype=int)
    phase[1000:] = 1
    idx = _check_indices(tcp, q, grip, obj, phase)
    steps = np.diff(tcp[idx, 0, 3])
    assert steps.max() <= 0.01 + 1e-12
    assert len(idx) >= 50
    assert {0, 999, 1000, T - 1} <= set(idx.tolist())


def test_world_from_the_urdf_and_srdf(repo):
    report = {"plan_file": str(repo / "plans" / "cheezit_pivot3.yaml"), "table_height": 0.0,
              "object": {"box_extents": [0.1, 0.05, 0.2]}}
    w = build_world(report)
    pairs = {frozenset((w.links[a], w.links[b])) for a, b in w.self_pairs}
    assert frozenset(("panda_link0", "panda_link1")) not in pairs  # SRDF: adjacent
    assert frozenset(("panda_link1", "panda_link5")) in pairs
    assert all(w.links[i] != "panda_link0" for i in w.table_geoms)
    assert len(w.convex) == 9  # the 9 link meshes are convex; the finger pads are boxes
