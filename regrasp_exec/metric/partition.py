"""The minimal partition of a plan's segments into grasp groups (alpha), and why two differ.

Stage 5 of the pipeline, after :mod:`.regions` (the regions and the gamma of a group).

* Removing a segment from a group never lowers the other members' ``gamma_i``, so
  sub-intervals of a valid group are valid and the greedy left-to-right grouping
  (the intent of Algorithm 1: ``j`` starts at ``i + 1``, the last group is kept)
  uses the minimum number of groups ``alpha``.
* Among all contiguous partitions with ``alpha`` valid groups, a dynamic program
  picks the one maximizing the smallest group ``gamma``; :attr:`Partition.maxmin`
  says whether it differs from the greedy one.

Graspable partitions (``minimal_partition(..., start_mask=...)``): the same minimal
partition when a group ``[a..b]`` may only use the cells of its intersection that the
fingers can grasp at the start pose of its first segment ``a`` (where the robot takes
the grasp): ``U(a, b) = I_a & ... & I_b & G_a``, ``G_a = start_mask[a]``. Its score is
the paper's formula over the graspable cells of each region, with graspable meaning
graspable at the group's grasp pose: ``gamma_i = |U(a, b)| / |I_i & G_a|``. With
``start_mask`` all True it is the paper's partition. Why this denominator: a
segment alone keeps gamma 1 whenever one of its cells is graspable (the paper's
``|I_i|`` or "graspable at some start pose" would call a segment infeasible alone
although one grasp carries it); and cells the fingers cannot reach at ``a`` count
neither for nor against sharing the grasp. So a graspable group may also be valid
where the paper's is not (the paper's gamma counted cells that no grasp at ``a`` can
use). Removing the first segment changes the grasp pose, so sub-intervals of a valid
group need not be valid and the greedy grouping is no longer minimal: ``alpha`` comes
from a dynamic program over the valid groups (:attr:`Partition.greedy_groups` is still
the greedy answer, on the graspable cells).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from .regions import GAMMA_TIE, group_cells, group_gamma, group_gammas

logger = logging.getLogger(__name__)

__all__ = [
    "Partition",
    "explain_partition_difference",
    "greedy_partition",
    "group_gamma_min",
    "minimal_partition",
]


def _valid(regions: np.ndarray, group, gamma_th: float, start_mask=None) -> bool:
    gam = group_gamma(regions, group, start_mask)
    return gam > 0.0 and gam >= gamma_th


def greedy_partition(
    regions: np.ndarray, gamma_th: float, start_mask: np.ndarray | None = None
) -> list[list[int]]:
    """Greedy left-to-right grouping (the intent of the paper's Algorithm 1).

    Each group starts at the first segment not yet grouped and takes the following
    segments while the group stays valid (non-empty intersection, ``gamma >= gamma_th``).
    A segment that is not valid even on its own (empty region) becomes a singleton.

    Args:
        regions: Grasping regions (S,N) bool.
        gamma_th: Threshold on the group score.
        start_mask: (S,N) bool graspable cells per segment start (module docstring), or None.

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
        while j < S and _valid(regions, group + [j], gamma_th, start_mask):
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
        intersections: Candidate cells common to each group's regions (G,N) bool; for a
            graspable partition, only those graspable at the group's first start pose.
        greedy_groups: The greedy partition (Algorithm 1's answer).
        maxmin: True when ``groups`` (the max-min-gamma partition) differs from ``greedy_groups``.
        feasible: False when some segment has an empty region or no valid partition exists.
        reason: Why it is infeasible (names the segment), else None.
        time_s: Wall time of the computation (s).
        gamma_th: The threshold it was computed with.
        graspable: True when computed on graspable cells (``start_mask`` given).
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
    gamma_th: float | None = None
    graspable: bool = False

    @property
    def min_gamma(self) -> float:
        """The smallest group score of the partition (1.0 for no groups)."""
        return min((min(g) for g in self.gammas if g), default=1.0)


def _maxmin_partition(
    regions: np.ndarray, gamma_th: float, alpha: int, start_mask: np.ndarray | None = None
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
            valid = _valid(regions, grp, gamma_th, start_mask)
            score[a, b] = group_gamma(regions, grp, start_mask) if valid else None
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


def minimal_partition(
    regions: np.ndarray, gamma_th: float, start_mask: np.ndarray | None = None
) -> Partition:
    """Minimum number of grasps and, among those partitions, the max-min-gamma one.

    Args:
        regions: Grasping regions (S,N) bool.
        gamma_th: Threshold on the group score (``thresholds.gamma``).
        start_mask: None for the paper's partition (every candidate counts). Else (S,N)
            bool, the cells graspable at each segment's start pose
            (:func:`~regrasp_exec.grasps.grasp_poses.graspable_mask`): the graspable partition of
            the module docstring (a group uses only the cells graspable where it is grasped).

    Returns:
        The :class:`Partition`. ``feasible`` is False (with ``reason``) when a segment's
        own region is empty, or (graspable) when no partition into valid groups exists;
        the groups are then the greedy ones.

    Raises:
        ValueError: When ``start_mask`` does not have the shape of ``regions``.
    """
    t0 = time.perf_counter()
    regions = np.asarray(regions, dtype=bool)
    if regions.ndim == 1:
        regions = regions[None, :]
    if start_mask is not None:
        return _graspable_partition(regions, gamma_th, start_mask, t0)
    S, N = regions.shape
    greedy = greedy_partition(regions, gamma_th)
    groups = greedy
    feasible, reason = True, None
    empty = [i for i in range(S) if not regions[i].any()]
    invalid = [g for g in greedy if not _valid(regions, g, gamma_th)]
    if empty:
        feasible, reason = False, _empty_reason(empty)
    elif invalid:
        feasible = False
        reason = f"segment {invalid[0][0]}: gamma 1.0 alone is below the threshold {gamma_th}"
    elif S:
        found = _maxmin_partition(regions, gamma_th, len(greedy))
        if found is not None and found[1] > group_gamma_min(regions, greedy) + GAMMA_TIE:
            groups = found[0]
    return _partition(regions, gamma_th, None, groups, greedy, feasible, reason, t0)


def _empty_reason(empty: list[int]) -> str:
    return "; ".join(
        f"segment {i}: empty grasping region (no supported candidate reaches the eta threshold)"
        for i in empty
    )


def _partition(regions, gamma_th, mask, groups, greedy, feasible, reason, t0) -> Partition:
    gammas = tuple(group_gammas(regions, g, mask) for g in groups)
    inter = np.zeros((len(groups), regions.shape[1]), dtype=bool)
    for u, g in enumerate(groups):
        inter[u] = group_cells(regions, g, mask)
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
        gamma_th=gamma_th,
        graspable=mask is not None,
    )
    logger.debug("partition %s (greedy %s), gammas %s, graspable %s", part.groups,
                 part.greedy_groups, gammas, part.graspable)
    return part


def group_gamma_min(regions: np.ndarray, groups, start_mask: np.ndarray | None = None) -> float:
    """The smallest group score ``min_u gamma(C_u)`` of a partition (1.0 for no groups)."""
    return min((group_gamma(regions, g, start_mask) for g in groups), default=1.0)


def _graspable_partition(regions: np.ndarray, gamma_th: float, start_mask, t0: float) -> Partition:
    """:func:`minimal_partition` on graspable cells: fewest valid groups by a dynamic program."""
    mask = np.asarray(start_mask, dtype=bool)
    if mask.shape != regions.shape:
        raise ValueError(f"start_mask has shape {mask.shape}, the regions {regions.shape}")
    S = regions.shape[0]
    greedy = greedy_partition(regions, gamma_th, mask)
    groups = greedy
    feasible, reason = True, None
    empty = [i for i in range(S) if not regions[i].any()]
    if empty:
        feasible, reason = False, _empty_reason(empty)
    elif S:
        fewest = _fewest_groups(regions, gamma_th, mask)
        if fewest[S] > S:
            seg = next(b - 1 for b in range(1, S + 1) if fewest[b] > S)
            feasible, reason = False, _uncovered(regions, gamma_th, mask, seg)[0]
        else:
            found = _maxmin_partition(regions, gamma_th, fewest[S], mask)
            keep = found is None or len(greedy) == fewest[S] and all(
                _valid(regions, g, gamma_th, mask) for g in greedy
            ) and found[1] <= group_gamma_min(regions, greedy, mask) + GAMMA_TIE
            if not keep:
                groups = found[0]
    return _partition(regions, gamma_th, mask, groups, greedy, feasible, reason, t0)


def _uncovered(regions: np.ndarray, gamma_th: float, mask: np.ndarray, seg: int,
               because: str = "") -> tuple[str, str]:
    """Why no valid group carries segment ``seg`` (the first one that none reaches).

    Returns ``(reason for Partition.reason, the same sentence for explanations)``.
    """
    n = int(regions[seg].sum())
    if (regions[seg] & mask[seg]).any():
        text = f"segment {seg}: gamma 1.0 alone is below the threshold {gamma_th}"
        return text, text
    earlier = ""
    if seg > 0:
        earlier = (", and no group grasped at an earlier segment's start pose keeps a graspable "
                   f"common cell with gamma >= {gamma_th}")
    none = "graspable at its start pose"
    return (f"segment {seg}: none of its region's {n} cells is {none}{earlier}",
            f"segment {seg}'s region has {n} cells, none {none}{because}{earlier}")


def explain_partition_difference(paper: Partition, executed: Partition, regions: np.ndarray,
                                 start_mask: np.ndarray, why=None) -> str | None:
    """Why the graspable partition differs from the paper's (one sentence), None when it does not.

    Args:
        paper: ``minimal_partition(regions, gamma_th)``.
        executed: ``minimal_partition(regions, gamma_th, start_mask)``.
        regions: Grasping regions (S,N) bool.
        start_mask: (S,N) bool, the cells graspable at each segment's start pose.
        why: Optional ``why(s, cells (N,) bool) -> str``: why those cells cannot be grasped
            at segment ``s``'s start pose (e.g.
            :func:`~regrasp_exec.grasps.grasp_poses.explain_ungraspable` at that pose), appended
            after a colon: this module knows no geometry.

    Returns:
        E.g. ``"group [0, 1]'s intersection has 12 cells, none graspable at segment 0's start
        pose, so it is split"``, or None when the groups and the feasibility agree.
    """
    regions = np.asarray(regions, dtype=bool)
    mask = np.asarray(start_mask, dtype=bool)
    if paper.groups == executed.groups and paper.feasible == executed.feasible:
        return None
    th = executed.gamma_th if executed.gamma_th is not None else (paper.gamma_th or 0.0)

    def because(seg: int, cells: np.ndarray) -> str:
        text = why(seg, cells) if why is not None and cells.any() else ""
        return f": {text}" if text else ""

    if not paper.feasible:
        if paper.reason == executed.reason:
            return None
        return f"the paper's partition is infeasible: {paper.reason}"
    S = regions.shape[0]
    if not executed.feasible:
        fewest = _fewest_groups(regions, th, mask)
        seg = next((b - 1 for b in range(1, S + 1) if fewest[b] > S), None)
        if seg is None or not regions[seg].any():
            return executed.reason
        return _uncovered(regions, th, mask, seg, because(seg, regions[seg] & ~mask[seg]))[1]
    for g in paper.groups:
        if g in executed.groups:
            continue
        a, cells = g[0], group_cells(regions, g)
        n, usable = int(cells.sum()), int((cells & mask[a]).sum())
        if usable == 0 and len(g) == 1:
            host = next(h for h in executed.groups if a in h)
            return (f"segment {a}'s region has {n} cells, none graspable at its start pose"
                    f"{because(a, cells)}, so it is carried by group {list(host)}, grasped at "
                    f"segment {host[0]}'s start pose")
        if usable == 0:
            return (f"group {list(g)}'s intersection has {n} cells, none graspable at segment "
                    f"{a}'s start pose{because(a, cells)}, so it is split")
        if not _valid(regions, g, th, mask):
            gam = group_gamma(regions, g, mask)
            return (f"group {list(g)}: {usable} of its intersection's {n} cells are graspable at "
                    f"segment {a}'s start pose, gamma {gam:.2f} on graspable cells is below "
                    f"{th}{because(a, cells & ~mask[a])}, so it is split")
    # every paper group is valid on graspable cells: the executed partition is as short or shorter
    if executed.alpha < paper.alpha:
        g = next(g for g in executed.groups if g not in paper.groups and len(g) > 1)
        ours, theirs = group_gamma(regions, g, mask), group_gamma(regions, g)
        return (f"group {list(g)} is valid on graspable cells (gamma {ours:.2f} >= {th}) though "
                f"not in the paper's partition (gamma {theirs:.2f}): the paper counts cells of its "
                f"regions that cannot be grasped at segment {g[0]}'s start pose, so "
                f"{executed.alpha} grasps instead of {paper.alpha}")
    theirs = group_gamma_min(regions, paper.groups, mask)
    return (f"both partitions are valid on graspable cells; {[list(g) for g in executed.groups]} "
            f"has the larger smallest gamma there ({executed.min_gamma:.2f} vs {theirs:.2f})")


def _fewest_groups(regions: np.ndarray, gamma_th: float, mask: np.ndarray) -> list[int]:
    """``fewest[b]``: fewest valid groups covering segments ``0..b-1`` (``S + 1``: none)."""
    S = regions.shape[0]
    fewest = [0] + [S + 1] * S
    for b in range(1, S + 1):
        for a in range(b):
            if fewest[a] <= S and _valid(regions, range(a, b), gamma_th, mask):
                fewest[b] = min(fewest[b], fewest[a] + 1)
    return fewest
