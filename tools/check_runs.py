"""The independent trajectory check on every run a sweep kept (``regrasp sweep --keep-runs``).

``regrasp sweep ... --keep-runs --out OUT`` writes each feasible trial's ``report.json`` and
``trajectory.npz`` to ``OUT/runs/<trial>/``. This tool runs ``tests/trajectory_check.py``
(:func:`load_run`, :func:`check_trajectory`: its own robot model and coal world, the
obstacles read again from each plan file, none of the planner's collision code) on every
one of them and prints a table: per run whether it passes, the first failing check, its
smallest distance of a robot link or the held object to an obstacle and its smallest
clearance of any pair that must not touch; then the passes, the failures by check and the
smallest obstacle distance over all runs. So "every motion clear of every obstacle" is
measured, not the planner's own report figure.

Usage: ``.venv/bin/python tools/check_runs.py OUT [OUT ...] [--dense]`` (a sweep's
``--out``, its ``runs/`` folder, or one run's folder). Exit 0 when every run passes, 1 when
one fails, 2 when there is no run to check.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


@dataclass(frozen=True)
class RunCheck:
    """One kept run's check: ``failures`` empty when it passes; ``error`` when the check
    could not run (a missing plan file, a report that does not list the plan's obstacles)."""

    name: str
    failures: tuple[str, ...]
    samples: int = 0
    obstacles: int = 0
    min_obstacle_clearance: float = math.inf
    closest_obstacle: tuple[str, str] = ("", "")
    min_clearance: float = math.inf
    error: str | None = None

    @property
    def ok(self) -> bool:
        return not self.failures and self.error is None

    @property
    def failing_check(self) -> str:
        """The check of the first failure (``collision``, ``limits``, ...), ``error`` or ''."""
        if self.error is not None:
            return "error"
        return self.failures[0].split(":", 1)[0] if self.failures else ""


def find_runs(paths: list[Path]) -> list[Path]:
    """The run folders (holding report.json and trajectory.npz) under ``paths``, sorted."""
    runs: set[Path] = set()
    for p in paths:
        p = Path(p)
        if (p / "report.json").is_file() and (p / "trajectory.npz").is_file():
            runs.add(p)
            continue
        for rep in p.glob("**/report.json"):
            if (rep.parent / "trajectory.npz").is_file():
                runs.add(rep.parent)
    return sorted(runs)


def check_run(run: Path, dense: bool = False) -> RunCheck:
    """:func:`trajectory_check.check_trajectory` of one kept run (every part)."""
    from tests.trajectory_check import DEFAULT, DENSE, check_trajectory, load_run

    try:
        report, traj = load_run(run)
        c = check_trajectory(report, traj, resolution=DENSE if dense else DEFAULT)
    except Exception as e:  # the check itself could not run: a failure of this run
        return RunCheck(run.name, (), error=f"{type(e).__name__}: {e}")
    return RunCheck(run.name, c.failures, c.samples, c.obstacles, c.min_obstacle_clearance,
                    c.closest_obstacle, c.min_clearance)


def _m(d: float) -> str:
    return "-" if not math.isfinite(d) else f"{d:.4f}"


def table(checks: list[RunCheck]) -> str:
    """The per-run table and the totals (Markdown)."""
    lines = ["| run | result | samples | obstacles | min obstacle distance (m) | nearest "
             "obstacle | min clearance (m) | first failure |", "|" + "---|" * 8]
    for c in checks:
        first = c.error or (c.failures[0] if c.failures else "")
        lines.append(f"| {c.name} | {'pass' if c.ok else 'FAIL (' + c.failing_check + ')'} | "
                     f"{c.samples} | {c.obstacles} | {_m(c.min_obstacle_clearance)} | "
                     f"{' / '.join(c.closest_obstacle) if c.obstacles else '-'} | "
                     f"{_m(c.min_clearance)} | {first[:120]} |")
    passed = sum(c.ok for c in checks)
    by_check: dict[str, int] = {}
    for c in checks:
        if not c.ok:
            by_check[c.failing_check] = by_check.get(c.failing_check, 0) + 1
    lines.append("")
    lines.append(f"{len(checks)} runs checked: {passed} pass, {len(checks) - passed} fail"
                 + (" (" + ", ".join(f"{k} {n}" for k, n in sorted(by_check.items())) + ")"
                    if by_check else ""))
    with_obstacles = [c for c in checks if c.obstacles and math.isfinite(c.min_obstacle_clearance)]
    if with_obstacles:
        worst = min(with_obstacles, key=lambda c: c.min_obstacle_clearance)
        lines.append(f"smallest obstacle distance over all runs: {worst.min_obstacle_clearance:.4f} m "
                     f"({worst.name}: {' / '.join(worst.closest_obstacle)}); "
                     f"{len(with_obstacles)} runs with obstacles")
    else:
        lines.append("no run has obstacles")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", type=Path, nargs="+", metavar="OUT",
                    help="a sweep's --out (its runs/ kept with --keep-runs), or run folders")
    ap.add_argument("--dense", action="store_true",
                    help="collisions at 1 mm / 0.005 rad (trajectory_check.DENSE)")
    args = ap.parse_args(argv)
    runs = find_runs(args.paths)
    if not runs:
        print(f"error: no run (report.json with trajectory.npz) under "
              f"{', '.join(map(str, args.paths))}; sweep with --keep-runs", file=sys.stderr)
        return 2
    checks = [check_run(r, args.dense) for r in runs]
    print(table(checks))
    return 0 if all(c.ok for c in checks) else 1


if __name__ == "__main__":
    raise SystemExit(main())
