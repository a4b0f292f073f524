"""Primitives (box, cylinder): extents, triangle meshes, synthetic scans and lattice surfaces.

A plan's ``box`` or ``cylinder`` object is either its full surface on a regular
lattice (:func:`lattice_surface`) or a synthetic partial scan ray cast from a
pinhole camera (:func:`synthesize_scan`, :mod:`camera`); :func:`primitive_mesh` is
also what the synthetic raw scenes of ``tools/make_scene.py`` are made of.
:mod:`point_cloud` re-exports these functions.
"""

from __future__ import annotations

import logging

import numpy as np

from ..exceptions import CloudError
from . import camera as camera_mod
from .bounding_box import transform_points

__all__ = ["PRIMITIVE", "lattice_surface", "primitive_extents", "primitive_mesh",
           "synthesize_scan"]

log = logging.getLogger(__name__)

PRIMITIVE = "<primitive>"
"""The ``file`` of errors about a primitive's arguments."""


def _o3d():
    import open3d

    return open3d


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


def primitive_mesh(shape: str, size, oMo: np.ndarray):
    """The open3d triangle mesh of a box or cylinder (size as :func:`lattice_surface`)
    centred at the pose ``oMo`` (ray-cast by the scans and the synthetic scenes)."""
    o3d = _o3d()
    size = _check_shape(shape, size)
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
    the image; 60 deg horizontal field of view, square pixels: :mod:`camera`). One
    ray per pixel is cast against the primitive's triangle mesh with open3d's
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
    size = _check_shape(shape, size)
    oMo = np.asarray(oMo, dtype=float)
    try:
        oMcam = camera_mod.look_at(camera, oMo[:3, 3])
    except ValueError:
        raise CloudError(
            PRIMITIVE, "object.scan.camera", "a camera away from the object centre"
        ) from None
    eye, dirs = camera_mod.camera_rays(oMcam, camera_mod.Intrinsics.from_fov(*resolution))
    t_hit = camera_mod.raycast([primitive_mesh(shape, size, oMo)], eye, dirs)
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
