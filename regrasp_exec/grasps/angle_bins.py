"""The approach angle about a grasp's closing line, cut in bins, and the geometry rigid with
the TCP as sinusoids of that angle: what the interval bounds of :mod:`.free_angle` (the
object, the table, the wrist) and :mod:`.obstacle_bins` (the cell's obstacles) share.

A contact pair fixes the TCP position (the contacts' midpoint) and ``y_tcp`` (the closing
line); with ``z_tcp = cos(t) e_b + sin(t) e_c`` every point rigid with the TCP is
``a + b cos(t) + c sin(t)`` (:func:`sinusoids`), and it moves by at most ``r |dt|`` (``r``
its distance from the closing line, :func:`rigid_points`) when the hand turns by ``dt``.

Units: m, rad. Deterministic.
"""

from __future__ import annotations

import numpy as np

from .hand_check import hand_points

__all__ = ["SLACK", "STEP_DEG", "bin_angles", "pair_frames", "rigid_points", "sinusoids"]

#: Width of an angle bin (deg): a bin is ruled out only as a whole (interval bound).
STEP_DEG = 2.5
#: A vertex counts as inside the object, the table or an obstacle only beyond this depth (m).
SLACK = 5e-4


def rigid_points(robot, opening: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices rigid with the TCP (TCP frame) and their distance from the closing line."""
    pts = hand_points(robot, opening)
    return pts, np.sqrt(pts[:, 0] ** 2 + pts[:, 2] ** 2)


def bin_angles(step_deg: float) -> np.ndarray:
    """The bins' centres (K,) of a circle cut in ``step_deg`` bins (rad, from 0)."""
    K = int(round(360.0 / step_deg))
    if K < 4 or abs(K * step_deg - 360.0) > 1e-6:
        raise ValueError(f"step_deg must divide 360 degrees (got {step_deg!r})")
    return np.arange(K) * (2.0 * np.pi / K)


def pair_frames(candidates, cells):
    """Body-frame midpoints (C,3), closing lines (C,3) and the axes e_b, e_c (C,3) each."""
    c = np.asarray(candidates.contacts_body, dtype=float)[cells]
    axis = np.asarray(candidates.axis, dtype=int)[cells]
    eye = np.eye(3)
    eb, ec = eye[np.where(axis == 0, 1, 0)], eye[np.where(axis == 2, 1, 2)]
    y0 = c[:, 0] - c[:, 1]
    y0 = y0 / np.linalg.norm(y0, axis=1, keepdims=True)
    return c.mean(axis=1), y0, eb, ec


def sinusoids(mid, y, eb, ec, pts):
    """Coordinates of TCP-frame points ``pts`` (V,3) with the TCP at ``mid``, ``y_tcp = y``,
    ``z_tcp = cos(t) eb + sin(t) ec`` (each (C,3), one frame) as ``a + b cos(t) + c sin(t)``:
    ``(a, b, c)``, each (C,V,3) (``x_tcp = y x z_tcp`` is a sinusoid of ``t`` too)."""
    yb, yc = np.cross(y, eb), np.cross(y, ec)
    px, py, pz = (pts[None, :, i, None] for i in range(3))
    a = mid[:, None] + py * y[:, None]
    b = px * yb[:, None] + pz * eb[:, None]
    c = px * yc[:, None] + pz * ec[:, None]
    return a, b, c
