"""``regrasp execute`` against franky-sim in this process, on loopback addresses only.

A planned FR3 pivot (transit, approach, close, carry, open, retreat) runs on franky-sim's
MuJoCo FR3 with the table and the object as MuJoCo bodies at the plan's start; the
object's pose is read from the simulator's state, not from anything the executor says.
"""

from __future__ import annotations

import itertools
import json
import math
import threading
import time

import numpy as np
import pytest

pytest.importorskip("franky")
pytest.importorskip("franky_sim")

from regrasp_exec.cli import main  # noqa: E402
from regrasp_exec.execution.execute import ExecParams, execute  # noqa: E402
from regrasp_exec.execution.sim_scene import SimScene  # noqa: E402
from regrasp_exec.report.write import json_safe  # noqa: E402

PLAN = """\
name: fr3-pivot1
robot: fr3
object:
  shape: box
  size: [0.158, 0.06, 0.21]
  mass: 0.411
  pose: {xyz: [0.50, -0.15, 0.105], rpy_deg: [0, 0, 90]}
environment:
  table_height: 0.0
motions:
  - pivot: {edge: +y, angle_deg: 90}
"""

# a loopback address per simulator (franky-sim's ports are fixed): none is reused
_HOSTS = (f"127.29.{i}.{j}" for i, j in itertools.product(range(1, 250), range(1, 250)))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A feasible FR3 run's folder (report.json, trajectory.npz), planned once."""
    from regrasp_exec.executive import RunOptions, run_plan

    d = tmp_path_factory.mktemp("fr3_run")
    plan = d / "fr3_pivot1.yaml"
    plan.write_text(PLAN)
    result = run_plan(plan, RunOptions())
    assert result.feasible
    (d / "report.json").write_text(json.dumps(json_safe(result.report)))
    np.savez_compressed(d / "trajectory.npz", **{k: result.trajectory[k] for k in
                                                  ("t", "q", "gripper", "phase", "object_pose")})
    with np.load(d / "trajectory.npz") as z:
        return d, {k: z[k] for k in z.files}, result.report


def _pose_error(A: np.ndarray, B: np.ndarray) -> tuple[float, float]:
    c = 0.5 * (np.trace(A[:3, :3].T @ B[:3, :3]) - 1.0)
    return float(np.linalg.norm(A[:3, 3] - B[:3, 3])), math.degrees(math.acos(np.clip(c, -1, 1)))


def _quiet(*_):
    pass


def test_execute_moves_the_object_where_the_plan_puts_it(run, capsys):
    out, traj, report = run
    with SimScene(out, next(_HOSTS)) as scene:
        code = main(["execute", str(out), "--host", scene.hostname])
        time.sleep(0.3)  # the object settles
        end = scene.object_pose()
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert "every step ran and every grasp held" in printed
    dp, da = _pose_error(end, traj["object_pose"][-1])
    assert dp < 0.01 and da < 5.0, (dp, da)
    rep = json.loads((out / "execution.json").read_text())
    assert rep["ok"] and rep["cause"] is None and rep["stopped_at"] is None
    assert rep["max_joint_error_rad"] < ExecParams().max_joint_error_rad
    assert rep["max_tcp_error_m"] < 0.005
    phases = report["motion"]["phases"]
    assert [p["name"] for p in rep["phases"]] == [p["name"] for p in phases]
    for p in rep["phases"]:
        assert p["max_tcp_error_m"] is not None and p["final_tcp_error_m"] <= p["max_tcp_error_m"]
        if p["kind"] == "arm":  # every arm phase ran in its planned time, sample by sample
            assert p["complete"] and p["duration_s"] == pytest.approx(p["planned_duration_s"])
    grasp = next(p for p in rep["phases"] if p.get("command") == "grasp")
    assert grasp["held"] and abs(grasp["measured_width_m"] - grasp["width_m"]) < 0.01
    measured = np.load(out / "execution.npz")
    assert len(measured["k"]) >= len(traj["t"])  # a record per control cycle at least
    assert (out / "execution.png").stat().st_size > 10_000


def test_a_start_far_from_the_plan_is_refused(run, capsys):
    out, traj, _ = run
    home = (0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785)
    with SimScene(out, next(_HOSTS), initial_q=home) as scene:
        code = main(["execute", str(out), "--host", scene.hostname])
        q_after = np.array([scene.sim.data.qpos[scene.sim.model.joint(f"robot0_fr3_joint{i}")
                                                 .qposadr[0]] for i in range(1, 8)])
    printed = capsys.readouterr().out
    assert code == 1 and "start_far" in printed and "--move-to-start" in printed
    rep = json.loads((out / "execution.json").read_text())
    assert not rep["ok"] and rep["cause"] == "start_far" and rep["start"]["distance_rad"] > 0.5
    assert rep["stopped_at"]["plan_time_s"] == 0.0
    assert np.abs(q_after - np.array(home)).max() < 0.01  # it did not move


def test_a_grasp_on_nothing_stops_the_run(run):
    out, traj, report = run
    with SimScene(out, next(_HOSTS), with_object=False) as scene:
        res = execute(out, scene.hostname, say=_quiet)
    assert not res.ok and res.cause == "grasp_failed", res.detail
    close = next(i for i, p in enumerate(report["motion"]["phases"]) if p["name"] == "close")
    assert res.stopped_at["phase"] == close and res.stopped_at["phase_name"] == "close"
    assert "does not hold" in res.detail
    rows = {p["phase"]: p for p in res.phases}
    assert rows[close]["held"] is False
    assert all(p["kind"] == "not_run" for p in res.phases if p["phase"] > close)
    rep = json.loads((out / "execution.json").read_text())
    assert rep["cause"] == "grasp_failed" and rep["stopped_at"]["phase"] == close


def test_a_connection_lost_mid_carry_stops_with_a_clear_report(run):
    """franky-sim stops serving (no more robot state) once the object has moved 2 cm in the
    carry: the run ends with a connection error, never a traceback, and execution.json says
    it stopped in the carry."""
    out, traj, report = run
    P0 = traj["object_pose"][0]
    with SimScene(out, next(_HOSTS)) as scene:
        def drop():
            while scene.server.running:
                if np.linalg.norm(scene.object_pose()[:3, 3] - P0[:3, 3]) > 0.02:
                    scene.server.running = False
                time.sleep(0.002)

        threading.Thread(target=drop, daemon=True).start()
        res = execute(out, scene.hostname, say=_quiet)
    assert not res.ok and res.cause == "connection", (res.cause, res.detail)
    # the arm's state or the hand's, whichever is missed first
    assert "connection error" in res.detail and ("no robot state" in res.detail
                                                 or "Timeout" in res.detail), res.detail
    assert res.stopped_at["phase_name"] == "carry"
    carry = res.stopped_at["phase"]
    row = next(p for p in res.phases if p["phase"] == carry)
    assert row["kind"] == "arm" and not row["complete"]
    rep = json.loads((out / "execution.json").read_text())
    assert rep["cause"] == "connection" and rep["stopped_at"]["phase_name"] == "carry"


def test_execute_bad_input(tmp_path, capsys):
    assert main(["execute", str(tmp_path), "--host", "127.0.0.1"]) == 2
    assert "report.json" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["execute", str(tmp_path)])  # --host is required
    assert e.value.code == 2


def test_ctrl_c_mid_carry_stops_the_robot_and_reports(run):
    """Ctrl-C (KeyboardInterrupt in the main thread) once the object moves: the arm is
    stopped with franky's stop motion, the report says where, no traceback."""
    import _thread

    out, traj, _ = run
    P0 = traj["object_pose"][0]
    with SimScene(out, next(_HOSTS)) as scene:
        fired = threading.Event()

        def interrupt():
            while not fired.is_set():
                if np.linalg.norm(scene.object_pose()[:3, 3] - P0[:3, 3]) > 0.02:
                    fired.set()
                    _thread.interrupt_main()
                time.sleep(0.002)

        t0 = time.monotonic()
        threading.Thread(target=interrupt, daemon=True).start()
        res = execute(out, scene.hostname, say=_quiet)
        t_end = time.monotonic() - t0
        seen = fired.is_set()
        fired.set()
        time.sleep(0.5)
        m, d = scene.sim.model, scene.sim.data
        dq = [d.qvel[m.joint(f"robot0_fr3_joint{i}").dofadr[0]] for i in range(1, 8)]
    why = (f"interrupt {'sent' if seen else 'never sent'} (the object moved 2 cm), run "
           f"{t_end:.2f} s, {res.cause}: {res.detail}")
    assert not res.ok and res.cause == "interrupted" and res.stopped_at["phase_name"] == "carry", why
    assert np.abs(dq).max() < 0.05  # at rest after the stop


def test_a_ctrl_c_a_library_call_swallows_still_stops_the_run(run, monkeypatch):
    """A Ctrl-C that lands inside a call which catches it and goes on (a C++ wait, a
    callback) is remembered: the run stops at its next poll, in the carry, not at the end."""
    import _thread

    from regrasp_exec.execution import franka

    out, traj, _ = run
    P0 = traj["object_pose"][0]
    width = franka.FrankaLink.width
    done = {"n": 0}

    def swallowing_width(link):  # the first width read once the object moved 2 cm
        w = width(link)
        if not done["n"] and np.linalg.norm(scene.object_pose()[:3, 3] - P0[:3, 3]) > 0.02:
            done["n"] = 1
            try:
                _thread.interrupt_main()
                for _ in range(1000):  # the pending interrupt is raised here, and lost
                    time.sleep(0.0001)
            except KeyboardInterrupt:
                done["n"] = 2
        return w

    monkeypatch.setattr(franka.FrankaLink, "width", swallowing_width)
    with SimScene(out, next(_HOSTS)) as scene:
        res = execute(out, scene.hostname, say=_quiet)
    assert done["n"] == 2  # the interrupt was raised and swallowed inside the call
    assert not res.ok and res.cause == "interrupted" and res.stopped_at["phase_name"] == "carry"


def test_a_plan_beyond_the_fr3_limits_is_refused_before_connecting(tmp_path, capsys):
    """A Panda plan whose joint 6 goes below the FR3's 0.5445 rad: exit 2, nothing contacted
    (the host does not exist)."""
    from ..conftest import REPO

    t = np.arange(0.0, 0.1, 0.001)
    q = np.tile([0.0, -0.785398, 0.0, -2.356194, 0.0, 0.2, 0.785398], (len(t), 1))
    report = {"plan": "p", "plan_file": str(REPO / "plans" / "cheezit_pivot3.yaml"),
              "motion": {"phases": [{"name": "transit", "group": 0, "segments": [0]}]}}
    (tmp_path / "report.json").write_text(json.dumps(report))
    np.savez(tmp_path / "trajectory.npz", t=t, q=q, gripper=np.full(len(t), 0.08),
             phase=np.zeros(len(t), int), object_pose=np.tile(np.eye(4), (len(t), 1, 1)))
    assert main(["execute", str(tmp_path), "--host", "127.29.255.255"]) == 2
    err = capsys.readouterr().err
    assert "FR3's joint limits" in err and "joint 6" in err and "robot: fr3" in err
    assert not (tmp_path / "execution.json").exists()


_OFFLINE = """
import subprocess, sys, socket
subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
try:
    s.connect(("192.0.2.1", 9))  # TEST-NET-1: no route in this namespace, nothing is sent
    sys.exit("a route beyond the loopback exists")
except OSError:
    pass
from regrasp_exec.execution.execute import execute
from regrasp_exec.execution.sim_scene import SimScene
with SimScene(sys.argv[1], "127.29.250.1") as scene:
    res = execute(sys.argv[1], scene.hostname, say=lambda *a: None)
print("ok" if res.ok else res.detail)
"""


def test_execute_needs_only_the_loopback(run):
    """In a network namespace with the loopback only (unshare -n), the simulator and the
    executor still run the whole plan: nothing reaches any other address."""
    import shutil
    import subprocess
    import sys

    from ..conftest import REPO

    unshare, ip = shutil.which("unshare"), shutil.which("ip")
    if unshare is None or ip is None:
        pytest.skip("unshare (util-linux) and ip (iproute2) are needed")
    if subprocess.run([unshare, "-n", "true"], capture_output=True, timeout=30).returncode:
        pytest.skip("unshare -n cannot create a network namespace here")
    out, _, _ = run
    proc = subprocess.run([unshare, "-n", sys.executable, "-c", _OFFLINE, str(out)], cwd=REPO,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and proc.stdout.strip().endswith("ok"), proc.stdout + proc.stderr
