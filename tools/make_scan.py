"""Write ``plans/data/ritz_scan.ply``: a synthetic partial scan of a Ritz-like cracker box.

The box (0.19 x 0.05 x 0.14 m) stands upright on the table (z = 0) at about
(0.52, -0.05, 0.07) with a yaw of 20 deg; the camera sits where an eye-in-hand
RealSense would, at (0.30, 0.35, 0.55), looking at the box. Noise like a real
RGB-D scan: 1.5 mm range noise along the rays plus ~2% stray points ("flying
pixels" shifted 2-15 cm along their ray, and a few scattered in the camera's
view of the box). Seeded: the same file every run. Binary PLY, float32.

Usage: ``.venv/bin/python tools/make_scan.py [--out plans/data/ritz_scan.ply] [--seed 7]``
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from regrasp_exec.perception.point_cloud import synthesize_scan
from regrasp_exec.plan.parse import PoseSpec

REPO = Path(__file__).resolve().parents[1]
SIZE = (0.19, 0.05, 0.14)
POSE = PoseSpec(xyz=(0.52, -0.05, 0.07), rpy=(0.0, 0.0, np.radians(20.0)))
CAMERA = (0.30, 0.35, 0.55)
RESOLUTION = (320, 240)
NOISE = 0.0015
STRAY_FRACTION = 0.02


def make_scan(seed: int = 7) -> np.ndarray:
    """The noisy scan with stray points, (N, 3) float32 world points (m)."""
    rng = np.random.default_rng(seed)
    oMo = POSE.matrix()
    pts = synthesize_scan("box", SIZE, oMo, CAMERA, RESOLUTION, NOISE, seed)
    n_stray = int(round(STRAY_FRACTION * len(pts)))
    eye = np.asarray(CAMERA)
    # flying pixels: 3/4 of the strays, moved along their ray
    n_fly = (3 * n_stray) // 4
    idx = rng.choice(len(pts), n_fly, replace=False)
    rays = pts[idx] - eye
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    shift = rng.uniform(0.02, 0.15, n_fly) * rng.choice([-1.0, 1.0], n_fly)
    fly = pts[idx] + shift[:, None] * rays
    # scattered: uniform in a 0.4 m cube around the box, above the table
    lo = oMo[:3, 3] - 0.2
    lo[2] = 0.0
    scatter = rng.uniform(lo, lo + 0.4, (n_stray - n_fly, 3))
    cloud = np.vstack([pts, fly, scatter])
    return cloud[rng.permutation(len(cloud))].astype(np.float32)


def write_ply(path: Path, points: np.ndarray) -> None:
    """Write a binary little-endian PLY with float32 x, y, z vertices."""
    points = np.ascontiguousarray(points, dtype="<f4")
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        "comment synthetic partial scan of a Ritz-like cracker box, tools/make_scan.py\n"
        f"element vertex {len(points)}\nproperty float x\nproperty float y\nproperty float z\n"
        "end_header\n"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(header.encode("ascii") + points.tobytes())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "plans" / "data" / "ritz_scan.ply")
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args(argv)
    cloud = make_scan(args.seed)
    write_ply(args.out, cloud)
    print(f"wrote {args.out} ({len(cloud)} points, {args.out.stat().st_size} bytes)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
