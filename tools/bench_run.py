"""Benchmark of one whole run: ``regrasp run PLAN`` as a process, start-up included.

Runs the command ``-n`` times (after ``--warmup`` runs not counted) and prints, per figure,
the median with its minimum and maximum: wall seconds (from the process's start to its
exit), CPU seconds (user + system of the process and the children it waited for, as the
operating system accounts them), and the robot time of the motion (``report.json``
``motion.duration_s``) with the run's own ``total``. On a shared machine quote the medians
and the CPU time: wall time grows with the load, CPU time much less.

``--baseline DIR`` runs the same command with ``PYTHONPATH=DIR`` (another checkout of the
project) in turn with this one (A B A B ...), and prints the ratios A/B pair by pair, so that
a comparison holds while the machine's load drifts.

The project's modules run from their bytecode cache, as in an installed copy (pip compiles
the modules it installs; an editable checkout writes ``__pycache__`` on its first run): the
runs get ``PYTHONPYCACHEPREFIX`` (a folder of this benchmark's under the system's temporary
folder, one per checkout, filled by the warm-up) and not ``PYTHONDONTWRITEBYTECODE``, which
would compile every module of the project again in every run (about 0.3 s of CPU per process
on the shipped example). ``--no-bytecode-cache`` measures that way instead.

Usage::

    python tools/bench_run.py                       # plans/cheezit_pivot3.yaml, 5 runs
    python tools/bench_run.py -- --no-report        # arguments after -- go to regrasp run
    python tools/bench_run.py --baseline ../main    # A/B against another checkout

The issue's target (issue 30): median wall time at most 1.5 s, the robot time within 2 % of
6.29 s (the shipped example before the speed-ups).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TARGET_WALL_S = 1.5
REFERENCE_ROBOT_S = 6.29  # cheezit_pivot3's robot time before the speed-ups (issue 30)


def _env(pythonpath: Path, bytecode_cache: bool) -> dict:
    """The environment of a run of the checkout ``pythonpath`` (see the module's text)."""
    env = dict(os.environ, PYTHONPATH=str(pythonpath))
    if bytecode_cache:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        key = hashlib.sha1(str(pythonpath.resolve()).encode()).hexdigest()[:12]
        env["PYTHONPYCACHEPREFIX"] = str(Path(tempfile.gettempdir()) / "regrasp_bench_pyc" / key)
    return env


def run_once(python: str, pythonpath: Path, plan: Path, extra: list[str],
             bytecode_cache: bool = True) -> dict:
    """One ``regrasp run`` as a child process: wall, user, sys (s), its robot time and total."""
    with tempfile.TemporaryDirectory(prefix="bench_run_") as tmp:
        env = _env(pythonpath, bytecode_cache)
        cmd = [python, "-m", "regrasp_exec.cli", "run", str(plan), "--out", tmp, *extra]
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, env=env, cwd=str(pythonpath), stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        err = proc.stderr.read().decode(errors="replace")
        proc.stderr.close()
        if proc.returncode not in (0, 1):
            raise SystemExit(f"{' '.join(cmd)} exited {proc.returncode}:\n{err}")
        report = json.loads((Path(tmp) / "report.json").read_text())
    motion = report.get("motion") or {}
    return {"wall": wall, "cpu": usage.ru_utime + usage.ru_stime, "user": usage.ru_utime,
            "sys": usage.ru_stime, "robot": motion.get("duration_s"),
            "total": (report.get("timings_s") or {}).get("total"),
            "feasible": bool(motion.get("feasible"))}


def _row(name: str, values: list[float], unit: str = "s") -> str:
    return (f"{name:>10}: median {statistics.median(values):.3f} {unit} "
            f"(min {min(values):.3f}, max {max(values):.3f})")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    argv = argv[:argv.index("--")] if "--" in argv else argv
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plan", type=Path, default=Path("plans/cheezit_pivot3.yaml"))
    ap.add_argument("-n", type=int, default=5, help="counted runs (default 5)")
    ap.add_argument("--warmup", type=int, default=1, help="runs not counted, first (default 1)")
    ap.add_argument("--python", default=sys.executable, help="the interpreter (default this one)")
    ap.add_argument("--baseline", type=Path, default=None, metavar="DIR",
                    help="another checkout, run in turn with this one (A/B ratios)")
    ap.add_argument("--no-bytecode-cache", dest="bytecode_cache", action="store_false",
                    help="keep PYTHONDONTWRITEBYTECODE if set (every run compiles the project)")
    args = ap.parse_args(argv)
    plan = args.plan if args.plan.is_absolute() else (REPO / args.plan)
    sides = [("A", REPO)] + ([("B", args.baseline.resolve())] if args.baseline else [])
    for _ in range(args.warmup):
        for _, path in sides:
            run_once(args.python, path, plan, extra, args.bytecode_cache)
    runs: dict[str, list[dict]] = {name: [] for name, _ in sides}
    for _ in range(args.n):
        for name, path in sides:
            runs[name].append(run_once(args.python, path, plan, extra, args.bytecode_cache))
    print(f"regrasp run {plan.relative_to(REPO) if plan.is_relative_to(REPO) else plan}"
          f"{' ' + ' '.join(extra) if extra else ''}: {args.n} runs after {args.warmup} "
          f"warm-up, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}, "
          f"bytecode cache {'on' if args.bytecode_cache else 'as the environment says'}")
    for name, path in sides:
        rs = runs[name]
        print(f"{name} = {path}")
        for key in ("wall", "cpu", "user", "sys"):
            print(_row(key, [r[key] for r in rs]))
        robot = [r["robot"] for r in rs if r["robot"] is not None]
        if robot:
            print(_row("robot", robot))
        totals = [r["total"] for r in rs if r["total"] is not None]
        if totals:
            print(_row("total", totals))
        print(f"{'feasible':>10}: {sum(r['feasible'] for r in rs)} of {len(rs)}")
    if args.baseline:
        for key in ("wall", "cpu"):
            ratios = [a[key] / b[key] for a, b in zip(runs["A"], runs["B"])]
            print(_row(f"A/B {key}", ratios, unit=""))
    rs = runs["A"]
    wall = statistics.median(r["wall"] for r in rs)
    robot = [r["robot"] for r in rs if r["robot"] is not None]
    print(f"target: median wall {wall:.2f} s (at most {TARGET_WALL_S} s)"
          + (f", robot time {statistics.median(robot):.3f} s "
             f"({(statistics.median(robot) / REFERENCE_ROBOT_S - 1) * 100:+.1f} % of "
             f"{REFERENCE_ROBOT_S} s, at most +2 %)" if robot else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
