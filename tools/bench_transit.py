"""Benchmark of the transit planner (regrasp_exec.motion.transit) on its hard case.

The Panda of robots/panda.yaml, a 0.2 x 0.2 x 1.0 m pillar standing on the table
at (0.5, 0, 0.5), the hand pointing down 5 cm above the table on either side of
it (y = -0.3 and +0.3 m): the straight joint line, the line through home and the
hover via points (1.1 m up, out of reach) all fail, so RRT-Connect plans. Each
run is a fresh ``plan_transit`` call with the same seed (the first includes
importing ompl and is reported apart); the free straight case is timed too.
Times are wall-clock (``time.perf_counter``).

Usage: ``.venv/bin/python tools/bench_transit.py [--runs 5] [--seeds 0,1,2,3,4]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

OPENING = 0.08


def _pose(p, R) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = p
    return M


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="timed runs per seed")
    ap.add_argument("--seeds", default="0", help="comma-separated RRT seeds")
    args = ap.parse_args(argv)

    from regrasp_exec.collision.check import build_scene, check_path, config_checker
    from regrasp_exec.kinematics.ik import IKSettings, solve_pose
    from regrasp_exec.kinematics.robots import load_robot
    from regrasp_exec.motion.transit import plan_transit
    from regrasp_exec.plan.parse import load_robot_spec
    from regrasp_exec.plan.screws import box_vertices

    spec = load_robot_spec(REPO / "robots" / "panda.yaml")
    robot = load_robot(spec)
    ext = np.array([0.2, 0.2, 1.0])
    scene = build_scene(robot, 0.0, box_vertices(np.eye(4), ext))
    oMobj = _pose([0.5, 0.0, 0.5], np.eye(3))
    top_z = float(box_vertices(oMobj, ext)[:, 2].max())
    margin = spec.clearance_margin
    down = np.diag([1.0, -1.0, -1.0])

    def config_at(p):
        q0 = np.array(spec.q_home)
        q0[0] = np.arctan2(p[1], p[0])
        sol = solve_pose(robot, _pose(p, down), q0[None], settings=IKSettings(n_random_seeds=0))
        assert sol.ok, sol.failure
        return sol.q

    def check(qs):
        return check_path(scene, np.asarray(qs), OPENING, oMobj, held=False,
                          object_table_allowed=True, phase="transit", margin=margin)

    fast = config_checker(scene, OPENING, oMobj, held=False, object_table_allowed=True,
                          margin=margin)
    qa, qb = config_at([0.5, -0.3, 0.05]), config_at([0.5, 0.3, 0.05])
    q_free = config_at([0.3, -0.2, 0.3])

    def plan(q0, q1, seed):
        return plan_transit(robot, check, q0, q1, q_home=np.array(spec.q_home), top_z=top_z,
                            opening=OPENING, seed=seed, check_config=fast)

    t0 = time.perf_counter()
    first = plan(qa, qb, 0)
    cold = time.perf_counter() - t0
    print(f"first call (imports ompl): {cold * 1e3:.0f} ms, method {first.method}")
    for a in first.attempts:
        print(f"  {a}")
    print(f"{'seed':>4} {'median ms':>10} {'min ms':>8} {'max ms':>8} {'checks':>7} "
          f"{'waypoints':>9} {'ok':>3}")
    for seed in (int(s) for s in args.seeds.split(",")):
        runs = [plan(qa, qb, seed) for _ in range(args.runs)]
        ts = [r.planning_time_s * 1e3 for r in runs]
        same = all(np.array_equal(r.q, runs[0].q) for r in runs)
        r = runs[0]
        print(f"{seed:>4} {statistics.median(ts):>10.1f} {min(ts):>8.1f} {max(ts):>8.1f} "
              f"{r.validity_checks:>7} {len(r.q):>9} {str(r.ok and same):>3}")
    ts = [plan(np.array(spec.q_home), q_free, 0).planning_time_s * 1e3 for _ in range(args.runs)]
    print(f"free straight line: median {statistics.median(ts):.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
