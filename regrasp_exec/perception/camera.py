"""Pinhole depth cameras: rays, ray casting, depth images and their clouds.

The camera frame is open3d's (and OpenCV's): x to the right of the image, y down,
z forward along the optical axis. ``oMcam`` places the camera in the world (the
robot base frame). A pixel ``(u, v)`` (column, row, integers; pixel centres) sees
along the camera-frame direction ``((u - cx) / fx, (v - cy) / fy, 1)``, the
formula open3d's ``create_from_depth_image`` inverts. A depth image holds the z of
each hit in the camera frame (not the range along the ray); 0 means no depth.

Used by :func:`point_cloud.synthesize_scan` (a scan of one primitive), by the
synthetic raw scenes of the tests and tools (a table, the object, clutter), and by
the ``object.depth_image`` input of a plan (:func:`depth_image_points`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..exceptions import CloudError

__all__ = [
    "FOV_DEG",
    "Intrinsics",
    "backproject",
    "camera_rays",
    "depth_image_points",
    "look_at",
    "ray_depth",
    "raycast",
    "read_png",
    "render_depth",
    "write_depth_png",
]

log = logging.getLogger(__name__)

FOV_DEG = 60.0
"""Horizontal field of view of :meth:`Intrinsics.from_fov` (deg): the synthetic scans' camera."""

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _o3d():
    import open3d

    return open3d


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of an image of ``width`` x ``height`` pixels (focal lengths and
    principal point in pixels)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_fov(cls, width: int, height: int, fov_deg: float = FOV_DEG) -> Intrinsics:
        """Square pixels, ``fov_deg`` across the width, principal point at the image centre."""
        f = 0.5 * width / np.tan(np.radians(fov_deg) / 2)
        return cls(int(width), int(height), f, f, 0.5 * width - 0.5, 0.5 * height - 0.5)

    def o3d(self):
        """The same as an ``open3d.camera.PinholeCameraIntrinsic``."""
        return _o3d().camera.PinholeCameraIntrinsic(
            self.width, self.height, self.fx, self.fy, self.cx, self.cy
        )


def look_at(eye, target) -> np.ndarray:
    """``oMcam`` of a camera at ``eye`` whose optical axis points at ``target``.

    World z is up in the image (image y = down is as close to world -z as it can be);
    looking straight down or up, image up is world x.
    """
    eye = np.asarray(eye, dtype=float).reshape(3)
    fwd = np.asarray(target, dtype=float).reshape(3) - eye
    dist = np.linalg.norm(fwd)
    if dist < 1e-9:
        raise ValueError("the camera must not sit on its target")
    fwd /= dist
    up = np.array([0.0, 0.0, 1.0])
    if abs(fwd @ up) > 0.999:
        up = np.array([1.0, 0.0, 0.0])
    right = np.cross(fwd, up)
    right /= np.linalg.norm(right)
    down = np.cross(fwd, right)
    oMcam = np.eye(4)
    oMcam[:3, :3] = np.column_stack([right, down, fwd])
    oMcam[:3, 3] = eye
    return oMcam


def _pixel_dirs(intr: Intrinsics) -> np.ndarray:
    """(H*W, 3) camera-frame directions with z = 1, row-major (v slowest)."""
    u = (np.arange(intr.width) - intr.cx) / intr.fx
    v = (np.arange(intr.height) - intr.cy) / intr.fy
    uu, vv = np.meshgrid(u, v)
    return np.column_stack([uu.ravel(), vv.ravel(), np.ones(uu.size)])


def camera_rays(oMcam: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """The camera centre (3,) and the unit world direction of each pixel's ray (H*W, 3)."""
    dirs = _pixel_dirs(intr) @ np.asarray(oMcam, dtype=float)[:3, :3].T
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    return np.asarray(oMcam, dtype=float)[:3, 3].copy(), dirs


def raycast(meshes, origin: np.ndarray, dirs: np.ndarray, ids: bool = False):
    """Distance along each unit ray to the first hit on ``meshes`` (inf: no hit).

    Args:
        meshes: open3d legacy ``TriangleMesh`` es, in the world.
        origin: (3,) common origin of the rays.
        dirs: (M, 3) unit directions.
        ids: Also return which mesh each ray hit (index into ``meshes``, -1: none).
    """
    o3d = _o3d()
    scene = o3d.t.geometry.RaycastingScene()
    for mesh in meshes:
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    rays = np.hstack([np.broadcast_to(origin, dirs.shape), dirs]).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays), nthreads=1)
    t = hit["t_hit"].numpy().astype(float)
    if not ids:
        return t
    gid = hit["geometry_ids"].numpy().astype(np.int64)
    return t, np.where(np.isfinite(t), gid, -1)


def ray_depth(t: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """(H, W) depth image (camera z, m; 0 where ``t`` is not finite) of the ranges ``t``
    (H*W,) along the unit rays of :func:`camera_rays`."""
    d = _pixel_dirs(intr)
    z = np.where(np.isfinite(t), t / np.linalg.norm(d, axis=1), 0.0)
    return z.reshape(intr.height, intr.width)


def render_depth(meshes, oMcam: np.ndarray, intr: Intrinsics, noise: float = 0.0,
                 seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """What a camera at ``oMcam`` sees of ``meshes``: ``(depth (H, W) m, 0 = no hit;
    mesh (H, W) index into meshes of each pixel's hit, -1 = none)``.

    Each hit moves along its ray by N(0, ``noise``) (range noise), as in
    :func:`point_cloud.synthesize_scan`.
    """
    origin, dirs = camera_rays(oMcam, intr)
    t, gid = raycast(meshes, origin, dirs, ids=True)
    hit = np.isfinite(t)
    if noise > 0:
        t[hit] += np.random.default_rng(seed).normal(0.0, noise, int(hit.sum()))
    return ray_depth(t, intr), gid.reshape(intr.height, intr.width)


def backproject(depth: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """The organized camera-frame cloud (H*W, 3) of a depth image (m): NaN where depth is 0,
    the way ROS / PCL organized clouds mark invalid pixels."""
    z = np.asarray(depth, dtype=float).reshape(-1)
    pts = _pixel_dirs(intr) * z[:, None]
    pts[~(z > 0)] = np.nan
    return pts


def write_depth_png(path: str | Path, depth: np.ndarray, depth_scale: float = 1000.0) -> Path:
    """Write a depth image (m) as a 16-bit PNG of ``round(depth * depth_scale)`` (0 = no depth)."""
    raw = np.round(np.nan_to_num(np.asarray(depth, dtype=float), nan=0.0) * depth_scale)
    raw = np.clip(raw, 0, 65535).astype(np.uint16)
    path = Path(path)
    if not _o3d().io.write_image(str(path), _o3d().geometry.Image(np.ascontiguousarray(raw))):
        raise OSError(f"could not write {path}")
    return path


def read_png(path: Path, key_path: str, what: str) -> np.ndarray:
    """The pixels of a PNG file (open3d), or a :class:`CloudError` naming ``key_path``."""
    path = Path(path)
    if not path.is_file():
        raise CloudError(path, key_path, f"an existing {what}")
    with path.open("rb") as fh:
        if fh.read(8) != PNG_MAGIC:
            raise CloudError(path, key_path, f"a PNG file ({what})")
    o3d = _o3d()
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        img = o3d.io.read_image(str(path))
    if img.is_empty():
        raise CloudError(path, key_path, f"a readable PNG file ({what})")
    return np.asarray(img)


def depth_image_points(spec, key_path: str = "object.depth_image"):
    """The camera-frame cloud of a plan's ``object.depth_image`` (open3d
    ``create_from_depth_image``, or ``create_from_rgbd_image`` with the RGB image).

    Args:
        spec: A :class:`plan.DepthImageSpec` (path, fx, fy, cx, cy, depth_scale, rgb).
        key_path: Where the depth image was named (for error messages).

    Returns:
        ``(points (N, 3) camera frame (m), colors (N, 3) in [0, 1] or None, pixels)``:
        the valid-depth pixels only; ``pixels`` = width x height.

    Raises:
        CloudError: Not a 16-bit single-channel PNG, an RGB image of another size, or
            no pixel with depth.
    """
    o3d = _o3d()
    kp = f"{key_path}.path"
    raw = read_png(spec.path, kp, "16-bit depth image")
    if raw.dtype != np.uint16 or raw.ndim != 2:
        bits = 8 * raw.dtype.itemsize
        chans = 1 if raw.ndim == 2 else raw.shape[2]
        raise CloudError(spec.path, kp, "a 16-bit single-channel PNG depth image",
                         f"{bits}-bit, {chans} channel(s)")
    height, width = raw.shape
    intr = Intrinsics(width, height, spec.fx, spec.fy, spec.cx, spec.cy)
    depth = o3d.geometry.Image(np.ascontiguousarray(raw))
    trunc = 65536.0 / spec.depth_scale + 1.0  # keep every depth the PNG can hold
    colors = None
    if spec.rgb is not None:
        rgb = read_png(spec.rgb, f"{key_path}.rgb", "8-bit RGB image")
        if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] not in (3, 4):
            raise CloudError(spec.rgb, f"{key_path}.rgb", "an 8-bit RGB PNG image",
                             f"{raw.dtype}, shape {rgb.shape}")
        if rgb.shape[:2] != raw.shape:
            raise CloudError(spec.rgb, f"{key_path}.rgb",
                             f"an RGB image of the depth image's size {width} x {height}",
                             f"{rgb.shape[1]} x {rgb.shape[0]}")
        color = o3d.geometry.Image(np.ascontiguousarray(rgb[:, :, :3]))
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            color, depth, depth_scale=spec.depth_scale, depth_trunc=trunc,
            convert_rgb_to_intensity=False)
        pcd = o3d.geometry.PointCloud.create_from_rgbd_image(rgbd, intr.o3d())
        colors = np.asarray(pcd.colors, dtype=float)
    else:
        pcd = o3d.geometry.PointCloud.create_from_depth_image(
            depth, intr.o3d(), depth_scale=spec.depth_scale, depth_trunc=trunc)
    pts = np.asarray(pcd.points, dtype=float)
    if len(pts) == 0:
        raise CloudError(spec.path, kp, "a depth image with some valid (non-zero) depth",
                         f"0 of {width * height} pixels")
    log.debug("depth image %s: %d of %d pixels with depth", spec.path, len(pts), width * height)
    return pts, colors, width * height

