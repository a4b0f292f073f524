"""Z-up bounding boxes of objects resting on a table (DESIGN.md section 4).

The footprint of a box is the minimum-area rectangle of the points projected on
the table plane (2-D convex hull + rotating calipers); the box is extruded from
the table (given, or a robust lowest point: a low quantile of z) to the highest
point. The box centre and axes are the object's body frame at g1.

Axis convention of a fitted box: z is world up; x lies along the longer
horizontal side and points away from the world origin (the robot base unless
the plan moves it): non-negative dot product with the horizontal position of
the box centre (for a centre right above the origin: non-negative world x,
ties broken towards +y); y = z cross x.

No open3d here: :mod:`point_cloud` and :mod:`scene` both build on this module.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..exceptions import CloudError

__all__ = [
    "BOTTOM_QUANTILE",
    "TABLE_MARGIN",
    "BoundingBox",
    "convex_hull_2d",
    "fit_bounding_box",
    "min_area_rectangle",
    "transform_points",
]

BOTTOM_QUANTILE = 0.002
"""Without a table height, the box bottom is this quantile of the points' z (robust lowest point)."""

TABLE_MARGIN = 0.005
"""With a table height, points less than this (m) above the table are left out of the footprint."""


def transform_points(points: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Apply a homogeneous transform to points.

    Args:
        points: (N, 3) points in frame b (m).
        M: 4x4 pose ``aMb``.

    Returns:
        (N, 3) the same points in frame a.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    # einsum, not BLAS: a threaded (N, 3) @ (3, 3) product can take 10x longer on busy cores
    return np.einsum("ij,nj->ni", M[:3, :3], points) + M[:3, 3]


@dataclass(frozen=True, eq=False)
class BoundingBox:
    """An oriented box.

    Attributes:
        oMb: 4x4 world pose of the box centre; for a fitted box z is world up and x
            lies along the longer horizontal side.
        extents: (3,) side lengths along the box's x, y, z (m).
    """

    oMb: np.ndarray
    extents: np.ndarray

    @property
    def corners(self) -> np.ndarray:
        """(8, 3) world coordinates of the corners (m), x slowest, z fastest."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return transform_points(0.5 * signs * self.extents, self.oMb)

    @property
    def bottom(self) -> float:
        """Lowest world z of the box (m)."""
        return float(self.corners[:, 2].min())



# ------------------------------------------------------------------- 2-D hull and calipers


def _monotone_chain(pts: np.ndarray) -> np.ndarray:
    """Andrew's monotone chain on unique points sorted by x, then y (counter-clockwise hull)."""

    def half(seq: np.ndarray) -> list:
        chain: list = []
        for p in seq:
            while len(chain) >= 2:
                (ax, ay), (bx, by) = chain[-2], chain[-1]
                if (bx - ax) * (p[1] - ay) - (by - ay) * (p[0] - ax) <= 0.0:
                    chain.pop()
                else:
                    break
            chain.append((p[0], p[1]))
        return chain

    lower = half(pts)
    upper = half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def _drop_interior(pts: np.ndarray) -> np.ndarray:
    """``pts`` (sorted, unique) without those strictly inside the polygon of the extreme points
    along x, y, x + y and x - y (Akl-Toussaint): none of them can be a hull vertex, and
    the Python chain then sees only the few near the boundary."""
    keys = (pts[:, 0], pts[:, 1], pts[:, 0] + pts[:, 1], pts[:, 0] - pts[:, 1])
    idx = sorted({int(f(k)) for k in keys for f in (np.argmin, np.argmax)})
    poly = _monotone_chain(pts[idx])  # idx sorted: pts[idx] stays sorted
    if len(poly) < 3:
        return pts
    inside = np.ones(len(pts), dtype=bool)
    for a, b in zip(poly, np.roll(poly, -1, axis=0)):
        inside &= (b[0] - a[0]) * (pts[:, 1] - a[1]) - (b[1] - a[1]) * (pts[:, 0] - a[0]) > 0.0
    return pts[~inside]


def convex_hull_2d(xy: np.ndarray) -> np.ndarray:
    """Convex hull of planar points (Andrew's monotone chain, after dropping the points inside
    the polygon of the extreme points).

    Args:
        xy: (N, 2) points.

    Returns:
        (H, 2) hull vertices in counter-clockwise order, without collinear
        points; fewer than 3 rows when the points are all on a line (or one point).
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    pts = np.unique(xy, axis=0)  # sorted by x, then y
    if len(pts) < 3:
        return pts
    if len(pts) > 64:
        pts = _drop_interior(pts)
    return _monotone_chain(pts)


def min_area_rectangle(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Minimum-area enclosing rectangle of planar points (rotating calipers).

    One side of the optimal rectangle is collinear with a hull edge (Freeman &
    Shapira 1975). For each hull edge in turn the calipers keep three pointers
    (farthest vertex along the edge's inward normal, extreme vertices along and
    against the edge direction) that only ever move forward, so the sweep is
    linear in the number of hull vertices.

    Args:
        xy: (N, 2) points.

    Returns:
        ``(centre (2,), axis (2,) unit direction of the first side, sides (2,)
        lengths along axis and its left normal, area)``. Degenerate input (all
        points on a line) gives a zero-width rectangle along that line.
    """
    hull = convex_hull_2d(xy)
    h = len(hull)
    if h == 0:
        raise CloudError("<points>", "", "at least one point", "0 points")
    if h < 3:
        if h == 1:
            return hull[0].copy(), np.array([1.0, 0.0]), np.zeros(2), 0.0
        d = hull[1] - hull[0]
        length = float(np.linalg.norm(d))
        return 0.5 * (hull[0] + hull[1]), d / length, np.array([length, 0.0]), 0.0

    best = None
    top = right = left = -1
    for i in range(h):
        e = hull[(i + 1) % h] - hull[i]
        u = e / np.linalg.norm(e)
        n = np.array([-u[1], u[0]])  # inward for a counter-clockwise hull
        if i == 0:
            top = int(np.argmax(hull @ n))
            right = int(np.argmax(hull @ u))
            left = int(np.argmin(hull @ u))
        else:
            while hull[(top + 1) % h] @ n > hull[top] @ n:
                top = (top + 1) % h
            while hull[(right + 1) % h] @ u > hull[right] @ u:
                right = (right + 1) % h
            while hull[(left + 1) % h] @ u < hull[left] @ u:
                left = (left + 1) % h
        u_min, u_max = hull[left] @ u, hull[right] @ u
        n_min, n_max = hull[i] @ n, hull[top] @ n
        area = (u_max - u_min) * (n_max - n_min)
        if best is None or area < best[0]:
            best = (area, u, n, u_min, u_max, n_min, n_max)
    area, u, n, u_min, u_max, n_min, n_max = best
    centre = 0.5 * (u_min + u_max) * u + 0.5 * (n_min + n_max) * n
    return centre, u, np.array([u_max - u_min, n_max - n_min]), float(area)


# --------------------------------------------------------------------------- bounding box


def fit_bounding_box(points: np.ndarray, table_height: float | None = None) -> BoundingBox:
    """The z-up bounding box of an object resting on the table (DESIGN.md section 4).

    The footprint is the minimum-area rectangle of the points projected on the
    table plane; the box goes from the table (``table_height``, or the robust
    lowest point: the :data:`BOTTOM_QUANTILE` quantile of z) up to the highest
    point. With a table height, points less than :data:`TABLE_MARGIN` above the
    table (the table itself, in an uncropped scan) are left out of the footprint
    when enough remain. Axes: see the module docstring.

    Args:
        points: (N, 3) world points (m), outliers already removed.
        table_height: World z of the table (m), or None.

    Returns:
        The box; ``extents`` = (longer horizontal side, shorter one, height).

    Raises:
        CloudError: No points, or the points do not rise above the table.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(points) == 0:
        raise CloudError("<points>", "", "at least one point to fit a box to", "0 points")
    z = points[:, 2]
    top = float(z.max())
    if table_height is None:
        bottom = float(np.quantile(z, BOTTOM_QUANTILE))
        footprint = points
    else:
        bottom = float(table_height)
        above = points[z > bottom + TABLE_MARGIN]
        footprint = above if len(above) >= 3 else points
    if top <= bottom:
        raise CloudError(
            "<points>", "", "points above the table", f"highest z {top:.4f} <= table {bottom:.4f}"
        )
    centre, u, sides, _ = min_area_rectangle(footprint[:, :2])
    if sides[1] > sides[0]:
        u = np.array([-u[1], u[0]])
        sides = sides[::-1]
    ref = centre if np.linalg.norm(centre) > 1e-9 else np.array([1.0, 1e-3])
    if u @ ref < 0:
        u = -u
    x = np.array([u[0], u[1], 0.0])
    zax = np.array([0.0, 0.0, 1.0])
    oMb = np.eye(4)
    oMb[:3, :3] = np.column_stack([x, np.cross(zax, x), zax])
    oMb[:3, 3] = [centre[0], centre[1], 0.5 * (top + bottom)]
    return BoundingBox(oMb=oMb, extents=np.array([sides[0], sides[1], top - bottom]))


