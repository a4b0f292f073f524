"""What an execution measured, against the plan: ``execution.json``, ``execution.npz``,
``execution.png`` and the report's execution section.

Per phase (in the plan's order): the largest and the final tracking error of the measured
joints (rad, the largest over the 7) and of the TCP (m, the distance between the TCP at the
measured and at the planned joints, the robot file's kinematics), and the duration: an arm
phase from its first control cycle to the first at its last sample (the rest that ends a
stretch is not counted), a gripper step as long as the hand took; and the grasp results.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .steps import DT

logger = logging.getLogger(__name__)

__all__ = ["ExecutionResult", "phase_errors", "write_execution"]


def r7(x) -> float | None:
    """A number for JSON: rounded to 7 decimals, None when missing or not finite."""
    return None if x is None or not math.isfinite(float(x)) else round(float(x), 7)


@dataclass(frozen=True, eq=False)
class ExecutionResult:
    """An execution.

    Attributes:
        ok: Every step ran and every grasp held.
        cause: None, or why it stopped: ``start_far``, ``tracking``, ``grasp_failed``,
            ``grasp_lost``, ``gripper``, ``connection``, ``robot``, ``realtime``,
            ``interrupted``.
        detail: The stop (or the pass) in a sentence, with its numbers.
        stopped_at: None, or where: ``{step, phase, phase_name, plan_time_s}``.
        phases: Per phase (:func:`phase_errors`).
        max_joint_error_rad, max_tcp_error_m: Over the whole run (NaN: nothing measured).
        start: The start check: ``distance_rad``, ``joint``, ``moved``.
        duration_s, planned_duration_s: Measured (wall clock, from the first step) and planned.
        host: The robot's address.
        measured: ``t`` (s), ``k`` (the planned sample of each record), ``q`` (measured
            joints), ``hand_step`` (recorded while a gripper step ran), ``width_t``,
            ``width`` (measured openings).
    """

    ok: bool
    cause: str | None
    detail: str
    stopped_at: dict | None
    phases: list
    max_joint_error_rad: float
    max_tcp_error_m: float
    start: dict
    duration_s: float
    planned_duration_s: float
    host: str
    measured: dict = field(repr=False, default_factory=dict)

    def to_json(self) -> dict:
        return {"ok": self.ok, "cause": self.cause, "detail": self.detail,
                "stopped_at": self.stopped_at, "host": self.host,
                "max_joint_error_rad": r7(self.max_joint_error_rad),
                "max_tcp_error_m": r7(self.max_tcp_error_m), "start": self.start,
                "duration_s": r7(self.duration_s),
                "planned_duration_s": r7(self.planned_duration_s), "phases": self.phases}


def phase_errors(rs, phases: list, measured: dict, tcp, gripper_rows: dict
                 ) -> tuple[list, float, float]:
    """Per phase the errors of its records, its duration and its gripper result; and the
    run's largest joint and TCP errors.

    Args:
        rs: The run's :class:`.steps.RunSteps`.
        phases: ``report.json``'s ``motion.phases``.
        measured: :attr:`ExecutionResult.measured`.
        tcp: ``tcp(q) -> 4x4`` world TCP pose at the arm's joints ``q``.
        gripper_rows: Per gripper phase index, its result (command, widths, durations).
    """
    k, q, t = measured["k"], measured["q"], measured["t"]
    e_joint = np.abs(q - rs.q[k]).max(axis=1) if len(k) else np.zeros(0)
    planned_tcp = {int(kk): tcp(rs.q[kk])[:3, 3] for kk in np.unique(k)}
    e_tcp = np.array([np.linalg.norm(tcp(q[i])[:3, 3] - planned_tcp[int(k[i])])
                      for i in range(len(k))])
    rows = []
    for pid, ph in enumerate(phases):
        idx = np.flatnonzero(rs.phase == pid)
        if not len(idx):
            continue
        row = {"phase": pid, "name": ph["name"],
               "planned_duration_s": r7(rs.t[idx[-1]] - rs.t[idx[0]] + DT)}
        sel = np.flatnonzero(rs.phase[k] == pid) if len(k) else np.zeros(0, int)
        if pid in gripper_rows:
            row.update(kind="gripper", **gripper_rows[pid])
        else:
            row["kind"] = "arm" if len(sel) else "not_run"
        if len(sel):
            last = sel[-1]
            row.update(max_joint_error_rad=r7(e_joint[sel].max()),
                       final_joint_error_rad=r7(e_joint[last]),
                       max_tcp_error_m=r7(e_tcp[sel].max()), final_tcp_error_m=r7(e_tcp[last]))
            if pid not in gripper_rows:
                end = sel[np.argmax(k[sel])]
                row.update(duration_s=r7(t[end] - t[sel].min() + DT),
                           complete=bool(k[sel].max() >= idx[-1]))
        rows.append(row)
    max_je = float(e_joint.max()) if len(e_joint) else float("nan")
    max_te = float(e_tcp.max()) if len(e_tcp) else float("nan")
    return rows, max_je, max_te


def write_execution(out: Path, result: ExecutionResult, rs, joint_names) -> dict[str, Path]:
    """``execution.json``, ``execution.npz``, ``execution.png`` and the execution section of
    ``report.html`` / ``report.md`` in ``out``."""
    files = {"json": out / "execution.json", "npz": out / "execution.npz",
             "png": out / "execution.png"}
    files["json"].write_text(json.dumps(result.to_json(), indent=1) + "\n")
    np.savez_compressed(files["npz"], **result.measured)
    try:
        _plot(files["png"], result, rs, joint_names)
        _report_section(out, result, files["png"])
    except Exception as e:  # noqa: BLE001 - a figure must not hide the result
        logger.warning("execution figure not written: %s", e)
    return files


def _plot(path: Path, result: ExecutionResult, rs, joint_names) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = result.measured
    arm = ~m["hand_step"] if len(m["k"]) else np.zeros(0, bool)
    fig, axes = plt.subplots(2, 1, figsize=(10, 7), sharex=True,
                             gridspec_kw={"height_ratios": [3, 1]})
    for st in rs.steps:  # the gripper steps, shaded
        if st.kind == "gripper":
            for a in axes:
                a.axvspan(rs.t[st.a], rs.t[st.b - 1], color="0.9", lw=0)
    ax = axes[0]
    for j in range(rs.q.shape[1]):
        line, = ax.plot(rs.t, rs.q[:, j], lw=1.0, label=joint_names[j])
        if arm.any():
            ax.plot(rs.t[m["k"][arm]], m["q"][arm, j], ".", ms=1.0, color=line.get_color())
    ax.set_ylabel("joint (rad)")
    ax.set_title("planned (lines) and measured (dots) joints against plan time; grey: gripper"
                 + ("" if result.ok else f"; stopped: {result.cause}"))
    ax.legend(fontsize=7, ncol=7, loc="upper center")
    ax = axes[1]
    if arm.any():
        err = np.abs(m["q"][arm] - rs.q[m["k"][arm]]).max(axis=1) * 1000.0
        ax.plot(rs.t[m["k"][arm]], err, lw=0.8)
    ax.set_ylabel("largest joint\nerror (mrad)")
    ax.set_xlabel("plan time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _report_section(out: Path, result: ExecutionResult, figure: Path) -> None:
    from ..report.write import add_section

    def mm(v) -> str:
        return "" if v is None else f"{v * 1000:.2f}"

    items = [f"robot at {result.host}: " + ("every step ran and every grasp held" if result.ok
                                             else f"stopped ({result.cause}): {result.detail}"),
             f"largest tracking error: {mm(r7(result.max_tcp_error_m))} mm at the TCP, "
             f"{mm(r7(result.max_joint_error_rad))} mrad in a joint",
             f"duration {result.duration_s:.2f} s by the wall clock (planned "
             f"{result.planned_duration_s:.2f} s; the arm phases below in the robot's time, one "
             "sample per 1 ms control cycle, the gripper steps as long as the hand took)"]
    heads = ["phase", "kind", "max TCP error (mm)", "final TCP error (mm)",
             "max joint error (mrad)", "duration (s)", "planned (s)", "grasp"]
    rows = []
    for p in result.phases:
        grasp = "" if p.get("command") != "grasp" else (
            ("held" if p["held"] else "not held") + f" at {mm(p['measured_width_m'])} mm")
        rows.append([f"{p['phase']} {p['name']}", p["kind"], mm(p.get("max_tcp_error_m")),
                     mm(p.get("final_tcp_error_m")), mm(p.get("max_joint_error_rad")),
                     "" if p.get("duration_s") is None else f"{p['duration_s']:.3f}",
                     f"{p['planned_duration_s']:.3f}", grasp])
    add_section(out, "execution", "Execution on the robot", items, heads, rows, figure,
                "Planned against measured joints, and the largest joint error")
