"""Benchmark of the MuJoCo physics check (regrasp_exec.physics.simulate) against real time.

Plans a shipped plan once (default plans/cheezit_pivot3.yaml), then simulates its
trajectory ``--runs`` times, each a fresh model build (URDF, meshes, compile) and a
1 kHz run of the whole trajectory with the computed-torque arm and the contacts. It
prints the model build time and, per run, the simulated time, the wall time
(``time.perf_counter``, model build and verdict included), the process's CPU time
(``time.process_time``: what the wall time is on an idle machine, where other processes do
not share the cores) and both real-time factors (simulated time over each), then the medians.
The target (issue 28) is at least 10x real time on the 2-core machine.

Usage: ``.venv/bin/python tools/bench_simulate.py [PLAN] [--runs 5]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("plan", nargs="?", type=Path, default=REPO / "plans" / "cheezit_pivot3.yaml")
    ap.add_argument("--runs", type=int, default=5, help="timed simulations")
    args = ap.parse_args(argv)

    import mujoco

    from regrasp_exec.executive import RunOptions, run_plan
    from regrasp_exec.physics.sim_model import build_model
    from regrasp_exec.physics.simulate import simulate

    result = run_plan(args.plan, RunOptions())
    if result.trajectory is None:
        print(f"{args.plan}: no feasible motion to simulate")
        return 1
    rep, plan = result.report, result.plan
    fr = plan.environment.friction
    t0 = time.perf_counter()
    build_model(plan.robot, plan.robot_base.matrix(), rep["table_height"],
                rep["object"]["box_extents"], result.trajectory["object_pose"][0],
                rep["object"]["mass"], fr.gripper, fr.table)
    print(f"MuJoCo {mujoco.__version__}; model build {1e3 * (time.perf_counter() - t0):.1f} ms")
    factors, cpu_factors = [], []
    for k in range(args.runs):
        t0, c0 = time.perf_counter(), time.process_time()
        sim = simulate(rep, result.trajectory, plan=plan)
        total, cpu = time.perf_counter() - t0, time.process_time() - c0
        span = float(sim.t[-1] - sim.t[0])
        factors.append(span / total)
        cpu_factors.append(span / cpu)
        print(f"run {k}: {span:.2f} s simulated ({len(sim.t)} steps of 1 ms) in {total:.3f} s "
              f"wall ({sim.wall_time_s:.3f} s stepping), {cpu:.3f} s of CPU: {factors[-1]:.1f}x "
              f"real time by the wall clock, {cpu_factors[-1]:.1f}x by this process's CPU time; "
              f"ok {sim.ok}, max slip {1e3 * sim.max_slip_m:.2f} mm, TCP tracking "
              f"{1e3 * sim.tracking_error_m:.3f} mm")
    print(f"{result.plan.name}: median {statistics.median(factors):.1f}x real time (wall clock, "
          f"model and verdict included), {statistics.median(cpu_factors):.1f}x by CPU time, "
          f"over {args.runs} runs; target 10x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
