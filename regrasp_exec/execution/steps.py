"""A planned run as a robot executes it: stretches of arm motion and gripper steps.

The planner's phases (transit, approach, close, carry, open, retreat, ...) are cut where
the arm rests for a gripper step (the fingers close onto the object or open), not where a
phase ends: an approach hands over to nothing, a carry to its retreat through an open,
and the arm moves without a stop from one arm phase into the next. So a controller
receives one joint trajectory per stretch of arm motion between two gripper steps
(:class:`ArmStretch`, samples ``a`` to ``b - 1`` of the 1 kHz trajectory, the last one
the first sample of the gripper step that follows, where the arm is at rest), and one
command per gripper step (:class:`GripperStep`: ``grasp`` closing onto the object,
``move`` otherwise). Where the fingers move while the arm moves (they open on during a
retreat, move to the next grasp's opening during a transit), the stretch carries a
:class:`FingerMove` to send at its first sample.

Velocities and accelerations are central differences of the 1 kHz positions within each
stretch (the trajectory is jerk-limited, they are smooth), zero at its first and last
sample, where the arm rests; within a stretch the arm moves from one phase into the next
without a stop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..physics.simulate import grasp_commands

__all__ = ["DT", "GRASP_EPSILON_M", "ArmStretch", "FingerMove", "GripperStep", "RunSteps", "derivatives",
           "run_steps"]

DT = 0.001
#: A change of the opening within an arm stretch smaller than this (m) is not a move (the
#: planned opening settles by a micrometre at the end of a carry).
MIN_FINGER_MOVE = 1e-4
#: A grasp holds when the hand's opening is within this of the object's planned width (m):
#: the box model's error on a real object and the pads' give; ``epsilon`` of the ROS 2
#: Grasp goals and of ``regrasp execute``.
GRASP_EPSILON_M = 0.01


@dataclass(frozen=True)
class FingerMove:
    """A move of the fingers while the arm moves.

    Attributes:
        sample: Trajectory sample where it starts.
        width: Opening where it ends (m).
        speed: Its largest rate of change of the opening (m/s).
    """

    sample: int
    width: float
    speed: float


@dataclass(frozen=True)
class ArmStretch:
    """Arm motion between two gripper steps (or the run's start and end).

    Attributes:
        a, b: Samples ``a .. b - 1`` (``b - 1``: where the arm rests again).
        phases: Indices of the phases it runs through, in order.
        finger_moves: Moves of the fingers during the stretch.
    """

    a: int
    b: int
    phases: tuple[int, ...]
    finger_moves: tuple[FingerMove, ...]

    kind = "arm"


@dataclass(frozen=True)
class GripperStep:
    """The fingers move while the arm rests (a close onto the object, or an open).

    Attributes:
        a, b: Samples ``a .. b - 1`` of the step's phase.
        phase: Index of that phase.
        command: ``grasp`` (closing onto the object) or ``move``.
        width: Opening where it ends (m): for a grasp, the object's width there.
        speed: Largest planned rate of change of the opening (m/s).
        group: The grasp group of the phase.
    """

    a: int
    b: int
    phase: int
    command: str
    width: float
    speed: float
    group: int

    kind = "gripper"


@dataclass(frozen=True, eq=False)
class RunSteps:
    """The run's samples and its steps in execution order.

    Attributes:
        t: (T,) plan time (s).
        q, qd, qdd: (T, 7) joint positions, velocities, accelerations.
        width: (T,) planned opening (m).
        phase: (T,) phase index per sample.
        steps: Arm stretches and gripper steps, in order.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    width: np.ndarray
    phase: np.ndarray
    steps: tuple

    @property
    def stretches(self) -> tuple[ArmStretch, ...]:
        return tuple(s for s in self.steps if s.kind == "arm")


def derivatives(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations: central differences of the 1 kHz positions, zero at
    the first and the last sample."""
    if len(q) < 3:
        return np.zeros_like(q), np.zeros_like(q)
    qd = np.gradient(q, DT, axis=0)
    qd[[0, -1]] = 0.0
    qdd = np.gradient(qd, DT, axis=0)
    qdd[[0, -1]] = 0.0
    return qd, qdd


def spans(phase: np.ndarray) -> list[tuple[int, int, int]]:
    """(phase index, first sample, last sample + 1) in execution order."""
    cut = np.concatenate([[0], np.flatnonzero(np.diff(phase)) + 1, [len(phase)]])
    return [(int(phase[a]), int(a), int(b)) for a, b in zip(cut[:-1], cut[1:])]


def peak_rate(width: np.ndarray, a: int, b: int) -> float:
    """The largest rate of change of the opening over samples ``a`` to ``b`` (m/s)."""
    return round(float(np.abs(np.diff(width[max(a - 1, 0):b])).max(initial=0.0)) / DT, 9)


def run_steps(report: dict, trajectory: dict) -> RunSteps:
    """Cut a planned run (``report.json``, ``trajectory.npz``) into its steps."""
    phases = report["motion"]["phases"]
    t, q = np.asarray(trajectory["t"], float), np.asarray(trajectory["q"], float)
    phase = np.asarray(trajectory["phase"], int)
    width, grasp = grasp_commands(report, trajectory)
    steps: list = []
    run: list[tuple[int, int, int]] = []  # phases of the stretch being collected

    def close_stretch(end: int) -> None:
        if not run:
            return
        a, b = run[0][1], end
        steps.append(ArmStretch(a=a, b=b, phases=tuple(p for p, _, _ in run),
                                finger_moves=_finger_moves(width, a, b)))
        run.clear()

    for pid, a, b in spans(phase):
        arm_moves = np.ptp(q[a:b], axis=0).max(initial=0.0) > 0.0
        fingers_move = np.ptp(width[a:b]) > 0.0 or (a > 0 and width[a] != width[a - 1])
        if arm_moves or not fingers_move:
            run.append((pid, a, b))
            continue
        close_stretch(a + 1)  # the arm rests at sample a, the step's first
        closing = bool(grasp[b - 1]) and width[b - 1] < width[max(a - 1, 0)]
        steps.append(GripperStep(a=a, b=b, phase=pid, command="grasp" if closing else "move",
                                 width=float(width[b - 1]), speed=peak_rate(width, a, b),
                                 group=int(phases[pid]["group"])))
    close_stretch(len(t))
    # a stretch that starts at a gripper step's last sample begins there
    fixed = []
    for i, s in enumerate(steps):
        if s.kind == "arm" and i > 0 and steps[i - 1].kind == "gripper":
            s = ArmStretch(a=steps[i - 1].b - 1, b=s.b, phases=s.phases,
                           finger_moves=s.finger_moves)
        fixed.append(s)
    qd, qdd = np.zeros_like(q), np.zeros_like(q)
    for s in fixed:  # every stretch starts and ends at rest (a gripper step, or the run's ends)
        if s.kind == "arm":
            qd[s.a:s.b], qdd[s.a:s.b] = derivatives(q[s.a:s.b])
    return RunSteps(t=t, q=q, qd=qd, qdd=qdd, width=width, phase=phase, steps=tuple(fixed))


def _finger_moves(width: np.ndarray, a: int, b: int) -> tuple[FingerMove, ...]:
    """Every run of samples in ``a .. b - 1`` whose opening changes, as a move to the width
    where it ends, at its largest rate."""
    w = width[a:b]
    changing = np.concatenate([[False], np.abs(np.diff(w)) > 0.0, [False]])
    edges = np.flatnonzero(np.diff(changing.astype(int)))
    out = []
    for s, e in zip(edges[::2], edges[1::2]):  # samples s..e: the opening changes s -> e
        s, e = int(s) + a, int(e) + a
        if abs(width[e] - width[s]) <= MIN_FINGER_MOVE:
            continue
        out.append(FingerMove(sample=s, width=float(width[e]), speed=peak_rate(width, s + 1, e + 1)))
    return tuple(out)
