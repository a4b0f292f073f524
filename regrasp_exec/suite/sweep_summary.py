"""A sweep's summary: the tables of summary.md and summary.csv, and failures.txt.

Counts per object and skeleton (like the paper's Table I), per skeleton, per object and per
failure cause, from the trial records of ``trials.jsonl`` (:mod:`regrasp_exec.suite.sweep`), with
the median robot time of the feasible motions; with simulated trials, a physics column and
a section listing every MuJoCo failure.
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict

__all__ = ["SUMMARY_COLUMNS", "failure_lines", "median_robot_time", "summarize",
           "summary_tables"]


SUMMARY_COLUMNS = ["trials", "feasible", "certified infeasible", "planner failures", "alpha",
                   "median robot time (s)", "failure causes"]


def median_robot_time(records: list[dict]) -> float | None:
    """The median ``duration_s`` (s) of the feasible motions among ``records`` (None: none)."""
    times = sorted(float(r["duration_s"]) for r in records
                   if r.get("feasible") and r.get("duration_s") is not None)
    if not times:
        return None
    n = len(times)
    return times[n // 2] if n % 2 else 0.5 * (times[n // 2 - 1] + times[n // 2])


def _simulated(records: list[dict]) -> bool:
    return any("physics" in r for r in records)


#: With obstacles: after ``certified infeasible``, how many of those an obstacle in the
#: object's own way certified, and the feasible fraction of the trials not certified.
OBSTACLE_COLUMNS = ["of which by an obstacle", "feasible of not certified"]


def _cluttered(records: list[dict]) -> bool:
    return any(r.get("obstacles") for r in records)


def _columns(records: list[dict]) -> list[str]:
    """SUMMARY_COLUMNS, with ``physics`` before the failure causes when trials were simulated,
    and :data:`OBSTACLE_COLUMNS` after the certified ones when trials had obstacles."""
    cols = list(SUMMARY_COLUMNS)
    if _cluttered(records):
        cols[3:3] = OBSTACLE_COLUMNS
    if _simulated(records):
        return cols[:-1] + ["physics"] + cols[-1:]
    return cols


def _physics_cell(recs: list[dict]) -> str:
    """``passed/simulated pass``, and the physics failure causes."""
    sims = [r["physics"] for r in recs if r.get("physics")]
    causes = Counter(p["cause"] for p in sims if not p["ok"])
    text = f"{sum(p['ok'] for p in sims)}/{len(sims)} pass"
    return text + "".join(f"; {k} x{v}" for k, v in causes.most_common())


def _row(recs: list[dict], physics: bool = False, obstacles: bool = False) -> list:
    """The summary columns of a group of trial records (with ``physics``, its column too;
    with ``obstacles``, :data:`OBSTACLE_COLUMNS`)."""
    feasible = sum(bool(r.get("feasible")) for r in recs)
    certified = sum(r.get("certified") is True for r in recs if not r.get("feasible"))
    alphas = [r["alpha"] for r in recs if r.get("alpha") is not None]
    alpha = "-" if not alphas else (f"{min(alphas)}" if min(alphas) == max(alphas)
                                     else f"{min(alphas)}-{max(alphas)}")
    causes = Counter(r["failure"] for r in recs if r.get("failure"))
    physics = [_physics_cell(recs)] if physics else []
    t = median_robot_time(recs)
    extra = []
    if obstacles:
        by_obstacle = sum(bool(r.get("obstacle_certified")) for r in recs if not r.get("feasible"))
        free = len(recs) - certified
        extra = [by_obstacle, f"{feasible}/{free} ({100.0 * feasible / free:.0f} %)" if free
                 else "-"]
    return [len(recs), feasible, certified, *extra, len(recs) - feasible - certified, alpha,
            "-" if t is None else f"{t:.2f}", *physics,
            "; ".join(f"{k} x{v}" for k, v in causes.most_common()) or "-"]


def _group(records: list[dict], key, physics: bool = False,
           obstacles: bool = False) -> list[list]:
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in records:
        groups[key(r)].append(r)
    return [list(k) + _row(v, physics, obstacles) for k, v in sorted(groups.items())]


def _markdown(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _kind(r: dict) -> str:
    return str(r.get("kind") or r.get("object") or "?")


def summarize(records: list[dict]) -> tuple[str, list[list]]:
    """Markdown table and CSV rows per (object, skeleton), with a total row.

    The object is the record's ``kind`` (the object itself for plan sweeps)."""
    header = ["object", "skeleton"] + _columns(records)
    sim, obs = _simulated(records), _cluttered(records)
    rows = _group(records, lambda r: (_kind(r), str(r.get("skeleton", "?"))), sim, obs)
    total = ["all", ""] + _row(records, sim, obs)[:-1] + [""]
    return _markdown(header, rows + [total]), [header] + rows + [total]


def summary_tables(records: list[dict]) -> str:
    """summary.md's tables: per (object, skeleton), per skeleton, per object, per failure cause."""
    sim, obs = _simulated(records), _cluttered(records)
    total = ["all"] + _row(records, sim, obs)[:-1] + [""]
    by_skeleton = _group(records, lambda r: (str(r.get("skeleton", "?")),), sim, obs)
    by_kind = _group(records, lambda r: (_kind(r),), sim, obs)
    causes: dict[str, list[dict]] = defaultdict(list)
    for r in records:
        if not r.get("feasible"):
            causes[str(r.get("failure") or "infeasible")].append(r)
    cause_rows = sorted(([k, len(v), sum(r.get("certified") is True for r in v)]
                         for k, v in causes.items()), key=lambda row: (-row[1], row[0]))
    columns = _columns(records)
    return "\n\n".join([
        "## By object and skeleton\n\n" + summarize(records)[0],
        "## By skeleton\n\n" + _markdown(["skeleton"] + columns, by_skeleton + [total]),
        "## By object\n\n" + _markdown(["object"] + columns, by_kind + [total]),
        "## Failure causes\n\n" + _markdown(["cause", "trials", "certified"], cause_rows
                                               or [["-", 0, 0]]),
    ] + _physics_failures(records))


def _physics_failures(records: list[dict]) -> list[str]:
    """summary.md's physics section: every simulated trial that failed, with its numbers."""
    sims = [r for r in records if r.get("physics")]
    if not _simulated(records):
        return []
    rows = [[r["id"], r["physics"]["cause"], f"{1e3 * r['physics']['max_slip_m']:.1f} / "
             f"{math.degrees(r['physics']['max_slip_rad']):.1f}",
             f"{1e3 * max(e['end_error_m'] or 0.0 for e in r['physics']['segments']):.1f} / "
             f"{math.degrees(max(e['end_error_rad'] or 0.0 for e in r['physics']['segments'])):.1f}",
             ", ".join(f"{v:.2f}" for v in r["physics"].get("grasp_eta_n", [])),
             ", ".join(f"{v:.1f}" for v in r["physics"].get("grasp_eta", [])),
             r["physics"].get("detail", "")]
            for r in sims if not r["physics"]["ok"]]
    head = (f"## Physics (MuJoCo)\n\n{sum(r['physics']['ok'] for r in sims)} of {len(sims)} "
            "feasible motions pass (with the hand's own contact parameters: every segment ends "
            "within its kind's tolerance of its planned pose, nothing slips more than 3 mm / 2 deg "
            "in the hand, falls, touches the table with the robot or needs more than the joints' "
            "effort limits; `physics.params` of each trial lists them).")
    return [head + ("\n\n" + _markdown(
        ["trial", "cause", "max slip (mm / deg)", "worst end error (mm / deg)",
         "grasp eta_n (min per grasp)", "grasp eta (min per grasp)", "what happened"], rows)
        if rows else "")]


def failure_lines(records: list[dict]) -> str:
    """failures.txt: plan file, cause, certified, reason (tab-separated), one infeasible trial a line."""
    lines = ["# plan\tcause\tcertified\treason"]
    for r in records:
        if not r.get("feasible"):
            reason = " ".join(str(r.get("reason") or "").split())
            lines.append(f"{r.get('plan')}\t{r.get('failure')}\t{r.get('certified')}\t{reason}")
    return "\n".join(lines) + "\n"
