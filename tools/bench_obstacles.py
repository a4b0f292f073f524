"""Benchmark: what obstacles cost a run (plans/cheezit_pivot3.yaml with and without 5).

The plan as shipped, and the same plan with five obstacles around the object that
neither its motion nor (as it happens) the motion planned without them runs into (two
boxes and a cylinder of plans/cell_cheezit_pivot3.yaml's kinds, another box and
cylinder), are run in turn (A B A B ...), each ``run_plan`` in this process after one
warm-up of each; the wall and CPU seconds (``time.perf_counter``, ``time.process_time``)
of each run and the ratio of each pair are printed as min / median / max. Quote the
median; on a shared machine the spread says how noisy it was.

Usage: ``.venv/bin/python tools/bench_obstacles.py [--runs 5] [--plan plans/cheezit_pivot3.yaml]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

OBSTACLES = [
    {"box": {"size": [0.06, 0.20, 0.18], "pose": {"xyz": [0.68, 0.05, 0.09],
                                                   "rpy_deg": [0, 0, 10]}}},
    {"cylinder": {"radius": 0.035, "height": 0.20, "pose": {"xyz": [0.36, -0.32, 0.10]}}},
    {"box": {"size": [0.08, 0.08, 0.12], "pose": {"xyz": [0.30, 0.38, 0.06]}}},
    {"cylinder": {"radius": 0.04, "height": 0.15, "pose": {"xyz": [0.66, -0.25, 0.075]}}},
    {"box": {"size": [0.10, 0.05, 0.08], "pose": {"xyz": [0.55, 0.48, 0.04],
                                                   "rpy_deg": [0, 0, 25]}}},
]


def cluttered(plan: Path, out_dir: Path) -> Path:
    """The plan with :data:`OBSTACLES` added, written to ``out_dir``."""
    data = yaml.safe_load(plan.read_text())
    data.setdefault("environment", {})["obstacles"] = OBSTACLES
    data["name"] = f"{data.get('name', plan.stem)}-5-obstacles"
    p = out_dir / f"{plan.stem}_5_obstacles.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def _stats(xs) -> str:
    return f"{min(xs):.3f} / {statistics.median(xs):.3f} / {max(xs):.3f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--plan", type=Path, default=REPO / "plans" / "cheezit_pivot3.yaml")
    args = ap.parse_args()
    from regrasp_exec.executive import run_plan

    with tempfile.TemporaryDirectory() as tmp:
        plans = {"none": args.plan, "5 obstacles": cluttered(args.plan, Path(tmp))}
        wall = {k: [] for k in plans}
        cpu = {k: [] for k in plans}
        for k, p in plans.items():  # warm-up (imports, caches), and both are feasible
            r = run_plan(p)
            print(f"{k}: feasible {r.feasible}, robot time "
                  f"{r.report['motion']['duration_s']:.2f} s, closest obstacle "
                  f"{(r.report['scene']['min_clearance'] or {}).get('distance')}")
        for _ in range(args.runs):
            for k, p in plans.items():
                t0, c0 = time.perf_counter(), time.process_time()
                run_plan(p)
                wall[k].append(time.perf_counter() - t0)
                cpu[k].append(time.process_time() - c0)
    for k in plans:
        print(f"{k:12s} wall s {_stats(wall[k])}   cpu s {_stats(cpu[k])}")
    print(f"{'ratio':12s} wall {_stats([a / b for a, b in zip(wall['5 obstacles'], wall['none'])])}"
          f"   cpu {_stats([a / b for a, b in zip(cpu['5 obstacles'], cpu['none'])])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
