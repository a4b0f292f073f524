"""Export a planned run for a real robot: ROS 2 trajectories or a 1 kHz CSV.

``regrasp export OUT_DIR --format ros2|csv`` reads ``report.json`` and
``trajectory.npz`` and writes one of:

- ``ros2`` (``trajectory_ros2.yaml``): the phases in execution order, each either a
  ``trajectory_msgs/JointTrajectory`` (the arm moves: transit, approach, carry, retreat)
  or a gripper command (the arm rests and the fingers move: close, open). A trajectory
  has the arm's joint names (the URDF's), and points with ``positions``, ``velocities``,
  ``accelerations`` and ``time_from_start`` (``sec``, ``nanosec``, from the phase's start)
  every ``stride`` samples (default 10: 100 Hz, which a ``joint_trajectory_controller``
  interpolates with quintic splines) and at the phase's last sample. A gripper command
  is ``grasp`` (closing onto the object: ``width``, ``speed``, ``force`` = ``grasp_force`` of the
  robot file, as ``franka_msgs/action/Grasp`` takes them) or ``move`` (``width``,
  ``speed``); ``speed`` is the largest rate of the planned opening (the gripper's speed
  for a move long enough to reach it). Where the fingers move while the arm moves (they
  open on during a retreat, move to the next grasp's opening in a transit, close most of
  the way during an approach), the trajectory step in which such a move starts has a
  ``gripper`` entry too: a ``move`` (``width``: where that move ends, perhaps in a later
  step; ``speed``) to send at its ``start_time_s``, alongside the trajectory.
- ``csv`` (``trajectory.csv``): every 1 kHz sample, as a libfranka-style control loop
  reads them, one line per 1 ms tick: ``t``, the 7 joint positions, velocities and
  accelerations (named after the joints), the planned ``gripper_width`` (m), the
  ``gripper_force`` to grasp with there (N; 0 where the gripper only moves), the
  phase index and name.

Velocities and accelerations are central differences of the 1 kHz positions (the
trajectory is jerk-limited, they are smooth), zero where the motion starts and ends.
Where a phase hands over to the next one without stopping, its last point has a
velocity: send the next trajectory to start at its ``start_time_s`` and the controller
goes on without a stop. Numbers are written with Python's shortest round-trip form, so
reading a file back gives the same floats.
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

logger = logging.getLogger(__name__)

__all__ = ["FORMATS", "export_csv", "export_dir", "export_ros2", "read_csv", "read_ros2"]

FORMATS = ("ros2", "csv")
DT = 0.001


def _num(x) -> str:
    """A float in YAML 1.1 form (a dot before any exponent, so PyYAML reads a float)."""
    s = repr(float(x))
    return s.replace("e", ".0e") if "e" in s and "." not in s else s


def _flow(v) -> str:
    return "[" + ", ".join(_num(x) for x in v) + "]"


def _derivatives(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations: central differences of the 1 kHz positions (across
    phase changes too: a phase may hand over to the next one moving), zero at the first
    and the last sample, where the robot is at rest."""
    if len(q) < 3:
        return np.zeros_like(q), np.zeros_like(q)
    qd = np.gradient(q, DT, axis=0)
    qd[[0, -1]] = 0.0
    qdd = np.gradient(qd, DT, axis=0)
    qdd[[0, -1]] = 0.0
    return qd, qdd


def _load(out_dir: Path) -> tuple[dict, dict]:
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


def _spans(phase: np.ndarray) -> list[tuple[int, int, int]]:
    """(phase index, first sample, last sample + 1) in execution order."""
    cut = np.concatenate([[0], np.flatnonzero(np.diff(phase)) + 1, [len(phase)]])
    return [(int(phase[a]), int(a), int(b)) for a, b in zip(cut[:-1], cut[1:])]


def _samples(report: dict, trajectory: dict):
    """What both exports read: the robot, the phases, the samples, their derivatives and
    the gripper commands (width, grasping) per sample."""
    spec, names = _robot(report)
    phases = report["motion"]["phases"]
    t, q = np.asarray(trajectory["t"], float), np.asarray(trajectory["q"], float)
    phase = np.asarray(trajectory["phase"], int)
    qd, qdd = _derivatives(q)
    width, grasp = grasp_commands(report, trajectory)
    return spec, names, phases, t, q, phase, qd, qdd, width, grasp


def export_ros2(report: dict, trajectory: dict, path: str | Path, stride: int = 10) -> Path:
    """Write the ROS 2 export (module docstring) of a run to ``path``."""
    if stride < 1:
        raise InputError("--stride", "", "a positive number of samples", stride)
    spec, names, phases, t, q, phase, qd, qdd, width, grasp = _samples(report, trajectory)
    out = [f"# regrasp-exec export of {report['plan']} for ROS 2 (from report.json and "
           "trajectory.npz); steps run in order",
           f"plan: {json.dumps(report['plan'])}", f"robot: {spec.name}",
           f"joint_names: [{', '.join(names)}]",
           f"finger_joints: [{', '.join(spec.finger_joints)}]",
           f"sample_period_s: {_num(DT)}", f"stride: {stride}", "steps:"]
    arm_moves = _arm_moves(q, phase)
    moves = _finger_moves(t, width, arm_moves)
    for pid, a, b in _spans(phase):
        ph = phases[pid]
        duration = t[min(b, len(t) - 1)] - t[a]  # to the next phase's first sample
        head = (f"  - {{phase: {ph['name']}, phase_index: {pid}, group: {ph['group']}, "
                f"segments: [{', '.join(str(s) for s in ph['segments'])}], "
                f"start_time_s: {_num(t[a])}, duration_s: {_num(round(duration, 9))}, ")
        if arm_moves[a]:
            idx = sorted(set(range(a, b, stride)) | {b - 1})
            # the fingers may move alongside (a gripper move sent during the trajectory)
            along = "".join(m + ", " for k0, m in moves if a <= k0 < b)
            out.append(head + "kind: trajectory, " + along)
            out.append("     trajectory: {header: {frame_id: ''}, joint_names: "
                       f"[{', '.join(names)}], points: [")
            for k in idx:
                ns = int(round((t[k] - t[a]) * 1e9))
                out.append(f"       {{positions: {_flow(q[k])}, velocities: {_flow(qd[k])}, "
                           f"accelerations: {_flow(qdd[k])}, time_from_start: "
                           f"{{sec: {ns // 1_000_000_000}, nanosec: {ns % 1_000_000_000}}}}},")
            out.append("     ]}}")
            continue
        if np.ptp(width[a:b]) > 0.0:
            speed = _peak_rate(width, a, b)
            if grasp[b - 1] and width[b - 1] < width[a]:
                cmd = (f"command: grasp, width: {_num(width[b - 1])}, speed: {_num(speed)}, "
                       f"force: {_num(spec.gripper.grasp_force)}}}")
            else:
                cmd = f"command: move, width: {_num(width[b - 1])}, speed: {_num(speed)}}}"
            out.append(head + "kind: gripper, " + cmd)
    path = Path(path)
    path.write_text("\n".join(out) + "\n")
    logger.info("wrote %s (%.1f MB)", path, path.stat().st_size / 1e6)
    return path


def _peak_rate(width: np.ndarray, a: int, b: int) -> float:
    """The largest rate of change of the opening over samples ``a`` to ``b`` (m/s)."""
    return round(float(np.abs(np.diff(width[max(a - 1, 0):b])).max(initial=0.0)) / DT, 9)


def _arm_moves(q: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Per sample, whether it is in a phase where the arm moves (a trajectory step)."""
    out = np.zeros(len(q), dtype=bool)
    for _, a, b in _spans(phase):
        out[a:b] = np.ptp(q[a:b], axis=0).max(initial=0.0) > 0.0
    return out


def _finger_moves(t: np.ndarray, width: np.ndarray, moving: np.ndarray) -> list[tuple[int, str]]:
    """Every move of the fingers while the arm moves (a run of samples of trajectory steps
    whose opening changes; a gripper step's own move is its command) as ``(its first
    sample, its gripper entry)``: to the width where it ends, at its largest rate."""
    step = (np.abs(np.diff(width)) > 0.0) & moving[1:] & moving[:-1]
    changing = np.concatenate([[False], step, [False]])
    edges = np.flatnonzero(np.diff(changing.astype(int)))
    out = []
    for a, b in zip(edges[::2], edges[1::2]):  # samples a..b: the opening changes a -> b
        a, b = int(a), int(b)
        out.append((a, f"gripper: {{command: move, width: {_num(width[b])}, speed: "
                       f"{_num(_peak_rate(width, a + 1, b + 1))}, start_time_s: {_num(t[a])}}}"))
    return out


def read_ros2(path: str | Path) -> dict:
    """Read a ROS 2 export back: ``joint_names``, ``steps`` (the YAML's), and the arm's
    samples ``t``, ``q``, ``qd``, ``qdd``, ``phase`` of every trajectory point (absolute time)."""
    doc = yaml.safe_load(Path(path).read_text())
    t, q, qd, qdd, phase = [], [], [], [], []
    for step in doc["steps"]:
        if step["kind"] != "trajectory":
            continue
        for p in step["trajectory"]["points"]:
            tf = p["time_from_start"]
            t.append(step["start_time_s"] + tf["sec"] + tf["nanosec"] * 1e-9)
            q.append(p["positions"])
            qd.append(p["velocities"])
            qdd.append(p["accelerations"])
            phase.append(step["phase_index"])
    return {"joint_names": doc["joint_names"], "steps": doc["steps"], "t": np.array(t),
            "q": np.array(q), "qd": np.array(qd), "qdd": np.array(qdd),
            "phase": np.array(phase, int)}


def export_csv(report: dict, trajectory: dict, path: str | Path) -> Path:
    """Write the 1 kHz CSV export (module docstring) of a run to ``path``."""
    spec, names, phases, t, q, phase, qd, qdd, width, grasp = _samples(report, trajectory)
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
    report, trajectory = _load(out)
    if fmt == "ros2":
        return export_ros2(report, trajectory, output or out / "trajectory_ros2.yaml", stride)
    return export_csv(report, trajectory, output or out / "trajectory.csv")
