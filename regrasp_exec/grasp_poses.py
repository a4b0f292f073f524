"""Panda end-effector poses from a grasp group's intersection region (DESIGN.md section 6).

Stage 6 of the pipeline: the paper's bounding-box rule. For a candidate contact
pair in the intersection of a group's grasping regions:

* the TCP is at the midpoint of the two contacts;
* ``y_tcp`` (the finger closing direction) is along the contact line;
* ``z_tcp`` (the approach, out of the hand into the object) is along one of the
  two body axes perpendicular to the closing axis, either sign; the fingers come
  in through the face that ``z_tcp`` points away from (the *approach face*);
* ``x_tcp = y_tcp x z_tcp``.

Of the two ``y_tcp`` signs (the hand turned by 180 degrees about its approach)
the one closer to the Panda's "ready" orientation (``diag(1, -1, -1)`` in the
world: pointing down, x forward) at the group's start pose is kept.

An approach is kept when

* the contact depth below the approach face is at most ``finger_depth``;
* the width (face separation) is at most ``max_opening``;
* it does not come from below: the world approach direction has a z component
  of at most :data:`MAX_APPROACH_UP` at the group's start pose;
* no finger tip (the contact point, widened by :data:`FINGER_HALF_WIDTH` along
  ``x_tcp``) goes below the table top + :data:`TABLE_CLEARANCE`.

Ranking: ``score = margin + border`` where ``margin = min_s eta_n[s, cell]`` over the
group's segments and ``border`` is the fraction of the cell's 8 in-face neighbours
that are also in the intersection (cells deep inside the region first). Ties:
approaches from above first (smaller world approach z), then the candidate
index, then the approach order (body axis, sign). Deterministic.

Units: m.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

logger = logging.getLogger(__name__)

__all__ = [
    "FINGER_HALF_WIDTH",
    "MAX_APPROACH_UP",
    "TABLE_CLEARANCE",
    "GraspCandidate",
    "grasp_candidates",
    "neighbour_fraction",
]

#: Largest z component of the world approach direction (a larger one comes up through the table).
MAX_APPROACH_UP = 0.2
#: Smallest height of a finger tip above the table top (m).
TABLE_CLEARANCE = 0.005
#: Half the width of a Panda finger pad across the closing direction (along x_tcp) (m).
FINGER_HALF_WIDTH = 0.01
#: Panda TCP orientation in the "ready" configuration (approach down, x forward).
READY_ROTATION = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True, eq=False)
class GraspCandidate:
    """A concrete grasp: TCP and pre-grasp poses in the object's body frame.

    Attributes:
        cand_index: Index of the contact pair in the :class:`~regrasp_exec.grasp_metric.Candidates`.
        contacts_body: The two contacts (2,3) in the body frame (m).
        objMtcp: TCP pose in the body frame (4x4): z = approach, y = closing direction.
        objMpre: Pre-grasp pose in the body frame (4x4): ``objMtcp`` moved back along -z_tcp.
        approach_body: Approach direction z_tcp in the body frame (3,).
        width: Distance between the contacts (m).
        score: Ranking score ``margin + border`` (higher is better).
        margin: ``min_s eta_n[s, cell]`` over the group's segments.
        border: Fraction of the cell's 8 neighbours inside the intersection.
        depth: Contact depth below the approach face (m).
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


def neighbour_fraction(candidates, mask: np.ndarray) -> np.ndarray:
    """For each candidate, the fraction of its 8 in-face neighbour cells (same closing axis) in ``mask``.

    Cells beyond the face's grid count as outside the mask (the face's border is a region border).

    Args:
        candidates: The :class:`~regrasp_exec.grasp_metric.Candidates`.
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


def _frame(y: np.ndarray, z: np.ndarray) -> np.ndarray:
    R = np.empty((3, 3))
    R[:, 0] = np.cross(y, z)
    R[:, 1] = y
    R[:, 2] = z
    return R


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
) -> list[GraspCandidate]:
    """Every reachable grasp on the cells of ``mask``, ranked best first.

    Args:
        candidates: The :class:`~regrasp_exec.grasp_metric.Candidates` (body frame).
        mask: (N,) bool, the group's intersection region.
        eta_n: (S,N) normalized metric of the group's segments (or (N,) for one segment).
        extents: (3,) bounding-box extents (m); the box centre is the body origin.
        oMobj: Object pose at the group's start (4x4, world).
        table_height: Height of the table top (m).
        finger_depth: Deepest contact below the approach face the fingers reach (m).
        max_opening: Largest gripper opening (m).
        pregrasp_distance: How far the pre-grasp is backed off along -z_tcp (m).

    Returns:
        The grasps (possibly none), best first; one per (cell, approach direction).
    """
    ext = np.asarray(extents, dtype=float).reshape(3)
    mask = np.asarray(mask, dtype=bool).reshape(-1)
    eta_n = np.atleast_2d(np.asarray(eta_n, dtype=float))
    oMobj = np.asarray(oMobj, dtype=float)
    R_obj, p_obj = oMobj[:3, :3], oMobj[:3, 3]
    contacts_all = np.asarray(candidates.contacts_body, dtype=float)
    axis_all = np.asarray(candidates.axis, dtype=int)
    width_all = np.asarray(candidates.width, dtype=float)
    margin_all = np.min(np.where(np.isnan(eta_n), -np.inf, eta_n), axis=0) if eta_n.size else None
    border_all = neighbour_fraction(candidates, mask)
    back = np.eye(4)
    back[2, 3] = -pregrasp_distance

    ranked = []
    for i in np.flatnonzero(mask):
        width = float(width_all[i])
        if width > max_opening + 1e-12:
            continue
        c = contacts_all[i]
        a = int(axis_all[i])
        line = c[0] - c[1]
        y0 = line / np.linalg.norm(line)
        mid = 0.5 * (c[0] + c[1])
        tips_world = c @ R_obj.T + p_obj
        margin = float(margin_all[i]) if margin_all is not None else 0.0
        if not np.isfinite(margin):
            continue
        border = float(border_all[i])
        for order, (b, s) in enumerate((b, s) for b in range(3) if b != a for s in (1.0, -1.0)):
            z = np.zeros(3)
            z[b] = s
            depth = float(s * mid[b] + 0.5 * ext[b])
            if depth > finger_depth + 1e-12:
                continue
            z_world = R_obj @ z
            if z_world[2] > MAX_APPROACH_UP:
                continue
            # the hand turned about z: keep the y sign closer to the ready orientation
            y = y0 if np.trace(READY_ROTATION.T @ R_obj @ _frame(y0, z)) >= np.trace(
                READY_ROTATION.T @ R_obj @ _frame(-y0, z)
            ) else -y0
            R = _frame(y, z)
            x_world = R_obj @ R[:, 0]
            lowest = float(np.min(tips_world[:, 2])) - FINGER_HALF_WIDTH * abs(float(x_world[2]))
            if lowest < table_height + TABLE_CLEARANCE - 1e-9:
                continue
            objMtcp = np.eye(4)
            objMtcp[:3, :3] = R
            objMtcp[:3, 3] = mid
            score = margin + border
            key = (-round(score, 9), round(float(z_world[2]), 9), int(i), order)
            ranked.append(
                (
                    key,
                    GraspCandidate(
                        cand_index=int(i),
                        contacts_body=c.copy(),
                        objMtcp=objMtcp,
                        objMpre=objMtcp @ back,
                        approach_body=z,
                        width=width,
                        score=float(score),
                        margin=margin,
                        border=border,
                        depth=depth,
                    ),
                )
            )
    ranked.sort(key=lambda kv: kv[0])
    out = [g for _, g in ranked]
    logger.debug("%d grasps on %d cells", len(out), int(mask.sum()))
    return out
