"""The approaches of a grasp about its closing line, and the filters they must pass.

For a candidate contact pair in the intersection of a group's grasping regions
(:mod:`.grasp_poses` ranks the grasps this module gives):

* the TCP is at the midpoint ``mid`` of the two contacts;
* ``y_tcp`` (the finger closing direction) is along the contact line (body axis ``a``);
* ``z_tcp`` (the approach, out of the hand into the object) is any direction
  perpendicular to it: the finger pads stay flat on the two grip faces whatever the
  hand's angle about the closing line. With ``b < c`` the two other body axes,
  ``z_tcp = cos(theta) e_b + sin(theta) e_c``, ``theta`` (``GraspCandidate.approach_angle``)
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

Units: m, rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "APPROACH_STEP_DEG",
    "FINGER_HALF_WIDTH",
    "MAX_APPROACH_UP",
    "READY_ROTATION",
    "TABLE_CLEARANCE",
    "ApproachGeometry",
    "approach_angles",
    "approach_checks",
    "approach_depth",
    "approach_geometry",
    "body_grasps",
    "closing_sign",
    "passes",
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
class ApproachGeometry:
    """Pose-independent quantities of candidates ``idx`` for K approach angles."""

    idx: np.ndarray  # (M,) candidate indices
    z: np.ndarray  # (M,K,3) approach directions, body frame
    x: np.ndarray  # (M,K,3) x_tcp for the +y0 closing direction
    y0: np.ndarray  # (M,3) unit contact line c0 - c1
    mid: np.ndarray  # (M,3)
    contacts: np.ndarray  # (M,2,3)
    depth: np.ndarray  # (M,K)
    width: np.ndarray  # (M,)


def approach_geometry(candidates, idx: np.ndarray, extents, K: int) -> ApproachGeometry:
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
    return ApproachGeometry(idx, z, x, y0, mid, contacts, depth, width)


def approach_checks(geo: ApproachGeometry, oMobj: np.ndarray, table_height: float, finger_depth: float,
            max_opening: float, half_bin: float = 0.0) -> dict[str, np.ndarray]:
    """Each filter of the module docstring, (..., M, K) bool, for one pose (4,4) or many (S,4,4).

    ``half_bin`` (rad) > 0: ``table`` says whether *some* angle within ``half_bin`` of each
    sampled one keeps the finger tips above the table (the contacts do not move with the
    angle and ``x_tcp`` turns at unit rate, so ``|x_up|`` changes by at most ``half_bin``):
    with bins covering the circle, a cell that fails everywhere fails at every angle."""
    oMobj = np.asarray(oMobj, dtype=float)
    r2 = oMobj[..., 2, :3]  # world z row of the rotation
    pz = oMobj[..., 2, 3]
    lead = r2.shape[:-1]
    z_up = np.einsum("mkj,...j->...mk", geo.z, r2)
    tips = np.einsum("mtj,...j->...mt", geo.contacts, r2).min(axis=-1) + pz[..., None]
    x_up = np.abs(np.einsum("mkj,...j->...mk", geo.x, r2))
    lowest = tips[..., :, None] - FINGER_HALF_WIDTH * np.maximum(x_up - half_bin, 0.0)
    shape = lead + geo.depth.shape
    return {
        "width": np.broadcast_to((geo.width <= max_opening + 1e-12)[:, None], shape),
        "depth": np.broadcast_to(geo.depth <= finger_depth + 1e-12, shape),
        "from_above": z_up <= MAX_APPROACH_UP,
        "table": lowest >= table_height + TABLE_CLEARANCE - 1e-9,
        "z_up": z_up,
    }


def passes(checks: dict[str, np.ndarray]) -> np.ndarray:
    return checks["width"] & checks["depth"] & checks["from_above"] & checks["table"]


def closing_sign(R_obj: np.ndarray, x_plus: np.ndarray, y0: np.ndarray) -> np.ndarray:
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
    geo = approach_geometry(candidates, idx, extents, K)
    ok = (geo.depth <= finger_depth + 1e-12) & (geo.width <= max_opening + 1e-12)[:, None]
    if start_poses is not None:
        poses = np.asarray(start_poses, dtype=float).reshape(-1, 4, 4)
        table = approach_checks(geo, poses, table_height, finger_depth, max_opening)["table"]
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
        candidates: The :class:`~regrasp_exec.metric.grasp_metric.Candidates`.
        extents: (3,) bounding-box extents (m).
        approach_step_deg: Sampling of the approach angle (see :func:`approach_angles`).

    Returns:
        (N,K) depths, column ``k`` for ``theta_k`` of :func:`approach_angles`.
    """
    K = approach_angles(approach_step_deg).size
    return approach_geometry(candidates, np.arange(len(candidates.axis)), extents, K).depth
