"""Physics check of a planned motion in MuJoCo: does the object really pivot, slide, lift
and pour as planned?

A feasible plan is proven kinematically only: the object is assumed to follow the TCP
rigidly. Here the arm follows ``trajectory.npz`` at 1 kHz through a computed-torque
loop (``tau = M(q) (qdd_ref + kp e + kd de) + bias``, 200 rad/s bandwidth, MuJoCo's
effort limits), the fingers squeeze with the hand's grasp force whenever the plan holds
the object, and the object is a free body on the table (:mod:`.sim_model`: the contacts
are the hand's pads, not the grasp metric's model). The result says whether the object
ended every segment where the plan says (per segment kind, ``SimParams.end_tol``), how
far it slipped in the hand, how well the arm tracked, how often the commanded torques
exceeded the effort limits, and the first thing that went wrong:

- ``slip``: while carried, the object moved in the hand by more than 3 mm / 2 deg: its
  point at the TCP when the carry starts moved that far from the TCP, or it turned
  that much in the hand (the size that changes a grasp: a sixth of the pad);
- ``drop``: while carried, both fingers lost contact (for 50 ms) and the object left
  its planned pose: it fell;
- ``lost_contact``: while carried, a finger lost contact (50 ms) but nothing fell;
- ``torque_limit``: a commanded arm torque exceeded the joint's effort limit (MuJoCo
  clamps it; the real arm would stop);
- ``robot_table``: a robot link or finger pressed on the table;
- ``table``: not held, the object did not rest where the plan has it (it tipped or slid
  on the table after a release, or was pushed), or a segment ended off its pose
  without any of the above.

The gripper command is read from the trajectory: where the planned opening is the
group's grasp width (``motion.grasps_executed``), the gripper grasps (it closes at the
hand's speed until the fingers stop at the object and press with the grasp force);
elsewhere it moves to the planned opening. An edited trajectory that opens mid-carry drops the object.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from ..exceptions import InputError
from .sim_model import ContactParams, SimParams, build_model

logger = logging.getLogger(__name__)

__all__ = ["CAUSES", "SimParams", "SimulationResult", "grasp_commands", "plot_simulation",
           "read_run", "sim_params_record", "simulate", "simulate_dir", "write_simulation"]

CAUSES = ("torque_limit", "robot_table", "slip", "drop", "lost_contact", "table", "obstacle")
GRASP_WIDTH_TOL = 1e-4  # m: the planned opening is at the grasp width


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """A simulated run.

    Attributes:
        ok: Every segment ended within its kind's tolerance of its planned pose, and
            nothing slipped, fell, lost contact, hit the table, touched an obstacle
            or saturated a joint.
        cause: None, or the first failure in time (one of :data:`CAUSES`).
        detail: The failure (or the pass) in a sentence, with its numbers.
        failure_time: Time (s) of that failure (nan when ok).
        failure_phase: Index of the phase it happened in (-1 when ok).
        failure_segments: The plan segments of that phase.
        end_errors: (S, 2) per segment, the object's end-pose error (m, rad).
        end_tolerances: (S, 2) per segment, the tolerance of its kind (m, rad).
        end_samples: (S,) trajectory sample where each segment ends.
        max_slip_m, max_slip_rad: Largest slip of the object in the hand while carried.
        dropped: The object fell out of the hand.
        final_object_pose: 4x4, robot base frame (world).
        t: (T,) time (s); object_pose: (T,4,4) simulated; pos_error, rot_error: (T,) against
            the plan; slip_m, slip_rad: (T,) in the hand (nan when not carried);
            contacts: (T,2) left / right finger touches the object; tcp_error: (T,) the
            TCP's distance from the planned TCP (m).
        tracking_error_m: Largest TCP distance from the planned TCP.
        max_torque_ratio: Largest commanded |tau| / effort limit of an arm joint.
        torque_saturated: Samples where a commanded arm torque exceeded its limit.
        robot_table_n: Largest force (N) of the robot on the table.
        params: Every parameter simulated with (:func:`sim_params_record`).
        overridden: Names of the parameters not at their defaults.
        wall_time_s: Time the simulation took.
    """

    ok: bool
    cause: str | None
    detail: str
    failure_time: float
    failure_phase: int
    failure_segments: tuple
    end_errors: np.ndarray
    end_tolerances: np.ndarray
    end_samples: np.ndarray
    max_slip_m: float
    max_slip_rad: float
    dropped: bool
    final_object_pose: np.ndarray
    t: np.ndarray
    object_pose: np.ndarray
    pos_error: np.ndarray
    rot_error: np.ndarray
    slip_m: np.ndarray
    slip_rad: np.ndarray
    contacts: np.ndarray
    tcp_error: np.ndarray
    tracking_error_m: float
    max_torque_ratio: float
    torque_saturated: int
    robot_table_n: float
    params: dict
    overridden: tuple
    wall_time_s: float

    @property
    def friction(self) -> tuple[float, float]:
        """(gripper, table) coefficients simulated."""
        return self.params["friction_gripper"], self.params["friction_table"]

    @property
    def realtime_factor(self) -> float:
        """Simulated time over wall time."""
        return float(self.t[-1] - self.t[0]) / max(self.wall_time_s, 1e-9)

    def to_report(self) -> dict:
        """The ``simulation`` key of ``report.json``."""
        return {
            "ok": bool(self.ok),
            "cause": self.cause,
            "detail": self.detail,
            "failure": None if self.ok else {
                "t": _r(self.failure_time), "phase": int(self.failure_phase),
                "segments": list(self.failure_segments)},
            "segments": [{"end_error_m": _r(e[0]), "end_error_rad": _r(e[1]),
                          "tol_m": _r(tol[0]), "tol_rad": _r(tol[1])}
                         for e, tol in zip(self.end_errors, self.end_tolerances)],
            "max_slip_m": _r(self.max_slip_m),
            "max_slip_rad": _r(self.max_slip_rad),
            "dropped": bool(self.dropped),
            "tracking_error_m": _r(self.tracking_error_m),
            "max_torque_ratio": _r(self.max_torque_ratio),
            "torque_saturated_samples": int(self.torque_saturated),
            "robot_table_force_n": _r(self.robot_table_n),
            "final_object_pose": [[_r(v) for v in row] for row in self.final_object_pose],
            "params": self.params,
            "overridden": list(self.overridden),
        }


def _r(x) -> float | None:
    x = float(x)
    return round(x, 7) if np.isfinite(x) else None


def _angle(R: np.ndarray) -> np.ndarray:
    """Rotation angles of (..., 3, 3) matrices."""
    c = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    return np.arccos(np.clip(c, -1.0, 1.0))


def grasp_commands(report: dict, trajectory: dict) -> tuple[np.ndarray, np.ndarray]:
    """Per sample, the planned opening (m) and whether the gripper grasps there (bool):
    the opening is at its group's grasp width (``motion.grasps_executed[g].width``)."""
    motion = report.get("motion") or {}
    phases, grasps = motion.get("phases") or [], motion.get("grasps_executed") or []
    width = np.asarray(trajectory["gripper"], float)
    phase = np.asarray(trajectory["phase"], int)
    widths = np.array([grasps[p["group"]]["width"] if p["group"] < len(grasps) else np.nan
                       for p in phases] or [np.nan])
    wg = widths[np.clip(phase, 0, len(widths) - 1)]
    return width, np.isfinite(wg) & (width <= wg + GRASP_WIDTH_TOL)


def _poses(xyz_wxyz: np.ndarray) -> np.ndarray:
    """(T,4,4) poses from (T,7) positions and unit quaternions (w, x, y, z)."""
    p, (w, x, y, z) = xyz_wxyz[:, :3], xyz_wxyz[:, 3:].T
    M = np.tile(np.eye(4), (len(p), 1, 1))
    M[:, :3, 3] = p
    M[:, 0, 0], M[:, 0, 1], M[:, 0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    M[:, 1, 0], M[:, 1, 1], M[:, 1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    M[:, 2, 0], M[:, 2, 1], M[:, 2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return M


def _slice(idx: np.ndarray):
    """``idx`` as a slice when it is a run of consecutive indices (cheaper to index with)."""
    idx = np.asarray(idx)
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


def _runs(mask: np.ndarray, n: int) -> int | None:
    """Index where the first run of at least ``n`` True samples starts."""
    k = 0
    for i, m in enumerate(mask):
        k = k + 1 if m else 0
        if k >= n:
            return i - n + 1
    return None


def sim_params_record(params: SimParams, contact: ContactParams, plan_mu: float,
                      mass: float) -> tuple[dict, tuple[str, ...]]:
    """``simulation.params`` (every parameter simulated with, SI units, angles in rad) and
    which of them are not the defaults (overrides of the plan, the robot file or
    :class:`SimParams`)."""
    base = SimParams()
    rec = {
        "friction_gripper": contact.mu, "friction_table": contact.mu_table,
        "torsion_m": round(contact.torsion, 7), "rolling_m": round(contact.rolling, 7),
        "pad_size_m": list(contact.pad_size), "grasp_force_n": contact.grasp_force,
        "object_mass_kg": round(mass * params.mass_scale, 7),
        "mass_scale": params.mass_scale, "com_offset_m": list(params.com_offset),
        "table_offset_m": params.table_offset,
        "timestep_s": params.timestep, "solver": params.solver,
        "iterations": params.iterations, "noslip_iterations": params.noslip_iterations,
        "cone": "elliptic", "integrator": "implicitfast",
        "pad_condim": 6, "pad_timeconst_s": params.pad_timeconst,
        "table_timeconst_s": params.table_timeconst, "joint_bandwidth_rad_s": params.joint_bandwidth,
        "slip_tol_m": params.slip_tol_m, "slip_tol_rad": round(params.slip_tol_rad, 7),
        "rest_tol_m": params.rest_tol_m, "rest_tol_rad": round(params.rest_tol_rad, 7),
        "end_tol": {k: [v[0], round(v[1], 7)] for k, v in sorted(params.end_tol.items())},
        "contact_loss_s": params.contact_loss_s, "robot_contact_n": params.robot_contact_n,
        "mujoco": mujoco.__version__,
    }
    over = []
    if params.gripper_friction is not None and params.gripper_friction != plan_mu:
        over.append("friction_gripper")
    for f in dataclasses.fields(SimParams):
        if f.name == "gripper_friction":
            continue
        if getattr(params, f.name) != getattr(base, f.name):
            over.append(f.name)
    return rec, tuple(over)


def simulate(report: dict, trajectory: dict, plan=None, params: SimParams | None = None
             ) -> SimulationResult:
    """Simulate a planned run.

    Args:
        report: The run's ``report.json`` content (``motion.phases``, ``object``,
            ``table_height``, ``segments``, ``plan_file``).
        trajectory: ``t, q, gripper, phase, object_pose`` (``trajectory.npz``).
        plan: The plan (friction, robot, base); default: ``load_plan(report["plan_file"])``.
        params: Settings (``gripper_friction`` overrides the plan's, and so on).
    """
    from ..plan.parse import load_plan

    params = params or SimParams()
    if plan is None:
        plan = load_plan(report["plan_file"])
    fr = plan.environment.friction
    mu = fr.gripper if params.gripper_friction is None else params.gripper_friction
    P = np.asarray(trajectory["object_pose"], float)
    obstacles = (report.get("scene") or {}).get("obstacles") or ()
    sim = build_model(plan.robot, plan.robot_base.matrix(), report["table_height"],
                      report["object"]["box_extents"], P[0], report["object"]["mass"], mu,
                      fr.table, params, obstacles=obstacles)
    m = sim.model
    d = mujoco.MjData(m)
    dt = params.timestep
    t = np.asarray(trajectory["t"], float)
    q = np.asarray(trajectory["q"], float)
    qd = np.gradient(q, dt, axis=0)
    qdd = np.gradient(qd, dt, axis=0)
    width, grasp = grasp_commands(report, trajectory)
    # grasping, the finger target closes fully at the hand's speed: the fingers stop at the
    # object and the actuator saturates at its force limit (the grasp force); released, it
    # opens from where the fingers are, at that speed, to the planned opening
    goal = np.where(grasp, 0.0, 0.5 * width)
    step = 0.5 * plan.robot.gripper.speed * dt
    fq = int(sim.finger_qpos[0])
    tgt = 0.5 * float(width[0])
    T = len(t)
    aq, ad, oq = sim.arm_qpos, sim.arm_dof, sim.object_qpos
    d.qpos[aq] = q[0]
    d.qpos[sim.finger_qpos] = 0.5 * width[0]
    d.qpos[oq:oq + 3] = P[0, :3, 3] + [0.0, 0.0, params.table_offset]
    mujoco.mju_mat2Quat(d.qpos[oq + 3:oq + 7], P[0, :3, :3].ravel())
    mujoco.mj_forward(m, d)
    wn = params.joint_bandwidth
    kp, kd = wn * wn, 2.0 * wn
    acc, Macc = np.zeros(m.nv), np.zeros(m.nv)
    grip_act = m.actuator("gripper").id
    arm_act = np.array([m.actuator(j).id for j in plan.robot.arm_joints])
    rec = np.zeros((T, m.nsensordata))  # tcp xyz, wxyz, finger contacts, robot-table found + force
    obj = np.zeros((T, 7))
    taus = np.zeros((T, len(aq)))
    aq, ad, arm_act = _slice(aq), _slice(ad), _slice(arm_act)  # views, not copies, per step
    t0 = time.perf_counter()
    for k in range(T):
        mujoco.mj_step1(m, d)  # positions and velocities, contacts, sensors of this sample
        rec[k] = d.sensordata
        obj[k] = d.qpos[oq:oq + 7]
        acc[ad] = qdd[k] + kp * (q[k] - d.qpos[aq]) + kd * (qd[k] - d.qvel[ad])
        mujoco.mj_mulM(m, d, Macc, acc)
        taus[k] = tau = Macc[ad] + d.qfrc_bias[ad] - d.qfrc_passive[ad]
        d.ctrl[arm_act] = tau
        if not grasp[k] and tgt < d.qpos[fq]:
            tgt = float(d.qpos[fq])
        tgt += min(max(goal[k] - tgt, -step), step)
        d.ctrl[grip_act] = tgt
        mujoco.mj_step2(m, d)
    wall = time.perf_counter() - t0
    S, tcp = _poses(obj), _poses(rec[:, :7])
    contacts = rec[:, 7:9] > 0
    table_force = np.linalg.norm(rec[:, 10:13], axis=1) * (rec[:, 9] > 0)
    ratio = np.abs(taus) / sim.torque_limit
    # the planned TCP, by the same model's kinematics at the planned joints
    dk = mujoco.MjData(m)
    planned_tcp = np.zeros((T, 3))
    for k in range(T):
        dk.qpos[aq] = q[k]
        mujoco.mj_kinematics(m, dk)
        planned_tcp[k] = dk.site_xpos[sim.tcp_site]
    tcp_err = np.linalg.norm(planned_tcp - tcp[:, :3, 3], axis=1)
    logger.info("simulated %.2f s in %.2f s (%.1fx real time), TCP tracking %.3f mm",
                t[-1] - t[0], wall, (t[-1] - t[0]) / max(wall, 1e-9), tcp_err.max() * 1e3)
    record, over = sim_params_record(params, sim.contact, fr.gripper, report["object"]["mass"])
    if params.table_offset:  # the plan's poses on the moved table
        P = P.copy()
        P[:, 2, 3] += params.table_offset
        trajectory = dict(trajectory, object_pose=P)
        report = dict(report, segments=[dict(s, end_pose=_lift(s["end_pose"], params.table_offset))
                                        for s in report["segments"]])
    result = _evaluate(report, trajectory, params, S, tcp, contacts, tcp_err, ratio, table_force,
                       record, over, wall)
    touching = np.stack([rec[:, m.sensor_adr[m.sensor(f"obstacle{i}_contacts").id]] > 0
                         for i in range(len(obstacles))], axis=1) if obstacles else np.zeros((T, 0), bool)
    return obstacle_contact(result, touching, t, obstacles, trajectory, report)


def obstacle_contact(result: SimulationResult, touching: np.ndarray, t: np.ndarray,
                     obstacles, trajectory=None, report=None) -> SimulationResult:
    """``result``, failed with cause ``obstacle`` when anything touched an obstacle
    (``touching`` (T,K): its contact sensors) and nothing else failed; with another
    failure, the contact is added to its detail. With ``trajectory`` and ``report`` the
    failure's phase and segments are those of the first touching sample."""
    if not touching.size or not touching.any():
        return result
    k, i = np.argwhere(touching)[0]
    what = (f"{obstacles[i].get('name', f'obstacle {i}')} ({obstacles[i].get('source', '')}) "
            f"was touched at t={t[k]:.3f} s")
    if result.ok:
        when = {"failure_time": float(t[k])}
        if trajectory is not None and report is not None:
            ph = int(np.asarray(trajectory["phase"])[k])
            when.update(failure_phase=ph, failure_segments=tuple(
                report["motion"]["phases"][ph].get("segments") or ()))
        return dataclasses.replace(result, ok=False, cause="obstacle", detail=what, **when)
    return dataclasses.replace(result, detail=f"{result.detail}; {what}")


def _lift(M, dz: float) -> list:
    M = np.array(M, float)
    M[2, 3] += dz
    return M.tolist()


def _evaluate(report, trajectory, params, S, tcp, contacts, tcp_err, ratio, table_force,
              record, over, wall) -> SimulationResult:
    """Errors against the plan, slip in the hand, contacts, torques, and the first failure."""
    t = np.asarray(trajectory["t"], float)
    P = np.asarray(trajectory["object_pose"], float)
    phase = np.asarray(trajectory["phase"], int)
    phases = report["motion"]["phases"]
    pos_err = np.linalg.norm(S[:, :3, 3] - P[:, :3, 3], axis=1)
    rot_err = _angle(np.swapaxes(P[:, :3, :3], 1, 2) @ S[:, :3, :3])
    off = (pos_err > params.rest_tol_m) | (rot_err > params.rest_tol_rad)
    T = len(t)
    slip_m, slip_r = np.full(T, np.nan), np.full(T, np.nan)
    carried = np.zeros(T, bool)
    events: list[tuple[float, str, str, int]] = []  # time, cause, sentence, sample
    dropped = False
    n_loss = max(1, int(round(params.contact_loss_s / params.timestep)))

    def where(k: int) -> str:
        ph = phases[phase[k]] if 0 <= phase[k] < len(phases) else {"name": "?", "group": -1,
                                                                     "segments": []}
        return f"{ph['name']} of group {ph['group']}, segments {ph.get('segments')}"

    sat = np.flatnonzero((ratio > 1.0).any(axis=1))
    if sat.size:
        k = int(sat[0])
        j = int(np.argmax(ratio[k]))
        events.append((t[k], "torque_limit", f"joint {j + 1} was commanded {ratio[k, j] * 100:.0f} % "
                       f"of its effort limit at t = {t[k]:.3f} s ({where(k)}; {sat.size} samples "
                       "over a limit in all)", k))
    touch = np.flatnonzero(table_force > params.robot_contact_n)
    if touch.size:
        k = int(touch[0])
        events.append((t[k], "robot_table", f"the robot pressed on the table with "
                       f"{table_force[k]:.1f} N at t = {t[k]:.3f} s ({where(k)}; at most "
                       f"{table_force.max():.1f} N)", k))
    for i, ph in enumerate(phases):
        idx = np.flatnonzero(phase == i)
        if ph["name"] != "carry" or idx.size == 0:
            continue
        carried[idx] = True
        rel = np.linalg.inv(tcp[idx]) @ S[idx]  # the object in the hand
        # the object's point at the TCP when the carry starts: where it is in the hand since
        p = rel[0, :3, :3].T @ -rel[0, :3, 3]
        slip_m[idx] = np.linalg.norm(rel[:, :3, :3] @ p + rel[:, :3, 3], axis=1)
        slip_r[idx] = _angle(rel[0, :3, :3].T @ rel[:, :3, :3])
        what = f"the carry of segments {ph['segments']}"
        bad = np.flatnonzero((slip_m[idx] > params.slip_tol_m) | (slip_r[idx] > params.slip_tol_rad))
        both = _runs(~contacts[idx].any(axis=1), n_loss)
        one = _runs(~contacts[idx].all(axis=1), n_loss)
        fell = both is not None and off[idx[both]:idx[-1] + 1].any()
        # a slip is timed from its onset (a third of the tolerance, not crossed back before
        # the tolerance is): what the arm feels of it (torque peaks) comes after, not before
        onset = None
        if bad.size:
            small = (slip_m[idx[:bad[0] + 1]] > params.slip_tol_m / 3) | (
                slip_r[idx[:bad[0] + 1]] > params.slip_tol_rad / 3)
            onset = idx[int(np.flatnonzero(~small)[-1]) + 1 if (~small).any() else 0]
        if bad.size and not fell:  # a slip that ends in a fall is the fall
            k = idx[bad[0]]
            events.append((t[onset], "slip", f"the object slipped {slip_m[k] * 1e3:.1f} mm / "
                           f"{np.degrees(slip_r[k]):.1f} deg in the hand at t = {t[k]:.3f} s, "
                           f"from t = {t[onset]:.3f} s ({what}; at most "
                           f"{slip_m[idx].max() * 1e3:.1f} mm / {np.degrees(slip_r[idx].max()):.1f}"
                           " deg)", onset))
        if fell:
            dropped = True
            k = idx[both]
            k0 = k if onset is None else min(k, onset)
            events.append((t[k0], "drop", f"both fingers lost contact at t = {t[k]:.3f} s ({what}"
                           + ("" if onset is None or onset >= k else
                              f", slipping from t = {t[onset]:.3f} s")
                           + f") and the object fell {pos_err[idx[-1]] * 1e3:.0f} mm from the plan",
                           k0))
        elif one is not None:
            k = idx[one]
            events.append((t[k], "lost_contact", f"a finger lost contact for at least "
                           f"{params.contact_loss_s * 1e3:.0f} ms at t = {t[k]:.3f} s ({what})", k))
    rest = np.flatnonzero(off & ~carried)
    if rest.size:
        k = rest[0]
        events.append((t[k], "table", f"not held, the object was {pos_err[k] * 1e3:.1f} mm / "
                       f"{np.degrees(rot_err[k]):.1f} deg off its planned pose at t = {t[k]:.3f} s"
                       f" ({where(k)})", k))
    ends, samples, tols = [], [], []
    for i, seg in enumerate(report["segments"]):
        tols.append(params.end_tolerance(seg.get("kind", "")))
        idx = np.flatnonzero(np.isin(phase, [j for j, p in enumerate(phases)
                                             if p["name"] == "carry" and i in p["segments"]]))
        if idx.size == 0:
            ends.append((np.nan, np.nan))
            samples.append(-1)
            continue
        E = np.asarray(seg["end_pose"], float)
        dist = np.linalg.norm(P[idx, :3, 3] - E[:3, 3], axis=1) + 0.1 * _angle(
            E[:3, :3].T @ P[idx, :3, :3])
        k = idx[np.flatnonzero(dist <= dist.min() + 1e-6)[0]]
        ends.append((pos_err[k], rot_err[k]))
        samples.append(k)
    ends = np.array(ends, float).reshape(-1, 2)  # nan: a segment the trajectory does not carry
    tols = np.array(tols, float).reshape(-1, 2)
    bad_end = np.flatnonzero((ends[:, 0] > tols[:, 0]) | (ends[:, 1] > tols[:, 1]))
    if bad_end.size and not events:
        i = int(bad_end[0])
        events.append((t[samples[i]], "table", f"segment {i} ({report['segments'][i].get('kind')})"
                       f" ended {ends[i, 0] * 1e3:.1f} mm / {np.degrees(ends[i, 1]):.1f} deg from "
                       f"its planned pose (tolerance {tols[i, 0] * 1e3:.0f} mm / "
                       f"{np.degrees(tols[i, 1]):.0f} deg)", samples[i]))
    events.sort(key=lambda e: (e[0], CAUSES.index(e[1])))
    ok = not events
    fail_k = -1 if ok else int(events[0][3])
    if ok:
        worst = np.nan_to_num(ends, nan=0.0).max(axis=0, initial=0.0)
        detail = (f"every segment ended within its tolerance (at most {worst[0] * 1e3:.1f} mm / "
                  f"{np.degrees(worst[1]):.1f} deg), the object slipped at most "
                  f"{np.nanmax(slip_m, initial=0.0) * 1e3:.1f} mm / "
                  f"{np.degrees(np.nanmax(slip_r, initial=0.0)):.1f} deg in the hand "
                  f"(limit {params.slip_tol_m * 1e3:.0f} mm / {np.degrees(params.slip_tol_rad):.0f}"
                  " deg), nothing fell")
        if np.isnan(ends).any():
            detail += f"; segments {np.flatnonzero(np.isnan(ends[:, 0])).tolist()} not carried"
    else:
        detail = events[0][2]
    if over:
        detail += f" [overridden: {', '.join(over)}]"
    fph = -1 if ok else int(phase[fail_k])
    return SimulationResult(
        ok=ok, cause=None if ok else events[0][1], detail=detail,
        failure_time=np.nan if ok else float(t[fail_k]), failure_phase=fph,
        failure_segments=tuple(phases[fph].get("segments", ())) if 0 <= fph < len(phases) else (),
        end_errors=ends, end_tolerances=tols,
        end_samples=np.array(samples), max_slip_m=float(np.max(np.nan_to_num(slip_m), initial=0.0)),
        max_slip_rad=float(np.max(np.nan_to_num(slip_r), initial=0.0)), dropped=dropped,
        final_object_pose=S[-1].copy(), t=t, object_pose=S, pos_error=pos_err,
        rot_error=rot_err, slip_m=slip_m, slip_rad=slip_r, contacts=contacts, tcp_error=tcp_err,
        tracking_error_m=float(tcp_err.max(initial=0.0)),
        max_torque_ratio=float(ratio.max(initial=0.0)), torque_saturated=int(sat.size),
        robot_table_n=float(table_force.max(initial=0.0)), params=record, overridden=over,
        wall_time_s=wall)


def read_run(out_dir: Path) -> tuple[dict, dict]:
    """``report.json`` and ``trajectory.npz`` of a run's folder (bad input: InputError)."""
    rep_path, traj_path = out_dir / "report.json", out_dir / "trajectory.npz"
    if not rep_path.is_file():
        raise InputError(str(out_dir), "report.json", "the folder of a `regrasp run`", "missing")
    report = json.loads(rep_path.read_text())
    if not traj_path.is_file():
        raise InputError(str(out_dir), "trajectory.npz", "a feasible run's trajectory (regrasp "
                         "writes it only for a feasible motion)", "missing")
    with np.load(traj_path) as z:
        trajectory = {k: z[k] for k in z.files}
    return report, trajectory


def simulate_dir(out_dir: str | Path, params: SimParams | None = None) -> SimulationResult:
    """``regrasp simulate OUT_DIR``: simulate a run's ``report.json`` and ``trajectory.npz``
    and write the results there (:func:`write_simulation`; with the variations:
    :func:`.sensitivity.sensitivity_dir`)."""
    out = Path(out_dir)
    report, trajectory = read_run(out)
    result = simulate(report, trajectory, params=params)
    write_simulation(out, result, trajectory)
    return result


def write_simulation(out_dir: str | Path, result: SimulationResult, trajectory: dict,
                     sensitivity: dict | None = None) -> dict[str, Path]:
    """Add ``simulation`` to ``OUT_DIR/report.json`` (read, add the key, write back; with
    ``sensitivity`` its ``simulation.sensitivity``), write ``simulation.npz`` (``t``,
    simulated ``object_pose``, errors, slip, contacts), ``simulation.png`` and a section
    in ``report.html`` and ``report.md``."""
    from ..report.write import add_simulation_section

    out = Path(out_dir)
    rep_path = out / "report.json"
    report = json.loads(rep_path.read_text())
    report["simulation"] = result.to_report()
    if sensitivity is not None:
        report["simulation"]["sensitivity"] = sensitivity
    rep_path.write_text(json.dumps(report, indent=2, allow_nan=False) + "\n")
    files = {"json": rep_path, "npz": out / "simulation.npz", "png": out / "simulation.png"}
    np.savez_compressed(files["npz"], t=result.t, object_pose=result.object_pose,
                        pos_error=result.pos_error, rot_error=result.rot_error,
                        slip_m=result.slip_m, slip_rad=result.slip_rad, contacts=result.contacts)
    names = [p["name"] for p in report["motion"]["phases"]]
    plot_simulation(result, np.asarray(trajectory["phase"]), names, files["png"])
    p = result.params
    items = [("physics: ok, " if result.ok else f"physics: FAILED ({result.cause}), ")
             + result.detail,
             f"MuJoCo {mujoco.__version__}, {1 / p['timestep_s']:.0f} Hz, {p['solver']} "
             f"({p['iterations']} iterations, {p['noslip_iterations']} noslip); the hand's pads "
             f"{p['pad_size_m'][0] * 1e3:.1f} x {p['pad_size_m'][1] * 1e3:.1f} mm: friction "
             f"{p['friction_gripper']:g}, torsion {p['torsion_m'] * 1e3:.2f} mm, rolling "
             f"{p['rolling_m'] * 1e3:.2f} mm, {p['grasp_force_n']:g} N per finger; table "
             f"friction {p['friction_table']:g}"
             + (f"; overridden: {', '.join(result.overridden)}" if result.overridden else ""),
             f"{result.t[-1]:.2f} s simulated in {result.wall_time_s:.2f} s "
             f"({result.realtime_factor:.0f}x real time)",
             f"largest slip in the hand {result.max_slip_m * 1e3:.2f} mm / "
             f"{np.degrees(result.max_slip_rad):.2f} deg (limit {p['slip_tol_m'] * 1e3:.0f} mm / "
             f"{np.degrees(p['slip_tol_rad']):.0f} deg); dropped: {result.dropped}; TCP tracking "
             f"within {result.tracking_error_m * 1e3:.2f} mm; torques at most "
             f"{result.max_torque_ratio * 100:.0f} % of the effort limits "
             f"({result.torque_saturated} samples over); robot on the table at most "
             f"{result.robot_table_n:.1f} N"]
    rows = [[str(i), seg["kind"], f"{e[0] * 1e3:.2f}", f"{np.degrees(e[1]):.2f}",
             f"{tol[0] * 1e3:.0f} mm / {np.degrees(tol[1]):.0f} deg",
             "yes" if e[0] <= tol[0] and e[1] <= tol[1] else "no"]
            for i, (seg, e, tol) in enumerate(zip(report["segments"], result.end_errors,
                                                  result.end_tolerances))]
    heads = ["segment", "kind", "end error (mm)", "end error (deg)", "tolerance", "within"]
    sens = report["simulation"].get("sensitivity")
    if sens:
        items.append(f"sensitivity: {sens['passed']}/{sens['total']} variations pass ("
                     + "; ".join(f"{r['variation']}: {'ok' if r['ok'] else r['cause']}"
                                 for r in sens["runs"]) + ")")
    files.update(add_simulation_section(out, items, heads, rows, files["png"]))
    return files


def plot_simulation(result: SimulationResult, phase: np.ndarray, phase_names, path) -> Path:
    """``simulation.png``: the object's position and orientation error against the plan,
    and its slip in the hand, over time, with the phases marked and the tolerances dashed."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.0, 5.5), dpi=100)
    FigureCanvasAgg(fig)
    t = result.t
    cut = np.concatenate([[0], np.flatnonzero(np.diff(phase)) + 1, [len(t)]])
    status = "ok" if result.ok else f"FAILED: {result.cause}"
    fig.suptitle(f"MuJoCo physics check: {status}", fontsize=11, y=0.99)
    p = result.params
    curves = ((1e3 * result.pos_error, 1e3 * result.slip_m, 1e3 * p["slip_tol_m"], "mm",
               "position"), (np.degrees(result.rot_error), np.degrees(result.slip_rad),
                             np.degrees(p["slip_tol_rad"]), "deg", "orientation"))
    for r, (err, slip, lim, unit, what) in enumerate(curves):
        ax = fig.add_subplot(2, 1, r + 1)
        floor = 1e-3 * lim  # a log scale: a pass (about 1 mm) and a fall (metres) both show
        ax.semilogy(t, np.maximum(err, floor), color="#1f77b4", linewidth=1.2,
                    label="error against the plan")
        ax.semilogy(t, np.maximum(slip, floor), color="#ff7f0e", linewidth=1.0,
                    label="slip in the hand (carry)")
        ax.axhline(lim, color="#d62728", linestyle="--", linewidth=1.0, label="slip tolerance")
        top = max(3.0 * lim, float(np.nanmax(np.concatenate([err, np.nan_to_num(slip)]))) * 2)
        ax.set_ylim(floor, top)
        ax.vlines(t[cut[1:-1]], floor, top, colors="0.6", linewidth=0.6)
        if r == 0:
            for j, (a, b) in enumerate(zip(cut[:-1], cut[1:])):
                name = phase_names[phase[a]] if 0 <= phase[a] < len(phase_names) else str(phase[a])
                ax.text(0.5 * (t[a] + t[b - 1]), top * (1.15 if j % 2 else 1.6), name,
                        ha="center", va="bottom", fontsize=6)
        for k in result.end_samples[result.end_samples >= 0]:
            ax.plot(t[k], max(err[k], floor), "o", color="#2ca02c", markersize=4)
        ax.set_ylabel(f"{what} ({unit})")
        ax.set_xlim(t[0], t[-1])
        if r == 1:
            ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.22), ncol=3, fontsize=8,
                      frameon=False)
    fig.axes[-1].set_xlabel("time (s); green dots: segment ends", fontsize=8)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.16, top=0.88, hspace=0.3)
    fig.savefig(path, format="png", metadata={"Software": None})
    return Path(path)
