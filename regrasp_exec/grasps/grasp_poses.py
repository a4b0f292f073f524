"""Panda end-effector poses from a grasp group's intersection region (DESIGN.md section 6).

Stage 6 of the pipeline: the paper's bounding-box rule, with the approach free about
the closing line (:mod:`.approach_geometry`: the TCP frame of a contact pair, the
approaches sampled about the closing line, the closing sign, and the filters an
approach must pass: depth, width, not from below, finger tips above the table).

Ranking: ``score = margin + border`` where ``margin = min_s eta_n[s, cell]`` over the
group's segments and ``border`` is the fraction of the cell's 8 in-face neighbours
that are also in the intersection (cells deep inside the region first). A tilted
approach ranks with ``score - TILT_PENALTY * tilt`` (``tilt`` its angle to the nearest
body axis; 0.02 per 15 degrees, a tie-break at the score's resolution) so that the
paper's axis-aligned approaches come first unless a tilted one is on a clearly better
cell. Ties: the approach closest to a body axis first, then from above first (smaller
world approach z), then the candidate index, then the approach order (``+e_b, -e_b,
+e_c, -e_c`` for the axis-aligned ones, then by angle). The axis-aligned grasps keep
the paper's order among themselves, and ``approach_step_deg=90`` gives exactly the
paper's list. Deterministic.

Units: m, rad.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from .approach_geometry import (
    APPROACH_STEP_DEG,
    FINGER_HALF_WIDTH,
    MAX_APPROACH_UP,
    TABLE_CLEARANCE,
    approach_angles,
    approach_checks,
    approach_depth,
    approach_geometry,
    body_grasps,
    closing_sign,
    passes,
)

logger = logging.getLogger(__name__)

__all__ = [
    "APPROACH_STEP_DEG",
    "FINGER_HALF_WIDTH",
    "MAX_APPROACH_UP",
    "TABLE_CLEARANCE",
    "TILT_PENALTY",
    "GraspCandidate",
    "approach_angles",
    "approach_depth",
    "body_grasps",
    "explain_ungraspable",
    "grasp_from_pose",
    "grasp_candidates",
    "graspable_mask",
    "neighbour_fraction",
    "reachable_by_fingers",
]

#: Ranking penalty of a tilted approach per radian away from the nearest body axis (0.02
#: per 15 degrees): a tie-break at the score's resolution that tries the paper's
#: axis-aligned approaches first unless a tilted one is on a clearly better cell.
TILT_PENALTY = 0.02 / np.radians(15.0)


@dataclass(frozen=True, eq=False)
class GraspCandidate:
    """A concrete grasp: TCP and pre-grasp poses in the object's body frame.

    Attributes:
        cand_index: Index of the contact pair in the :class:`~regrasp_exec.metric.grasp_metric.Candidates`.
        contacts_body: The two contacts (2,3) in the body frame (m).
        objMtcp: TCP pose in the body frame (4x4): z = approach, y = closing direction.
        objMpre: Pre-grasp pose in the body frame (4x4): ``objMtcp`` moved back along -z_tcp.
        approach_body: Approach direction z_tcp in the body frame (3,).
        width: Distance between the contacts (m).
        score: Ranking score ``margin + border`` (higher is better).
        margin: ``min_s eta_n[s, cell]`` over the group's segments.
        border: Fraction of the cell's 8 neighbours inside the intersection.
        depth: Contact depth along the approach, ``h(-z) + z . mid`` (m).
        approach_angle: ``theta`` in ``[0, 2 pi)`` with ``z_tcp = cos(theta) e_b + sin(theta) e_c``,
            ``b < c`` the body axes perpendicular to the closing axis (rad): 0 is along
            ``+e_b``, multiples of ``pi / 2`` are the axis-aligned approaches.
    """

    cand_index: int
    contacts_body: np.ndarray
    objMtcp: np.ndarray
    objMpre: np.ndarray
    approach_body: np.ndarray
    width: float
    score: float
    margin: float = 0.0
    border: float = 0.0
    depth: float = 0.0
    approach_angle: float = 0.0


def neighbour_fraction(candidates, mask: np.ndarray) -> np.ndarray:
    """For each candidate, the fraction of its 8 in-face neighbour cells (same closing axis) in ``mask``.

    Cells beyond the face's grid count as outside the mask (the face's border is a region border).

    Args:
        candidates: The :class:`~regrasp_exec.metric.grasp_metric.Candidates`.
        mask: (N,) bool.

    Returns:
        (N,) fractions in [0, 1].
    """
    mask = np.asarray(mask, dtype=bool).reshape(-1)
    axis = np.asarray(candidates.axis, dtype=int)
    cell = np.asarray(candidates.cell, dtype=int)
    out = np.zeros(mask.shape[0])
    for a, (nb, nc) in candidates.shape.items():
        sel = np.flatnonzero(axis == a)
        grid = np.zeros((nb + 2, nc + 2), dtype=int)
        grid[cell[sel, 0] + 1, cell[sel, 1] + 1] = mask[sel]
        count = np.zeros((nb, nc), dtype=int)
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                if di or dj:
                    count += grid[1 + di : nb + 1 + di, 1 + dj : nc + 1 + dj]
        out[sel] = count[cell[sel, 0], cell[sel, 1]] / 8.0
    return out


def grasp_candidates(
    candidates,
    mask: np.ndarray,
    eta_n: np.ndarray,
    extents,
    oMobj: np.ndarray,
    table_height: float,
    finger_depth: float,
    max_opening: float,
    pregrasp_distance: float = 0.1,
    approach_step_deg: float = APPROACH_STEP_DEG,
    from_below: bool = False,
) -> list[GraspCandidate]:
    """Every reachable grasp on the cells of ``mask``, ranked best first.

    Args:
        candidates: The :class:`~regrasp_exec.metric.grasp_metric.Candidates` (body frame).
        mask: (N,) bool, the group's intersection region.
        eta_n: (S,N) normalized metric of the group's segments (or (N,) for one segment);
            cells where it is nan for a segment (not solved, infeasible) are skipped.
        extents: (3,) bounding-box extents (m); the box centre is the body origin.
        oMobj: Object pose at the group's start (4x4, world).
        table_height: Height of the table top (m).
        finger_depth: Deepest contact along the approach the fingers reach (m).
        max_opening: Largest gripper opening (m).
        pregrasp_distance: How far the pre-grasp is backed off along -z_tcp (m).
        approach_step_deg: Sampling of the approach about the closing line (degrees, a
            divisor of 90); 90 gives the paper's four axis-aligned approaches only.
        from_below: Keep approaches from below too (only the physical limits: width, depth,
            finger tips above the table); the collision checks decide whether they work.

    Returns:
        The grasps (possibly none), best first; one per (cell, approach angle).
    """
    K = approach_angles(approach_step_deg).size
    mask = np.asarray(mask, dtype=bool).reshape(-1)
    eta_n = np.atleast_2d(np.asarray(eta_n, dtype=float))
    oMobj = np.asarray(oMobj, dtype=float)
    if eta_n.size:
        margin_all = np.min(np.where(np.isnan(eta_n), -np.inf, eta_n), axis=0)
    else:
        margin_all = np.zeros(mask.shape[0])
    border_all = neighbour_fraction(candidates, mask)
    idx = np.flatnonzero(mask & np.isfinite(margin_all))
    geo = approach_geometry(candidates, idx, extents, K)
    checks = approach_checks(geo, oMobj, table_height, finger_depth, max_opening)
    if from_below:  # only the physical limits; collision checks decide the rest
        checks = dict(checks, from_above=np.ones_like(checks["from_above"]))
    m, k = np.nonzero(passes(checks))
    if m.size == 0:
        logger.debug("0 grasps on %d cells", int(mask.sum()))
        return []

    z = geo.z[m, k]
    R_obj = oMobj[:3, :3]
    x_plus, y0 = geo.x[m, k], geo.y0[m]
    sign = closing_sign(R_obj, x_plus, y0)[:, None]
    E = m.size
    objMtcp = np.zeros((E, 4, 4))
    objMtcp[:, :3, 0] = sign * x_plus
    objMtcp[:, :3, 1] = sign * y0
    objMtcp[:, :3, 2] = z
    objMtcp[:, :3, 3] = geo.mid[m]
    objMtcp[:, 3, 3] = 1.0
    objMpre = objMtcp.copy()
    objMpre[:, :3, 3] -= pregrasp_distance * z

    cand = geo.idx[m]
    margin = margin_all[cand]
    border = border_all[cand]
    score = margin + border
    q = K // 4
    off = np.minimum(k % q, q - k % q)  # steps away from the nearest body axis
    tilt = off * (np.pi / 2 / q)
    order = np.where(k % q == 0, np.array([0, 2, 1, 3])[(k // q) % 4], 4 + k)
    key = (order, cand, np.round(checks["z_up"][m, k], 9), off,
           -np.round(score - TILT_PENALTY * tilt, 9))
    rank = np.lexsort(key)
    angles = approach_angles(approach_step_deg)
    contacts = geo.contacts[m]
    depth = geo.depth[m, k]
    width = geo.width[m]
    out = [
        GraspCandidate(
            cand_index=int(cand[e]),
            contacts_body=contacts[e],
            objMtcp=objMtcp[e],
            objMpre=objMpre[e],
            approach_body=z[e],
            width=float(width[e]),
            score=float(score[e]),
            margin=float(margin[e]),
            border=float(border[e]),
            depth=float(depth[e]),
            approach_angle=float(angles[k[e]]),
        )
        for e in rank.tolist()
    ]
    logger.debug("%d grasps on %d cells", len(out), int(mask.sum()))
    return out


def graspable_mask(
    candidates,
    start_poses: np.ndarray,
    extents,
    table_height: float,
    finger_depth: float,
    max_opening: float,
    approach_step_deg: float = APPROACH_STEP_DEG,
    physical_only: bool = False,
    continuous: bool = False,
) -> np.ndarray:
    """Which cells can be grasped at each segment's start pose.

    Candidate ``i`` is graspable at pose ``s`` iff :func:`grasp_candidates` (with ``i`` in
    the mask and a finite metric) gives at least one grasp of it at that pose: some
    sampled approach passes the depth, width, not-from-below and table checks.

    Args:
        candidates: The :class:`~regrasp_exec.metric.grasp_metric.Candidates`.
        start_poses: (S,4,4) object poses (world) at the start of each segment (or one (4,4)).
        extents: (3,) bounding-box extents (m).
        table_height: Height of the table top (m).
        finger_depth: Deepest contact along the approach the fingers reach (m).
        max_opening: Largest gripper opening (m).
        approach_step_deg: Sampling of the approach about the closing line (degrees).
        physical_only: Drop the not-from-below preference (:data:`MAX_APPROACH_UP`) and keep
            only the physical limits (width, finger depth, finger tips above the table):
            a cell that fails these cannot be held at that pose at all (used to certify).
        continuous: Each sampled approach stands for the angles within half a step of it
            (:func:`approach_checks` ``half_bin``): a cell is False only when no approach
            angle of the circle passes (the certificates' reading).

    Returns:
        (S,N) bool.
    """
    K = approach_angles(approach_step_deg).size
    poses = np.asarray(start_poses, dtype=float).reshape(-1, 4, 4)
    geo = approach_geometry(candidates, np.arange(len(candidates.axis)), extents, K)
    half = np.radians(approach_step_deg) / 2 if continuous else 0.0
    checks = approach_checks(geo, poses, table_height, finger_depth, max_opening, half)
    if physical_only:
        return (checks["width"] & checks["depth"] & checks["table"]).any(axis=-1)
    return passes(checks).any(axis=-1)


def reachable_by_fingers(
    candidates, extents, finger_depth: float, max_opening: float
) -> np.ndarray:
    """Cells the fingers can hold from some approach, whatever the object's pose.

    Some approach angle has ``depth <= finger_depth`` and the width fits the opening.
    The shallowest approach of a cell is an axis-aligned one (module docstring), so this
    is the same for any sampling step and for the continuum of angles: the contact is
    within ``finger_depth`` of the border of the cross-section along a body axis.

    Returns:
        (N,) bool.
    """
    geo = approach_geometry(candidates, np.arange(len(candidates.axis)), extents, 4)
    return (geo.width <= max_opening + 1e-12) & (geo.depth <= finger_depth + 1e-12).any(axis=1)


def explain_ungraspable(
    candidates,
    mask: np.ndarray,
    oMobj: np.ndarray,
    extents,
    table_height: float,
    finger_depth: float,
    max_opening: float,
    approach_step_deg: float = APPROACH_STEP_DEG,
) -> str:
    """Why the cells of ``mask`` that cannot be grasped at ``oMobj`` cannot be (for reports).

    Each cell is charged to the first filter that removes all its approaches: too wide
    for the opening, contacts too deep from every side, only approaches from below,
    a finger tip in the table for every remaining approach.

    Returns:
        The cause when it is the same for all of them (``"contacts deeper than 4 cm below
        every face the fingers can come from"``), else the causes with their cell counts
        (``"30 with contacts deeper than ..., 4 reachable only from below the table"``);
        ``""`` when every cell of ``mask`` can be grasped.
    """
    K = approach_angles(approach_step_deg).size
    idx = np.flatnonzero(np.asarray(mask, dtype=bool).reshape(-1))
    geo = approach_geometry(candidates, idx, extents, K)
    ch = approach_checks(geo, oMobj, table_height, finger_depth, max_opening)
    wide = ~ch["width"].any(axis=1)
    deep = ~wide & ~ch["depth"].any(axis=1)
    below = ~wide & ~deep & ~(ch["depth"] & ch["from_above"]).any(axis=1)
    table = ~wide & ~deep & ~below & ~passes(ch).any(axis=1)
    causes = [
        (wide, f"wider than the opening ({100 * max_opening:g} cm)"),
        (deep, f"with contacts deeper than {100 * finger_depth:g} cm below every face the fingers "
               "can come from"),
        (below, "reachable only from below the table"),
        (table, "where a finger tip would go into the table"),
    ]
    causes = [(int(sel.sum()), text) for sel, text in causes if sel.any()]
    if len(causes) == 1:
        return causes[0][1].removeprefix("with ").removeprefix("where ")
    return ", ".join(f"{n} {text}" for n, text in causes)


def grasp_from_pose(candidates, cell: int, objMtcp: np.ndarray, extents, score: float = 0.0,
                    pregrasp_distance: float = 0.1, approach_angle: float = 0.0
                    ) -> GraspCandidate:
    """The :class:`GraspCandidate` of contact pair ``cell`` held with TCP pose ``objMtcp``
    (body frame; e.g. a lead of :func:`free_angle.free_angle_leads` at an angle between the
    sampled ones): its pre-grasp ``pregrasp_distance`` back along the approach, its depth by
    the bounding-box rule of :mod:`.approach_geometry` (for the record: such a grasp was
    found with the hand's own geometry out of the object, not by that rule)."""
    M = np.array(objMtcp, dtype=float)
    z = M[:3, 2]
    ext = 0.5 * np.asarray(extents, dtype=float)
    mid = M[:3, 3]
    depth = float(np.abs(z) @ ext + z @ mid)
    pre = M.copy()
    pre[:3, 3] -= pregrasp_distance * z
    contacts = np.asarray(candidates.contacts_body, dtype=float)[int(cell)]
    return GraspCandidate(cand_index=int(cell), contacts_body=contacts, objMtcp=M, objMpre=pre,
                          approach_body=z.copy(), width=float(candidates.width[int(cell)]),
                          score=float(score), depth=depth, approach_angle=float(approach_angle))
