"""Grasping regions, the gamma score and the minimal partition into grasp groups.

Stage 5 of the pipeline (DESIGN.md section 5, the paper's Algorithms 1 and 2).
All regions are boolean masks over the candidate cells of one body-frame grid,
so the paper's ``transformRegion`` is the identity on cell ids.

* ``I_i`` = supported candidates whose normalized metric ``eta_n >= eta_th``.
* For a group ``C_u`` of contiguous segments: ``gamma_i = |intersection| / |I_i|``,
  ``gamma = min_i gamma_i``; the group is valid when its intersection is not empty
  and ``gamma >= gamma_th``.
* Removing a segment from a group never lowers the other members' ``gamma_i``, so
  sub-intervals of a valid group are valid and the greedy left-to-right grouping
  (the intent of Algorithm 1: ``j`` starts at ``i + 1``, the last group is kept)
  uses the minimum number of groups ``alpha``.
* Among all contiguous partitions with ``alpha`` valid groups, a dynamic program
  picks the one maximizing the smallest group ``gamma``; :attr:`Partition.maxmin`
  says whether it differs from the greedy one.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

logger = logging.getLogger(__name__)

__all__ = [
    "Partition",
    "group_gamma",
    "group_gamma_min",
    "group_gammas",
    "grasping_regions",
    "greedy_partition",
    "minimal_partition",
    "normalize",
]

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


def group_gammas(regions: np.ndarray, group) -> tuple[float, ...]:
    """``gamma_i = |intersection| / |I_i|`` for each member ``i`` of a group.

    Args:
        regions: Grasping regions (S,N) bool.
        group: Segment indices of the group.

    Returns:
        One ``gamma_i`` per member, in the group's order (0 for an empty ``I_i``).
    """
    regions = np.asarray(regions, dtype=bool)
    group = list(group)
    if not group:
        return ()
    inter = int(np.logical_and.reduce(regions[group], axis=0).sum())
    out = []
    for i in group:
        size = int(regions[i].sum())
        out.append(inter / size if size else 0.0)
    return tuple(out)


def group_gamma(regions: np.ndarray, group) -> float:
    """The group score ``gamma = min_i gamma_i`` (0 for an empty intersection or group)."""
    g = group_gammas(regions, group)
    return min(g) if g else 0.0


def _valid(regions: np.ndarray, group, gamma_th: float) -> bool:
    gam = group_gamma(regions, group)
    return gam > 0.0 and gam >= gamma_th


def greedy_partition(regions: np.ndarray, gamma_th: float) -> list[list[int]]:
    """Greedy left-to-right grouping (the intent of the paper's Algorithm 1).

    Each group starts at the first segment not yet grouped and takes the following
    segments while the group stays valid (non-empty intersection, ``gamma >= gamma_th``).
    A segment that is not valid even on its own (empty region) becomes a singleton.

    Args:
        regions: Grasping regions (S,N) bool.
        gamma_th: Threshold on the group score.

    Returns:
        The groups, each a list of contiguous 0-based segment indices.
    """
    regions = np.asarray(regions, dtype=bool)
    S = regions.shape[0]
    groups: list[list[int]] = []
    i = 0
    while i < S:
        group = [i]
        j = i + 1
        while j < S and _valid(regions, group + [j], gamma_th):
            group.append(j)
            j += 1
        groups.append(group)
        i = j
    return groups


@dataclass(frozen=True, eq=False)
class Partition:
    """The grasp groups of a plan.

    Attributes:
        groups: Contiguous 0-based segment indices per group (the reported partition Z).
        gammas: ``gamma_i`` of each member, same shape as ``groups``.
        alpha: Number of grasps ``len(groups)``.
        intersections: Candidate cells common to each group's regions (G,N) bool.
        greedy_groups: The greedy partition (Algorithm 1's answer).
        maxmin: True when ``groups`` (the max-min-gamma partition) differs from ``greedy_groups``.
        feasible: False when some segment has an empty region or no valid partition exists.
        reason: Why it is infeasible (names the segment), else None.
        time_s: Wall time of the computation (s).
    """

    groups: tuple[tuple[int, ...], ...]
    gammas: tuple[tuple[float, ...], ...]
    alpha: int
    intersections: np.ndarray
    greedy_groups: tuple[tuple[int, ...], ...]
    maxmin: bool
    feasible: bool
    reason: str | None
    time_s: float = 0.0

    @property
    def min_gamma(self) -> float:
        """The smallest group score of the partition (1.0 for no groups)."""
        return min((min(g) for g in self.gammas if g), default=1.0)


def _maxmin_partition(
    regions: np.ndarray, gamma_th: float, alpha: int
) -> tuple[list[list[int]], float] | None:
    """Among contiguous partitions into ``alpha`` valid groups, one maximizing the min group gamma.

    Dynamic program over (groups used, segments covered); O(alpha S^2) group scores.
    Ties keep the earliest split found (deterministic).
    """
    S = regions.shape[0]
    score = {}
    for a in range(S):
        for b in range(a + 1, S + 1):
            grp = list(range(a, b))
            score[a, b] = group_gamma(regions, grp) if _valid(regions, grp, gamma_th) else None
    neg = -np.inf
    best = np.full((alpha + 1, S + 1), neg)
    prev = np.full((alpha + 1, S + 1), -1, dtype=int)
    best[0, 0] = np.inf
    for k in range(1, alpha + 1):
        for b in range(1, S + 1):
            for a in range(k - 1, b):
                if best[k - 1, a] == neg or score[a, b] is None:
                    continue
                val = min(best[k - 1, a], score[a, b])
                if val > best[k, b] + GAMMA_TIE:
                    best[k, b] = val
                    prev[k, b] = a
    if best[alpha, S] == neg:
        return None
    groups = []
    b = S
    for k in range(alpha, 0, -1):
        a = int(prev[k, b])
        groups.append(list(range(a, b)))
        b = a
    return groups[::-1], float(best[alpha, S])


def minimal_partition(regions: np.ndarray, gamma_th: float) -> Partition:
    """Minimum number of grasps and, among those partitions, the max-min-gamma one.

    Args:
        regions: Grasping regions (S,N) bool.
        gamma_th: Threshold on the group score (``thresholds.gamma``).

    Returns:
        The :class:`Partition`. ``feasible`` is False (with ``reason``) when a segment's
        own region is empty; the groups are then the greedy ones (that segment alone).
    """
    t0 = time.perf_counter()
    regions = np.asarray(regions, dtype=bool)
    if regions.ndim == 1:
        regions = regions[None, :]
    S, N = regions.shape
    greedy = greedy_partition(regions, gamma_th)
    groups = greedy
    feasible, reason = True, None
    empty = [i for i in range(S) if not regions[i].any()]
    invalid = [g for g in greedy if not _valid(regions, g, gamma_th)]
    if empty:
        feasible = False
        reason = "; ".join(
            f"segment {i}: empty grasping region (no supported candidate reaches the eta threshold)"
            for i in empty
        )
    elif invalid:
        feasible = False
        reason = f"segment {invalid[0][0]}: gamma 1.0 alone is below the threshold {gamma_th}"
    elif S:
        found = _maxmin_partition(regions, gamma_th, len(greedy))
        if found is not None and found[1] > group_gamma_min(regions, greedy) + GAMMA_TIE:
            groups = found[0]
    gammas = tuple(group_gammas(regions, g) for g in groups)
    inter = np.zeros((len(groups), N), dtype=bool)
    for u, g in enumerate(groups):
        inter[u] = np.logical_and.reduce(regions[g], axis=0)
    part = Partition(
        groups=tuple(tuple(g) for g in groups),
        gammas=gammas,
        alpha=len(groups),
        intersections=inter,
        greedy_groups=tuple(tuple(g) for g in greedy),
        maxmin=[list(g) for g in groups] != [list(g) for g in greedy],
        feasible=feasible,
        reason=reason,
        time_s=time.perf_counter() - t0,
    )
    logger.debug("partition %s (greedy %s), gammas %s", part.groups, part.greedy_groups, gammas)
    return part


def group_gamma_min(regions: np.ndarray, groups) -> float:
    """The smallest group score ``min_u gamma(C_u)`` of a partition (1.0 for no groups)."""
    return min((group_gamma(regions, g) for g in groups), default=1.0)
