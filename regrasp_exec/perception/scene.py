"""Raw depth-camera scenes -> the object's points (DESIGN.md section 4, "From the camera").

A cloud straight from a depth camera holds invalid points, is in the camera frame,
can be dense, and holds the table, the background and other objects. Before the
object's bounding box is fitted (:mod:`point_cloud`), :func:`cut_scene` runs, in
this order:

1. non-finite points (NaN / inf, how organized ROS / PCL clouds mark pixels without
   depth) are dropped and counted (:func:`drop_non_finite`);
2. the cloud is moved from the camera frame to the robot base frame
   (``object.camera_pose``);
3. an optional crop box in the base frame (``object.crop``);
4. voxel downsampling (``object.voxel``, open3d ``voxel_down_sample``);
5. for a raw scene only (``camera_pose``, ``depth_image`` or ``near`` given): the
   table plane by RANSAC (open3d ``segment_plane``, :func:`find_table`), the points on
   and below it removed, the rest cut into clusters (open3d ``cluster_dbscan``), and
   the object chosen: the cluster nearest to ``object.near`` when given, else the
   largest.

Each step's counts go to ``ObjectModel.segmentation`` (``report.json``
``object.segmentation``). Every way this can fail on bad input (no plane, no
cluster, a camera pose that puts the scene under the table, a chosen cluster the
gripper cannot hold) is a :class:`~regrasp_exec.exceptions.CloudError` (exit 2).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from ..exceptions import CloudError
from .bounding_box import BoundingBox, convex_hull_2d, min_area_rectangle, transform_points

__all__ = [
    "TablePlane",
    "SceneCut",
    "VOXEL_DEFAULT",
    "VOXEL_AUTO_POINTS",
    "cluster_labels",
    "crop_mask",
    "cut_scene",
    "check_fits_gripper",
    "drop_non_finite",
    "find_table",
    "is_raw_scene",
    "stray_points",
    "voxel_downsample",
]

log = logging.getLogger(__name__)

VOXEL_DEFAULT = 0.003
"""Default voxel size (m) of the downsampling."""
VOXEL_AUTO_POINTS = 100_000
"""Without ``object.voxel``, only clouds of more points than this are downsampled (a smaller
one would only have its points moved to voxel centroids)."""
TABLE_DISTANCE = 0.004
"""RANSAC inlier distance of the table plane (m)."""
TABLE_CLEARANCE = 0.005
"""Points less than this (m) above the table plane are the table's (removed with it)."""
MAX_TILT_DEG = 10.0
"""A table plane's normal is within this of world z (deg); a steeper plane is a wall or a face."""
PLANES_TRIED = 3
"""Planes RANSAC extracts in turn, largest first, looking for a horizontal one."""
RANSAC_ITERATIONS = 1000
CLUSTER_EPS = 0.01
"""Smallest DBSCAN neighbourhood radius (m); denser than 3 points per cm it is 3 point spacings."""
CLUSTER_EPS_MAX = 0.03
CLUSTER_DENSITY = 5
"""DBSCAN core points need this many neighbours within the radius."""
TABLE_MISMATCH = 0.01
"""With ``environment.table_height``, the table plane is within this (m) of it."""
CLUSTERS_REPORTED = 12
FOOTPRINT_GRID = 0.005
"""Cell (m) the footprints in the report are drawn on (their hulls' vertices are rounded to it)."""
STRAY_CELL = 0.01
"""Cell (m) of the occupancy grid of the stray points (those above the table that no cluster of
``min_points`` took: a wire, a pole, the edge of a shelf seen at a grazing angle)."""
STRAY_MIN_POINTS = 3
"""A stray cell is occupied when it holds at least this many points (a lone flying pixel of the
depth camera fills none)."""
STRAY_OBJECT_MARGIN = 0.02
"""Stray points within this (m) of the chosen object's points are its own (mixed pixels at its
edges, the points outlier removal drops), not an obstacle."""


def _o3d():
    import open3d

    return open3d


def _cloud(points: np.ndarray, colors: np.ndarray | None = None):
    o3d = _o3d()
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points)))
    if colors is not None:
        pcd.colors = o3d.utility.Vector3dVector(np.ascontiguousarray(colors))
    return pcd


# ----------------------------------------------------------------------- point clean-up


def drop_non_finite(points: np.ndarray, colors: np.ndarray | None = None):
    """``(points, colors, dropped)`` without the rows that hold a NaN or an infinity (like
    open3d's ``remove_non_finite_points`` and PCL's ``removeNaNFromPointCloud``)."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    good = np.isfinite(points).all(axis=1)
    if good.all():
        return points, colors, 0
    return points[good], None if colors is None else colors[good], int((~good).sum())


def crop_mask(points: np.ndarray, lo, hi) -> np.ndarray:
    """(N,) True for the points inside the axis-aligned box ``[lo, hi]`` (m, inclusive)."""
    return np.all((points >= np.asarray(lo)) & (points <= np.asarray(hi)), axis=1)


def voxel_downsample(points: np.ndarray, voxel: float, colors: np.ndarray | None = None):
    """``(points, colors)``: one point per occupied voxel of side ``voxel`` (m), the centroid
    of the points in it (open3d ``voxel_down_sample``; colours averaged the same way)."""
    down = _cloud(points, colors).voxel_down_sample(voxel)
    out = np.asarray(down.points, dtype=float)
    return out, (np.asarray(down.colors, dtype=float) if colors is not None else None)


# ------------------------------------------------------------------------------ the table


@dataclass(frozen=True, eq=False)
class TablePlane:
    """The table plane ``normal . p + offset = 0`` (world), normal up (z > 0).

    Attributes:
        normal: (3,) unit normal, pointing up.
        offset: The plane's offset (m).
        inliers: (K,) indices of the RANSAC inliers in the cloud it was found in.
        tilt_deg: Angle between the normal and world z (deg).
    """

    normal: np.ndarray
    offset: float
    inliers: np.ndarray
    tilt_deg: float

    def height(self, points: np.ndarray) -> np.ndarray:
        """(N,) signed height (m) of points above the plane."""
        return np.asarray(points).reshape(-1, 3) @ self.normal + self.offset

    def z_at(self, xy) -> float:
        """World z (m) of the plane above the horizontal position ``xy``."""
        n = self.normal
        return float(-(self.offset + n[0] * xy[0] + n[1] * xy[1]) / n[2])


def _refit(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares plane (normal up, offset) of points (SVD of the centred points)."""
    c = points.mean(axis=0)
    n = np.linalg.svd(points - c, full_matrices=False)[2][-1]
    if n[2] < 0:
        n = -n
    return n, float(-n @ c)


def find_table(points: np.ndarray, min_points: int = 100, seed: int = 0,
               height: float | None = None):
    """The table: the largest near-horizontal plane of the cloud (RANSAC, open3d).

    Up to :data:`PLANES_TRIED` planes are extracted in turn, largest first; the first
    whose normal is within :data:`MAX_TILT_DEG` of world z, that holds at least
    ``min_points`` inliers (and 5 % of the cloud) and, when ``height`` (the plan's table
    height) is given, lies within :data:`TABLE_MISMATCH` of it (not the top of a box) is
    the table, refitted by least squares to its inliers.

    Returns:
        ``(plane, tried)``: the :class:`TablePlane` or None, and one line per plane
        tried (its inliers, tilt and height), the evidence of an error.
    """
    o3d = _o3d()
    points = np.asarray(points, dtype=float)
    left = np.arange(len(points))
    need = max(min_points, int(0.05 * len(points)))
    tried = []
    for _ in range(PLANES_TRIED):
        if len(left) < max(need, 3):
            break
        o3d.utility.random.seed(seed)
        _, idx = _cloud(points[left]).segment_plane(TABLE_DISTANCE, 3, RANSAC_ITERATIONS)
        idx = left[np.asarray(idx, dtype=int)]
        if len(idx) < 3:
            break
        n, d = _refit(points[idx])
        tilt = float(np.degrees(np.arccos(np.clip(abs(n[2]), 0.0, 1.0))))
        z = float(points[idx, 2].mean())
        tried.append(f"{len(idx)} points at {tilt:.0f} deg from horizontal, z {z:.3f} m")
        if (tilt <= MAX_TILT_DEG and len(idx) >= need
                and (height is None or abs(z - height) <= TABLE_MISMATCH)):
            inl = np.flatnonzero(np.abs(points @ n + d) <= TABLE_DISTANCE)
            return TablePlane(n, d, inl, tilt), tried
        left = np.setdiff1d(left, idx, assume_unique=True)
    return None, tried


# ------------------------------------------------------------------------------ clusters


def cluster_labels(points: np.ndarray, eps: float | None = None) -> np.ndarray:
    """(N,) DBSCAN cluster label of each point (open3d ``cluster_dbscan``; -1 = noise).

    ``eps`` defaults to three median nearest-neighbour spacings, at least
    :data:`CLUSTER_EPS` and at most :data:`CLUSTER_EPS_MAX`.
    """
    if len(points) == 0:
        return np.zeros(0, dtype=int)
    pcd = _cloud(points)
    if eps is None:
        spacing = float(np.median(np.asarray(pcd.compute_nearest_neighbor_distance())))
        eps = min(max(CLUSTER_EPS, 3.0 * spacing), CLUSTER_EPS_MAX)
    return np.asarray(pcd.cluster_dbscan(eps, CLUSTER_DENSITY), dtype=int)


def _footprint(points: np.ndarray) -> list:
    """Convex hull of the points' (x, y), on a :data:`FOOTPRINT_GRID` grid (m), as a list.

    Only the lowest and highest cell of each grid column can be a hull vertex, so the hull
    is taken of those.
    """
    ix, iy = np.round(points[:, :2] / FOOTPRINT_GRID).astype(np.int64).T
    cols, inv = np.unique(ix, return_inverse=True)
    lo = np.full(len(cols), np.iinfo(np.int64).max)
    hi = np.full(len(cols), np.iinfo(np.int64).min)
    np.minimum.at(lo, inv, iy)
    np.maximum.at(hi, inv, iy)
    ends = np.vstack([np.column_stack([cols, lo]), np.column_stack([cols, hi])])
    return np.round(convex_hull_2d(ends * FOOTPRINT_GRID), 4).tolist()


def _in_footprint(xy: np.ndarray, object_xy: np.ndarray, margin: float) -> np.ndarray:
    """(M,) True for the ``xy`` within ``margin`` (m) of the convex hull of ``object_xy``."""
    hull = convex_hull_2d(object_xy)
    inside = np.ones(len(xy), dtype=bool)
    if len(hull) < 3:
        return ~inside
    for a, b in zip(hull, np.roll(hull, -1, axis=0)):
        e = b - a
        # left of each counter-clockwise edge, or at most margin to its right
        cross = e[0] * (xy[:, 1] - a[1]) - e[1] * (xy[:, 0] - a[0])
        inside &= cross >= -margin * np.linalg.norm(e)
    return inside


def _cluster_entry(points: np.ndarray, near) -> dict:
    entry = {
        "points": int(len(points)),
        "centre": np.round(points.mean(axis=0), 4).tolist(),
        "z": [round(float(points[:, 2].min()), 4), round(float(points[:, 2].max()), 4)],
        "footprint": _footprint(points),
    }
    if near is not None:
        entry["distance"] = round(float(np.linalg.norm(points - near, axis=1).min()), 4)
    return entry


# ----------------------------------------------------------------------------- the scene


@dataclass(frozen=True, eq=False)
class SceneCut:
    """A cloud after :func:`cut_scene`.

    Attributes:
        points: (N, 3) world points (m): the chosen cluster of a raw scene, else the
            cleaned cloud.
        colors: (N, 3) RGB in [0, 1], or None.
        table_height: World z of the table plane below the object (m), or None when no
            plane was searched.
        report: The counts of each step (``report.json`` ``object.segmentation``).
        others: ``(cluster number in report["clusters"]["list"] order, (N,3) world points)``
            of every cluster of a raw scene that is not the object (the clutter).
        stray: (M,3) world points of a raw scene above the table that no cluster took, in
            occupied cells (:func:`stray_points`), or a (0,3) array.
    """

    points: np.ndarray
    colors: np.ndarray | None
    table_height: float | None
    report: dict
    others: tuple = ()
    stray: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))


def stray_points(points: np.ndarray, object_points: np.ndarray) -> tuple[np.ndarray, dict]:
    """The stray points of a raw scene that can be an obstacle, and their counts.

    Of ``points`` (above the table, in no cluster of the object's size), those within
    :data:`STRAY_OBJECT_MARGIN` of the object's points are dropped (its own edge pixels), then
    those in cells of :data:`STRAY_CELL` holding fewer than :data:`STRAY_MIN_POINTS` (lone
    flying pixels).

    Returns:
        ``((M,3) points kept, {"points", "near_object", "sparse", "kept", "cells"})``.
    """
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=float).reshape(-1, 3)
    counts = {"points": int(len(points)), "near_object": 0, "sparse": 0, "kept": 0, "cells": 0}
    if len(points) == 0:
        return points, counts
    near = cKDTree(object_points).query(points, distance_upper_bound=STRAY_OBJECT_MARGIN)[0]
    far = points[~np.isfinite(near) | (near > STRAY_OBJECT_MARGIN)]
    counts["near_object"] = int(len(points) - len(far))
    if len(far) == 0:
        return far, counts
    cell = np.floor(far / STRAY_CELL).astype(np.int64)
    _, inv, n = np.unique(cell, axis=0, return_inverse=True, return_counts=True)
    dense = n[inv.ravel()] >= STRAY_MIN_POINTS
    counts["sparse"] = int((~dense).sum())
    counts["kept"] = int(dense.sum())
    counts["cells"] = int((n >= STRAY_MIN_POINTS).sum())
    return far[dense], counts


def is_raw_scene(spec) -> bool:
    """A plan's object is a raw scene (table plane and clusters searched) when it names a
    camera pose, a depth image or a point near the object."""
    return (spec.camera_pose is not None or spec.depth_image is not None
            or spec.near is not None)


def cut_scene(points: np.ndarray, colors: np.ndarray | None, spec, table_height: float | None,
              file: str, key_path: str, min_points: int = 50) -> SceneCut:
    """Steps 2-5 of the module docstring on finite points of a cloud.

    Args:
        points: (N, 3) finite points, in the camera frame when ``spec.camera_pose`` is set.
        colors: (N, 3) or None.
        spec: The plan's :class:`plan.ObjectSpec` (camera_pose, crop, voxel, near).
        table_height: ``environment.table_height`` (m), or None.
        file, key_path: The cloud's file and key path (``object.cloud``, ``object.depth_image``).
        min_points: Fewest points of a cluster that can be the object.

    Raises:
        CloudError: No horizontal plane (and no table height given), a camera pose that
            puts the scene under the table (or below the given table height), no cluster
            of ``min_points`` points above the table.
    """
    rep: dict = {}
    oMcam = spec.camera_pose.matrix() if spec.camera_pose is not None else None
    cam_key = "object.camera_pose"
    if oMcam is not None:
        points = transform_points(points, oMcam)
    rep["camera_pose"] = None if oMcam is None else np.round(oMcam, 6).tolist()
    rep["crop"] = None
    if spec.crop is not None:
        keep = crop_mask(points, spec.crop.min, spec.crop.max)
        rep["crop"] = {"min": list(spec.crop.min), "max": list(spec.crop.max),
                       "removed": int((~keep).sum())}
        points, colors = points[keep], None if colors is None else colors[keep]
        if len(points) < min_points:
            raise CloudError(file, "object.crop", f"a crop box holding at least {min_points} "
                             "points of the cloud (base frame, m)", f"{len(points)} points")
    voxel = spec.voxel
    if voxel is None:
        voxel = VOXEL_DEFAULT if len(points) > VOXEL_AUTO_POINTS else 0.0
    rep["voxel"] = voxel or None
    if voxel:
        points, colors = voxel_downsample(points, voxel, colors)
    rep["after_voxel"] = int(len(points))
    rep["table"] = None
    rep["clusters"] = None
    if not is_raw_scene(spec):
        return SceneCut(points, colors, None, rep)

    plane, tried = find_table(points, height=table_height)
    if plane is None and table_height is None:
        found = "; ".join(tried) or "none"
        raise CloudError(file, key_path, "a scene with the table in view: a plane within "
                         f"{MAX_TILT_DEG:g} deg of horizontal (RANSAC, {TABLE_DISTANCE * 1e3:g} mm; "
                         f"planes found: {found}); check object.camera_pose, or give "
                         "environment.table_height", f"{len(points)} points")
    note = ""
    if plane is None:  # the plan's table height, where RANSAC found no plane
        z = points[:, 2]
        plane = TablePlane(np.array([0.0, 0.0, 1.0]), -float(table_height),
                           np.flatnonzero(np.abs(z - table_height) <= TABLE_DISTANCE), 0.0)
        note = (f"; no horizontal plane within {TABLE_MISMATCH * 100:g} cm of "
                f"environment.table_height {table_height:g} m: {'; '.join(tried) or 'none'}")
    h = plane.height(points)
    above, below = h > TABLE_CLEARANCE, h < -TABLE_CLEARANCE
    where = cam_key if oMcam is not None else key_path
    if oMcam is not None and plane.height(oMcam[:3, 3])[0] < 0:
        raise CloudError(file, cam_key, "a camera pose above the table (the table plane found "
                         f"lies above the camera: check rpy_deg{note})",
                         f"camera {plane.height(oMcam[:3, 3])[0]:.3f} m below the plane")
    if below.sum() > above.sum():
        raise CloudError(file, where, "a camera pose that puts the scene on the table, not "
                         f"under it (check rpy_deg and xyz{note})",
                         f"{below.sum()} of {above.sum() + below.sum()} points off the table "
                         f"plane lie below it")
    keep = h > TABLE_CLEARANCE
    rep["table"] = {
        "height": None, "normal": np.round(plane.normal, 5).tolist(),
        "tilt_deg": round(plane.tilt_deg, 2), "inliers": int(len(plane.inliers)),
        "removed": int((~keep).sum()), "below": int(below.sum()),
        "footprint": _footprint(points[plane.inliers]) if len(plane.inliers) >= 3 else [],
    }
    obj_pts, obj_col = points[keep], None if colors is None else colors[keep]
    labels = cluster_labels(obj_pts)
    ids, counts = np.unique(labels[labels >= 0], return_counts=True)
    big = [(int(c), int(i)) for i, c in zip(ids, counts) if c >= min_points]
    big.sort(key=lambda ci: (-ci[0], ci[1]))
    if not big:
        raise CloudError(file, key_path, f"an object on the table: a cluster of at least "
                         f"{min_points} points above the table plane", f"{len(obj_pts)} points "
                         f"above it in {len(ids)} clusters of at most "
                         f"{int(counts.max()) if len(counts) else 0} points")
    near = None if spec.near is None else np.asarray(spec.near, dtype=float)
    entries = [_cluster_entry(obj_pts[labels == i], near) for _, i in big]
    if near is not None:
        chosen = int(np.argmin([e["distance"] for e in entries]))
    else:
        chosen = 0
    pick = labels == big[chosen][1]
    # the object's lowest few mm went with the table: give back the points of the table band
    # over its footprint (the table itself is hidden there, under the object)
    band = np.flatnonzero(np.abs(h) <= TABLE_CLEARANCE)
    base = band[_in_footprint(points[band, :2], obj_pts[pick, :2], 0.0)]
    pts = np.vstack([obj_pts[pick], points[base]])
    cols = None if colors is None else np.vstack([obj_col[pick], colors[base]])
    th = plane.z_at(pts[:, :2].mean(axis=0))
    rep["table"]["height"] = round(th, 5)
    rep["table"]["base_points"] = int(len(base))
    rep["clusters"] = {
        "count": len(big), "small": int(len(ids) - len(big)), "noise": int((labels < 0).sum()),
        "chosen": chosen, "chosen_by": "near" if near is not None else "largest",
        "list": entries[:CLUSTERS_REPORTED],
    }
    log.info("scene: table at z %.4f (%d inliers), %d clusters, chose %d (%s, %d points)",
             th, len(plane.inliers), len(big), chosen, rep["clusters"]["chosen_by"], len(pts))
    others = tuple((n, obj_pts[labels == i]) for n, (_, i) in enumerate(big) if n != chosen)
    in_big = np.isin(labels, [i for _, i in big])
    stray, rep["clusters"]["stray"] = stray_points(obj_pts[~in_big], obj_pts[pick])
    return SceneCut(pts, cols, th if table_height is None else float(table_height), rep, others,
                    stray)


def check_fits_gripper(box: BoundingBox, cut: SceneCut, max_width: float | None,
                       file: str, key_path: str) -> None:
    """A chosen cluster wider than the gripper on every face pair is an error naming it
    (and the clusters that would fit), before the grasp stages say it less helpfully."""
    clusters = cut.report.get("clusters")
    if max_width is None or clusters is None or box.extents.min() <= max_width + 1e-12:
        return
    k = clusters["chosen"]
    entry = clusters["list"][k] if k < len(clusters["list"]) else {}
    others = []
    for i, e in enumerate(clusters["list"]):
        if i == k or len(e["footprint"]) < 3:
            continue
        width = min(min_area_rectangle(np.asarray(e["footprint"]))[2].min(), e["z"][1] - e["z"][0])
        if width <= max_width:
            others.append(f"{i} near {e['centre']} ({e['points']} points)")
    hint = ("; other clusters: " + ", ".join(others) + ": give object.near or object.crop"
            if others else "; give object.near or object.crop to choose another one")
    raise CloudError(file, "object.near" if clusters["chosen_by"] == "near" else key_path,
                     f"a chosen cluster the gripper can hold: at most {max_width:g} m across "
                     f"some pair of faces{hint}",
                     f"cluster {k} ({clusters['chosen_by']}, {entry.get('points')} points, "
                     f"box {' x '.join(f'{e:.3f}' for e in box.extents)} m)")
