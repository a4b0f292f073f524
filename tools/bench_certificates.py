"""Benchmark: what a certified failure costs, on the failures of a sweep of the random suite.

Reads ``OUT/trials.jsonl`` of ``regrasp sweep --random-tasks N --seed S --out OUT``, runs
again each trial that was not feasible (its plan file in ``OUT/tasks/``), and prints per
task: certified or not, the seconds of the certificate checks (``timings_s.certify``, which
includes the cross-check), of the searches in ``certificate_check`` and of the planner's
searches of the approach angle (``free_angle_searches``); then, for each run that was not
feasible, ``certify_run`` once more on the run's stages and failed segments, timed in wall
and in CPU seconds of this process (``time.process_time``: what a loaded machine inflates
less); then the mean cost per certificate. Wall-clock: on a loaded machine the figures are
high (say so with them).

Usage: ``.venv/bin/python tools/bench_certificates.py OUT [--limit N]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep", type=Path, help="output folder of a regrasp sweep --random-tasks")
    ap.add_argument("--limit", type=int, default=None, help="at most this many failed trials")
    a = ap.parse_args(argv)
    from regrasp_exec.executive import RunOptions, run_plan

    trials = [json.loads(line) for line in (a.sweep / "trials.jsonl").read_text().splitlines()
              if line.strip()]
    failed = [t for t in trials if not t.get("feasible") and not t.get("error")]
    from types import SimpleNamespace

    from regrasp_exec.motion.certificates import certify_run

    costs, cpu, rows = [], [], []
    for t in failed[: a.limit]:
        plan = Path(t["plan"])
        if not plan.exists():
            plan = a.sweep / "tasks" / plan.name
        r = run_plan(plan, RunOptions(grasp_choices=1, last_grasp_choices=2))
        rep = r.report
        tim = rep.get("timings_s", {})
        check = rep.get("certificate_check") or {}
        searches = rep.get("free_angle_searches") or []
        cost = float(tim.get("certify", 0.0))
        again = ""
        if not rep.get("feasible"):
            fail = ((rep.get("motion") or {}).get("failure") or {})
            motion = SimpleNamespace(failure=SimpleNamespace(segments=fail.get("segments") or []))
            w0, c0 = time.perf_counter(), time.process_time()
            out = certify_run(r.stages, motion if rep.get("motion") else None)
            w1, c1 = time.perf_counter() - w0, time.process_time() - c0
            again = f" | again: certified {out.text is not None!s:5s} {w1:6.2f} s wall {c1:6.2f} s CPU"
            if rep.get("certified"):
                cpu.append(c1)
        if rep.get("certified"):
            costs.append(cost)
        rows.append((plan.name, rep.get("feasible"), rep.get("certified"), cost,
                     float(check.get("time_s", 0.0)), sum(s["time_s"] for s in searches)))
        print(f"{plan.name[:60]:60s} feasible {rep.get('feasible')!s:5s} certified "
              f"{rep.get('certified')!s:5s} certify {cost:7.2f} s (searches "
              f"{rows[-1][4]:6.2f} s) planner angle searches {rows[-1][5]:6.2f} s{again}",
              flush=True)
        if not rep.get("certified") and check.get("not_certified"):
            print(f"    not certified: {check['not_certified'][:200]}", flush=True)
    if costs:
        print(f"{len(costs)} certificates: mean {statistics.mean(costs):.2f} s, median "
              f"{statistics.median(costs):.2f} s, max {max(costs):.2f} s (wall, in the run)")
    if cpu:
        print(f"{len(cpu)} certificates again: mean {statistics.mean(cpu):.2f} s, median "
              f"{statistics.median(cpu):.2f} s, max {max(cpu):.2f} s (CPU)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
