"""The earlier path time law, kept for comparison (``retime_path(..., method="ruckig")``,
``tools/bench_retiming.py``), and the sampling of ruckig trajectories.

The polyline through the samples, every interior vertex rounded by a quartic blend
(:mod:`.path_geometry`), and one ruckig profile of the arc length per piece, with limits
``(V, A, J)`` on ``s`` that hold for the worst point of the piece. Ruckig's intermediate
waypoints are never used (in the open-source build they are computed by a remote service).
"""

from __future__ import annotations

import logging
import time

import numpy as np
import ruckig

from ..exceptions import MotionFailure
from .path_geometry import PathGeometry, simplify
from .trajectory import Trajectory, _prepare, _ratios, _rest

logger = logging.getLogger(__name__)


def _ruckig_1d(length: float, V: float, A: float, J: float, dt: float, discrete: bool):
    """Rest-to-rest ruckig profile of ``s`` from 0 to ``length``."""
    otg = ruckig.Ruckig(1, dt)
    inp = ruckig.InputParameter(1)
    inp.current_position = [0.0]
    inp.target_position = [length]
    inp.max_velocity = [V]
    inp.max_acceleration = [A]
    inp.max_jerk = [J]
    if discrete:
        inp.duration_discretization = ruckig.DurationDiscretization.Discrete
    traj = ruckig.Trajectory(1)
    res = otg.calculate(inp, traj)
    if res not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise MotionFailure("retiming", "tracking", detail=f"ruckig failed ({res}) on a path of {length:.4f} rad")
    return traj


def _scaling_limits(
    geom: PathGeometry, v: np.ndarray, a: np.ndarray, j: np.ndarray, dt: float
) -> tuple[float, float, float]:
    """Limits (V, A, J) on s that respect every joint's limits; shortest duration on a grid."""
    d1, d2, d3 = geom.derivative_bounds()
    with np.errstate(divide="ignore"):
        v_cap = np.min(np.where(d1 > 0, v / d1, np.inf))
        a_cap = np.min(np.where(d2 > 0, np.sqrt(a / np.where(d2 > 0, d2, 1.0)), np.inf))
        j_cap = np.min(np.where(d3 > 0, np.cbrt(j / np.where(d3 > 0, d3, 1.0)), np.inf))
    v_top = float(min(v_cap, a_cap, j_cap))
    m1 = d1 > 0

    def acc_cap(V: float) -> float:
        return float(np.min((a[m1] - V * V * d2[m1]) / d1[m1]))

    def jerk_cap(V: float, A: float) -> float:
        return float(np.min((j[m1] - V**3 * d3[m1] - 3.0 * V * A * d2[m1]) / d1[m1]))

    if not np.any(d2 > 0) and not np.any(d3 > 0):
        V = v_top
        return V, acc_cap(V), jerk_cap(V, 0.0)
    best = None
    for lam in (0.4, 0.55, 0.7, 0.8, 0.88, 0.94, 0.98):
        V = lam * v_top
        a_top = acc_cap(V)
        if a_top <= 0:
            continue
        for mu in (0.3, 0.5, 0.7, 0.85, 0.95):
            A = mu * a_top
            J = jerk_cap(V, A)
            if J <= 0:
                continue
            dur = _ruckig_1d(geom.length, V, A, J, dt, discrete=False).duration
            if best is None or dur < best[0]:
                best = (dur, V, A, J)
    if best is None:  # pragma: no cover - lam < 1 always leaves a positive budget
        raise MotionFailure("retiming", "tracking", detail="no feasible path-velocity limits")
    return best[1], best[2], best[3]


def _profile_state(prof, t: np.ndarray) -> tuple[np.ndarray, ...]:
    """Position, velocity, acceleration and jerk of one ruckig DoF profile at times t."""
    dur = np.asarray(prof.t, dtype=float)
    start = np.concatenate([[0.0], np.cumsum(dur)])
    p0, v0, a0 = (np.asarray(x, dtype=float) for x in (prof.p, prof.v, prof.a))
    jk = np.asarray(prof.j, dtype=float)
    k = np.clip(np.searchsorted(start, t, side="right") - 1, 0, len(dur) - 1)
    tau = np.clip(t - start[k], 0.0, dur[k])
    after = t >= start[-1]
    j = np.where(after, 0.0, jk[k])
    a = a0[k] + jk[k] * tau
    v = v0[k] + a0[k] * tau + 0.5 * jk[k] * tau**2
    p = p0[k] + v0[k] * tau + 0.5 * a0[k] * tau**2 + jk[k] * tau**3 / 6.0
    p[after], v[after], a[after] = p0[-1], 0.0, 0.0
    return p, v, a, j


def _sample(traj, n_dof: int, dt: float) -> tuple[np.ndarray, ...]:
    """Sample a rest-to-rest ruckig trajectory at ``k * dt``: t (T,), p, v, a, j (T,n).

    Evaluated from the profiles' phases (seven constant-jerk phases per DoF);
    ``at_time`` is used instead if a profile has a brake or acceleration pre-phase.
    """
    n = int(round(traj.duration / dt))
    t = np.arange(n + 1) * dt
    out = [np.empty((n + 1, n_dof)) for _ in range(4)]
    profiles = traj.profiles[0]
    simple = all(pr.brake.duration == 0.0 and pr.accel.duration == 0.0 for pr in profiles)
    for d in range(n_dof):
        if simple:
            vals = _profile_state(profiles[d], t)
        else:  # pragma: no cover - not reached from rest
            vals = (*np.array([traj.at_time(float(ti)) for ti in t])[:, :, d].T,
                    _profile_state(profiles[d], t)[3])
        for o, x in zip(out, vals):
            o[:, d] = x
    p, v, a, j = out
    v[-1] = 0.0  # exactly at rest (ruckig leaves ~1e-17 residues)
    a[-1] = 0.0
    return t, p, v, a, j


def _split_vertices(P: np.ndarray, v: np.ndarray, a: np.ndarray, j: np.ndarray, tol: float,
                    ratio: float) -> list[int]:
    """Interior vertices where blending would force the path below ``ratio`` of its line speed."""
    if len(P) < 3:
        return []
    g = PathGeometry.build(P, tol)
    v_line = float(np.min(v / np.maximum(np.abs(g.u), 1e-300)))
    k = np.flatnonzero(g.b > 0)
    if len(k) == 0:
        return []
    adu = np.abs(g.du[k])
    bk = g.b[k][:, None]
    v_acc = np.min(np.sqrt(a / np.maximum(0.75 * adu / bk, 1e-300)), axis=1)
    v_jerk = np.min(np.cbrt(j / np.maximum(1.5 * adu / bk**2, 1e-300)), axis=1)
    return [int(x) for x in k[np.minimum(v_acc, v_jerk) < ratio * v_line]]


def _retime_path_ruckig(
    q_path: np.ndarray,
    v_max: np.ndarray,
    a_max: np.ndarray,
    j_max: np.ndarray,
    dt: float = 0.001,
    tol: float = 1e-4,
    split_ratio: float = 0.3,
) -> Trajectory:
    """Time-parameterize a geometric joint path, from rest to rest.

    Args:
        q_path: Joint path (M,n), rad; the polyline through these samples is followed.
        v_max: Joint velocity limits (n,), rad/s.
        a_max: Joint acceleration limits (n,), rad/s^2.
        j_max: Joint jerk limits (n,), rad/s^3.
        dt: Sample period (s).
        tol: Largest distance of the followed path from the polyline (rad, joint
            space): up to half for simplifying the polyline (dense samples of a
            smooth curve give longer, gentler chords), the rest for the blends.
        split_ratio: Stop at a corner instead of blending it when the blend would
            limit the path speed below this fraction of the speed on its lines.

    Returns:
        The trajectory (qd, qdd, qddd by the chain rule from ruckig's s, s_dot,
        s_ddot and the jerk of its profile).

    Raises:
        ValueError: Bad shapes or limits.
    """
    t0 = time.perf_counter()
    q_path, v, a, j, P, idx = _prepare(q_path, v_max, a_max, j_max)
    if len(P) == 1:
        return _rest(P, dt, t0)
    keep, eps = simplify(P, 0.5 * tol)
    P, idx = P[keep], idx[keep]
    tol = 0.995 * (tol - eps)  # what the simplification used is left out of the blends
    cuts = _split_vertices(P, v, a, j, tol, split_ratio)
    ends = [0, *cuts, len(P) - 1]
    parts: list[tuple[np.ndarray, ...]] = []
    t_off = 0.0
    for lo, hi in zip(ends[:-1], ends[1:]):
        geom = PathGeometry.build(P[lo : hi + 1], tol)
        V, A, J = _scaling_limits(geom, v, a, j, dt)
        traj = _ruckig_1d(geom.length, V, A, J, dt, discrete=True)
        ts, s, sd, sdd, sddd = (x[:, 0] if x.ndim == 2 else x for x in _sample(traj, 1, dt))
        q, d1, d2, d3 = geom.evaluate(s)
        sd_, sdd_, sddd_ = sd[:, None], sdd[:, None], sddd[:, None]
        qd = d1 * sd_
        qdd = d2 * sd_**2 + d1 * sdd_
        qddd = d3 * sd_**3 + 3.0 * d2 * sd_ * sdd_ + d1 * sddd_
        q[-1] = P[hi]
        first = 0 if not parts else 1  # the previous piece ends here, at rest
        parts.append((ts[first:] + t_off, q[first:], qd[first:], qdd[first:], qddd[first:]))
        t_off += traj.duration
        logger.debug("piece %d-%d: %.4f rad, V=%.3f A=%.3f J=%.1f -> %.3f s",
                     lo, hi, geom.length, V, A, J, traj.duration)
    t, q, qd, qdd, qddd = (np.concatenate(x) for x in zip(*parts))
    duration = round((len(t) - 1) * dt, 12)
    t = np.arange(len(t)) * dt
    return Trajectory(t=t, q=q, qd=qd, qdd=qdd, qddd=qddd, duration=duration, dt=dt,
                      stops=tuple(int(idx[c]) for c in cuts), time_s=time.perf_counter() - t0,
                      ratios=_ratios(qd, qdd, qddd, v, a, j), method="ruckig")
