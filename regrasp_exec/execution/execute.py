"""``regrasp execute OUT --host HOST``: run a planned motion on a Franka arm and hand.

Reads ``report.json`` and ``trajectory.npz`` of a ``regrasp run`` (and the plan it names,
for the robot file), connects through franky (:mod:`.franka`), and:

1. checks the start: the robot's joints within ``start_tol_rad`` of the plan's first
   sample, else (only with ``--move-to-start``, after saying so) a slow joint motion
   there; the fingers to the planned opening; no payload;
2. runs the steps of :mod:`.steps` in order: every arm stretch as planned, one 1 ms
   sample per control cycle (positions, velocities and the torque of the planned
   accelerations), the fingers' moves during it sent at their planned samples; every
   gripper step as the hand's own command, ``move`` to open and ``grasp(width, speed,
   force, epsilon)`` to close (force: ``gripper.grasp_force`` of the robot file), the arm
   resting meanwhile;
3. checks each grasp: the hand says it holds and its opening is within
   ``grasp_epsilon_m`` of the object's planned width (a hand that closed on nothing ends
   at its commanded width or at zero, not at the object's); then sets the payload (the
   object's mass, centre and inertia in the flange frame at the grasp) until the hand
   opens. While carrying, an opening below that width less ``grasp_epsilon_m`` is a lost
   grasp;
4. stops the robot safely (franky's stop motion: joint damping to rest) at Ctrl-C, a
   robot error (a reflex, a rejected command), a lost connection, a joint farther than
   ``max_joint_error_rad`` from its planned sample (or, during a gripper step, from its
   rest), a grasp that does not hold, and reports where and why: never a traceback.

It writes ``execution.json``, ``execution.npz`` and ``execution.png`` (:mod:`.record`).

The grasp is commanded ``grasp_inside_m`` inside the object's width, with its
``epsilon_outer`` that much larger: the Franka Hand grasps with force control (it stops on
the object and squeezes with the force whatever the commanded width), so on the real hand
this only widens what it accepts; franky-sim's hand is a force-limited position servo
(1000 N/m per finger), which squeezes with the commanded force only with its target
that far inside.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..exceptions import InputError
from .export import load_run
from .franka import RobotLinkError, TrackParams, connect
from .record import ExecutionResult, phase_errors, r7, write_execution
from .steps import DT, GRASP_EPSILON_M, ArmStretch, GripperStep, run_steps

logger = logging.getLogger(__name__)

__all__ = ["ExecParams", "ExecutionResult", "execute", "execute_dir"]

#: The hand's opening is read this often during an arm stretch (s): a read waits for the
#: hand's next state (about 1.4 ms on franky-sim) in the thread that shares the interpreter
#: with the control callback.
WIDTH_PERIOD_S = 0.02


@dataclass(frozen=True)
class ExecParams:
    """Settings of an execution.

    Attributes:
        start_tol_rad: The robot's joints must be this close to the plan's start.
        move_to_start: Else move there (a joint motion at ``start_speed_factor``).
        start_speed_factor: Fraction of the robot's velocity, acceleration and jerk limits.
        max_joint_error_rad: A measured joint farther than this from its sample stops the run.
        grasp_epsilon_m: A grasp holds when the measured opening is this close to the
            object's width.
        grasp_inside_m: The grasp is commanded this far inside the object's width.
        feedforward: Add ``M(q) qdd`` of the planned accelerations to the reference.
        track: Gains of the tracking controller.
        realtime: Require a realtime kernel (libfranka's default; off for a simulator).
    """

    start_tol_rad: float = 0.01
    move_to_start: bool = False
    start_speed_factor: float = 0.1
    max_joint_error_rad: float = 0.05
    grasp_epsilon_m: float = GRASP_EPSILON_M
    grasp_inside_m: float = 0.06
    feedforward: bool = True
    track: TrackParams = field(default_factory=TrackParams)
    realtime: bool = False


class _Stop(Exception):
    """The run stops: ``cause`` (see :class:`ExecutionResult`), at plan sample ``k``."""

    def __init__(self, cause: str, detail: str, k: int | None = None):
        self.cause, self.detail, self.k = cause, detail, k
        super().__init__(detail)


class _CtrlC:
    """Ctrl-C latched for the whole run: SIGINT raises ``KeyboardInterrupt`` as Python's own
    handler does, and is remembered, so that one that lands inside a library call that
    does not pass it on (a C++ wait, a callback) still stops the run at the next poll or
    step (:meth:`check`); once the run stops (``raising`` false) it is only remembered, so
    the stop and the report are not cut short. Installed only from the main thread
    (signals go there); the handler before is put back at the end."""

    def __init__(self):
        self.pressed = False
        self.raising = True
        self._before = None

    def __enter__(self) -> _CtrlC:
        if threading.current_thread() is threading.main_thread():
            self._before = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        if self._before is not None:
            signal.signal(signal.SIGINT, self._before)

    def _handler(self, signum, frame) -> None:
        self.pressed = True
        if self.raising:
            raise KeyboardInterrupt

    def check(self) -> None:
        """Raises:
            KeyboardInterrupt: Ctrl-C was pressed during the run."""
        if self.pressed:
            raise KeyboardInterrupt


class _Model:
    """Kinematics and dynamics of the planned robot (Pinocchio, the robot file's URDF):
    TCP poses, the flange, the feed-forward torques."""

    def __init__(self, plan):
        import pinocchio as pin

        from ..kinematics.robots import load_robot

        self.pin = pin
        self.robot = load_robot(plan.robot, plan.robot_base.matrix())
        self.data = self.robot.model.createData()
        flange = plan.robot.links.flange
        self.flange_id = self.robot.model.getFrameId(flange)

    def tcp(self, q: np.ndarray) -> np.ndarray:
        return self.robot.tcp_pose(q, self.data)

    def flange(self, q: np.ndarray) -> np.ndarray:
        pin, m = self.pin, self.robot.model
        pin.forwardKinematics(m, self.data, self.robot.full_q(q, 0.0))
        return pin.updateFramePlacement(m, self.data, self.flange_id).homogeneous

    def feedforward(self, Q: np.ndarray, QDD: np.ndarray) -> np.ndarray:
        """``M(q) qdd`` per sample (N m; zero where the planned acceleration is)."""
        pin, m, r = self.pin, self.robot.model, self.robot
        out = np.zeros_like(Q)
        iv = r.arm_v_idx
        for k in np.flatnonzero(np.abs(QDD).max(axis=1) > 0.0):
            M = pin.crba(m, self.data, r.full_q(Q[k], 0.0))
            M = np.triu(M) + np.triu(M, 1).T
            out[k] = M[np.ix_(iv, iv)] @ QDD[k]
        return out


def _check_fr3_limits(out: Path, robot: str, q: np.ndarray) -> None:
    """franky (libfranka 0.10 and later) drives the FR3 only: a plan for another robot
    runs only if its joints stay within the FR3's limits (robots/fr3.yaml).

    Raises:
        InputError: A joint leaves them (where and by how much).
    """
    from ..plan.parse import ROBOTS_DIR, load_robot_spec

    fr3 = load_robot_spec(ROBOTS_DIR / "fr3.yaml")
    lo, hi = np.asarray(fr3.q_min), np.asarray(fr3.q_max)
    over = np.maximum(lo - q, q - hi)
    if over.max() > 0.0:
        k, j = np.unravel_index(int(np.argmax(over)), over.shape)
        raise InputError(str(out), "trajectory.npz", f"a motion within the FR3's joint limits "
                         f"(franky drives the FR3; this plan is for robot: {robot}; plan it with "
                         f"robot: fr3)", f"joint {j + 1} {over[k, j]:.3f} rad beyond them at "
                         f"sample {k}")


def _box_inertia(mass: float, extents) -> np.ndarray:
    x, y, z = (float(v) for v in extents)
    return mass / 12.0 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y])


class _Run:
    """One execution: the plan, the connection, what was measured."""

    def __init__(self, out: Path, host: str, params: ExecParams, say):
        from ..plan.parse import load_plan

        self.out, self.host, self.params, self.say = out, host, params, say
        self.report, trajectory = load_run(out)
        if not (self.report.get("motion") or {}).get("phases"):
            raise InputError(str(out), "report.json: motion.phases",
                             "a feasible run with a motion (regrasp run without --no-motion)")
        self.plan = load_plan(self.report["plan_file"])
        self.spec = self.plan.robot
        if self.spec.name != "fr3":
            _check_fr3_limits(out, self.spec.name, np.asarray(trajectory["q"], float))
        self.model = _Model(self.plan)
        self.rs = run_steps(self.report, trajectory)
        self.phases = self.report["motion"]["phases"]
        self.object_pose = np.asarray(trajectory["object_pose"], float)
        self.link = None
        self.ctrl_c = _CtrlC()
        self.t0 = time.monotonic()
        self.rec: dict[str, list] = {"t": [], "k": [], "q": [], "hand": []}
        self.widths: tuple[list, list] = ([], [])
        self.gripper_rows: dict[int, dict] = {}
        self.holding: float | None = None  # the held object's width
        self.step_i = -1
        self.k_now = 0
        self.start: dict = {}

    # --- the run -------------------------------------------------------------------------
    def run(self) -> ExecutionResult:
        cause, detail, k_stop = None, "every step ran and every grasp held", None
        with self.ctrl_c:
            try:
                self.say(f"connecting to {self.host}")
                self.link = connect(self.host, self.params.realtime)
                self._start()
                self.t0 = time.monotonic()
                for i, step in enumerate(self.rs.steps):
                    self.ctrl_c.check()
                    self.step_i = i
                    if isinstance(step, ArmStretch):
                        self._stretch(step)
                    else:
                        self._gripper(step)
                self.ctrl_c.check()
            except _Stop as s:
                cause, detail, k_stop = s.cause, s.detail, s.k
            except RobotLinkError as e:
                cause, detail = e.kind, str(e)
            except KeyboardInterrupt:
                cause, detail = "interrupted", "stopped by Ctrl-C"
            # from here a Ctrl-C is noted, not raised: the stop and the report run to their end
            self.ctrl_c.raising = False
            duration = time.monotonic() - self.t0
            if self.link is not None and cause not in (None, "start_far"):
                self.link.stop()
            return self._result(cause, detail, k_stop, duration)

    def _start(self) -> None:
        p, rs, link = self.params, self.rs, self.link
        d = np.abs(link.joints() - rs.q[0])
        j = self.spec.arm_joints[int(np.argmax(d))]
        self.start = {"distance_rad": r7(d.max()), "joint": j, "moved": False}
        if d.max() > p.start_tol_rad:
            if not p.move_to_start:
                raise _Stop("start_far", f"the robot is {d.max():.3f} rad ({j}) from the plan's "
                            f"start (more than {p.start_tol_rad} rad); --move-to-start moves "
                            "it there slowly", 0)
            self.say(f"moving to the plan's start: {d.max():.3f} rad at {j}, at "
                     f"{p.start_speed_factor:.0%} of the robot's limits")
            link.move_to(rs.q[0], p.start_speed_factor)
            # the joint motion ends within a few mrad (the robot's own controller): the
            # tracker then holds the start until it is there, as each stretch ends
            rest = np.tile(rs.q[0], (2, 1))
            link.track(rest, np.zeros_like(rest), np.zeros_like(rest), p.track,
                       p.max_joint_error_rad)
            d2 = float(np.abs(link.joints() - rs.q[0]).max())
            self.start.update(moved=True, distance_after_rad=r7(d2))
            if d2 > p.start_tol_rad:
                raise _Stop("start_far", f"after the move to the start the robot is still "
                            f"{d2:.4f} rad from it", 0)
        if abs(link.width() - rs.width[0]) > 0.002:
            link.hand("move", rs.width[0], self.spec.gripper.speed)
        link.set_load(0.0, np.zeros(3), np.zeros((3, 3)))

    def _record(self, t, k, q, hand: bool) -> None:
        self.rec["t"].append(np.asarray(t, float))
        self.rec["k"].append(np.asarray(k, int))
        self.rec["q"].append(np.asarray(q, float).reshape(-1, 7))
        self.rec["hand"].append(np.full(len(self.rec["t"][-1]), hand))

    def _width(self) -> float:
        w = self.link.width()
        self.widths[0].append(time.monotonic() - self.t0)
        self.widths[1].append(w)
        return w

    def _stretch(self, s: ArmStretch) -> None:
        rs, p, link, g = self.rs, self.params, self.link, self.spec.gripper
        Q, DQ, QDD = rs.q[s.a:s.b], rs.qd[s.a:s.b], rs.qdd[s.a:s.b]
        TAU = self.model.feedforward(Q, QDD) if p.feedforward else np.zeros_like(Q)
        moves = list(s.finger_moves)

        next_width = [0.0]

        def on_poll(k: int) -> None:  # every few ms of the stretch, ``k``: its sample
            self.k_now = s.a + k
            self.ctrl_c.check()
            while moves and moves[0].sample - s.a <= k:
                m = moves.pop(0)
                link.move_fingers_async(m.width, min(m.speed, g.speed) if m.speed > 0 else g.speed)
            now = time.monotonic()
            if now < next_width[0]:
                return
            next_width[0] = now + WIDTH_PERIOD_S
            w = self._width()
            if self.holding is not None and w < self.holding - p.grasp_epsilon_m:
                raise _Stop("grasp_lost", f"the opening fell to {w * 1000:.1f} mm while carrying "
                            f"(the object is {self.holding * 1000:.1f} mm)", s.a + k)

        t_start = time.monotonic() - self.t0
        log = None
        try:
            log, why = link.track(Q, DQ, TAU, p.track, p.max_joint_error_rad, on_poll)
        finally:
            log = log or link.last_log
            if log is not None and len(log["k"]):
                self._record(log["t"] + t_start, log["k"] + s.a, log["q"], False)
                self.k_now = int(log["k"][-1]) + s.a
        if why == "tracking":
            k = self.k_now
            e = np.abs(log["q"][-1] - rs.q[k])
            raise _Stop("tracking", f"joint {self.spec.arm_joints[int(np.argmax(e))]} "
                        f"{e.max():.4f} rad from its planned sample (bound "
                        f"{p.max_joint_error_rad} rad)", k)

    def _gripper(self, s: GripperStep) -> None:
        rs, p, link, g = self.rs, self.params, self.link, self.spec.gripper
        self.k_now = s.a
        speed = min(s.speed, g.speed) if s.speed > 0 else g.speed
        ts, qs = [], []

        def watch() -> None:  # every few ms of the hand's command: the resting arm
            self.ctrl_c.check()
            q = link.joints()
            ts.append(time.monotonic() - self.t0)
            qs.append(q)
            e = np.abs(q - rs.q[s.a])
            if e.max() > p.max_joint_error_rad:
                raise _Stop("tracking", f"joint {self.spec.arm_joints[int(np.argmax(e))]} moved "
                            f"{e.max():.4f} rad from its rest during the hand's {s.command} "
                            f"(bound {p.max_joint_error_rad} rad)", s.a)

        t0 = time.monotonic()
        try:
            if s.command == "grasp":
                ok = link.hand("grasp", s.width - p.grasp_inside_m, speed, g.grasp_force,
                               p.grasp_epsilon_m, p.grasp_inside_m + p.grasp_epsilon_m, watch)
            else:
                ok = link.hand("move", s.width, speed, on_poll=watch)
        finally:
            if ts:
                self._record(ts, np.full(len(ts), s.a), qs, True)
        w = self._width()
        row = {"command": s.command, "width_m": r7(s.width), "measured_width_m": r7(w),
               "hand_ok": bool(ok), "duration_s": r7(time.monotonic() - t0)}
        self.gripper_rows[s.phase] = row
        name = self.phases[s.phase]["name"]
        if s.command == "grasp":
            row.update(force_n=g.grasp_force, held=bool(ok) and abs(w - s.width) <= p.grasp_epsilon_m)
            if not row["held"]:
                raise _Stop("grasp_failed", f"the grasp in phase {s.phase} ({name}) does not "
                            f"hold: the opening is {w * 1000:.1f} mm, the object "
                            f"{s.width * 1000:.1f} mm (the hand says "
                            f"{'held' if ok else 'not held'})", s.a)
            self.holding = s.width
            k = s.b - 1
            fMo = np.linalg.inv(self.model.flange(rs.q[k])) @ self.object_pose[k]
            mass = float(self.report["object"]["mass"])
            I_C = _box_inertia(mass, self.report["object"]["box_extents"])
            link.set_load(mass, fMo[:3, 3], fMo[:3, :3] @ I_C @ fMo[:3, :3].T)
            return
        if self.holding is not None and s.width > self.holding:
            self.holding = None
            link.set_load(0.0, np.zeros(3), np.zeros((3, 3)))
        if not ok:
            raise _Stop("gripper", f"the hand did not reach {s.width * 1000:.1f} mm in phase "
                        f"{s.phase} ({name}): it is at {w * 1000:.1f} mm", s.a)

    # --- the result ----------------------------------------------------------------------
    def _result(self, cause, detail, k_stop, duration) -> ExecutionResult:
        rs = self.rs
        stopped_at = None
        if cause is not None:
            k = int(np.clip(self.k_now if k_stop is None else k_stop, 0, len(rs.t) - 1))
            pid = int(rs.phase[k])
            stopped_at = {"step": self.step_i, "phase": pid, "phase_name": self.phases[pid]["name"],
                          "plan_time_s": r7(rs.t[k])}
        cat = {key: np.concatenate(v) if v else None for key, v in self.rec.items()}
        measured = {
            "t": cat["t"] if cat["t"] is not None else np.zeros(0),
            "k": cat["k"] if cat["k"] is not None else np.zeros(0, int),
            "q": cat["q"] if cat["q"] is not None else np.zeros((0, 7)),
            "hand_step": cat["hand"] if cat["hand"] is not None else np.zeros(0, bool),
            "width_t": np.array(self.widths[0]), "width": np.array(self.widths[1])}
        rows, max_je, max_te = phase_errors(rs, self.phases, measured, self.model.tcp,
                                            self.gripper_rows)
        result = ExecutionResult(
            ok=cause is None, cause=cause, detail=detail, stopped_at=stopped_at, phases=rows,
            max_joint_error_rad=max_je, max_tcp_error_m=max_te, start=self.start,
            duration_s=duration, planned_duration_s=float(rs.t[-1] - rs.t[0] + DT),
            host=self.host, measured=measured)
        write_execution(self.out, result, rs, self.spec.arm_joints)
        return result


def execute(out_dir: str | Path, host: str, params: ExecParams | None = None,
            say=print) -> ExecutionResult:
    """Execute the planned run in ``out_dir`` on the robot at ``host`` and write
    ``execution.json``, ``execution.npz`` and ``execution.png`` there.

    Args:
        out_dir: A ``regrasp run`` output folder of a feasible run.
        host: The robot's (or simulator's) address.
        params: Settings.
        say: Where the progress lines go.

    Raises:
        InputError: Not a feasible run's folder (exit 2). Robot and connection failures
            are results (``ok`` false), never exceptions.
    """
    return _Run(Path(out_dir), host, params or ExecParams(), say).run()


def execute_dir(out_dir, host: str, params: ExecParams | None = None, say=print
                ) -> ExecutionResult:
    """``regrasp execute OUT_DIR --host HOST``."""
    return execute(out_dir, host, params, say)
