"""Time laws: jerk-limited, rest to rest, sampled at 1 kHz.

``retime_path`` follows a given geometric joint path time-optimally (:mod:`topp`): the
path between two stops is the natural cubic spline through its samples (C2, so the
acceleration is continuous wherever the robot moves), and its time law respects every
joint's velocity, acceleration and jerk limit. The robot stops only at the ``breaks`` the
caller names (where the task needs it: a contact change, a corner of the path) and at
the ends. ``method="ruckig"`` is the earlier law, kept for comparison (``tools/
bench_retiming.py``; :mod:`.ruckig_law`). Every law returns a
:class:`.trajectory.Trajectory`.

Ruckig's intermediate waypoints are never used (in the open-source build they
are computed by a remote service); ruckig times the point-to-point moves.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections import OrderedDict

import numpy as np
import ruckig

from ..exceptions import MotionFailure
from .path_geometry import PathGeometry, blended_polyline, polyline_distance, simplify
from .ruckig_law import _retime_path_ruckig, _sample
from .topp import CubicPath, evaluate_by_joint, time_optimal
from .trajectory import Trajectory, _check_limits, _prepare, _ratios, _rest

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


CORNER_RAD = 0.5
"""A turn of the polyline's direction by more than this at one vertex is a corner (a stop)."""
SPLINE_TOL = 1e-3
"""A piece whose spline strays farther (rad) from its polyline, or leaves the joint limits,
follows the polyline instead (blended within ``POLYLINE_TOL``): a kink of the samples."""
POLYLINE_TOL = 1e-4
"""How far (rad) the blended polyline of such a piece strays from the polyline."""
MEMO_SIZE = 16
"""Time laws :func:`retime_path` keeps, by their inputs (see :func:`_memo_key`)."""
_MEMO: OrderedDict = OrderedDict()


def _memo_key(q_path, v_max, a_max, j_max, dt, breaks, corner, q_limits, torque):
    """The inputs of a ``topp`` :func:`retime_path`, as bytes: the same key, the same law (the
    computation is a deterministic function of them). ``torque`` is keyed by identity (its
    :func:`.torque.torque_bound` is cached), and the entry keeps it so the id stays its."""
    arrs = [np.asarray(x, dtype=float) for x in (q_path, v_max, a_max, j_max)]
    if q_limits is not None:
        arrs += [np.asarray(x, dtype=float) for x in q_limits]
    return (tuple((x.shape, np.ascontiguousarray(x).tobytes()) for x in arrs), float(dt),
            tuple(int(b) for b in breaks), corner, q_limits is None, id(torque))


def _copied(tr: Trajectory) -> Trajectory:
    """``tr`` with its own arrays (a memoized law is handed out as a copy)."""
    return dataclasses.replace(tr, **{f.name: getattr(tr, f.name).copy()
                                      for f in dataclasses.fields(tr)
                                      if isinstance(getattr(tr, f.name), np.ndarray)})


def _spline_ok(path, q_limits) -> bool:
    return bool(path.chord_deviation().max() <= SPLINE_TOL
                and (q_limits is None or _within(path, *q_limits)))


def _piece_paths(P, lo, hi, q_limits, v, a, j, dt, torque=None, laws=None) -> list[tuple]:
    """The geometry of the piece ``P[lo..hi]``: ``[(lo, hi, path, deviation)]``.

    The spline through the samples, unless it strays more than ``SPLINE_TOL`` from them or
    leaves the joint limits (a kink of the samples). Then the faster of: the piece cut at its
    corners (sharper than ``CORNER_RAD``; a stop at each) with a spline per part where that
    part's spline is fine, and the whole piece on its polyline blended within ``POLYLINE_TOL``.
    The time laws computed to compare the two go into ``laws`` (by ``id`` of the path, the
    path kept with its law: a path of the option not chosen is dropped by the caller, and
    a later path could otherwise get its id and be handed its law).
    """
    laws = {} if laws is None else laws

    def law(g):
        laws[id(g)] = (g, time_optimal(g, v, a, j, dt, torque=torque))
        return laws[id(g)][1]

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
    t_whole = law(whole[0]).t[-1]
    t_cut = sum(law(g).t[-1] for _, _, g, _ in cutp)
    return cutp if t_cut < t_whole else best


def _within(path, q_min, q_max, per_interval: int = 8) -> bool:
    """Whether the spline stays within the joint limits (sampled per knot interval)."""
    q = path.interval_samples(per_interval)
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
    torque=None,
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
        torque: A :class:`.torque.TorqueBound`: the inverse-dynamics torques stay within its
            ``tau_max`` too (``topp`` only).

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
    # the same path is often timed more than once (a retreat timed alone for a grasp's
    # robot time and again when it is rechecked; a transit's rounding that is as wide
    # under two tolerances): the law is computed once
    try:
        key = _memo_key(q_path, v_max, a_max, j_max, dt, breaks, corner, q_limits, torque)
    except (TypeError, ValueError):
        key = None
    hit = _MEMO.get(key) if key is not None else None
    if hit is not None and hit[0] is torque:
        _MEMO.move_to_end(key)
        return _copied(hit[1])
    tr = _retime_topp(q_path, v_max, a_max, j_max, dt, breaks, corner, q_limits, torque)
    if key is not None:
        _MEMO[key] = (torque, _copied(tr))
        while len(_MEMO) > MEMO_SIZE:
            _MEMO.popitem(last=False)
    return tr


def _retime_topp(q_path, v_max, a_max, j_max, dt, breaks, corner, q_limits, torque):
    """:func:`retime_path` with ``method="topp"``, computed."""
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
    laws = {}  # the laws _piece_paths computed: id of the path -> (path, law)
    for lo, hi in zip(ends[:-1], ends[1:]):
        pieces += _piece_paths(P, lo, hi, q_limits, v, a, j, dt, torque, laws)
    cut = sorted(set(cut) | {lo for lo, _, _, _ in pieces[1:]})
    parts, s_parts = [], []
    t_ratio = 0.0
    dev = np.zeros(n)
    dev_p = np.zeros((len(P) - 1, n))  # per interval of the distinct samples
    for lo, hi, path, d in pieces:
        dev = np.maximum(dev, d)
        through = isinstance(path, CubicPath) and len(path.P) == hi - lo + 1
        dev_p[lo:hi] = path.interval_deviation() if through else d
        known = laws.get(id(path))
        law = (known[1] if known is not None and known[0] is path
               else time_optimal(path, v, a, j, dt, torque=torque))
        if law.torque_ratio is not None:
            t_ratio = max(t_ratio, law.torque_ratio)
        # joint by joint (n,K): each joint's row times the (K,) path speeds
        q, d1, d2, d3 = (evaluate_by_joint(path, law.s) if law.geometry is None
                         else law.geometry)
        q = q.copy()  # (the law's own)
        sd, sdd, sddd = law.sd, law.sdd, law.sddd
        qd = d1 * sd
        qdd = d2 * sd**2 + d1 * sdd
        qddd = d3 * sd**3 + 3.0 * d2 * sd * sdd + d1 * sddd
        q[:, -1] = P[hi]
        k = 0 if not parts else 1  # the previous piece ends here, at rest
        parts.append((q[:, k:], qd[:, k:], qdd[:, k:], qddd[:, k:]))
        s_parts.append(S[lo] + law.s[k:])
    q, qd, qdd, qddd = (np.ascontiguousarray(np.concatenate(x, axis=1).T) for x in zip(*parts))
    s = np.concatenate(s_parts)
    t = np.arange(len(q)) * dt
    return Trajectory(t=t, q=q, qd=qd, qdd=qdd, qddd=qddd, duration=round((len(t) - 1) * dt, 12),
                      dt=dt, stops=tuple(int(idx[c]) for c in cut), time_s=time.perf_counter() - t0,
                      s=s, knots=knots, ratios=_ratios(qd, qdd, qddd, v, a, j), deviation=dev,
                      method="topp", interval_deviation=_input_intervals(dev_p, idx, len(q_path)),
                      torque_ratio=t_ratio if torque is not None else None)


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
