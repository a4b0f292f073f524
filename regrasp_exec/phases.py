"""The robot motion as phases: their types, their time laws and the 1 kHz trajectory.

A grasp group's motion is ``transit -> approach -> close -> carry -> open -> retreat``
(DESIGN.md, the executive). This module holds what a planned phase is
(:class:`Phase`), what the whole motion is (:class:`MotionResult`), and how a
geometric joint path becomes a phase sampled at 1 kHz (ruckig for point-to-point
moves, :func:`retiming.retime_path` along a path, a smooth finger motion while the
arm rests). The executive decides which phases to plan; this module only builds them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "GRIPPER_TIME_S",
    "OPEN_MARGIN_M",
    "MotionResult",
    "Phase",
    "concat_phases",
    "failure_dict",
    "fk_tcp",
    "make_phase",
    "path_error",
    "retimed_p2p",
    "retimed_path",
    "static_phase",
]

GRIPPER_TIME_S = 0.5  # closing or opening the Panda gripper
OPEN_MARGIN_M = 0.02  # fingers open this much wider than the grasp width (when possible)


def r_(x, nd: int = 6):
    """Round floats (and nested lists) for the report; inf/nan become None."""
    if isinstance(x, np.ndarray):
        x = x.tolist()
    if isinstance(x, (list, tuple)):
        return [r_(v, nd) for v in x]
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return round(x, nd) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


@dataclass(frozen=True, eq=False)
class Phase:
    """One phase of the robot motion, retimed.

    Attributes:
        name: ``transit``, ``approach``, ``close``, ``carry``, ``open`` or ``retreat``.
        group: Index of the grasp group it belongs to (in execution order).
        segments: Segment indices of that group.
        ok: Whether the phase is feasible.
        t: (T,) local time (s) at 1 kHz, q: (T,7) arm joints, gripper: (T,) opening (m),
        object_pose: (T,4,4) object in the world.
        min_joint_margin: Smallest distance to a joint limit (rad).
        min_clearance: Smallest distance of a pair that is not allowed to touch (m).
        max_path_error: Largest TCP deviation from the ScLERP path (m, rad), carry/approach/retreat.
        failure: The evidence when not ok.
    """

    name: str
    group: int
    segments: tuple[int, ...]
    ok: bool
    t: np.ndarray
    q: np.ndarray
    gripper: np.ndarray
    object_pose: np.ndarray
    min_joint_margin: float | None = None
    min_clearance: float | None = None
    max_path_error: tuple[float, float] | None = None
    failure: object = None

    @property
    def duration(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0

    def to_report(self) -> dict:
        d = {
            "name": self.name,
            "group": self.group,
            "segments": list(self.segments),
            "ok": self.ok,
            "duration_s": round(self.duration, 4),
            "min_joint_margin": r_(self.min_joint_margin, 5),
            "min_clearance": r_(self.min_clearance, 5),
            "max_path_error": r_(self.max_path_error[0], 7) if self.max_path_error else None,
            "max_path_error_rad": r_(self.max_path_error[1], 7) if self.max_path_error else None,
        }
        if self.failure is not None:
            d["failure"] = failure_dict(self.failure)
        return d


def failure_dict(f) -> dict:
    return {"phase": f.phase, "cause": f.cause, "segments": list(f.segments), "joint": f.joint,
            "detail": f.detail, "message": str(f)}


@dataclass(frozen=True, eq=False)
class MotionResult:
    """The whole robot motion.

    Attributes:
        feasible: Every group got a grasp and every phase is feasible.
        reason: Why not (names the phase, the cause, the segments and the joint).
        phases: The phases in execution order (only those of executed groups).
        groups: The groups as executed (after splits).
        chosen_grasps: Per executed group, the grasp used.
        splits: Groups that were split because no grasp worked, with the evidence.
        attempts: Every failed grasp attempt with its failure (evidence).
        trajectory: ``t, q, gripper, phase, object_pose`` at 1 kHz, or None.
        failure: The evidence (phase, cause, segments, joint) when infeasible.
        holds_at_end: The robot keeps holding the object at the end (it would not rest
            stably on the table: in the air, or tilted on an edge).
    """

    feasible: bool
    reason: str | None
    phases: tuple[Phase, ...]
    groups: tuple[tuple[int, ...], ...]
    chosen_grasps: tuple
    splits: tuple[dict, ...]
    attempts: tuple[dict, ...]
    trajectory: dict | None
    failure: object = None
    holds_at_end: bool = False
    merges: tuple[dict, ...] = ()
    inserted: tuple[dict, ...] = ()

    def to_report(self) -> dict:
        return {
            "merges": list(self.merges),
            "inserted_segments": list(self.inserted),
            "feasible": self.feasible,
            "reason": self.reason,
            "failure": failure_dict(self.failure) if self.failure is not None else None,
            "holds_object_at_end": self.holds_at_end,
            "duration_s": round(float(self.trajectory["t"][-1]), 4) if self.trajectory else None,
            "groups_executed": [list(g) for g in self.groups],
            "regrasps_executed": max(len(self.groups) - 1, 0),
            "splits": list(self.splits),
            "failed_attempts": len(self.attempts),
            "attempts": list(self.attempts[:20]),
            "phases": [p.to_report() for p in self.phases],
            "grasps_executed": [
                {"segments": list(g), "cand_index": int(c.cand_index), "width": r_(c.width)}
                for g, c in zip(self.groups, self.chosen_grasps)
            ],
        }



def make_phase(robot, name, gi, group, traj_t, q, gripper, obj, clearance, path_err=None):
    """A feasible :class:`Phase` with its smallest joint margin."""
    r = robot
    margin = float(np.min(np.minimum(q - r.q_min, r.q_max - q)))
    return Phase(name, gi, tuple(group), True, traj_t, q, gripper, obj, margin, clearance,
                 path_err)

def retimed_p2p(robot, name, gi, group, qs, opening, oMobj, clearance):
    """A joint-space move through waypoints ``qs``, each leg point to point (ruckig)."""
    from .retiming import retime_point_to_point

    r = robot
    ts, qq = [], []
    t_off = 0.0
    for qa, qb in zip(qs[:-1], qs[1:]):
        tr = retime_point_to_point(qa, qb, r.v_max, r.a_max, r.j_max)
        ts.append(tr.t + t_off if not ts else (tr.t + t_off)[1:])
        qq.append(tr.q if len(qq) == 0 else tr.q[1:])
        t_off = float(ts[-1][-1])
    t = np.concatenate(ts)
    q = np.concatenate(qq)
    return make_phase(robot, name, gi, group, t, q, np.full(len(t), opening),
                       np.broadcast_to(oMobj, (len(t), 4, 4)), clearance)

def static_phase(robot, name, gi, group, q, w0, w1, oMobj):
    """The arm at rest while the fingers move from ``w0`` to ``w1`` (m)."""
    n = int(round(GRIPPER_TIME_S / 0.001)) + 1
    t = np.arange(n) * 0.001
    s = t / t[-1]
    s = s * s * (3 - 2 * s)  # smooth finger motion
    return make_phase(robot, name, gi, group, t, np.tile(q, (n, 1)), w0 + (w1 - w0) * s,
                       np.broadcast_to(oMobj, (n, 4, 4)), None)

def retimed_path(robot, name, gi, group, q_path, opening, oMobj, clearance, tcp_ref, objMtcp):
    """A joint path retimed along itself; the object follows the TCP when ``objMtcp`` is given."""
    from .retiming import retime_path

    r = robot
    tr = retime_path(q_path, r.v_max, r.a_max, r.j_max)
    tcp = fk_tcp(r, tr.q)
    err = path_error(tcp, tcp_ref)
    if objMtcp is None:
        obj = np.broadcast_to(oMobj, (len(tr.t), 4, 4))
    else:
        obj = tcp @ np.linalg.inv(objMtcp)
    return make_phase(robot, name, gi, group, tr.t, tr.q, np.full(len(tr.t), opening), obj,
                       clearance, err)



def fk_tcp(robot, q: np.ndarray) -> np.ndarray:
    """TCP poses (T,4,4) for arm configurations (T,7)."""
    import pinocchio as pin

    model, data = robot.model, robot.model.createData()
    full = np.tile(pin.neutral(model), (len(q), 1))
    full[:, robot.arm_q_idx] = q
    out = np.empty((len(q), 4, 4))
    fid = robot.tcp_frame_id
    for k in range(len(q)):
        pin.forwardKinematics(model, data, full[k])
        out[k] = pin.updateFramePlacement(model, data, fid).homogeneous
    return out


def path_error(tcp: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """Largest distance (m, rad) of the TCP poses from the reference polyline of poses."""
    p = tcp[:, :3, 3]
    a, b = ref[:-1, :3, 3], ref[1:, :3, 3]
    if len(ref) == 1:
        a, b = ref[:, :3, 3], ref[:, :3, 3]
    ab = b - a
    L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    # distance of every sample to every polyline segment (T x K); K is small (path samples)
    ap = p[:, None, :] - a[None, :, :]
    lam = np.clip(np.einsum("tkj,kj->tk", ap, ab) / L2, 0.0, 1.0)
    proj = a[None] + lam[..., None] * ab[None]
    d = np.linalg.norm(p[:, None, :] - proj, axis=2)
    k = np.argmin(d, axis=1)
    pos_err = float(np.max(d[np.arange(len(p)), k]))
    # rotation error against the nearer end of the closest segment, interpolated on SO(3)
    import pinocchio as pin

    rot_err = 0.0
    for t in range(0, len(p), max(1, len(p) // 400)):
        kk, lm = k[t], lam[t, k[t]]
        Ra = ref[kk, :3, :3]
        Rb = ref[min(kk + 1, len(ref) - 1), :3, :3]
        R = Ra @ pin.exp3(lm * pin.log3(Ra.T @ Rb))
        rot_err = max(rot_err, float(np.linalg.norm(pin.log3(R.T @ tcp[t, :3, :3]))))
    return pos_err, rot_err


def concat_phases(phases: list[Phase]) -> dict:
    """Concatenate the phases into one 1 kHz trajectory."""
    ts, qs, gs, ph, obj = [], [], [], [], []
    t_off = 0.0
    for i, p in enumerate(phases):
        sl = slice(1, None) if ts else slice(None)
        ts.append(p.t[sl] + t_off)
        qs.append(p.q[sl])
        gs.append(p.gripper[sl])
        ph.append(np.full(len(p.t[sl]), i, dtype=np.int32))
        obj.append(np.asarray(p.object_pose)[sl])
        t_off = float(ts[-1][-1]) if len(ts[-1]) else t_off
    t = np.concatenate(ts)
    # re-grid on exact 1 ms steps (phase durations are whole milliseconds already)
    t = np.round(t, 6)
    return {
        "t": t,
        "q": np.concatenate(qs),
        "gripper": np.concatenate(gs),
        "phase": np.concatenate(ph),
        "object_pose": np.concatenate(obj),
    }


