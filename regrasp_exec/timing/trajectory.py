"""A sampled joint trajectory (what every time law returns), and the checks of its inputs."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

__all__ = ["Trajectory"]


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A sampled joint trajectory.

    Attributes:
        t: Sample times (T,), s, ``t[k] = k * dt``.
        q: Joint positions (T,n), rad.
        qd: Joint velocities (T,n), rad/s.
        qdd: Joint accelerations (T,n), rad/s^2.
        qddd: Joint jerks (T,n), rad/s^3.
        duration: Total duration (s), a multiple of ``dt``.
        dt: Sample period (s).
        stops: Input-sample indices where the path is cut and the robot stops
            (sharp corners); empty when it moves in one piece.
        time_s: Computation time (s).
        s: Arc length along the input polyline's parameter at each sample (T,), rad
            (``knots`` maps input samples to it); None for point-to-point moves.
        knots: Arc length of each input sample (M,) (repeated samples share one).
        ratios: Peak fraction of the velocity, acceleration and jerk limits (3,).
        deviation: Largest distance per joint of the followed path from the input
            polyline (n,), rad.
        method: ``topp`` or ``ruckig``.
        interval_deviation: The same per interval between consecutive input samples
            (M-1,n) (a repeated sample's empty interval takes its neighbours'); None for
            point-to-point moves and the ruckig method.
        torque_ratio: Timed with a torque bound: the peak planned |tau| / tau_max (the
            bound's share of the effort limits); else None.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    qddd: np.ndarray
    duration: float
    dt: float = 0.001
    stops: tuple[int, ...] = ()
    time_s: float = 0.0
    s: np.ndarray | None = None
    knots: np.ndarray | None = None
    ratios: tuple[float, float, float] = (0.0, 0.0, 0.0)
    deviation: np.ndarray | None = None
    method: str = "ruckig"
    interval_deviation: np.ndarray | None = None
    torque_ratio: float | None = None


def _sanitize(q_path: np.ndarray, eps: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """Drop repeated samples; return the kept samples and their input indices."""
    q_path = np.atleast_2d(np.asarray(q_path, dtype=float))
    step = np.linalg.norm(np.diff(q_path, axis=0), axis=1)
    idx = np.concatenate([[0], 1 + np.flatnonzero(step > eps)])
    return q_path[idx], idx


def _prepare(q_path, v_max, a_max, j_max):
    """The path as a finite (M,n) array, the limits checked, and its distinct samples.

    Returns:
        ``(q_path (M,n), v, a, j, P (distinct samples), idx (their indices in q_path))``.

    Raises:
        ValueError: Bad shapes or limits.
    """
    q_path = np.atleast_2d(np.asarray(q_path, dtype=float))
    if q_path.ndim != 2 or not np.all(np.isfinite(q_path)):
        raise ValueError(f"q_path: finite (M,n) array expected, got shape {q_path.shape}")
    v, a, j = _check_limits(v_max, a_max, j_max, q_path.shape[1])
    P, idx = _sanitize(q_path)
    return q_path, v, a, j, P, idx


def _check_limits(v_max, a_max, j_max, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    out = []
    for name, lim in (("v_max", v_max), ("a_max", a_max), ("j_max", j_max)):
        arr = np.broadcast_to(np.asarray(lim, dtype=float), (n,)).copy()
        if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise ValueError(f"{name}: {n} positive finite limits expected, got {lim}")
        out.append(arr)
    return out[0], out[1], out[2]


def _rest(q: np.ndarray, dt: float, t0: float, stops=()) -> Trajectory:
    q = np.atleast_2d(q)
    z = np.zeros_like(q)
    return Trajectory(t=np.zeros(1), q=q.copy(), qd=z, qdd=z.copy(), qddd=z.copy(), duration=0.0,
                      dt=dt, stops=tuple(stops), time_s=time.perf_counter() - t0)


def _ratios(qd, qdd, qddd, v, a, j) -> tuple[float, float, float]:
    """Peak fractions of the velocity, acceleration and jerk limits."""
    return (float((np.abs(qd) / v).max()), float((np.abs(qdd) / a).max()),
            float((np.abs(qddd) / j).max()))
