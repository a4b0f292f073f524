"""Task-dependent grasp metric eta (DESIGN.md section 4).

Stage 4 of the pipeline. For every antipodal contact pair on the grip faces of
the object's bounding box (:func:`make_candidates`) and every constant-screw
segment of the plan, eta is the largest wrench magnitude ``t`` along the task
direction ``v`` that the two soft-finger contacts, the environment contacts and
gravity can produce together (a second-order cone program):

* finger k = 1, 2 (contact frame, z = inward normal): ``(fx, fy, fz, mz)`` with
  ``||(fx, fy, mz/e_r)|| <= mu fz``, ``|mz| <= sigma fz``, ``0 <= fz <= f_max``;
* static environment point contact j (world frame): ``(gx, gy, gz)`` with
  ``||(gx, gy)|| <= mu_env gz``;
* sliding environment contact: force ``fn (ez - mu_env s)``, ``fn >= 0``;
* gravity ``m g`` at the box centre;
* ``sum(contact wrenches) + gravity wrench = t v`` with ``v = [u; 0]`` for a pure
  translation (moments about the box centre) and ``v = [0; u]`` otherwise
  (moments about the screw point ``r``); wrenches are ``[force; moment]``.

``eta = max t`` (``t`` is free: a negative eta means the grasp cannot even hold
the object against the task, e.g. a too-heavy pickup); infeasible: ``-inf``.

Solvers:

* ``"ipopt"``, ``"cvxpy"``: the references of :mod:`.metric_reference`;
* ``"fast"``: :func:`regrasp_exec.metric.metric_fast.solve_eta_batch` (batched, the default).

The candidates are made in :mod:`.candidates`, the model (parameters, contact frames,
the problem's geometry) is :mod:`.metric_model`; this module dispatches to a solver and
evaluates whole segments.

Units: SI (m, N, N m, kg).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import MetricError
from .candidates import FACE_TOLERANCE, Candidates, make_candidates
from .metric_model import (
    GRAVITY,
    MetricParams,
    contact_frames,
    prepare_problem,
    screw_parts,
    task_direction,
)

log = logging.getLogger(__name__)

__all__ = [
    "FACE_TOLERANCE",
    "GRAVITY",
    "SOLVERS",
    "Candidates",
    "MetricParams",
    "MetricResult",
    "contact_frames",
    "dump_metric",
    "evaluate_segments",
    "make_candidates",
    "solve_eta",
    "task_direction",
]

SOLVERS = ("fast", "ipopt", "cvxpy")
"""Valid values of the ``solver`` argument."""

DEFAULT_SOLVER = "fast"
"""Solver used when none is given: the batched interior-point path of metric_fast (IPOPT is the reference)."""


# ---------------------------------------------------------------------------
# Solvers
# ---------------------------------------------------------------------------


def solve_eta(
    contacts: np.ndarray,
    normals: np.ndarray,
    screw: Any,
    com: np.ndarray,
    env_points: np.ndarray,
    env_sliding: np.ndarray,
    params: MetricParams,
    solver: str = DEFAULT_SOLVER,
) -> np.ndarray:
    """eta of a batch of contact pairs for one segment (world frame).

    Args:
        contacts: (N, 2, 3) finger contact points (m).
        normals: (N, 2, 3) inward unit normals.
        screw: The segment's :class:`regrasp_exec.plan.screws.Screw` (axis, point, pitch,
            ``is_translation``).
        com: (3,) box centre, where gravity acts (m).
        env_points: (M, 3) environment contact points (m).
        env_sliding: (3,) unit horizontal sliding direction, zeros when the contacts are static.
        params: Physical parameters.
        solver: ``"ipopt"``, ``"cvxpy"`` or ``"fast"``.

    Returns:
        (N,) eta (N for a translation, N m for a rotation); ``-inf`` where infeasible.

    Raises:
        MetricError: Unknown or unavailable solver, or a solver failure.
    """
    axis, point, translation = screw_parts(screw)
    if solver == "fast":
        try:
            from .metric_fast import solve_eta_batch
        except ImportError as e:
            raise MetricError(
                f'solver "fast" is not available (regrasp_exec.metric.metric_fast: {e}); '
                f"use one of {[s for s in SOLVERS if s != 'fast']}"
            ) from None
        return np.asarray(
            solve_eta_batch(
                contacts, normals, axis, point, translation, com, env_points, env_sliding, params
            ),
            dtype=float,
        )
    if solver not in SOLVERS:
        raise MetricError(f'solver "{solver}" not in {list(SOLVERS)}')
    prob = prepare_problem(
        contacts, normals, axis, point, translation, com, env_points, env_sliding, params
    )
    from .metric_reference import solve_cvxpy, solve_ipopt

    if solver == "ipopt":
        return solve_ipopt(prob, params)
    return solve_cvxpy(prob, params)


# ---------------------------------------------------------------------------
# Segments
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class MetricResult:
    """Raw eta of every candidate for every segment.

    Attributes:
        eta: (S, N) raw eta (N for a translation, N m otherwise); ``-inf`` where
            infeasible, ``nan`` for unsupported candidates (not solved).
        solver: The solver used (``fast``, ``ipopt`` or ``cvxpy``).
        time_s: Total wall time (s).
        per_segment_time_s: (S,) wall time per segment (s); with the fast solver, which
            solves segments of the same structure in one batch, each segment's share
            of its batch by candidates.
        n_solved: (S,) number of SOCPs solved per segment (the supported candidates).
        n_infeasible: (S,) number of infeasible supported candidates per segment.
    """

    eta: np.ndarray
    solver: str
    time_s: float
    per_segment_time_s: np.ndarray
    n_solved: np.ndarray | None = None
    n_infeasible: np.ndarray | None = None


def _world_geometry(candidates: Candidates, oMb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Candidate contacts and inward normals (N, 2, 3) in the world at box pose ``oMb``."""
    R, p = oMb[:3, :3], oMb[:3, 3]
    return candidates.contacts_body @ R.T + p, candidates.normals_body @ R.T


def _check_extents(candidates: Candidates, object_model: Any) -> None:
    box = getattr(object_model, "box", None)
    if candidates.extents is None or box is None:
        return
    if not np.allclose(candidates.extents, np.asarray(box.extents, dtype=float), atol=1e-9):
        raise MetricError(
            f"candidates were made for box extents {candidates.extents.tolist()}, "
            f"but the object's box has extents {np.asarray(box.extents).tolist()}"
        )


def evaluate_segments(
    candidates: Candidates,
    object_model: Any,
    segments: Any,
    params: MetricParams,
    solver: str = DEFAULT_SOLVER,
) -> MetricResult:
    """eta of every supported candidate for every segment (at the segment's start pose).

    The segment poses are poses of the object's box frame, so a body-frame point
    ``b`` is at ``segment.start_pose @ b`` in the world; gravity acts at the box
    centre ``segment.start_pose[:3, 3]``.

    Args:
        candidates: From :func:`make_candidates` on ``object_model.box.extents``.
        object_model: The :class:`regrasp_exec.perception.point_cloud.ObjectModel`.
        segments: The :class:`regrasp_exec.plan.screws.Segment` sequence.
        params: Physical parameters.
        solver: ``"ipopt"``, ``"cvxpy"`` or ``"fast"``.

    Returns:
        The :class:`MetricResult`.

    Raises:
        MetricError: Solver unavailable or failed, or candidates of another box.
    """
    if solver not in SOLVERS:
        raise MetricError(f'solver "{solver}" not in {list(SOLVERS)}')
    _check_extents(candidates, object_model)
    segments = tuple(segments)
    n = len(candidates)
    idx = np.flatnonzero(candidates.supported)
    eta = np.full((len(segments), n), np.nan)
    seg_time = np.zeros(len(segments))
    n_inf = np.zeros(len(segments), dtype=int)
    t_all = time.perf_counter()
    if solver == "fast" and idx.size:
        # All segments in one call: those of the same SOCP structure share a batch.
        eta, seg_time = _evaluate_fast(candidates, idx, segments, params, eta)
    for s, seg in enumerate(segments):
        if solver != "fast" and idx.size:
            t0 = time.perf_counter()
            oMb = np.asarray(seg.start_pose, dtype=float)
            contacts, normals = _world_geometry(candidates, oMb)
            eta[s, idx] = solve_eta(
                contacts[idx],
                normals[idx],
                seg.screw,
                oMb[:3, 3],
                seg.env_points,
                seg.env_sliding,
                params,
                solver=solver,
            )
            seg_time[s] = time.perf_counter() - t0
        n_inf[s] = int(np.sum(np.isneginf(eta[s, idx])))
        log.info(
            "metric segment %d (%s): %d candidates solved (%d infeasible) in %.3f s with %s",
            s,
            getattr(seg, "kind", "?"),
            idx.size,
            n_inf[s],
            seg_time[s],
            solver,
        )
    return MetricResult(
        eta=eta,
        solver=solver,
        time_s=time.perf_counter() - t_all,
        per_segment_time_s=seg_time,
        n_solved=np.full(len(segments), idx.size, dtype=int),
        n_infeasible=n_inf,
    )


def _evaluate_fast(
    candidates: Candidates, idx: np.ndarray, segments: tuple, params: MetricParams, eta: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The fast path of :func:`evaluate_segments`: every segment through one call of
    :func:`regrasp_exec.metric.metric_fast.solve_batches` (segments of the same SOCP
    structure share a batch). Returns (eta filled in, per-segment share of the time)."""
    from .metric_fast import raise_on_failure, solve_batches

    problems = []
    for seg in segments:
        oMb = np.asarray(seg.start_pose, dtype=float)
        contacts, normals = _world_geometry(candidates, oMb)
        axis, point, translation = screw_parts(seg.screw)
        problems.append(
            dict(
                contacts=contacts[idx],
                normals=normals[idx],
                screw_axis=axis,
                screw_point=point,
                translation=translation,
                com=oMb[:3, 3],
                env_points=seg.env_points,
                env_sliding=seg.env_sliding,
                params=params,
            )
        )
    from .metric_fast import FAILED

    sols = solve_batches(problems)
    for s, sol in enumerate(sols):
        eta[s, idx] = sol.eta
        bad = np.flatnonzero(sol.status == FAILED)
        if bad.size:
            # the batched interior point lost a few candidates (a step it could not take):
            # those are solved again by the reference solver (IPOPT), one at a time
            log.warning("fast metric failed on %d of %d candidates of segment %d: solved "
                        "again with ipopt", bad.size, idx.size, s)
            prob = problems[s]
            try:
                eta[s, idx[bad]] = solve_eta(
                    prob["contacts"][bad], prob["normals"][bad], segments[s].screw, prob["com"],
                    prob["env_points"], prob["env_sliding"], params, solver="ipopt")
            except MetricError:
                raise_on_failure(sol, f" of segment {s}")
    return eta, np.array([sol.time_s for sol in sols])


def dump_metric(
    path: str | Path,
    candidates: Candidates,
    object_model: Any,
    segments: Any,
    params: MetricParams,
    result: MetricResult,
) -> Path:
    """Write the ``--dump-metric`` npz (DESIGN.md section 7).

    Per segment ``i`` (0-based): ``contacts_i`` (N, 2, 3) and ``normals_i`` (N, 2, 3,
    inward) in the world at the segment's start pose, ``eta_i`` (N,) raw eta (nan
    for unsupported candidates), ``screw_i`` (7: axis, point, pitch; pitch inf for a
    translation), ``translation_i`` (bool), ``env_points_i`` (M, 3),
    ``env_sliding_i`` (3, zeros when static), ``com_i`` (3); scalars ``mass``,
    ``mu``, ``e_r``, ``sigma``, ``f_max``, ``mu_env``. Also ``n_segments``,
    ``supported`` (N,), ``solver`` and ``time_s``.

    Args:
        path: The ``.npz`` file to write (its folder must exist).
        candidates: The candidates.
        object_model: The object (its box must match the candidates).
        segments: The segments.
        params: The parameters the metric was computed with.
        result: The :class:`MetricResult` of :func:`evaluate_segments`.

    Returns:
        The path written.

    Raises:
        MetricError: When ``result`` does not match the segments and candidates.
    """
    _check_extents(candidates, object_model)
    segments = tuple(segments)
    if result.eta.shape != (len(segments), len(candidates)):
        raise MetricError(
            f"metric result of shape {result.eta.shape} does not match "
            f"{len(segments)} segments x {len(candidates)} candidates"
        )
    out: dict[str, np.ndarray] = {
        "n_segments": np.array(len(segments)),
        "supported": candidates.supported.copy(),
        "solver": np.array(result.solver),
        "time_s": np.array(result.time_s),
        "mass": np.array(params.mass),
        "mu": np.array(params.mu),
        "e_r": np.array(params.e_r),
        "sigma": np.array(params.sigma),
        "f_max": np.array(params.f_max),
        "mu_env": np.array(params.mu_env),
    }
    for i, seg in enumerate(segments):
        oMb = np.asarray(seg.start_pose, dtype=float)
        contacts, normals = _world_geometry(candidates, oMb)
        axis, point, translation = screw_parts(seg.screw)
        out[f"contacts_{i}"] = contacts
        out[f"normals_{i}"] = normals
        out[f"eta_{i}"] = result.eta[i].copy()
        out[f"screw_{i}"] = np.concatenate([axis, point, [float(seg.screw.pitch)]])
        out[f"translation_{i}"] = np.array(translation)
        out[f"env_points_{i}"] = np.asarray(seg.env_points, dtype=float).reshape(-1, 3)
        out[f"env_sliding_{i}"] = np.asarray(seg.env_sliding, dtype=float).reshape(3)
        out[f"com_{i}"] = oMb[:3, 3].copy()
    path = Path(path)
    with path.open("wb") as fh:
        np.savez(fh, **out)
    log.info("metric dump: %d segments x %d candidates -> %s", len(segments), len(candidates), path)
    return path
