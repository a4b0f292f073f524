"""Time the geometry stage on a 2 M-point cloud: the real CheezIt scan, densified.

The scan (``plans/data/partial_point_cloud/cheezit_cracker_box.ply``) loses its outliers
first (2236 of 2436 points are kept): densified, a stray point would no longer be alone,
and no filter could tell it from the surface. Then 2 000 000 points are drawn on the
segments between each kept point and its 8 nearest neighbours, plus N(0, 0.3 mm) noise
(a 48 MB ``.npy``): the same surface, 900 times denser. The plan is
``tests/plans/real_cheezit_pivot3.yaml`` on that cloud. Each variant runs
``regrasp_exec.executive.run_plan(..., RunOptions(motion=False))`` in a fresh process
that has imported open3d first (its import, about 1 s, is not geometry), and prints the
``geometry`` time (load, non-finite points, voxel grid, outliers, box, segments,
candidates), the peak memory of the process, and how far the box is from the box of the
scan (centre and extents, mm; axes, deg).

Variants: the default (``object.voxel`` unset: 3 mm above 100 000 points) and, with
``--baseline``, ``voxel: 0`` (no downsampling: the path before the voxel grid existed).

Usage: ``.venv/bin/python tools/bench_geometry.py [--baseline] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
SCAN = REPO / "plans" / "data" / "partial_point_cloud" / "cheezit_cracker_box.ply"
PLAN = REPO / "tests" / "plans" / "real_cheezit_pivot3.yaml"
N_POINTS = 2_000_000
NEIGHBOURS = 8
NOISE = 0.0003  # m


def densify(pts: np.ndarray, out: Path, seed: int = 0) -> int:
    """Write ``N_POINTS`` points on the segments between neighbouring points of ``pts`` to
    ``out`` (.npy); returns their number."""
    import open3d as o3d

    tree = o3d.geometry.KDTreeFlann(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)))
    nbr = np.array([np.asarray(tree.search_knn_vector_3d(p, NEIGHBOURS + 1)[1])[1:]
                    for p in pts])
    rng = np.random.default_rng(seed)
    i = rng.integers(0, len(pts), N_POINTS)
    j = nbr[i, rng.integers(0, NEIGHBOURS, N_POINTS)]
    t = rng.uniform(0.0, 1.0, (N_POINTS, 1))
    dense = (1 - t) * pts[i] + t * pts[j] + rng.normal(0.0, NOISE, (N_POINTS, 3))
    np.save(out, dense)
    return len(dense)


def one(plan: Path, repeat: int) -> dict:
    """Run the plan ``repeat`` times in this process; the geometry times and the box."""
    import resource

    import open3d  # noqa: F401  (imported before the clock starts)

    from regrasp_exec.executive import RunOptions, run_plan

    times = []
    for _ in range(repeat):
        run = run_plan(plan, RunOptions(motion=False))
        times.append(run.timings["geometry"])
    obj = run.stages.obj
    return {"geometry_s": times, "box_pose": obj.box.oMb.tolist(),
            "extents": obj.box.extents.tolist(), "points_kept": len(obj.points_world),
            "segmentation": obj.segmentation, "alpha": run.report["alpha"],
            "partition": run.report["partition"],
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def _child(plan: Path, repeat: int) -> dict:
    r = subprocess.run([sys.executable, __file__, "--one", str(plan), "--repeat", str(repeat)],
                       capture_output=True, text=True, check=True, cwd=REPO)
    return json.loads(r.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", action="store_true", help="also time voxel: 0")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--one", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(one(args.one, args.repeat)))
        return 0
    from regrasp_exec.perception.point_cloud import fit_bounding_box, load_cloud, remove_outliers

    kept = remove_outliers(load_cloud(SCAN))
    ref = fit_bounding_box(kept)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        n = densify(kept, tmp / "dense.npy")
        plan = yaml.safe_load(PLAN.read_text())
        variants = {"default (voxel 3 mm)": {}}
        if args.baseline:
            variants["voxel: 0 (no downsampling)"] = {"voxel": 0.0}
        clean = _child(PLAN, 1)
        print(f"{n} points; the scan itself: alpha {clean['alpha']} partition {clean['partition']}, "
              f"geometry {clean['geometry_s'][0]:.3f} s, peak RSS {clean['peak_rss_mb']:.0f} MB")
        for name, extra in variants.items():
            plan["object"] = {"shape": "cloud", "cloud": str(tmp / "dense.npy"),
                              "mass": plan["object"]["mass"], **extra}
            path = tmp / "plan.yaml"
            path.write_text(yaml.safe_dump(plan))
            res = _child(path, args.repeat if not extra else 1)
            M = np.array(res["box_pose"])
            d_centre = 1000 * np.abs(M[:3, 3] - ref.oMb[:3, 3]).max()
            d_ext = 1000 * np.abs(np.array(res["extents"]) - ref.extents).max()
            c = (np.trace(M[:3, :3].T @ ref.oMb[:3, :3]) - 1) / 2
            d_rot = np.degrees(np.arccos(np.clip(c, -1, 1)))
            t = res["geometry_s"]
            print(f"{name}: geometry {min(t):.3f} s (best of {len(t)}; all "
                  f"{', '.join(f'{x:.3f}' for x in t)}), peak RSS {res['peak_rss_mb']:.0f} MB, "
                  f"{res['segmentation']['after_voxel']} points after the voxel grid, "
                  f"{res['points_kept']} kept; box vs the scan's: centre {d_centre:.2f} mm, "
                  f"extents {d_ext:.2f} mm, axes {d_rot:.2f} deg; alpha {res['alpha']} "
                  f"partition {res['partition']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
