"""A Franka arm and hand through franky (libfranka's protocol): connect, follow a joint
reference at 1 kHz, move slowly to a configuration, set the payload, grasp, stop.

franky is imported here only (``pip install 'regrasp-exec[franka]'``), so planning never
needs it. Every failure of the robot or of the connection comes out as a
:class:`RobotLinkError` with what was being done and franky's message.

An arm stretch runs as one :class:`franky.JointImpedanceTrackingMotion` (a torque
controller on the client, on top of the robot's gravity compensation): in every control
cycle its callback records the measured joints and sets the reference of the next
cycle, the planned position and velocity of that 1 ms sample and the torque
``M(q) qdd`` that its planned acceleration needs (Pinocchio, the robot file's URDF), so
the stiffness only corrects what the model does not know. The stretch ends with
:class:`franky.TorqueStopMotion` (joint damping, the arm at rest): the robot then holds
its position until the next motion.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

logger = logging.getLogger(__name__)

__all__ = ["FrankaLink", "RobotLinkError", "TrackParams", "connect"]


class RobotLinkError(RuntimeError):
    """The robot or the connection failed.

    Attributes:
        action: What was being done (``connect``, ``grasp``, ``stretch``, ...).
        kind: ``connection`` (lost or refused), ``robot`` (a reflex, a rejected command)
            or ``realtime`` (the kernel has no realtime scheduling).
        detail: franky's message.
    """

    def __init__(self, action: str, kind: str, detail: str):
        self.action, self.kind, self.detail = action, kind, detail
        super().__init__(f"{action}: {kind} error: {detail}")


def _kind(exc: BaseException) -> str:
    name = type(exc).__name__
    if name in ("NetworkException", "IncompatibleVersionException", "ProtocolException"):
        return "connection"
    if name == "RealtimeException":
        return "realtime"
    return "robot"


def _errors():
    import franky

    return (franky.Exception, franky.GripperException)


@dataclass(frozen=True)
class TrackParams:
    """Gains of the joint tracking controller.

    Attributes:
        stiffness: (7,) joint stiffness (N m/rad).
        damping: (7,) joint damping (N m s/rad); None: franky's default (critical).
        hold_s: How long the reference rests at a stretch's last sample before the stop.
        cutoff_hz: libfranka's low-pass filter on the commanded torque; 1000 (its largest,
            ``kMaxCutoffFrequency``) turns it off. Its default 100 Hz delays the
            feed-forward torque: in franky-sim the first stretch of cheezit_pivot3_fr3
            then tracks within 8.1 mm at the TCP instead of 0.7 mm.
    """

    stiffness: tuple[float, ...] = (2000.0, 2000.0, 2000.0, 2000.0, 800.0, 600.0, 300.0)
    damping: tuple[float, ...] | None = None
    hold_s: float = 0.2
    cutoff_hz: float = 1000.0


class StretchLog:
    """What one tracked stretch measured, per control cycle (filled by the callback)."""

    def __init__(self, n_max: int):
        self.t = np.zeros(n_max)
        self.k = np.zeros(n_max, dtype=int)
        self.q = np.zeros((n_max, 7))
        self.n = 0
        self.err_max = 0.0

    def trim(self) -> dict:
        n = self.n
        return {"t": self.t[:n].copy(), "k": self.k[:n].copy(), "q": self.q[:n].copy()}


class FrankaLink:
    """A connected arm and hand."""

    def __init__(self, host: str, realtime: bool = False):
        import franky

        self.franky = franky
        self.host = host
        rt = franky.RealtimeConfig.Enforce if realtime else franky.RealtimeConfig.Ignore
        try:
            self.robot = franky.Robot(host, realtime_config=rt)
        except _errors() as e:
            raise RobotLinkError("connect to the arm", _kind(e), str(e)) from None
        try:
            self.gripper = franky.Gripper(host)
        except _errors() as e:
            raise RobotLinkError("connect to the hand", _kind(e), str(e)) from None
        #: No control cycle for this long (s) is a lost connection.
        self.state_timeout_s = 1.0
        #: The measurement of the last stretch, also when it stopped early.
        self.last_log: dict | None = None
        #: Whether an arm motion of ours runs (a stretch not yet ended or stopped).
        self.moving = False
        #: How often (s) this thread looks at a running stretch or hand command: it shares
        #: the interpreter with the control callback (and, in tests, with franky-sim).
        self.poll_s = 0.005

    # --- state -------------------------------------------------------------------------
    def joints(self) -> np.ndarray:
        try:
            return np.array(self.robot.current_joint_positions, dtype=float)
        except _errors() as e:
            raise RobotLinkError("read the joints", _kind(e), str(e)) from None

    def width(self) -> float:
        try:
            return float(self.gripper.width)
        except _errors() as e:
            raise RobotLinkError("read the hand", _kind(e), str(e)) from None

    # --- motions -----------------------------------------------------------------------
    def move_to(self, q: np.ndarray, speed_factor: float) -> None:
        """A slow joint motion (franky's time-optimal profile at ``speed_factor`` of the
        robot's limits) to ``q``."""
        f = self.franky
        try:
            self.robot.relative_dynamics_factor = float(speed_factor)
            self.robot.move(f.JointMotion(np.asarray(q, float).tolist()))
        except _errors() as e:
            raise RobotLinkError("move to the start", _kind(e), str(e)) from None
        finally:
            try:
                self.robot.relative_dynamics_factor = 1.0
            except _errors():
                pass

    def set_load(self, mass: float, F_x_C: np.ndarray, I_C: np.ndarray) -> None:
        """The payload: mass (kg), centre in the flange frame (m), inertia about it (3x3)."""
        try:
            self.robot.set_load(float(mass), [float(v) for v in F_x_C],
                                [float(v) for v in np.asarray(I_C, float).T.ravel()])
        except _errors() as e:
            raise RobotLinkError("set the payload", _kind(e), str(e)) from None

    def track(self, Q: np.ndarray, DQ: np.ndarray, TAU: np.ndarray, params: TrackParams,
              bound_rad: float, on_poll=None) -> tuple[dict, str | None]:
        """Follow ``Q, DQ`` (N, 7) at 1 kHz, one sample per control cycle, then rest.

        Args:
            Q, DQ, TAU: Planned positions, velocities and feed-forward torques per sample.
            params: Gains and the rest at the end.
            bound_rad: A measured joint farther than this from its sample stops the robot.
            on_poll: Called from this thread every few ms with the index of the sample
                the robot is at; it may raise (the robot is then stopped).

        Returns:
            The measurement (``t``, ``k``: sample index, ``q``) and None, or the cause of a
            stop: ``tracking`` (the bound was passed).

        Raises:
            RobotLinkError: The robot or the connection failed (the robot is stopped when
                it can be).
            KeyboardInterrupt: Ctrl-C (the robot is stopped first).
        """
        f = self.franky
        self.last_log = None
        N = len(Q)
        hold = int(round(params.hold_s * 1000))
        log = StretchLog(N + hold + 2000)
        motion = f.JointImpedanceTrackingMotion(
            stiffness=np.asarray(params.stiffness, float),
            damping=None if params.damping is None else np.asarray(params.damping, float))
        motion.set_reference(f.JointReference(q=Q[0], dq=DQ[0], tau_ff=TAU[0]))
        state = {"done": False, "over": False, "k": 0}

        def cycle(rs, dt, rel, abs_, ctl):
            i = int(round(rel.to_sec() * 1000.0))
            k = min(i, N - 1)
            kn = min(i + 1, N - 1)
            motion.set_reference(f.JointReference(q=Q[kn], dq=DQ[kn], tau_ff=TAU[kn]))
            n = log.n
            if n < len(log.t):
                q = rs.q
                log.t[n], log.k[n] = rel.to_sec(), k
                log.q[n] = q
                log.n = n + 1
                e = float(np.max(np.abs(log.q[n] - Q[k])))
                if e > log.err_max:
                    log.err_max = e
                if e > bound_rad:
                    state["over"] = True
            state["k"] = k
            if i >= N - 1 + hold:
                state["done"] = True

        motion.register_callback(cycle)
        self.moving = True
        try:
            self.robot.move(motion, asynchronous=True, cutoff_frequency=params.cutoff_hz)
        except _errors() as e:
            raise RobotLinkError("start the arm stretch", _kind(e), str(e)) from None
        last_n, last_change = 0, time.monotonic()
        try:
            while True:
                time.sleep(self.poll_s)
                try:  # raises what went wrong in the control loop (its flag is not used:
                    self.robot.poll_motion()  # it is False for a running tracking motion)
                except _errors() as e:
                    raise RobotLinkError("arm stretch", _kind(e), str(e)) from None
                if state["over"]:
                    self.stop()
                    return log.trim(), "tracking"
                if state["done"]:
                    break
                if log.n != last_n:
                    last_n, last_change = log.n, time.monotonic()
                elif time.monotonic() - last_change > self.state_timeout_s:
                    raise RobotLinkError("arm stretch", "connection",
                                         f"no robot state for {self.state_timeout_s} s")
                if on_poll is not None:
                    on_poll(state["k"])
        except BaseException:
            self.stop()
            raise
        finally:
            self.last_log = log.trim()
        self._finish()
        return log.trim(), None

    def _finish(self) -> None:
        try:
            self.robot.move(self.franky.TorqueStopMotion())
        except _errors() as e:
            raise RobotLinkError("end the arm stretch", _kind(e), str(e)) from None
        self.moving = False

    def stop(self) -> None:
        """Stop safely: joint damping to rest (franky's stop motion for torque control),
        else libfranka's stop; never raises."""
        if not self.moving:  # the arm rests under the robot's own control
            self._stop_hand()
            return
        self.moving = False
        try:
            self.robot.move(self.franky.TorqueStopMotion())
            return
        except _errors() as e:
            logger.warning("stop motion failed (%s); stopping the control loop", e)
        except Exception as e:  # noqa: BLE001 - a stop must not raise
            logger.warning("stop motion failed (%s)", e)
        try:
            self.robot.stop()
        except Exception as e:  # noqa: BLE001
            logger.warning("robot stop failed (%s)", e)

    # --- hand --------------------------------------------------------------------------
    def hand(self, command: str, width: float, speed: float, force: float = 0.0,
             eps_inner: float = 0.0, eps_outer: float = 0.0, on_poll=None) -> bool:
        """A hand command (``move`` or ``grasp``) while the arm rests; ``on_poll`` is called
        every few ms until it ends (it may raise: the hand is then stopped).

        Returns:
            What the hand says: the move reached ``width``, or the grasp holds an object
            within ``width - eps_inner .. width + eps_outer``.
        """
        g = self.gripper
        try:
            if command == "grasp":
                fut = g.grasp_async(float(width), float(speed), float(force), float(eps_inner),
                                    float(eps_outer))
            else:
                fut = g.move_async(float(width), float(speed))
            while not fut.wait(self.poll_s):
                if on_poll is not None:
                    try:
                        on_poll()
                    except BaseException:
                        self._stop_hand()
                        raise
            return bool(fut.get())
        except _errors() as e:
            raise RobotLinkError(f"hand {command}", _kind(e), str(e)) from None

    def move_fingers_async(self, width: float, speed: float):
        """Start a move of the fingers (while the arm moves); returns its future."""
        try:
            return self.gripper.move_async(float(width), float(speed))
        except _errors() as e:
            raise RobotLinkError("move the fingers", _kind(e), str(e)) from None

    def _stop_hand(self) -> None:
        try:
            self.gripper.stop()
        except Exception as e:  # noqa: BLE001 - a stop must not raise
            logger.warning("hand stop failed (%s)", e)


def connect(host: str, realtime: bool = False) -> FrankaLink:
    """Connect to the arm and the hand at ``host``."""
    try:
        import franky  # noqa: F401
    except ImportError:
        raise RobotLinkError("connect", "robot", "franky is not installed "
                             "(pip install 'regrasp-exec[franka]')") from None
    return FrankaLink(host, realtime)
