"""Benchmark the time laws on the paths of a real run, and the planning time of the run.

For every path the executive times in ``regrasp run PLAN`` (transit + approach, carry,
retreat; captured by wrapping ``retiming.retime_path``), this prints the robot time of

- ``topp``: the law the executive uses (retiming.retime_path, topp.time_optimal per piece);
- ``ruckig``: the earlier law (blended polyline, one ruckig profile of the arc length per
  piece, stops at sharp corners);
- ``ipopt`` (with ``--ipopt``): a CasADi/IPOPT minimum-time problem over the path parameter
  with the same velocity, acceleration and jerk limits, on a grid of ``--grid`` points per
  piece (constraints at the grid points only: a reference, slightly optimistic);

and the computation time of each. Then it runs the whole plan ``--runs`` times and prints the
median planning time (``timings.total`` of the report: what ``regrasp run`` spends before
writing its files), with ``regrasp run``'s default workers (2 on 2 or more cores) and with one,
interleaved, and the machine's speed meanwhile (10^7 Python additions).

    .venv/bin/python tools/bench_retiming.py plans/cheezit_pivot3.yaml --ipopt --runs 5

With ``--sweep OUT`` it instead runs the README's 48 trials (4 objects x 3 skeletons x 4
poses, seed 0) one after the other, writes each run into ``OUT/<trial>/``, re-checks every
feasible trajectory with ``tests/trajectory_check.py`` (every part, collisions at the
DENSE resolution: 1 mm / 0.005 rad) and prints the feasible count, the median robot time
and every failure:

    .venv/bin/python tools/bench_retiming.py --sweep /tmp/dense48
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from regrasp_exec.executive import RunOptions, run_plan  # noqa: E402
from regrasp_exec.plan.parse import load_plan  # noqa: E402
from regrasp_exec.timing import retiming, trajectory  # noqa: E402
from regrasp_exec.timing.topp import CubicPath  # noqa: E402


def capture(plan: str) -> tuple[list[dict], float]:
    """The paths (and breaks) the executive retimes in one run, and the run's robot time."""
    calls: list[dict] = []
    orig = retiming.retime_path

    def spy(q_path, v, a, j, dt=0.001, breaks=(), corner=retiming.CORNER_RAD, method="topp",
            **kw):
        calls.append({"q": np.array(q_path), "breaks": tuple(breaks), "corner": corner})
        return orig(q_path, v, a, j, dt, breaks=breaks, corner=corner, method=method, **kw)

    retiming.retime_path = spy
    try:
        res = run_plan(plan, RunOptions())
    finally:
        retiming.retime_path = orig
    return calls, float(res.report["motion"]["duration_s"] or 0.0)


def ipopt_min_time(path: CubicPath, v, a, j, n: int = 120) -> float:
    """Minimum time (s) along ``path`` with velocity, acceleration and jerk limits (IPOPT).

    Variables on a uniform grid in s: ``b = sd^2`` and ``c = sdd`` at the nodes, with
    ``b' = 2 c`` (trapezoid), rest at both ends (b = c = 0), and at every node
    ``|q' sd| <= v``, ``|q' c + q'' b| <= a``,
    ``|q''' b^1.5 + 3 q'' sd c + q' sd c'| <= j`` (``c'`` by central differences).
    The objective is the time ``sum 2 ds / (sd_i + sd_{i+1})``.
    """
    import casadi as ca

    s = np.linspace(0.0, path.length, n + 1)
    _, d1, d2, d3 = path.evaluate(s)
    ds = s[1] - s[0]
    opti = ca.Opti()
    b = opti.variable(n + 1)
    c = opti.variable(n + 1)
    sd = ca.sqrt(b + 1e-10)
    opti.subject_to(b >= 0)
    opti.subject_to(b[0] == 0)
    opti.subject_to(b[n] == 0)
    opti.subject_to(c[0] == 0)
    opti.subject_to(c[n] == 0)
    opti.subject_to(b[1:] - b[:-1] == ds * (c[1:] + c[:-1]))
    cp = ca.vertcat(c[1] - c[0], (c[2:] - c[:-2]) / 2, c[n] - c[n - 1]) / ds
    for k in range(d1.shape[1]):
        opti.subject_to(d1[:, k] ** 2 * b <= v[k] ** 2)
        acc = d1[:, k] * c + d2[:, k] * b
        opti.subject_to(opti.bounded(-a[k], acc, a[k]))
        jerk = d3[:, k] * b * sd + 3 * d2[:, k] * sd * c + d1[:, k] * sd * cp
        opti.subject_to(opti.bounded(-j[k], jerk, j[k]))
    opti.minimize(ca.sum1(2 * ds / (sd[1:] + sd[:-1])))
    x0 = np.minimum(np.min((v / np.maximum(np.abs(d1), 1e-9)) ** 2, axis=1), 0.25)
    x0[[0, -1]] = 0.0
    opti.set_initial(b, x0)
    opti.set_initial(c, 0.0)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "max_iter": 3000,
                                                 "tol": 1e-8})
    try:
        sol = opti.solve()
        bb = np.maximum(sol.value(b), 0.0)
    except RuntimeError:
        bb = np.maximum(opti.debug.value(b), 0.0)
    sq = np.sqrt(bb)
    return float(np.sum(2 * ds / np.maximum(sq[1:] + sq[:-1], 1e-12)))


def pieces(call: dict) -> list[np.ndarray]:
    """The stop-to-stop pieces retime_path makes of a captured path."""
    P, idx = trajectory._sanitize(call["q"])
    cut = {int(np.searchsorted(idx, b, side="right")) - 1 for b in call["breaks"]}
    if call["corner"] is not None:
        cut |= set(retiming.corners(P, call["corner"]))
    ends = [0, *sorted(c for c in cut if 0 < c < len(P) - 1), len(P) - 1]
    return [P[lo : hi + 1] for lo, hi in zip(ends[:-1], ends[1:])]


SWEEP_PLANS = [f"plans/{o}_{k}.yaml" for o in ("cheezit", "domino", "ritz", "pringles")
               for k in ("pivot3", "slide_pivot_slide", "slide_pivot_pickup")]


def dense_sweep(out: Path) -> int:
    """The README's 48 trials, each trajectory re-checked densely (see the module doc)."""
    from regrasp_exec.executive import write_outputs
    from regrasp_exec.suite.sweep import _moved_plan, make_trials
    from tests.trajectory_check import DENSE, check_trajectory, load_run

    repo = Path(__file__).resolve().parents[1]
    trials = make_trials([repo / p for p in SWEEP_PLANS], 4, 0)
    durations, bad, stops = [], [], 0
    for k, trial in enumerate(trials):
        work = out / f"{k:02d}_{Path(trial.plan).stem}_{trial.pose_index}"
        work.mkdir(parents=True, exist_ok=True)
        plan = load_plan(trial.plan)
        run = _moved_plan(plan, trial, work) if trial.perturb else plan
        res = run_plan(run, RunOptions())
        if not res.feasible:
            print(f"{work.name}: infeasible ({res.report.get('reason')})")
            continue
        write_outputs(res, work)
        report, traj = load_run(work)
        chk = check_trajectory(report, traj, resolution=DENSE)
        d = float(report["motion"]["duration_s"])
        durations.append(d)
        stops += sum(p["stops"] for p in report["motion"]["phases"])
        print(f"{work.name}: {d:.3f} s, dense check {'ok' if chk.ok else 'FAILED'} "
              f"({chk.collision_checks} checks, min clearance {chk.min_clearance * 1e3:.2f} mm, "
              f"jerk {chk.max_jerk_ratio:.3f} of the limit)", flush=True)
        if not chk.ok:
            bad.append((work.name, chk.failures))
    print(f"{len(durations)}/{len(trials)} feasible, median robot time "
          f"{statistics.median(durations):.3f} s, {stops} stops in all, "
          f"{len(bad)} trajectories fail the dense check")
    for name, fails in bad:
        print(name, *fails, sep="\n  ")
    return 1 if bad else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("plan", nargs="?", default="plans/cheezit_pivot3.yaml")
    ap.add_argument("--ipopt", action="store_true", help="also the CasADi/IPOPT reference")
    ap.add_argument("--grid", type=int, default=120, help="IPOPT grid points per piece")
    ap.add_argument("--runs", type=int, default=5, help="runs for the planning time")
    ap.add_argument("--workers", type=int, default=None,
                    help="RunOptions.workers of the timed runs (default: regrasp run's)")
    ap.add_argument("--sweep", type=Path, default=None,
                    help="run and densely re-check the 48 README trials into this folder")
    args = ap.parse_args(argv)
    if args.sweep is not None:
        return dense_sweep(args.sweep)

    robot = load_plan(args.plan).robot
    v, a, j = (np.array(x, dtype=float) for x in (robot.v_max, robot.a_max, robot.j_max))
    calls, robot_time = capture(args.plan)
    print(f"{args.plan}: robot time {robot_time:.3f} s; {len(calls)} retimed paths")
    print(f"{'path':>4} {'length':>7} {'stops':>5} {'topp s':>7} {'ms':>6} {'ruckig s':>8} "
          f"{'ms':>6}" + (f" {'ipopt s':>7} {'ms':>7}" if args.ipopt else ""))
    tot = {"topp": 0.0, "ruckig": 0.0, "ipopt": 0.0}
    for k, call in enumerate(calls):
        t0 = time.perf_counter()
        tr = retiming.retime_path(call["q"], v, a, j, breaks=call["breaks"], corner=call["corner"])
        t_topp = time.perf_counter() - t0
        t0 = time.perf_counter()
        old = retiming.retime_path(call["q"], v, a, j, method="ruckig")
        t_ruck = time.perf_counter() - t0
        tot["topp"] += tr.duration
        tot["ruckig"] += old.duration
        line = (f"{k:>4} {tr.knots[-1]:7.3f} {len(tr.stops):5d} {tr.duration:7.3f} "
                f"{t_topp * 1e3:6.1f} {old.duration:8.3f} {t_ruck * 1e3:6.1f}")
        if args.ipopt:
            t0 = time.perf_counter()
            T = sum(ipopt_min_time(CubicPath.through(p), v, a, j, args.grid)
                    for p in pieces(call) if len(p) > 1)
            tot["ipopt"] += T
            line += f" {T:7.3f} {(time.perf_counter() - t0) * 1e3:7.0f}"
        print(line)
    print("total: " + ", ".join(f"{m} {t:.3f} s" for m, t in tot.items() if t > 0 or m != "ipopt"))

    # The planning time as `regrasp run` has it (its default workers), and with one
    # worker, interleaved so that both see the same load; with the machine's speed
    # (a shared machine's speed drifts by 2x within minutes).
    from regrasp_exec.cli import _run_workers

    workers = _run_workers(args.workers)
    times: dict[int, list[float]] = {workers: [], 1: []}
    speed, pair = [], []
    for _ in range(args.runs):
        speed.append(python_speed())
        pair.append(max(_two_at_once()))
        for w in times:
            res = run_plan(args.plan, RunOptions(workers=w))
            times[w].append(res.timings["total"])
    for w, ts in times.items():
        print(f"planning time with {w} worker(s) over {args.runs} runs: median "
              f"{statistics.median(ts):.3f} s (min {min(ts):.3f}, max {max(ts):.3f})")
    print(f"machine: 10^7 Python additions in {statistics.median(speed):.2f} s (median; "
          f"min {min(speed):.2f}, max {max(speed):.2f}), two at once in "
          f"{statistics.median(pair):.2f} s (the slower of the two, median: above the first "
          f"figure when the cores are shared); motion phase timings of the last run: "
          + ", ".join(f"{k} {v:.3f}" for k, v in res.timings.items()))
    return 0


def _two_at_once() -> tuple[float, float]:
    """:func:`python_speed` in this process and in a forked one at the same time."""
    import multiprocessing as mp

    with mp.get_context("fork").Pool(1) as pool:
        other = pool.apply_async(python_speed)
        mine = python_speed()
        return mine, other.get()


def python_speed() -> float:
    """Seconds for 10^7 Python additions: how fast this machine is right now."""
    t0 = time.perf_counter()
    s = 0
    for i in range(10**7):
        s += i
    return time.perf_counter() - t0


if __name__ == "__main__":
    raise SystemExit(main())
