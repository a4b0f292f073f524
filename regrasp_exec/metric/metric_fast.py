"""Fast grasp metric: all candidates of a segment in one batched conic interior-point solve.

The metric of DESIGN.md section 4 is a small second-order cone program (SOCP) per
candidate contact pair. The candidates of one segment share everything except
the two contact points and normals, so every candidate's SOCP has the same cone
structure; this module solves all of them in lockstep (numpy arrays with the
candidates on the last axis, no per-candidate Python loop) with a primal-dual
interior-point method on the homogeneous self-dual embedding (HSDE): Nesterov-Todd
scaling, Mehrotra predictor-corrector, and Farkas certificates for infeasible
(``eta = -inf``) and unbounded (``+inf``) candidates instead of a phase I.

Exact reductions before the solve (they do not change the answer):

* the task scalar ``t`` is eliminated: with ``Q`` an orthonormal basis of the
  complement of the unit task direction ``v``, ``sum w + w_g = t v`` is
  ``Q (B x + w_g) = 0`` (5 equalities) and ``t = v . (B x + w_g)``;
* every cone is written on its own variables: finger ``(mu fz, fx, fy, mz/e_r)``
  in a 4-dimensional Lorentz cone, static table contact ``(mu_env gz, gx, gy)``
  in a 3-dimensional one (padded to 4 with a coordinate fixed at 0, so that all
  cones form one group), sliding ``fn >= 0``; what is left are the linear rows
  ``fz <= f_max`` and, only when ``sigma < mu e_r`` (otherwise it is implied by
  the cone), ``|mz| <= sigma fz``;
* the equalities are eliminated once per candidate (a batched QR of ``A^T``,
  an SVD where ``A`` is rank deficient or nearly so): ``x = x_b + Z xi``
  with ``Z`` a basis of the null space, so each Newton step is a k x k
  positive-definite system (k = 3 for a pickup or a pour, 4 for a slide, 9 for a
  pivot), factored by a batched Cholesky;
* segments of the same structure (e.g. the pivots of a plan) are solved as one
  batch (:func:`solve_batches`): an iteration has about a millisecond of fixed
  cost whatever the batch size;
* degenerate parameters shrink the cones (``mu = 0``: frictionless fingers,
  ``sigma = 0``: no torsion, ``f_max = 0``: no fingers, ``mu_env = 0``:
  frictionless table).

Every step keeps the primal and dual residuals on their path exactly (the slack
step is taken from the linearized primal row, the dual step corrected along
``Z``), so the rounding of the ill-conditioned end game only affects
complementarity; candidates that stall there keep their best iterate.

The conic form is built in :mod:`.metric_conic`, solved by :mod:`.conic_ipm` (with the cone
algebra of :mod:`.cone_algebra`); this module is the interface: one segment, several
segments in batches, the results as data with timings.

Units: SI (m, N, N m, kg). Deterministic (no randomness at all).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import MetricError
from .conic_ipm import (
    FAILED,
    INACCURATE,
    INFEASIBLE,
    LOOSE_TOL,
    OPTIMAL,
    STATUS,
    UNBOUNDED,
    solve_conic,
)
from .metric_conic import Conic, build_conic, stack_conics

log = logging.getLogger(__name__)

__all__ = [
    "LOOSE_TOL",
    "STATUS",
    "BatchSolution",
    "raise_on_failure",
    "solve_batch",
    "solve_batches",
    "solve_eta_batch",
    "solve_eta_batches",
]


@dataclass(frozen=True, eq=False)
class BatchSolution:
    """Result of one batched solve (one segment).

    Attributes:
        eta: (N,) eta (N for a translation, N m for a rotation); ``-inf`` where
            infeasible, ``+inf`` where unbounded, ``nan`` where the solver failed.
        status: (N,) int codes into :data:`STATUS`.
        iterations: (N,) interior-point iterations used per candidate.
        merit: (N,) ``max(primal residual, dual residual, relative gap)`` of the
            returned iterate (nan for certificates of infeasibility).
        time_s: Wall time of the whole batch (s), or its share of a batch of
            several segments (:func:`solve_batches`).
    """

    eta: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    merit: np.ndarray
    time_s: float

    @property
    def status_names(self) -> list[str]:
        """Status of each candidate as a string."""
        return [STATUS[int(k)] for k in self.status]


# ---------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------


def solve_batch(
    contacts: np.ndarray,
    normals: np.ndarray,
    screw_axis: np.ndarray,
    screw_point: np.ndarray,
    translation: bool,
    com: np.ndarray,
    env_points: np.ndarray,
    env_sliding: np.ndarray,
    params: Any,
) -> BatchSolution:
    """eta of every candidate of one segment, with per-candidate evidence.

    Args:
        contacts: (N, 2, 3) finger contact points, world frame (m).
        normals: (N, 2, 3) inward normals, world frame (normalized here).
        screw_axis: (3,) screw axis direction (normalized here).
        screw_point: (3,) point on the screw axis (m); unused for a translation.
        translation: True for a pure translation (force along the axis, moments
            about ``com``), False otherwise (moment about the axis through ``screw_point``).
        com: (3,) bounding-box centre, where gravity acts (m).
        env_points: (M, 3) environment contact points (m).
        env_sliding: (3,) unit horizontal sliding direction, zeros for static contacts.
        params: Anything with ``mass`` (kg), ``mu``, ``e_r`` (m), ``sigma``,
            ``f_max`` (N), ``mu_env`` (e.g. :class:`grasp_metric.MetricParams`).

    Returns:
        A :class:`BatchSolution`.

    Raises:
        MetricError: Bad parameters or shapes.
    """
    t0 = time.perf_counter()
    P = build_conic(
        contacts,
        normals,
        screw_axis,
        screw_point,
        translation,
        com,
        env_points,
        env_sliding,
        params,
    )
    return _solve_built(P, t0)


def _solve_built(P: Conic, t0: float) -> BatchSolution:
    """Solve a built batch; ``t0`` is when its building began (``time.perf_counter``)."""
    N, n = P.c.shape
    if N == 0 or n == 0:
        # No variables: only gravity, feasible iff it has no component off the task direction.
        ok = np.linalg.norm(P.b, axis=1) <= 1e-9 * np.maximum(1.0, np.abs(P.offset))
        eta = np.where(ok, P.offset, -np.inf)
        status = np.where(ok, OPTIMAL, INFEASIBLE)
        return BatchSolution(eta, status, np.zeros(N, int), np.zeros(N), time.perf_counter() - t0)
    with np.errstate(all="ignore"):  # non-finite iterates are detected and stopped
        obj, status, iters, merit = solve_conic(P)
    eta = np.where(
        status == INFEASIBLE, -np.inf, np.where(status == UNBOUNDED, np.inf, P.offset - obj)
    )
    n_bad = int(np.sum(status == FAILED))
    n_inacc = int(np.sum(status == INACCURATE))
    if n_bad or n_inacc:
        log.warning("fast metric: %d inaccurate, %d failed of %d candidates", n_inacc, n_bad, N)
    return BatchSolution(eta, status, iters, merit, time.perf_counter() - t0)


def solve_batches(problems: Sequence[Mapping[str, Any]]) -> list[BatchSolution]:
    """:func:`solve_batch` on several segments, those of the same structure in one batch.

    Segments whose SOCPs have the same variables, cones and linear rows (e.g. the
    pivots of one plan: same fingers, same number of table contacts) are solved
    together: an interior-point iteration costs about a millisecond of fixed
    overhead whatever the batch size, so one batch of 3N candidates is cheaper
    than three of N. Every candidate's answer is the one :func:`solve_batch` gives
    it (the method is the same per candidate; only rounding may differ).

    Args:
        problems: One mapping per segment with the keyword arguments of
            :func:`solve_batch` (``contacts, normals, screw_axis, screw_point,
            translation, com, env_points, env_sliding, params``).

    Returns:
        One :class:`BatchSolution` per segment, in order; its ``time_s`` is its
        share (by candidates) of the wall time of the batch it was solved in,
        building included.
    """
    t0 = time.perf_counter()
    built = [build_conic(**prob) for prob in problems]
    t_build = time.perf_counter() - t0
    by_structure: dict[tuple, list[int]] = {}
    for i, P in enumerate(built):
        by_structure.setdefault(P.structure(), []).append(i)
    n_total = max(1, sum(P.c.shape[0] for P in built))
    out: list[BatchSolution | None] = [None] * len(built)
    for members in by_structure.values():
        t1 = time.perf_counter()
        sol = _solve_built(stack_conics([built[i] for i in members]), t1)
        sizes = [built[i].c.shape[0] for i in members]
        n_group = max(1, sum(sizes))
        lo = 0
        for i, size in zip(members, sizes):
            sl = slice(lo, lo + size)
            share = sol.time_s * size / n_group + t_build * size / n_total
            out[i] = BatchSolution(
                sol.eta[sl], sol.status[sl], sol.iterations[sl], sol.merit[sl], share
            )
            lo += size
    return out  # type: ignore[return-value]


def raise_on_failure(sol: BatchSolution, what: str = "") -> None:
    """Raise :class:`MetricError` if the solver failed on a candidate of ``sol``
    (``what`` names the batch in the message, e.g. ``" of segment 2"``)."""
    failed = np.flatnonzero(sol.status == FAILED)
    if failed.size:
        raise MetricError(
            f"fast metric failed on {failed.size} of {sol.eta.size} candidates{what} "
            f"(first: {failed[:5].tolist()})"
        )


def solve_eta_batches(problems: Sequence[Mapping[str, Any]]) -> list[np.ndarray]:
    """eta of each segment's candidates, as :func:`solve_eta_batch`, through :func:`solve_batches`.

    Raises:
        MetricError: Bad input, or a candidate on which the solver failed.
    """
    sols = solve_batches(problems)
    for s, sol in enumerate(sols):
        raise_on_failure(sol, f" of segment {s}")
    return [sol.eta for sol in sols]


def solve_eta_batch(
    contacts: np.ndarray,
    normals: np.ndarray,
    screw_axis: np.ndarray,
    screw_point: np.ndarray,
    translation: bool,
    com: np.ndarray,
    env_points: np.ndarray,
    env_sliding: np.ndarray,
    params: Any,
) -> np.ndarray:
    """eta (N,) of one segment's candidates; ``-inf`` where infeasible (see :func:`solve_batch`).

    Raises:
        MetricError: Bad input, or a candidate on which the solver failed.
    """
    sol = solve_batch(
        contacts,
        normals,
        screw_axis,
        screw_point,
        translation,
        com,
        env_points,
        env_sliding,
        params,
    )
    raise_on_failure(sol)
    return sol.eta
