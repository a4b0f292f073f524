"""Grasping regions and the gamma score of a group of segments.

Stage 5 of the pipeline (DESIGN.md section 5, the paper's Algorithms 1 and 2; the
partition into groups is :mod:`.partition`). All regions are boolean masks over the
candidate cells of one body-frame grid, so the paper's ``transformRegion`` is the
identity on cell ids.

* ``I_i`` = supported candidates whose normalized metric ``eta_n >= eta_th``.
* For a group ``C_u`` of contiguous segments: ``gamma_i = |intersection| / |I_i|``,
  ``gamma = min_i gamma_i``; the group is valid when its intersection is not empty
  and ``gamma >= gamma_th``.
* With ``start_mask`` (graspable cells per segment's start pose), a group ``[a..b]``
  may only use the cells of its intersection that the fingers can grasp at the start
  pose of ``a``: ``U(a, b) = I_a & ... & I_b & G_a`` and
  ``gamma_i = |U(a, b)| / |I_i & G_a|`` (:mod:`.partition` says why).
"""

from __future__ import annotations

import logging

import numpy as np

logger = logging.getLogger(__name__)

__all__ = [
    "GAMMA_ANY",
    "group_cells",
    "group_gamma",
    "group_gammas",
    "grasping_regions",
    "holdable_regions",
    "positive_cells",
    "normalize",
]

GAMMA_ANY = 1e-9  # a gamma threshold that only asks a group's regions to share a cell

#: Scores closer than this are treated as equal (keeps the greedy partition on ties).
GAMMA_TIE = 1e-12
#: Relative spread of a segment's eta below which all candidates count as equal (eta_n = 1):
#: a constant metric must not have solver noise (about 1e-9 relative) stretched into a region.
EQUAL_RTOL = 1e-6


def normalize(eta: np.ndarray, supported: np.ndarray) -> np.ndarray:
    """Min-max normalization of the raw metric, per segment (the authors' code).

    Args:
        eta: Raw metric (S,N): -inf where infeasible, nan where not solved.
        supported: Candidates supported by the cloud (N,) bool.

    Returns:
        ``eta_n`` (S,N): ``(eta - min) / (max - min)`` over the segment's feasible
        (finite) supported candidates, all 1 when ``max == min`` (within a relative
        :data:`EQUAL_RTOL`); nan elsewhere.
    """
    eta = np.atleast_2d(np.asarray(eta, dtype=float))
    supported = np.asarray(supported, dtype=bool).reshape(-1)
    out = np.full(eta.shape, np.nan)
    for s in range(eta.shape[0]):
        ok = supported & np.isfinite(eta[s])
        if not ok.any():
            continue
        lo, hi = float(eta[s, ok].min()), float(eta[s, ok].max())
        span = hi - lo
        if span <= EQUAL_RTOL * max(1.0, abs(hi)):
            out[s, ok] = 1.0
        else:
            out[s, ok] = (eta[s, ok] - lo) / span
    return out


def grasping_regions(
    eta: np.ndarray, supported: np.ndarray, eta_threshold: float
) -> tuple[np.ndarray, np.ndarray]:
    """Normalized metric and grasping regions of every segment.

    Args:
        eta: Raw metric (S,N).
        supported: Candidates supported by the cloud (N,) bool.
        eta_threshold: Threshold on ``eta_n`` (``thresholds.eta``).

    Returns:
        ``(eta_n (S,N), regions (S,N) bool)`` with ``regions = eta_n >= eta_threshold``
        (False where ``eta_n`` is nan).
    """
    eta_n = normalize(eta, supported)
    with np.errstate(invalid="ignore"):
        regions = np.nan_to_num(eta_n, nan=-np.inf) >= eta_threshold
    return eta_n, regions


def positive_cells(eta: np.ndarray, supported: np.ndarray) -> np.ndarray:
    """(S,N) bool: the supported cells whose metric is positive, those that resist each
    segment's task at all (``eta`` nan or -inf: not)."""
    eta = np.nan_to_num(np.atleast_2d(np.asarray(eta, dtype=float)), nan=-np.inf)
    return (eta > 0.0) & np.asarray(supported, dtype=bool).reshape(-1)[None, :]


def holdable_regions(eta: np.ndarray, supported: np.ndarray, regions: np.ndarray,
                     holdable: np.ndarray, eta_threshold: float) -> tuple[np.ndarray, tuple[int, ...]]:
    """The regions the robot executes: the paper's, or the best cells the fingers can hold.

    A segment whose grasping region has no cell that the fingers can hold where its grasp
    may close (``holdable[i]``: at the start pose of segment ``i`` or of an earlier one)
    is not made infeasible by it: the region is a quality threshold (``eta_n >=
    eta_threshold`` of the range of all candidates), and a cell of lower ``eta > 0``
    still resists the task's wrench. Such a segment's executed region is the same
    threshold on the range that ends at the best holdable cell: the holdable cells with
    ``eta > 0`` and ``(eta - lo) / (hi_held - lo) >= eta_threshold``, ``lo`` the smallest
    feasible metric of the segment (the paper's floor) and ``hi_held`` the largest of a
    holdable cell. Other segments keep the paper's region.

    Args:
        eta: Raw metric (S,N): -inf where infeasible, nan where not solved.
        supported: (N,) bool, candidates supported by the cloud.
        regions: (S,N) bool, the paper's grasping regions (:func:`grasping_regions`).
        holdable: (S,N) bool, cells the fingers can hold for segment ``i``.
        eta_threshold: Threshold on the normalized metric (``thresholds.eta``).

    Returns:
        ``(regions (S,N) bool, the segments whose region was replaced)``. A segment with
        no holdable cell of positive metric keeps its (unholdable) region.
    """
    eta = np.atleast_2d(np.asarray(eta, dtype=float))
    supported = np.asarray(supported, dtype=bool).reshape(-1)
    out = np.array(regions, dtype=bool, copy=True)
    holdable = np.asarray(holdable, dtype=bool)
    replaced = []
    for i in range(eta.shape[0]):
        if (out[i] & holdable[i]).any():
            continue
        finite = supported & np.isfinite(eta[i])
        pool = finite & holdable[i] & (np.nan_to_num(eta[i], nan=-np.inf) > 0.0)
        if not pool.any():
            continue
        lo, hi = float(eta[i, finite].min()), float(eta[i, pool].max())
        span = hi - lo
        if span <= EQUAL_RTOL * max(1.0, abs(hi)):
            out[i] = pool
        else:
            out[i] = pool & ((np.where(pool, eta[i], lo) - lo) / span >= eta_threshold)
        replaced.append(i)
    return out, tuple(replaced)


def group_cells(regions: np.ndarray, group, start_mask: np.ndarray | None = None) -> np.ndarray:
    """The cells a group may use: its regions' intersection, graspable at its first segment's start.

    Args:
        regions: Grasping regions (S,N) bool.
        group: Segment indices of the group (contiguous, in order).
        start_mask: (S,N) bool, cells graspable at each segment's start pose; None: all.

    Returns:
        (N,) bool.
    """
    regions = np.asarray(regions, dtype=bool)
    group = list(group)
    if not group:
        return np.zeros(regions.shape[-1], dtype=bool)
    inter = np.logical_and.reduce(regions[group], axis=0)
    if start_mask is not None:
        inter = inter & np.asarray(start_mask, dtype=bool)[group[0]]
    return inter


def group_gammas(
    regions: np.ndarray, group, start_mask: np.ndarray | None = None
) -> tuple[float, ...]:
    """``gamma_i = |intersection| / |I_i|`` for each member ``i`` of a group.

    Args:
        regions: Grasping regions (S,N) bool.
        group: Segment indices of the group.
        start_mask: (S,N) bool, cells graspable at each segment's start pose, or None (the
            paper). Given, ``gamma_i = |group_cells| / |I_i & start_mask[group[0]]|`` (module
            docstring).

    Returns:
        One ``gamma_i`` per member, in the group's order (0 for an empty ``I_i``).
    """
    regions = np.asarray(regions, dtype=bool)
    group = list(group)
    if not group:
        return ()
    inter = int(group_cells(regions, group, start_mask).sum())
    grasp = None if start_mask is None else np.asarray(start_mask, dtype=bool)[group[0]]
    out = []
    for i in group:
        size = int(regions[i].sum() if grasp is None else (regions[i] & grasp).sum())
        out.append(inter / size if size else 0.0)
    return tuple(out)


def group_gamma(regions: np.ndarray, group, start_mask: np.ndarray | None = None) -> float:
    """The group score ``gamma = min_i gamma_i`` (0 for an empty intersection or group)."""
    g = group_gammas(regions, group, start_mask)
    return min(g) if g else 0.0
