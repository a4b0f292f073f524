"""Export a planned run for a real robot: ROS 2 trajectories and gripper goals, or a 1 kHz CSV.

``regrasp export OUT_DIR --format ros2|csv`` reads ``report.json`` and
``trajectory.npz`` and writes one of:

- ``ros2`` (``trajectory_ros2.yaml``, written with PyYAML): ``steps`` to run in order, cut
  as :mod:`.steps` cuts the run (where the arm rests for a gripper step, not per phase):

  1. ``move_to_start``: the plan's first joint positions and opening, to reach slowly
     (with any planner) before the first trajectory;
  2. per stretch of arm motion, a ``trajectory``: one ``trajectory_msgs/JointTrajectory``
     (the robot file's arm joint names, FR3 names for ``robot: fr3``) with points every
     ``stride`` samples (default 10: 100 Hz, which a ``joint_trajectory_controller``
     interpolates with quintic splines) and at its last sample; ``positions``,
     ``velocities``, ``accelerations``, ``time_from_start`` (``sec``, ``nanosec``). Every
     stretch starts and ends at rest: its last point's velocities and accelerations are
     zero, so the controller's default ``allow_nonzero_velocity_at_trajectory_end: false``
     takes it (the step says which value it needs). ``gripper_moves``: the fingers' moves
     during the stretch, ``franka_msgs/action/Move`` goals (``width``, ``speed``) to send
     at ``time_from_start_s`` of the trajectory;
  3. per gripper step (the arm rests), a ``gripper`` step: a ``franka_msgs/action/Grasp``
     goal closing onto the object (``width``: the object's, ``epsilon``: ``inner`` and
     ``outer`` (m), ``speed``, ``force``: ``gripper.grasp_force`` of the robot file) or a
     ``franka_msgs/action/Move`` goal (``width``, ``speed``).

  ``speed`` is the largest rate of the planned opening (the gripper's speed for a move
  long enough to reach it). ``start_time_s`` and ``duration_s`` say when each step runs
  in the plan; a step starts when the one before it has ended (the gripper's action
  result, the trajectory controller's goal result).
- ``csv`` (``trajectory.csv``): every 1 kHz sample, as a libfranka-style control loop
  reads them, one line per 1 ms tick: ``t``, the 7 joint positions, velocities and
  accelerations (named after the joints), the planned ``gripper_width`` (m), the
  ``gripper_force`` to grasp with there (N; 0 where the gripper only moves), the
  phase index and name. Velocities and accelerations are central differences of the
  1 kHz positions, zero where the motion starts and ends.

Numbers are Python floats, which PyYAML and the csv module write in their shortest
round-trip form: reading a file back gives the same floats.
"""

from __future__ import annotations

import csv
import io
import json
import logging
from pathlib import Path

import numpy as np
import yaml

from ..exceptions import InputError
from ..physics.simulate import grasp_commands
from .steps import DT, GRASP_EPSILON_M, derivatives, run_steps

logger = logging.getLogger(__name__)

__all__ = ["FORMATS", "export_csv", "export_dir", "export_ros2", "load_run", "read_csv",
           "read_ros2"]

FORMATS = ("ros2", "csv")


def load_run(out_dir: str | Path) -> tuple[dict, dict]:
    """``report.json`` and ``trajectory.npz`` of a ``regrasp run`` folder.

    Raises:
        InputError: Not a feasible run's folder.
    """
    out_dir = Path(out_dir)
    rep, traj = out_dir / "report.json", out_dir / "trajectory.npz"
    if not rep.is_file():
        raise InputError(str(out_dir), "report.json", "the folder of a `regrasp run`", "missing")
    if not traj.is_file():
        raise InputError(str(out_dir), "trajectory.npz", "a feasible run's trajectory", "missing")
    with np.load(traj) as z:
        return json.loads(rep.read_text()), {k: z[k] for k in z.files}


def _robot(report: dict):
    from ..kinematics.robots import load_robot
    from ..plan.parse import load_plan

    plan = load_plan(report["plan_file"])
    robot = load_robot(plan.robot, plan.robot_base.matrix())
    names = list(plan.robot.arm_joints)
    missing = [n for n in names if n not in list(robot.model.names)]
    if missing:  # the URDF's names, checked
        raise InputError(str(plan.robot.path), "arm_joints", "joints of the URDF", missing)
    return plan.robot, names


def _floats(v) -> list[float]:
    return [float(x) for x in v]


def _stamp(seconds: float) -> dict:
    ns = int(round(seconds * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _move_goal(width: float, speed: float) -> dict:
    return {"action": "franka_msgs/action/Move", "goal": {"width": float(width),
                                                          "speed": float(speed)}}


def export_ros2(report: dict, trajectory: dict, path: str | Path, stride: int = 10) -> Path:
    """Write the ROS 2 export (module docstring) of a run to ``path``."""
    if stride < 1:
        raise InputError("--stride", "", "a positive number of samples", stride)
    spec, names = _robot(report)
    rs = run_steps(report, trajectory)
    phases = report["motion"]["phases"]
    t = rs.t
    steps: list[dict] = [{
        "kind": "move_to_start",
        "joint_positions": _floats(rs.q[0]),
        "gripper": _move_goal(rs.width[0], spec.gripper.speed),
        "note": "reach these joints slowly before the first trajectory (it starts there at rest)",
    }]
    for i, s in enumerate(rs.steps):
        if s.kind == "arm":
            idx = sorted(set(range(s.a, s.b, stride)) | {s.b - 1})
            points = [{"positions": _floats(rs.q[k]), "velocities": _floats(rs.qd[k]),
                       "accelerations": _floats(rs.qdd[k]),
                       "time_from_start": _stamp(t[k] - t[s.a])} for k in idx]
            end_moving = bool(np.any(rs.qd[s.b - 1] != 0.0) or np.any(rs.qdd[s.b - 1] != 0.0))
            steps.append({
                "kind": "trajectory", "step": i,
                "phases": [phases[p]["name"] for p in s.phases], "phase_indices": list(s.phases),
                "point_phase_indices": [int(rs.phase[k]) for k in idx],
                "start_time_s": float(t[s.a]), "duration_s": round(float(t[s.b - 1] - t[s.a]), 9),
                "ends_at_rest": not end_moving,
                "allow_nonzero_velocity_at_trajectory_end": end_moving,
                "trajectory": {"header": {"frame_id": ""}, "joint_names": list(names),
                               "points": points},
                "gripper_moves": [{"time_from_start_s": round(float(t[m.sample] - t[s.a]), 9),
                                   **_move_goal(m.width, m.speed)} for m in s.finger_moves],
            })
            continue
        head = {"kind": "gripper", "step": i, "phase": phases[s.phase]["name"],
                "phase_index": s.phase, "group": s.group, "start_time_s": float(t[s.a]),
                "duration_s": round(float(t[min(s.b, len(t) - 1)] - t[s.a]), 9)}
        if s.command == "grasp":
            steps.append({**head, "action": "franka_msgs/action/Grasp", "goal": {
                "width": float(s.width),
                "epsilon": {"inner": GRASP_EPSILON_M, "outer": GRASP_EPSILON_M},
                "speed": float(s.speed), "force": float(spec.gripper.grasp_force)}})
        else:
            steps.append({**head, **_move_goal(s.width, s.speed)})
    doc = {"format": "regrasp-exec ros2 export, steps in order",
           "plan": report["plan"], "robot": spec.name, "joint_names": list(names),
           "finger_joints": list(spec.finger_joints), "sample_period_s": DT, "stride": stride,
           "steps": steps}
    path = Path(path)
    path.write_text(f"# regrasp-exec export of {report['plan']} for ROS 2 (from report.json and "
                    "trajectory.npz)\n" + yaml.safe_dump(doc, sort_keys=False,
                                                         default_flow_style=None, width=100))
    logger.info("wrote %s (%.1f MB)", path, path.stat().st_size / 1e6)
    return path


def read_ros2(path: str | Path) -> dict:
    """Read a ROS 2 export back: ``joint_names``, ``steps`` (the YAML's), and the arm's
    samples ``t``, ``q``, ``qd``, ``qdd``, ``phase``, ``stretch`` of every trajectory point
    (absolute plan time)."""
    doc = yaml.safe_load(Path(path).read_text())
    t, q, qd, qdd, phase, stretch = [], [], [], [], [], []
    for step in doc["steps"]:
        if step["kind"] != "trajectory":
            continue
        for p, pid in zip(step["trajectory"]["points"], step["point_phase_indices"]):
            tf = p["time_from_start"]
            t.append(step["start_time_s"] + tf["sec"] + tf["nanosec"] * 1e-9)
            q.append(p["positions"])
            qd.append(p["velocities"])
            qdd.append(p["accelerations"])
            phase.append(pid)
            stretch.append(step["step"])
    return {"doc": doc, "joint_names": doc["joint_names"], "steps": doc["steps"],
            "t": np.array(t), "q": np.array(q), "qd": np.array(qd), "qdd": np.array(qdd),
            "phase": np.array(phase, int), "stretch": np.array(stretch, int)}


def export_csv(report: dict, trajectory: dict, path: str | Path) -> Path:
    """Write the 1 kHz CSV export (module docstring) of a run to ``path``."""
    spec, names = _robot(report)
    phases = report["motion"]["phases"]
    t, q = np.asarray(trajectory["t"], float), np.asarray(trajectory["q"], float)
    phase = np.asarray(trajectory["phase"], int)
    qd, qdd = derivatives(q)
    width, grasp = grasp_commands(report, trajectory)
    force = np.where(grasp, spec.gripper.grasp_force, 0.0)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["t"] + names + [f"d_{n}" for n in names] + [f"dd_{n}" for n in names]
               + ["gripper_width", "gripper_force", "phase", "phase_name"])
    r = repr
    for k in range(len(t)):
        w.writerow([r(float(t[k]))] + [r(float(x)) for x in q[k]] + [r(float(x)) for x in qd[k]]
                   + [r(float(x)) for x in qdd[k]]
                   + [r(float(width[k])), r(float(force[k])), int(phase[k]),
                      phases[phase[k]]["name"]])
    path = Path(path)
    path.write_text(buf.getvalue())
    logger.info("wrote %s (%d samples)", path, len(t))
    return path


def read_csv(path: str | Path) -> dict:
    """Read a CSV export back: ``t``, ``q``, ``qd``, ``qdd`` (T,7), ``gripper``,
    ``gripper_force``, ``phase``, ``phase_name``, ``joint_names``."""
    with Path(path).open(newline="") as fh:
        rows = list(csv.reader(fh))
    head, body = rows[0], rows[1:]
    num = np.array([[float(x) for x in row[:-2]] for row in body]).reshape(len(body), -1)
    return {"joint_names": head[1:8], "t": num[:, 0], "q": num[:, 1:8], "qd": num[:, 8:15],
            "qdd": num[:, 15:22], "gripper": num[:, 22], "gripper_force": num[:, 23],
            "phase": np.array([int(row[-2]) for row in body], int),
            "phase_name": [row[-1] for row in body]}


def export_dir(out_dir: str | Path, fmt: str, output: str | Path | None = None,
               stride: int = 10) -> Path:
    """``regrasp export OUT_DIR --format ros2|csv [-o FILE]``; default file in ``OUT_DIR``."""
    if fmt not in FORMATS:
        raise InputError("--format", "", f"one of {', '.join(FORMATS)}", fmt)
    out = Path(out_dir)
    report, trajectory = load_run(out)
    if fmt == "ros2":
        return export_ros2(report, trajectory, output or out / "trajectory_ros2.yaml", stride)
    return export_csv(report, trajectory, output or out / "trajectory.csv")
