"""Time laws: jerk-limited, rest to rest, sampled at 1 kHz.

``retime_path`` follows a given geometric joint path time-optimally (:mod:`topp`): the
path between two stops is the natural cubic spline through its samples (C2, so the
acceleration is continuous wherever the robot moves), and its time law respects every
joint's velocity, acceleration and jerk limit. The robot stops only at the ``breaks`` the
caller names (where the task needs it: a contact change, a corner of the path) and at
the ends. ``method="ruckig"`` is the earlier law, kept for comparison (``tools/
bench_retiming.py``): the polyline through the samples, every interior vertex rounded by
a quartic blend (:mod:`.path_geometry`), and one ruckig profile of the arc length per
piece, with limits ``(V, A, J)`` on ``s`` that hold for the worst point of the piece.

Ruckig's intermediate waypoints are never used (in the open-source build they
are computed by a remote service); ruckig times the point-to-point moves.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import ruckig

from .exceptions import MotionFailure
from .path_geometry import PathGeometry, blended_polyline, polyline_distance, simplify
from .topp import CubicPath, time_optimal

logger = logging.getLogger(__name__)

__all__ = [
    "CORNER_RAD",
    "PathGeometry",
    "Trajectory",
    "polyline_distance",
    "corners",
    "retime_path",
    "retime_point_to_point",
    "simplify",
]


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


CORNER_RAD = 0.5
"""A turn of the polyline's direction by more than this at one vertex is a corner (a stop)."""
SPLINE_TOL = 1e-3
"""A piece whose spline strays farther (rad) from its polyline, or leaves the joint limits,
follows the polyline instead (blended within ``POLYLINE_TOL``): a kink of the samples."""
POLYLINE_TOL = 1e-4
"""How far (rad) the blended polyline of such a piece strays from the polyline."""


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


def _rest(q: np.ndarray, dt: float, t0: float, stops=()) -> Trajectory:
    q = np.atleast_2d(q)
    z = np.zeros_like(q)
    return Trajectory(t=np.zeros(1), q=q.copy(), qd=z, qdd=z.copy(), qddd=z.copy(), duration=0.0,
                      dt=dt, stops=tuple(stops), time_s=time.perf_counter() - t0)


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


def _ratios(qd, qdd, qddd, v, a, j) -> tuple[float, float, float]:
    """Peak fractions of the velocity, acceleration and jerk limits."""
    return (float((np.abs(qd) / v).max()), float((np.abs(qdd) / a).max()),
            float((np.abs(qddd) / j).max()))


def _spline_ok(path, q_limits) -> bool:
    return bool(path.chord_deviation().max() <= SPLINE_TOL
                and (q_limits is None or _within(path, *q_limits)))


def _piece_paths(P, lo, hi, q_limits, v, a, j, dt) -> list[tuple]:
    """The geometry of the piece ``P[lo..hi]``: ``[(lo, hi, path, deviation)]``.

    The spline through the samples, unless it strays more than ``SPLINE_TOL`` from them or
    leaves the joint limits (a kink of the samples). Then the faster of: the piece cut at its
    corners (sharper than ``CORNER_RAD``; a stop at each) with a spline per part where that
    part's spline is fine, and the whole piece on its polyline blended within ``POLYLINE_TOL``.
    """
    spline = CubicPath.through(P[lo : hi + 1])
    if _spline_ok(spline, q_limits):
        return [(lo, hi, spline, spline.chord_deviation())]
    whole = blended_polyline(P[lo : hi + 1], POLYLINE_TOL)
    best = [(lo, hi, *whole)]
    inner = [lo + c for c in corners(P[lo : hi + 1])]
    if not inner:
        return best
    cutp = []
    for a0, b0 in zip([lo, *inner], [*inner, hi]):
        sp = CubicPath.through(P[a0 : b0 + 1])
        cutp.append((a0, b0, sp, sp.chord_deviation()) if _spline_ok(sp, q_limits)
                    else (a0, b0, *blended_polyline(P[a0 : b0 + 1], POLYLINE_TOL)))
    t_whole = time_optimal(whole[0], v, a, j, dt).t[-1]
    t_cut = sum(time_optimal(g, v, a, j, dt).t[-1] for _, _, g, _ in cutp)
    return cutp if t_cut < t_whole else best


def _within(path, q_min, q_max, per_interval: int = 8) -> bool:
    """Whether the spline stays within the joint limits (sampled per knot interval)."""
    f = np.arange(per_interval + 1) / per_interval
    s = (path.S[:-1, None] + f * np.diff(path.S)[:, None]).ravel()
    q = path.evaluate(s)[0]
    return bool(np.all(q >= q_min) and np.all(q <= q_max))


def corners(P: np.ndarray, angle: float = CORNER_RAD) -> list[int]:
    """Interior vertices of the polyline ``P`` (M,n) where its direction turns by more than ``angle``."""
    if len(P) < 3:
        return []
    d = np.diff(P, axis=0)
    u = d / np.linalg.norm(d, axis=1)[:, None]
    turn = np.arccos(np.clip(np.einsum("ij,ij->i", u[1:], u[:-1]), -1.0, 1.0))
    return [int(k) + 1 for k in np.flatnonzero(turn > angle)]


def retime_path(
    q_path: np.ndarray,
    v_max: np.ndarray,
    a_max: np.ndarray,
    j_max: np.ndarray,
    dt: float = 0.001,
    breaks=(),
    corner: float | None = CORNER_RAD,
    method: str = "topp",
    tol: float = 1e-4,
    split_ratio: float = 0.3,
    q_limits: tuple[np.ndarray, np.ndarray] | None = None,
) -> Trajectory:
    """Time-parameterize a geometric joint path, from rest to rest, time-optimally.

    Args:
        q_path: Joint path (M,n), rad.
        v_max: Joint velocity limits (n,), rad/s.
        a_max: Joint acceleration limits (n,), rad/s^2.
        j_max: Joint jerk limits (n,), rad/s^3.
        dt: Sample period (s).
        breaks: Input-sample indices where the robot must stop (contact changes).
        corner: Also stop where the polyline turns by more than this (rad); None: never.
        method: ``topp`` (the spline through the samples, :func:`topp.time_optimal` per
            piece) or ``ruckig`` (the earlier blended polyline with one ruckig profile per
            piece; ``tol`` and ``split_ratio`` are its options).
        q_limits: ``(q_min, q_max)``: a piece whose spline leaves them (or strays more
            than ``SPLINE_TOL`` from its polyline) follows its polyline, blended within
            ``POLYLINE_TOL``, instead.

    Returns:
        The trajectory; ``stops`` are the input indices where it stops, ``deviation`` how
        far the spline strays from the polyline through the samples.

    Raises:
        ValueError: Bad shapes, limits or method.
    """
    if method == "ruckig":
        return _retime_path_ruckig(q_path, v_max, a_max, j_max, dt, tol, split_ratio)
    if method != "topp":
        raise ValueError(f"method: 'topp' or 'ruckig' expected, got {method!r}")
    t0 = time.perf_counter()
    q_path, v, a, j, P, idx = _prepare(q_path, v_max, a_max, j_max)
    n = q_path.shape[1]
    S = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    knots = S[np.searchsorted(idx, np.arange(len(q_path)), side="right") - 1]
    if len(P) == 1:
        tr = _rest(P, dt, t0)
        return Trajectory(t=tr.t, q=tr.q, qd=tr.qd, qdd=tr.qdd, qddd=tr.qddd, duration=0.0,
                          dt=dt, s=np.zeros(1), knots=knots, deviation=np.zeros(n),
                          method="topp", time_s=time.perf_counter() - t0,
                          interval_deviation=np.zeros((len(q_path) - 1, n)))
    cut = {int(np.searchsorted(idx, b, side="right")) - 1 for b in breaks}
    if corner is not None:
        cut |= set(corners(P, corner))
    cut = sorted(c for c in cut if 0 < c < len(P) - 1)
    ends = [0, *cut, len(P) - 1]
    pieces = []  # (lo, hi, path, deviation)
    for lo, hi in zip(ends[:-1], ends[1:]):
        pieces += _piece_paths(P, lo, hi, q_limits, v, a, j, dt)
    cut = sorted(set(cut) | {lo for lo, _, _, _ in pieces[1:]})
    parts = []
    dev = np.zeros(n)
    dev_p = np.zeros((len(P) - 1, n))  # per interval of the distinct samples
    for lo, hi, path, d in pieces:
        dev = np.maximum(dev, d)
        through = isinstance(path, CubicPath) and len(path.P) == hi - lo + 1
        dev_p[lo:hi] = path.interval_deviation() if through else d
        law = time_optimal(path, v, a, j, dt)
        q, d1, d2, d3 = path.evaluate(law.s)
        sd, sdd, sddd = law.sd[:, None], law.sdd[:, None], law.sddd[:, None]
        qd = d1 * sd
        qdd = d2 * sd**2 + d1 * sdd
        qddd = d3 * sd**3 + 3.0 * d2 * sd * sdd + d1 * sddd
        q[-1] = P[hi]
        k = 0 if not parts else 1  # the previous piece ends here, at rest
        parts.append((q[k:], qd[k:], qdd[k:], qddd[k:], S[lo] + law.s[k:]))
    q, qd, qdd, qddd, s = (np.concatenate(x) for x in zip(*parts))
    t = np.arange(len(q)) * dt
    return Trajectory(t=t, q=q, qd=qd, qdd=qdd, qddd=qddd, duration=round((len(t) - 1) * dt, 12),
                      dt=dt, stops=tuple(int(idx[c]) for c in cut), time_s=time.perf_counter() - t0,
                      s=s, knots=knots, ratios=_ratios(qd, qdd, qddd, v, a, j), deviation=dev,
                      method="topp", interval_deviation=_input_intervals(dev_p, idx, len(q_path)))


def _input_intervals(dev_p: np.ndarray, idx: np.ndarray, M: int) -> np.ndarray:
    """Per-interval values of the distinct samples ``dev_p`` (len(idx)-1,n) on the input's
    M-1 intervals (``idx``: the distinct samples' input indices); the empty interval of a
    repeated sample takes the larger of its distinct neighbours'."""
    i = np.arange(M - 1)
    a = np.searchsorted(idx, i, side="right") - 1  # the distinct sample of input sample i
    b = np.searchsorted(idx, i + 1, side="right") - 1
    last = len(dev_p) - 1
    here = dev_p[np.clip(a, 0, last)]
    around = np.maximum(dev_p[np.clip(a - 1, 0, last)], here)
    return np.where((b > a)[:, None], here, around)


def retime_point_to_point(
    qa: np.ndarray,
    qb: np.ndarray,
    v_max: np.ndarray,
    a_max: np.ndarray,
    j_max: np.ndarray,
    dt: float = 0.001,
) -> Trajectory:
    """Rest-to-rest straight line in joint space: multi-DoF ruckig, phase-synchronized.

    Args:
        qa: Start configuration (n,), rad.
        qb: Goal configuration (n,), rad.
        v_max, a_max, j_max: Joint limits (n,), rad/s, rad/s^2, rad/s^3.
        dt: Sample period (s).

    Returns:
        The trajectory; q, qd, qdd from ruckig, qddd from its profiles. When
        ruckig cannot phase-synchronize it falls back to time synchronization
        (not a straight line); then the 1-DoF path retiming is used instead.
    """
    t0 = time.perf_counter()
    qa = np.asarray(qa, dtype=float).ravel()
    qb = np.asarray(qb, dtype=float).ravel()
    if qa.shape != qb.shape or not (np.all(np.isfinite(qa)) and np.all(np.isfinite(qb))):
        raise ValueError(f"qa, qb: two finite (n,) vectors expected, got {qa.shape} and {qb.shape}")
    n = len(qa)
    v, a, j = _check_limits(v_max, a_max, j_max, n)
    if np.linalg.norm(qb - qa) <= 1e-12:
        return _rest(qa, dt, t0)
    otg = ruckig.Ruckig(n, dt)
    inp = ruckig.InputParameter(n)
    inp.current_position = qa.tolist()
    inp.target_position = qb.tolist()
    inp.max_velocity = v.tolist()
    inp.max_acceleration = a.tolist()
    inp.max_jerk = j.tolist()
    inp.synchronization = ruckig.Synchronization.Phase
    inp.duration_discretization = ruckig.DurationDiscretization.Discrete
    traj = ruckig.Trajectory(n)
    res = otg.calculate(inp, traj)
    if res not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise MotionFailure("retiming", "tracking", detail=f"ruckig failed ({res}) from {qa} to {qb}")
    t, q, qd, qdd, qddd = _sample(traj, n, dt)
    q[-1] = qb
    # Straight line check: distance of every sample from the segment qa-qb.
    u = (qb - qa) / np.linalg.norm(qb - qa)
    rel = q - qa
    off = rel - (rel @ u)[:, None] * u
    dev = float(np.linalg.norm(off, axis=1).max())
    if dev > 1e-6:
        logger.debug("ruckig did not phase-synchronize (%.2e rad off the line): 1-DoF retiming", dev)
        return retime_path(np.array([qa, qb]), v, a, j, dt)
    return Trajectory(t=t, q=q, qd=qd, qdd=qdd, qddd=qddd, duration=round((len(t) - 1) * dt, 12),
                      dt=dt, time_s=time.perf_counter() - t0, ratios=_ratios(qd, qdd, qddd, v, a, j),
                      deviation=np.zeros(n), method="ruckig")
