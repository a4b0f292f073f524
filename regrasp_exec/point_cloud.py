"""Object point clouds: load, scan, clean, bounding box and object frame (DESIGN.md section 4).

Stage 3 of the pipeline. The object is described by a cloud of points in the
world frame (the robot base frame unless the robot is moved), in metres:

* a file (``.ply``, ``.pcd`` through open3d; ``.xyz``, ``.npy`` through numpy),
* a synthetic partial scan of a box or cylinder, ray cast from a pinhole camera
  (:func:`synthesize_scan`),
* or, for a primitive without a scan, its full surface on a regular lattice
  (:func:`lattice_surface`).

Clouds (files and scans) are cleaned with a statistical outlier filter (two
passes, :func:`remove_outliers`) and get a z-up bounding box
(:func:`fit_bounding_box`): the minimum-area rectangle of the points projected
on the table plane (2-D convex hull + rotating calipers), extruded from the
table (given, or a robust lowest point: a low quantile of z) to the highest
point. The box centre and axes are the object's body frame at g1.

Axis convention of a fitted box: z is world up; x lies along the longer
horizontal side and points away from the world origin (the robot base unless
the plan moves it): non-negative dot product with the horizontal position of
the box centre (for a centre right above the origin: non-negative world x,
ties broken towards +y); y = z cross x.
"""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .exceptions import CloudError
from .plan import ObjectSpec

__all__ = [
    "BoundingBox",
    "ObjectModel",
    "CLOUD_SUFFIXES",
    "MIN_POINTS",
    "load_cloud",
    "synthesize_scan",
    "lattice_surface",
    "primitive_extents",
    "remove_outliers",
    "convex_hull_2d",
    "min_area_rectangle",
    "fit_bounding_box",
    "transform_points",
    "build_object",
]

log = logging.getLogger(__name__)

CLOUD_SUFFIXES = (".ply", ".pcd", ".xyz", ".npy")
MIN_POINTS = 50
"""Fewest points an object model may keep after outlier removal."""

FOV_DEG = 60.0
"""Horizontal field of view of the synthetic pinhole camera (deg)."""

BOTTOM_QUANTILE = 0.002
"""Without a table height, the box bottom is this quantile of the points' z (robust lowest point)."""

PRIMITIVE = "<primitive>"
"""The ``file`` of errors about a primitive's arguments."""

TABLE_MARGIN = 0.005
"""With a table height, points less than this (m) above the table are left out of the footprint."""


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


@dataclass(frozen=True, eq=False)
class ObjectModel:
    """The object as the later stages see it.

    Attributes:
        points_world: (N, 3) points in the world at g1 (m), after outlier removal.
        box: The object's bounding box; its centre and axes are the body frame.
        table_height: World z of the table plane (m).
        source: ``"lattice:<shape>"``, ``"scan:<shape>"`` or ``"file:<path>"``.
        n_raw: Number of points before outlier removal.
        time_s: Time taken to build the model (s).
    """

    points_world: np.ndarray
    box: BoundingBox
    table_height: float
    source: str
    n_raw: int = 0
    time_s: float = 0.0

    @property
    def points_body(self) -> np.ndarray:
        """(N, 3) points in the box (body) frame (m)."""
        return transform_points(self.points_world, np.linalg.inv(self.box.oMb))


def transform_points(points: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Apply a homogeneous transform to points.

    Args:
        points: (N, 3) points in frame b (m).
        M: 4x4 pose ``aMb``.

    Returns:
        (N, 3) the same points in frame a.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    return points @ M[:3, :3].T + M[:3, 3]


def _o3d():
    """open3d, imported on first use (it is slow to import)."""
    import open3d

    return open3d


# ----------------------------------------------------------------------------- loading


def _check_points(arr: np.ndarray, path: Path, key_path: str) -> np.ndarray:
    if arr.size == 0:
        raise CloudError(path, key_path, "a non-empty point cloud", "0 points")
    if arr.ndim != 2 or arr.shape[1] < 3:
        raise CloudError(path, key_path, "an (N, 3) array of points (x, y, z columns)", arr.shape)
    pts = np.ascontiguousarray(arr[:, :3], dtype=float)
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        raise CloudError(
            path, key_path, "finite coordinates (no NaN or inf)", f"{int(bad.sum())} bad points"
        )
    return pts


def _magic(path: Path, n: int) -> bytes:
    with path.open("rb") as fh:
        return fh.read(n)


def load_cloud(path: str | Path, key_path: str = "object.cloud") -> np.ndarray:
    """Load a point cloud file.

    ``.ply`` and ``.pcd`` are read by open3d (vertices only; colours and normals
    are ignored); ``.xyz`` is whitespace-separated text and ``.npy`` a numpy
    array, both with one point a row, the first three columns x, y, z (further
    columns are ignored).

    Args:
        path: The cloud file.
        key_path: Where the file was named (for error messages).

    Returns:
        (N, 3) float points (m), in the file's frame.

    Raises:
        CloudError: Missing file, unknown suffix, unreadable, empty, NaN/inf
            coordinates or a wrong array shape.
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
    log.debug("loaded %d points from %s", len(pts), path)
    return pts


# ------------------------------------------------------------------- primitives and scans


def _check_shape(shape: str, size) -> tuple[float, ...]:
    """Validated primitive size (the plan parser checks these too; this guards direct calls)."""
    if shape not in ("box", "cylinder"):
        raise CloudError(PRIMITIVE, "object.shape", 'one of "box", "cylinder"', shape)
    size = tuple(float(s) for s in size)
    n = 3 if shape == "box" else 2
    if len(size) != n or not all(np.isfinite(s) and s > 0 for s in size):
        what = "[x, y, z]" if shape == "box" else "[radius, height]"
        raise CloudError(PRIMITIVE, "object.size", f"{what}, positive (m)", size)
    return size


def primitive_extents(shape: str, size) -> np.ndarray:
    """(3,) box extents of a primitive: the box size, or ``(2r, 2r, h)`` for a cylinder (m)."""
    size = _check_shape(shape, size)
    if shape == "box":
        return np.array(size)
    return np.array([2 * size[0], 2 * size[0], size[1]])


def _primitive_mesh(shape: str, size: tuple[float, ...], oMo: np.ndarray):
    o3d = _o3d()
    if shape == "box":
        mesh = o3d.geometry.TriangleMesh.create_box(*size)
        mesh.translate(-0.5 * np.asarray(size))
    else:
        mesh = o3d.geometry.TriangleMesh.create_cylinder(
            radius=size[0], height=size[1], resolution=128
        )
    mesh.transform(np.asarray(oMo, dtype=float))
    return mesh


def synthesize_scan(
    shape: str,
    size,
    oMo: np.ndarray,
    camera,
    resolution=(160, 120),
    noise: float = 0.001,
    seed: int = 0,
) -> np.ndarray:
    """A synthetic partial scan of a box or cylinder seen by a depth camera.

    A pinhole camera at ``camera`` looks at the object centre (world z is up in
    the image; 60 deg horizontal field of view, square pixels). One ray per
    pixel is cast against the primitive's triangle mesh with open3d's
    ``RaycastingScene``; each hit is moved along its ray by N(0, noise). The
    table is not in the scene, so only the object is returned.

    Args:
        shape: ``box`` or ``cylinder``.
        size: Box ``(x, y, z)`` extents or cylinder ``(radius, height)`` (m).
        oMo: 4x4 world pose of the primitive's centre.
        camera: (3,) camera position in the world (m).
        resolution: Image ``(width, height)`` (pixels).
        noise: Standard deviation of the range noise along the rays (m).
        seed: Seed of the noise.

    Returns:
        (N, 3) world points (m); N may be 0 when the camera misses the object.
    """
    o3d = _o3d()
    size = _check_shape(shape, size)
    oMo = np.asarray(oMo, dtype=float)
    eye = np.asarray(camera, dtype=float).reshape(3)
    target = oMo[:3, 3]
    width, height = (int(v) for v in resolution)
    fwd = target - eye
    dist = np.linalg.norm(fwd)
    if dist < 1e-9:
        raise CloudError(PRIMITIVE, "object.scan.camera", "a camera away from the object centre")
    fwd /= dist
    up = np.array([0.0, 0.0, 1.0])
    if abs(fwd @ up) > 0.999:  # looking straight down/up: image up along world x
        up = np.array([1.0, 0.0, 0.0])
    right = np.cross(fwd, up)
    right /= np.linalg.norm(right)
    down = np.cross(fwd, right)
    f = 0.5 * width / np.tan(np.radians(FOV_DEG) / 2)  # focal length (pixels)
    u = (np.arange(width) + 0.5 - 0.5 * width) / f
    v = (np.arange(height) + 0.5 - 0.5 * height) / f
    uu, vv = np.meshgrid(u, v)
    dirs = fwd + uu.reshape(-1, 1) * right + vv.reshape(-1, 1) * down
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(_primitive_mesh(shape, size, oMo)))
    rays = np.hstack([np.broadcast_to(eye, dirs.shape), dirs]).astype(np.float32)
    t_hit = scene.cast_rays(o3d.core.Tensor(rays), nthreads=1)["t_hit"].numpy().astype(float)
    hit = np.isfinite(t_hit)
    rng = np.random.default_rng(seed)
    t = t_hit[hit] + rng.normal(0.0, noise, hit.sum()) if noise > 0 else t_hit[hit]
    pts = eye + t[:, None] * dirs[hit]
    log.debug("scan of %s from %s: %d of %d rays hit", shape, eye, len(pts), len(dirs))
    return pts


def _grid(length: float, step: float) -> np.ndarray:
    """Points from -length/2 to length/2 inclusive, spacing at most ``step``."""
    n = int(np.ceil(length / step - 1e-9)) + 1
    return np.linspace(-0.5 * length, 0.5 * length, n)


def lattice_surface(shape: str, size, oMo: np.ndarray, step: float = 0.002) -> np.ndarray:
    """The full surface of a box or cylinder sampled on a regular lattice.

    Box: the six faces, each an inclusive grid of spacing at most ``step``
    (edges and corners appear once). Cylinder: the side on rings of spacing at
    most ``step`` in angle (arc length) and height, the two caps on the square
    grid of spacing ``step`` clipped to the disc.

    Args:
        shape: ``box`` or ``cylinder``.
        size: Box ``(x, y, z)`` extents or cylinder ``(radius, height)`` (m).
        oMo: 4x4 world pose of the primitive's centre.
        step: Lattice spacing (m).

    Returns:
        (N, 3) world points (m).
    """
    size = _check_shape(shape, size)
    if shape == "box":
        gx, gy, gz = (_grid(s, step) for s in size)
        hx, hy, hz = 0.5 * np.asarray(size)
        faces = []
        for a, b, fixed_axis, h in (
            (gy, gz, 0, hx),
            (gx[1:-1], gz, 1, hy),
            (gx[1:-1], gy[1:-1], 2, hz),
        ):
            A, B = np.meshgrid(a, b, indexing="ij")
            A, B = A.ravel(), B.ravel()
            for sign in (-1.0, 1.0):
                cols = [A, B]
                cols.insert(fixed_axis, np.full_like(A, sign * h))
                faces.append(np.column_stack(cols))
        body = np.vstack(faces)
    else:
        r, h = size
        n_theta = max(8, int(np.ceil(2 * np.pi * r / step)))
        theta = 2 * np.pi * np.arange(n_theta) / n_theta
        T, Z = np.meshgrid(theta, _grid(h, step), indexing="ij")
        side = np.column_stack([r * np.cos(T.ravel()), r * np.sin(T.ravel()), Z.ravel()])
        g = np.arange(-np.floor(r / step), np.floor(r / step) + 1) * step
        X, Y = np.meshgrid(g, g, indexing="ij")
        inside = X**2 + Y**2 < (r - 0.25 * step) ** 2
        disc = np.column_stack([X[inside], Y[inside]])
        caps = [np.column_stack([disc, np.full(len(disc), s * h / 2)]) for s in (-1.0, 1.0)]
        body = np.vstack([side, *caps])
    return transform_points(body, np.asarray(oMo, dtype=float))


# ------------------------------------------------------------------------------ cleaning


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
        (M, 3) the kept points, in their original order.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    o3d = _o3d()
    kept = points
    for _ in range(passes):
        if len(kept) <= nb_neighbors:
            break
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(kept))
        _, index = pcd.remove_statistical_outlier(nb_neighbors=nb_neighbors, std_ratio=std_ratio)
        if len(index) == len(kept):
            break
        kept = kept[np.sort(np.asarray(index, dtype=int))]
    log.debug("outlier removal kept %d of %d points", len(kept), len(points))
    return kept.copy() if kept is points else kept


# ------------------------------------------------------------------- 2-D hull and calipers


def convex_hull_2d(xy: np.ndarray) -> np.ndarray:
    """Convex hull of planar points (Andrew's monotone chain).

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


# ----------------------------------------------------------------------------- the object


def build_object(
    spec: ObjectSpec, table_height: float | None, key_path: str = "object"
) -> ObjectModel:
    """Build the object model of a plan's ``object`` section.

    * box/cylinder without ``scan``: the full surface on a 2 mm lattice at
      ``spec.pose``; the box keeps the primitive's own frame (extents = size,
      or ``(2r, 2r, h)`` for a cylinder);
    * box/cylinder with ``scan``: the synthetic partial scan, then as a cloud;
    * ``cloud``: the file, loaded.

    Clouds lose their outliers (:func:`remove_outliers`) and get a fitted box
    (:func:`fit_bounding_box`).

    Args:
        spec: The object section.
        table_height: World z of the table (m); None: the bottom of the object's box.
        key_path: Key path of the object section (for error messages).

    Returns:
        The object model at g1.

    Raises:
        CloudError: The cloud cannot be loaded, or fewer than :data:`MIN_POINTS`
            points remain after outlier removal.
    """
    t0 = time.perf_counter()
    if spec.shape == "cloud":
        where, file = f"{key_path}.cloud", spec.cloud
        raw = load_cloud(spec.cloud, where)
        source = f"file:{spec.cloud}"
    elif spec.scan is None:
        oMo = spec.pose.matrix() if spec.pose is not None else np.eye(4)
        pts = lattice_surface(spec.shape, spec.size, oMo)
        box = BoundingBox(oMb=oMo, extents=primitive_extents(spec.shape, spec.size))
        th = box.bottom if table_height is None else float(table_height)
        return ObjectModel(
            pts, box, th, f"lattice:{spec.shape}", len(pts), time.perf_counter() - t0
        )
    else:
        where, file = f"{key_path}.scan", "<synthetic scan>"
        oMo = spec.pose.matrix() if spec.pose is not None else np.eye(4)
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
