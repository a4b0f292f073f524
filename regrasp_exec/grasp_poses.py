"""Panda end-effector poses from a grasp group's intersection region (DESIGN.md section 6).

Stage 6 of the pipeline: the paper's bounding-box rule, with the approach free about
the closing line. For a candidate contact pair in the intersection of a group's
grasping regions:

* the TCP is at the midpoint ``mid`` of the two contacts;
* ``y_tcp`` (the finger closing direction) is along the contact line (body axis ``a``);
* ``z_tcp`` (the approach, out of the hand into the object) is any direction
  perpendicular to it: the finger pads stay flat on the two grip faces whatever the
  hand's angle about the closing line. With ``b < c`` the two other body axes,
  ``z_tcp = cos(theta) e_b + sin(theta) e_c``, ``theta`` (:attr:`GraspCandidate.approach_angle`)
  sampled every ``approach_step_deg`` (a divisor of 90 degrees, so the four
  axis-aligned approaches of the paper are always among them);
* ``x_tcp = y_tcp x z_tcp``.

Of the two ``y_tcp`` signs (the hand turned by 180 degrees about its approach)
the one closer to the Panda's "ready" orientation (``diag(1, -1, -1)`` in the
world: pointing down, x forward) at the group's start pose is kept.

An approach is kept when

* the contact depth along the approach is at most ``finger_depth``: the palm must
  clear the object, and the part of the object nearest the palm along ``z_tcp`` is
  ``depth(z) = h(-z) + z . mid`` behind the TCP, ``h`` being the support function of
  the object's cross-section perpendicular to the closing axis. The candidates lie on
  the bounding box's faces and the cross-section used is the bounding box's rectangle
  (half extents ``A_b, A_c``): ``h(u) = A_b |u_b| + A_c |u_c|``. It is exact for a box
  and for a cylinder gripped across its axis, and never smaller than the true one for
  a cylinder gripped along its axis or for a scanned object, so an approach kept here
  is never deeper than the fingers in reality. For an axis-aligned approach ``depth``
  is the distance below the approach face, as in the paper;
* the width (face separation) is at most ``max_opening``;
* it does not come from below: the world approach direction has a z component
  of at most :data:`MAX_APPROACH_UP` at the group's start pose;
* no finger tip (the contact point, widened by :data:`FINGER_HALF_WIDTH` along
  ``x_tcp``) goes below the table top + :data:`TABLE_CLEARANCE`.

On a quarter of the circle of approaches ``depth`` is a positive combination of
``|cos|`` and ``|sin|``, smallest at an end: the shallowest approach of a cell is
always an axis-aligned one. Tilted approaches add directions near the box's edges
(where both faces are close), which matter when an axis-aligned one comes from below
or puts a finger into the table, and give the arm other wrist angles to try.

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
    "grasp_candidates",
    "graspable_mask",
    "neighbour_fraction",
    "reachable_by_fingers",
]

#: Largest z component of the world approach direction (a larger one comes up through the table).
MAX_APPROACH_UP = 0.2
#: Smallest height of a finger tip above the table top (m).
TABLE_CLEARANCE = 0.005
#: Half the width of a Panda finger pad across the closing direction (along x_tcp) (m).
FINGER_HALF_WIDTH = 0.01
#: Panda TCP orientation in the "ready" configuration (approach down, x forward).
READY_ROTATION = np.diag([1.0, -1.0, -1.0])
#: Default sampling of the approach angle about the closing line (degrees).
APPROACH_STEP_DEG = 15.0
#: Orientation scores closer than this are a tie (cos(pi/2) in a pose is 6e-17, not 0).
TIE = 1e-9
#: Ranking penalty of a tilted approach per radian away from the nearest body axis (0.02
#: per 15 degrees): a tie-break at the score's resolution that tries the paper's
#: axis-aligned approaches first unless a tilted one is on a clearly better cell.
TILT_PENALTY = 0.02 / np.radians(15.0)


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


def approach_angles(approach_step_deg: float = APPROACH_STEP_DEG) -> np.ndarray:
    """The sampled approach angles ``theta_k = k * step`` over a full turn (rad).

    Args:
        approach_step_deg: Step (degrees); 90 divided by it must be an integer, so that
            the four axis-aligned approaches (``k * step`` = 0, 90, 180, 270) are sampled.

    Returns:
        (K,) angles, ``K = 360 / step``.

    Raises:
        ValueError: When the step does not divide 90 degrees.
    """
    step = float(approach_step_deg)
    per_quarter = 90.0 / step if step > 0 else 0.0
    whole = np.isfinite(per_quarter) and abs(per_quarter - round(per_quarter)) < 1e-9
    if not (whole and per_quarter >= 1):
        raise ValueError(f"approach_step_deg must divide 90 degrees (got {approach_step_deg!r})")
    K = 4 * round(per_quarter)
    return np.arange(K) * (2.0 * np.pi / K)


def _cos_sin(K: int) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of the K sampled angles, exact (0, +-1) at the axis-aligned ones."""
    th = np.arange(K) * (2.0 * np.pi / K)
    c, s = np.cos(th), np.sin(th)
    q = K // 4
    c[::q] = (1.0, 0.0, -1.0, 0.0)
    s[::q] = (0.0, 1.0, 0.0, -1.0)
    return c, s


@dataclass(frozen=True, eq=False)
class _Geometry:
    """Pose-independent quantities of candidates ``idx`` for K approach angles."""

    idx: np.ndarray  # (M,) candidate indices
    z: np.ndarray  # (M,K,3) approach directions, body frame
    x: np.ndarray  # (M,K,3) x_tcp for the +y0 closing direction
    y0: np.ndarray  # (M,3) unit contact line c0 - c1
    mid: np.ndarray  # (M,3)
    contacts: np.ndarray  # (M,2,3)
    depth: np.ndarray  # (M,K)
    width: np.ndarray  # (M,)


def _geometry(candidates, idx: np.ndarray, extents, K: int) -> _Geometry:
    ext = np.asarray(extents, dtype=float).reshape(3)
    contacts = np.asarray(candidates.contacts_body, dtype=float)[idx]
    axis = np.asarray(candidates.axis, dtype=int)[idx]
    # b < c: the two body axes perpendicular to the closing axis a
    b = np.where(axis == 0, 1, 0)
    c_ax = np.where(axis == 2, 1, 2)
    eye = np.eye(3)
    cos, sin = _cos_sin(K)
    z = cos[None, :, None] * eye[b][:, None, :] + sin[None, :, None] * eye[c_ax][:, None, :]
    line = contacts[:, 0] - contacts[:, 1]
    y0 = line / np.linalg.norm(line, axis=1, keepdims=True)
    mid = 0.5 * (contacts[:, 0] + contacts[:, 1])
    rows = np.arange(len(idx))
    mid_b, mid_c = mid[rows, b], mid[rows, c_ax]
    # depth(z) = h(-z) + z . mid, h of the bounding box's cross-section (A_b |u_b| + A_c |u_c|)
    depth = (
        (0.5 * ext[b])[:, None] * np.abs(cos) + (0.5 * ext[c_ax])[:, None] * np.abs(sin)
        + cos * mid_b[:, None] + sin * mid_c[:, None]
    )
    x = np.cross(np.broadcast_to(y0[:, None, :], z.shape), z)
    width = np.asarray(candidates.width, dtype=float)[idx]
    return _Geometry(idx, z, x, y0, mid, contacts, depth, width)


def _checks(geo: _Geometry, oMobj: np.ndarray, table_height: float, finger_depth: float,
            max_opening: float) -> dict[str, np.ndarray]:
    """Each filter of the module docstring, (..., M, K) bool, for one pose (4,4) or many (S,4,4)."""
    oMobj = np.asarray(oMobj, dtype=float)
    r2 = oMobj[..., 2, :3]  # world z row of the rotation
    pz = oMobj[..., 2, 3]
    lead = r2.shape[:-1]
    z_up = np.einsum("mkj,...j->...mk", geo.z, r2)
    tips = np.einsum("mtj,...j->...mt", geo.contacts, r2).min(axis=-1) + pz[..., None]
    x_up = np.abs(np.einsum("mkj,...j->...mk", geo.x, r2))
    lowest = tips[..., :, None] - FINGER_HALF_WIDTH * x_up
    shape = lead + geo.depth.shape
    return {
        "width": np.broadcast_to((geo.width <= max_opening + 1e-12)[:, None], shape),
        "depth": np.broadcast_to(geo.depth <= finger_depth + 1e-12, shape),
        "from_above": z_up <= MAX_APPROACH_UP,
        "table": lowest >= table_height + TABLE_CLEARANCE - 1e-9,
        "z_up": z_up,
    }


def _ok(checks: dict[str, np.ndarray]) -> np.ndarray:
    return checks["width"] & checks["depth"] & checks["from_above"] & checks["table"]


def _closing_sign(R_obj: np.ndarray, x_plus: np.ndarray, y0: np.ndarray) -> np.ndarray:
    """+1 to keep ``y0`` as the closing direction, -1 to turn the hand by pi about its approach.

    The sign whose frame is closer to the ready orientation: the larger
    ``trace(READY^T R_obj [x y z])``; the two differ by ``2 (x_world[0] - y_world[1])``.
    On a tie (``x_tcp`` and ``y_tcp`` both perpendicular to the ready x and y, e.g. a
    horizontal approach with the fingers closing along world x) the closing direction
    with a positive first nonzero world component (x, then y, then z) is kept.
    """
    y_world = y0 @ R_obj.T
    d = (x_plus @ R_obj.T) @ READY_ROTATION[:, 0] + y_world @ READY_ROTATION[:, 1]
    first = np.zeros(len(y0))
    for j in (2, 1, 0):  # the last one written wins: x first
        first = np.where(np.abs(y_world[:, j]) > TIE, np.sign(y_world[:, j]), first)
    return np.where(np.abs(d) > TIE, np.sign(d), np.where(first < 0, -1.0, 1.0))


def body_grasps(candidates, mask: np.ndarray, extents, finger_depth: float, max_opening: float,
                approach_step_deg: float = APPROACH_STEP_DEG, start_poses=None,
                table_height: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Every TCP pose in the body frame that holds a cell of ``mask``.

    For each cell no wider than the opening: the TCP at the contacts' midpoint, y along
    the contact line, every sampled approach about it whose palm clears the object
    (depth <= ``finger_depth``), and each of those turned by pi about the approach (the
    other closing sign). With ``start_poses`` (J,4,4) and ``table_height``, only the
    approaches whose finger tips stay above the table at one of those poses (where the
    grasp may close) are kept. No approach-from-below or collision condition: a superset
    of the grasps :func:`grasp_candidates` can give at those poses.

    Returns:
        ``(objMtcp (G,4,4), cell index (G,))``.
    """
    K = approach_angles(approach_step_deg).size
    idx = np.flatnonzero(np.asarray(mask, dtype=bool))
    if not len(idx):
        return np.zeros((0, 4, 4)), np.zeros(0, dtype=int)
    geo = _geometry(candidates, idx, extents, K)
    ok = (geo.depth <= finger_depth + 1e-12) & (geo.width <= max_opening + 1e-12)[:, None]
    if start_poses is not None:
        poses = np.asarray(start_poses, dtype=float).reshape(-1, 4, 4)
        table = _checks(geo, poses, table_height, finger_depth, max_opening)["table"]
        ok &= table.any(axis=0)
    m, k = np.nonzero(ok)
    out = np.zeros((2 * len(m), 4, 4))
    for sign, sl in ((1.0, slice(0, len(m))), (-1.0, slice(len(m), None))):
        out[sl, :3, 0] = sign * geo.x[m, k]
        out[sl, :3, 1] = sign * geo.y0[m]
        out[sl, :3, 2] = geo.z[m, k]
        out[sl, :3, 3] = geo.mid[m]
        out[sl, 3, 3] = 1.0
    return out, np.concatenate([idx[m], idx[m]])


def approach_depth(candidates, extents, approach_step_deg: float = APPROACH_STEP_DEG) -> np.ndarray:
    """Contact depth ``h(-z) + z . mid`` of every candidate for every sampled approach (m).

    Args:
        candidates: The :class:`~regrasp_exec.grasp_metric.Candidates`.
        extents: (3,) bounding-box extents (m).
        approach_step_deg: Sampling of the approach angle (see :func:`approach_angles`).

    Returns:
        (N,K) depths, column ``k`` for ``theta_k`` of :func:`approach_angles`.
    """
    K = approach_angles(approach_step_deg).size
    return _geometry(candidates, np.arange(len(candidates.axis)), extents, K).depth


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
        candidates: The :class:`~regrasp_exec.grasp_metric.Candidates` (body frame).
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
    geo = _geometry(candidates, idx, extents, K)
    checks = _checks(geo, oMobj, table_height, finger_depth, max_opening)
    if from_below:  # only the physical limits; collision checks decide the rest
        checks = dict(checks, from_above=np.ones_like(checks["from_above"]))
    m, k = np.nonzero(_ok(checks))
    if m.size == 0:
        logger.debug("0 grasps on %d cells", int(mask.sum()))
        return []

    z = geo.z[m, k]
    R_obj = oMobj[:3, :3]
    x_plus, y0 = geo.x[m, k], geo.y0[m]
    sign = _closing_sign(R_obj, x_plus, y0)[:, None]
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
) -> np.ndarray:
    """Which cells can be grasped at each segment's start pose.

    Candidate ``i`` is graspable at pose ``s`` iff :func:`grasp_candidates` (with ``i`` in
    the mask and a finite metric) gives at least one grasp of it at that pose: some
    sampled approach passes the depth, width, not-from-below and table checks.

    Args:
        candidates: The :class:`~regrasp_exec.grasp_metric.Candidates`.
        start_poses: (S,4,4) object poses (world) at the start of each segment (or one (4,4)).
        extents: (3,) bounding-box extents (m).
        table_height: Height of the table top (m).
        finger_depth: Deepest contact along the approach the fingers reach (m).
        max_opening: Largest gripper opening (m).
        approach_step_deg: Sampling of the approach about the closing line (degrees).
        physical_only: Drop the not-from-below preference (:data:`MAX_APPROACH_UP`) and keep
            only the physical limits (width, finger depth, finger tips above the table):
            a cell that fails these cannot be held at that pose at all (used to certify).

    Returns:
        (S,N) bool.
    """
    K = approach_angles(approach_step_deg).size
    poses = np.asarray(start_poses, dtype=float).reshape(-1, 4, 4)
    geo = _geometry(candidates, np.arange(len(candidates.axis)), extents, K)
    checks = _checks(geo, poses, table_height, finger_depth, max_opening)
    if physical_only:
        return (checks["width"] & checks["depth"] & checks["table"]).any(axis=-1)
    return _ok(checks).any(axis=-1)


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
    geo = _geometry(candidates, np.arange(len(candidates.axis)), extents, 4)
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
    geo = _geometry(candidates, idx, extents, K)
    ch = _checks(geo, oMobj, table_height, finger_depth, max_opening)
    wide = ~ch["width"].any(axis=1)
    deep = ~wide & ~ch["depth"].any(axis=1)
    below = ~wide & ~deep & ~(ch["depth"] & ch["from_above"]).any(axis=1)
    table = ~wide & ~deep & ~below & ~_ok(ch).any(axis=1)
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
