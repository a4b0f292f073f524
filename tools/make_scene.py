"""Synthetic raw depth-camera scenes: a table top, the object and clutter, seen from a camera.

Ray casting (open3d, :mod:`regrasp_exec.perception.camera`) of triangle meshes: the table top
(a 1.2 x 1.0 x 0.03 m slab whose top is the table plane), the object (a box or a
cylinder) and other boxes, with range noise along the rays. The result is what a
depth camera gives: a depth image (m, 0 = no depth) and the organized cloud in the
camera frame (NaN where there is no depth), plus which mesh each pixel sees.

The tests (``tests/perception/test_scene.py``) build their scenes with :func:`raw_scene`; run as a
script it writes the example of ``plans/camera_cheezit_pivot3.yaml``:
``plans/data/camera_scene/depth.png`` (16-bit, millimetres) and ``rgb.png`` (each
mesh in its own colour), from a camera across the table from the robot.

Usage: ``.venv/bin/python tools/make_scene.py [--out plans/data/camera_scene]``
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from regrasp_exec.perception import camera
from regrasp_exec.perception.point_cloud import primitive_mesh
from regrasp_exec.plan.parse import PoseSpec, matrix_to_rpy

REPO = Path(__file__).resolve().parents[1]
TABLE_SIZE = (1.2, 1.0, 0.03)
TABLE_CENTRE = (0.55, 0.0)
#: Colours of the RGB image: table, object, then each other box (8-bit RGB).
COLOURS = ((150, 120, 90), (200, 40, 30), (40, 90, 200), (60, 160, 70), (220, 190, 40))


def pose(xyz, yaw_deg: float = 0.0) -> np.ndarray:
    """A 4x4 pose at ``xyz`` turned by ``yaw_deg`` about world z."""
    return PoseSpec(tuple(float(v) for v in xyz), (0.0, 0.0, float(np.radians(yaw_deg)))).matrix()


@dataclass(frozen=True)
class Scene:
    """A table top at ``table_height`` with the object and other boxes on it.

    Attributes:
        shape, size, oMobj: The object (``box`` sizes [x, y, z], ``cylinder`` [r, h]).
        clutter: ``(size [x, y, z], oMb)`` of each other box.
        table_height: z of the table top (m).
    """

    shape: str
    size: tuple
    oMobj: np.ndarray
    clutter: tuple = field(default_factory=tuple)
    table_height: float = 0.0

    def meshes(self) -> list:
        """The table, the object, then the other boxes (the order of the mesh indices)."""
        th = self.table_height
        slab = pose((*TABLE_CENTRE, th - TABLE_SIZE[2] / 2))
        out = [primitive_mesh("box", TABLE_SIZE, slab),
               primitive_mesh(self.shape, self.size, self.oMobj)]
        out += [primitive_mesh("box", s, M) for s, M in self.clutter]
        return out


@dataclass(frozen=True, eq=False)
class RawScene:
    """What the camera sees: ``depth`` (H, W) m; ``mesh`` (H, W) index of the mesh seen
    (-1 none); ``points_cam`` (H*W, 3) organized camera-frame cloud (NaN: no depth)."""

    oMcam: np.ndarray
    intr: camera.Intrinsics
    depth: np.ndarray
    mesh: np.ndarray
    points_cam: np.ndarray

    def rgb(self) -> np.ndarray:
        """(H, W, 3) uint8: each mesh in its colour of :data:`COLOURS`, black where none."""
        img = np.zeros((*self.mesh.shape, 3), np.uint8)
        for i in range(self.mesh.max() + 1):
            img[self.mesh == i] = COLOURS[i % len(COLOURS)]
        return img


def raw_scene(scene: Scene, eye, target, resolution=(320, 240), noise: float = 0.001,
              seed: int = 0, fov_deg: float = 60.0) -> RawScene:
    """Ray-cast ``scene`` from a camera at ``eye`` looking at ``target`` (world, m)."""
    oMcam = camera.look_at(eye, target)
    intr = camera.Intrinsics.from_fov(*resolution, fov_deg=fov_deg)
    depth, mesh = camera.render_depth(scene.meshes(), oMcam, intr, noise, seed)
    return RawScene(oMcam, intr, depth, mesh, camera.backproject(depth, intr))


def object_scan(scene: Scene, eye, target, resolution=(320, 240), noise: float = 0.001,
                seed: int = 0, fov_deg: float = 60.0) -> np.ndarray:
    """The clean scan: the same camera seeing the object alone (world points, m)."""
    oMcam = camera.look_at(eye, target)
    intr = camera.Intrinsics.from_fov(*resolution, fov_deg=fov_deg)
    depth, _ = camera.render_depth([primitive_mesh(scene.shape, scene.size, scene.oMobj)],
                                   oMcam, intr, noise, seed)
    pts = camera.backproject(depth, intr)
    pts = pts[np.isfinite(pts).all(axis=1)]
    return pts @ oMcam[:3, :3].T + oMcam[:3, 3]


#: The example scene: the CheezIt box of plans/cheezit_pivot3.yaml and two other boxes.
EXAMPLE = Scene(
    "box", (0.158, 0.06, 0.21), pose((0.50, -0.15, 0.105), 90.0),
    clutter=(((0.10, 0.08, 0.12), pose((0.68, -0.32, 0.06), 25.0)),
             ((0.09, 0.09, 0.07), pose((0.66, 0.08, 0.035), -10.0))),
)
EXAMPLE_EYE = (1.05, 0.20, 0.62)
EXAMPLE_TARGET = (0.50, -0.15, 0.08)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "plans" / "data" / "camera_scene")
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args(argv)
    raw = raw_scene(EXAMPLE, EXAMPLE_EYE, EXAMPLE_TARGET, (320, 240), 0.0015, args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    camera.write_depth_png(args.out / "depth.png", raw.depth, 1000.0)
    import open3d as o3d

    o3d.io.write_image(str(args.out / "rgb.png"), o3d.geometry.Image(raw.rgb()))
    i, M = raw.intr, raw.oMcam
    rpy = np.degrees(matrix_to_rpy(M[:3, :3]))
    print(f"depth_image: {{fx: {i.fx:.4f}, fy: {i.fy:.4f}, cx: {i.cx}, cy: {i.cy}}}\n"
          f"camera_pose: {{xyz: {np.round(M[:3, 3], 4).tolist()}, "
          f"rpy_deg: {np.round(rpy, 4).tolist()}}}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
