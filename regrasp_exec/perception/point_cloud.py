"""Object point clouds: load, scan, clean, bounding box and object frame (DESIGN.md section 4).

Stage 3 of the pipeline. The object is described by a cloud of points in the
world frame (the robot base frame unless the robot is moved), in metres:

* a file (``.ply``, ``.pcd`` through open3d; ``.xyz``, ``.npy`` through numpy) or a
  16-bit depth image (:func:`camera.depth_image_points`), either possibly a raw
  camera scene in the camera frame: :mod:`scene` drops its invalid points, moves it
  to the base frame, crops, downsamples, and cuts the object out of the table and
  the clutter;
* a synthetic partial scan of a box or cylinder, ray cast from a pinhole camera
  (:func:`synthesize_scan`),
* or, for a primitive without a scan, its full surface on a regular lattice
  (:func:`lattice_surface`).

Clouds (files, depth images and scans) are cleaned with a statistical outlier
filter (two passes, :func:`remove_outliers`) and get a z-up bounding box
(:func:`bounding_box.fit_bounding_box`, re-exported here with the other box
helpers): its centre and axes are the object's body frame at g1.
"""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..exceptions import CloudError
from ..plan.parse import ObjectSpec
from . import camera as camera_mod
from .bounding_box import (
    BOTTOM_QUANTILE,
    TABLE_MARGIN,
    BoundingBox,
    convex_hull_2d,
    fit_bounding_box,
    min_area_rectangle,
    transform_points,
)
from .primitives import lattice_surface, primitive_extents, primitive_mesh, synthesize_scan
from .scene import check_fits_gripper, cut_scene, drop_non_finite

__all__ = [
    "BOTTOM_QUANTILE",
    "TABLE_MARGIN",
    "BoundingBox",
    "ObjectModel",
    "CLOUD_SUFFIXES",
    "MIN_POINTS",
    "read_cloud",
    "load_cloud",
    "synthesize_scan",
    "lattice_surface",
    "primitive_extents",
    "primitive_mesh",
    "remove_outliers",
    "outlier_index",
    "convex_hull_2d",
    "min_area_rectangle",
    "fit_bounding_box",
    "transform_points",
    "build_object",
]

log = logging.getLogger(__name__)

CLOUD_SUFFIXES = (".ply", ".pcd", ".xyz", ".npy")
MIN_POINTS = 50
"""Fewest points an object model may keep (after outlier removal), and fewest finite points
a cloud must hold."""

FOV_DEG = camera_mod.FOV_DEG
"""Horizontal field of view of the synthetic pinhole camera (deg)."""



@dataclass(frozen=True, eq=False)
class ObjectModel:
    """The object as the later stages see it.

    Attributes:
        points_world: (N, 3) points in the world at g1 (m), after outlier removal.
        box: The object's bounding box; its centre and axes are the body frame.
        table_height: World z of the table plane (m).
        source: ``"lattice:<shape>"``, ``"scan:<shape>"``, ``"file:<path>"`` or
            ``"depth:<path>"``.
        n_raw: Number of points before outlier removal.
        time_s: Time taken to build the model (s).
        segmentation: For a cloud file or a depth image, the counts of each step from
            the points read to the points kept (``report.json`` ``object.segmentation``,
            DESIGN.md section 7); None for a primitive.
        colors: (N, 3) RGB of ``points_world`` in [0, 1] (a depth image with ``rgb``),
            else None.
        clutter: A raw scene's other clusters: ``(cluster number, (N,3) world points)``
            each (:attr:`scene.SceneCut.others`); () otherwise.
        stray: A raw scene's stray points that can be an obstacle (:attr:`scene.SceneCut.stray`,
            (M,3) world), else a (0,3) array.
    """

    points_world: np.ndarray
    box: BoundingBox
    table_height: float
    source: str
    n_raw: int = 0
    time_s: float = 0.0
    segmentation: dict | None = None
    colors: np.ndarray | None = None
    clutter: tuple = ()
    stray: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    @property
    def points_body(self) -> np.ndarray:
        """(N, 3) points in the box (body) frame (m)."""
        return transform_points(self.points_world, np.linalg.inv(self.box.oMb))


def _o3d():
    """open3d, imported on first use (it is slow to import)."""
    import open3d

    return open3d


# ----------------------------------------------------------------------------- loading


def _check_points(arr: np.ndarray, path: Path, key_path: str) -> np.ndarray:
    if arr.size == 0:
        raise CloudError(path, key_path, "a non-empty point cloud", "0 points")
    if arr.ndim == 3 and arr.shape[2] >= 3:  # organized (H, W, 3+): row by row
        arr = arr.reshape(-1, arr.shape[2])
    if arr.ndim != 2 or arr.shape[1] < 3:
        raise CloudError(path, key_path, "an (N, 3) array of points (x, y, z columns)", arr.shape)
    return np.ascontiguousarray(arr[:, :3], dtype=float)


def _magic(path: Path, n: int) -> bytes:
    with path.open("rb") as fh:
        return fh.read(n)


def read_cloud(path: str | Path, key_path: str = "object.cloud") -> np.ndarray:
    """Read a point cloud file as it is, invalid (NaN / inf) points included.

    ``.ply`` and ``.pcd`` are read by open3d (vertices only; colours and normals
    are ignored); ``.xyz`` is whitespace-separated text and ``.npy`` a numpy
    array, both with one point a row, the first three columns x, y, z (further
    columns are ignored); an organized ``.npy`` of shape (H, W, 3) is read row by row.

    Args:
        path: The cloud file.
        key_path: Where the file was named (for error messages).

    Returns:
        (N, 3) float points (m), in the file's frame; rows may hold NaN or inf.

    Raises:
        CloudError: Missing file, unknown suffix, unreadable, empty or a wrong array shape.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in CLOUD_SUFFIXES:
        raise CloudError(path, key_path, f"a cloud file ending in one of {list(CLOUD_SUFFIXES)}")
    if not path.is_file():
        raise CloudError(path, key_path, "an existing cloud file")
    if suffix == ".ply" and _magic(path, 3) != b"ply":
        # checked here: open3d's PLY reader would print the complaint to stderr itself
        raise CloudError(path, key_path, "a readable .ply file (it must start with 'ply')")
    if suffix in (".ply", ".pcd"):
        o3d = _o3d()
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            try:
                pcd = o3d.io.read_point_cloud(str(path))
            except Exception as e:  # open3d raises RuntimeError on some malformed headers
                raise CloudError(path, key_path, f"a readable {suffix} file ({e})") from None
        arr = np.asarray(pcd.points, dtype=float)
        if len(arr) == 0:  # open3d returns an empty cloud for unreadable files
            raise CloudError(
                path, key_path, f"a readable, non-empty {suffix} point cloud", "0 points"
            )
    elif suffix == ".xyz":
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
                arr = np.loadtxt(path, dtype=float, ndmin=2, comments="#")
        except ValueError as e:
            raise CloudError(path, key_path, f"rows of numbers x y z ({e})") from None
    else:
        try:
            arr = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as e:
            raise CloudError(path, key_path, f"a readable .npy array ({e})") from None
        if not np.issubdtype(arr.dtype, np.number) or np.iscomplexobj(arr):
            raise CloudError(path, key_path, "a real numeric array", str(arr.dtype))
    pts = _check_points(np.asarray(arr), path, key_path)
    log.debug("read %d points from %s", len(pts), path)
    return pts


def load_cloud(path: str | Path, key_path: str = "object.cloud") -> np.ndarray:
    """:func:`read_cloud` without its non-finite points (NaN or inf in any coordinate).

    Raises:
        CloudError: As :func:`read_cloud`, and when no point is finite.
    """
    raw = read_cloud(path, key_path)
    pts, _, dropped = drop_non_finite(raw)
    if len(pts) == 0:
        raise CloudError(path, key_path, "finite coordinates (some points without NaN or inf)",
                         f"{dropped} of {dropped} points non-finite")
    if dropped:
        log.info("%s: dropped %d non-finite points of %d", path, dropped, len(raw))
    return pts


# ------------------------------------------------------------------------------ cleaning


def outlier_index(
    points: np.ndarray, nb_neighbors: int = 20, std_ratio: float = 2.0, passes: int = 2
) -> np.ndarray:
    """Indices (increasing) of the points :func:`remove_outliers` keeps."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    o3d = _o3d()
    kept = np.arange(len(points))
    for _ in range(passes):
        if len(kept) <= nb_neighbors:
            break
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points[kept]))
        _, index = pcd.remove_statistical_outlier(nb_neighbors=nb_neighbors, std_ratio=std_ratio)
        if len(index) == len(kept):
            break
        kept = kept[np.sort(np.asarray(index, dtype=int))]
    log.debug("outlier removal kept %d of %d points", len(kept), len(points))
    return kept


def remove_outliers(
    points: np.ndarray, nb_neighbors: int = 20, std_ratio: float = 2.0, passes: int = 2
) -> np.ndarray:
    """Statistical outlier removal (open3d), repeated.

    In each pass a point is dropped when its mean distance to its
    ``nb_neighbors`` nearest neighbours exceeds the cloud's mean of that
    distance by more than ``std_ratio`` standard deviations. Far stray points
    inflate the first pass's standard deviation, so that strays within a few
    centimetres of the surface survive it; the second pass, on the cleaned
    cloud, catches those.

    Args:
        points: (N, 3) points (m).
        nb_neighbors: Neighbours per point.
        std_ratio: Threshold in standard deviations.
        passes: Number of passes (stops early when a pass removes nothing).

    Returns:
        (M, 3) the kept points, in their original order (a copy).
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    return points[outlier_index(points, nb_neighbors, std_ratio, passes)]


# ----------------------------------------------------------------------------- the object


def _cloud_source(spec: ObjectSpec, key_path: str):
    """``(points, colors, n_in, file, where, source)`` of a cloud or depth-image object:
    finite points in the frame they were given in."""
    if spec.depth_image is not None:
        where, file = f"{key_path}.depth_image", spec.depth_image.path
        pts, colors, n_in = camera_mod.depth_image_points(spec.depth_image, where)
        return pts, colors, n_in, file, where, f"depth:{file}"
    where, file = f"{key_path}.cloud", spec.cloud
    raw = read_cloud(spec.cloud, where)
    pts, _, _ = drop_non_finite(raw)
    return pts, None, len(raw), file, where, f"file:{file}"


def _cloud_object(spec: ObjectSpec, table_height: float | None, key_path: str, t0: float):
    pts, colors, n_in, file, where, source = _cloud_source(spec, key_path)
    rep = {"points_in": int(n_in), "non_finite": int(n_in - len(pts))}
    if len(pts) < MIN_POINTS:
        raise CloudError(file, where, f"at least {MIN_POINTS} finite points (NaN, inf and "
                         "pixels without depth are dropped)", f"{len(pts)} of {n_in}")
    cut = cut_scene(pts, colors, spec, table_height, str(file), where, MIN_POINTS)
    rep.update(cut.report)
    keep = outlier_index(cut.points)
    kept = cut.points[keep]
    rep["outliers"] = int(len(cut.points) - len(kept))
    rep["points_kept"] = int(len(kept))
    if len(kept) < MIN_POINTS:
        raise CloudError(file, where, f"at least {MIN_POINTS} points after outlier removal",
                         f"{len(kept)} points")
    th = cut.table_height if table_height is None else float(table_height)
    try:
        box = fit_bounding_box(kept, th)
    except CloudError as e:
        raise CloudError(file, where, e.expected, e.got) from None
    check_fits_gripper(box, cut, spec.gripper_opening, str(file), where)
    th = box.bottom if th is None else th
    log.info("object %s: %d of %d points kept, box extents %s m", source, len(kept), n_in,
             np.round(box.extents, 4).tolist())
    cols = None if cut.colors is None else cut.colors[keep]
    return ObjectModel(kept, box, th, source, n_in, time.perf_counter() - t0, rep, cols,
                       cut.others, cut.stray)


def build_object(
    spec: ObjectSpec, table_height: float | None, key_path: str = "object"
) -> ObjectModel:
    """Build the object model of a plan's ``object`` section.

    * box/cylinder without ``scan``: the full surface on a 2 mm lattice at
      ``spec.pose``; the box keeps the primitive's own frame (extents = size,
      or ``(2r, 2r, h)`` for a cylinder);
    * box/cylinder with ``scan``: the synthetic partial scan, then as a cloud;
    * ``cloud`` (a file or a depth image): the points read, through
      :func:`scene.cut_scene` (non-finite points dropped, camera frame, crop, voxel,
      and for a raw scene the table and the clusters); the counts of each step go to
      ``ObjectModel.segmentation``.

    Clouds lose their outliers (:func:`remove_outliers`) and get a fitted box
    (:func:`fit_bounding_box`).

    Args:
        spec: The object section.
        table_height: World z of the table (m); None: the table plane of a raw scene,
            else the bottom of the object's box.
        key_path: Key path of the object section (for error messages).

    Returns:
        The object model at g1.

    Raises:
        CloudError: The cloud cannot be loaded, a raw scene cannot be segmented
            (:func:`scene.cut_scene`), or fewer than :data:`MIN_POINTS` points remain.
    """
    t0 = time.perf_counter()
    if spec.shape == "cloud":
        return _cloud_object(spec, table_height, key_path, t0)
    oMo = spec.pose.matrix() if spec.pose is not None else np.eye(4)
    if spec.scan is None:
        pts = lattice_surface(spec.shape, spec.size, oMo)
        box = BoundingBox(oMb=oMo, extents=primitive_extents(spec.shape, spec.size))
        th = box.bottom if table_height is None else float(table_height)
        return ObjectModel(
            pts, box, th, f"lattice:{spec.shape}", len(pts), time.perf_counter() - t0
        )
    where, file = f"{key_path}.scan", "<synthetic scan>"
    s = spec.scan
    raw = synthesize_scan(spec.shape, spec.size, oMo, s.camera, s.resolution, s.noise, s.seed)
    source = f"scan:{spec.shape}"
    pts = remove_outliers(raw)
    if len(pts) < MIN_POINTS:
        raise CloudError(
            file, where, f"at least {MIN_POINTS} points after outlier removal", f"{len(pts)} points"
        )
    try:
        box = fit_bounding_box(pts, table_height)
    except CloudError as e:
        raise CloudError(file, where, e.expected, e.got) from None
    th = box.bottom if table_height is None else float(table_height)
    log.info(
        "object %s: %d of %d points kept, box extents %s m",
        source,
        len(pts),
        len(raw),
        np.round(box.extents, 4).tolist(),
    )
    return ObjectModel(pts, box, th, source, len(raw), time.perf_counter() - t0)
