"""Success rate like the paper's robot experiments (its Table I), on the shipped plans.

The paper ran 20 trials: a CheezIt and a Ritz cracker box, each from 2 poses with
3 plan skeletons ({pivot, pivot, pivot}, {slide, pivot, slide}, {slide, pivot,
pickup}), and pours of a Spam and a Pringles container from 4 poses each. A
trial is successful when the whole motion is planned (the paper's failures were
joint limits). Here each trial is a shipped plan with its object moved to a
seeded pose on the table (:func:`regrasp_exec.suite.sweep.make_trials`; the skeletons
of one object share its poses, as in the paper) and run through the whole
pipeline (:func:`regrasp_exec.suite.sweep.run_trial`).

When fewer than 3 skeletons are shipped for a box (Ritz: only
``ritz_cloud_pivot3.yaml`` so far), its 6 trials are spread over the plans that
exist, with more poses each; the table says so.

Usage::

    .venv/bin/python tools/success_rate.py [--workers N] [--seed 0] [--objects cheezit,spam]
        [--no-motion] [--out DIR]

Prints the table (object, trials, successful, max alpha, min alpha, next to the
paper's numbers) and every failure with its reason; with ``--out`` also writes
``trials.jsonl`` and ``success_rate.md`` there.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

from regrasp_exec.suite.sweep import Trial, make_trials, run_trial

REPO = Path(__file__).resolve().parents[1]
PLANS = REPO / "plans"
SKELETONS = ("pivot3", "slide_pivot_slide", "slide_pivot_pickup")


@dataclass(frozen=True)
class ObjectRow:
    """One row of the paper's Table I.

    Attributes:
        key: Short name used on the command line.
        label: Name in the table.
        patterns: Plan file name patterns, in skeleton order (the first that exists each).
        trials: The paper's number of trials.
        paper: The paper's (trials, successful, max alpha, min alpha).
    """

    key: str
    label: str
    patterns: tuple[tuple[str, ...], ...]
    trials: int
    paper: tuple[int, int, int, int]


ROWS = (
    ObjectRow("cheezit", "CheezIt box",
              tuple((f"cheezit_{s}.yaml",) for s in SKELETONS), 6, (6, 4, 2, 1)),
    ObjectRow("ritz", "Ritz-like cracker box",
              tuple((f"ritz_{s}.yaml", f"ritz_cloud_{s}.yaml") for s in SKELETONS), 6,
              (6, 4, 2, 2)),
    ObjectRow("spam", "Spam (pouring)", (("spam_pour.yaml",),), 4, (4, 4, 1, 1)),
    ObjectRow("pringles", "Pringles (pouring)", (("pringles_pour.yaml",),), 4, (4, 3, 1, 1)),
)


def plans_of(row: ObjectRow, plans_dir: Path) -> list[Path]:
    """The shipped plans of a row, one per skeleton that exists."""
    found = []
    for alternatives in row.patterns:
        for name in alternatives:
            if (plans_dir / name).is_file():
                found.append(plans_dir / name)
                break
    return found


def trials_of(row: ObjectRow, plans: list[Path], seed: int) -> list[Trial]:
    """The row's trials: its poses (seeded) shared by every skeleton of the object."""
    if not plans:
        return []
    poses = math.ceil(row.trials / len(plans))
    base = make_trials([plans[0]], poses, seed)
    trials = []
    for p in plans:
        for b in base:
            if len(trials) == row.trials:
                break
            trials.append(Trial(f"{p.stem}#{b.pose_index}", str(p), b.pose_index, b.x, b.y, b.dyaw))
    return trials


def _table(rows: list[tuple[ObjectRow, list[dict], list[Path]]]) -> str:
    head = ["object", "trials", "successful", "max alpha", "min alpha", "paper (trials/succ/max/min)",
            "plans"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    tot_n = tot_ok = 0
    for row, recs, plans in rows:
        alphas = [r["alpha"] for r in recs if r.get("alpha") is not None]
        ok = sum(bool(r.get("feasible")) for r in recs)
        tot_n += len(recs)
        tot_ok += ok
        note = ", ".join(p.stem for p in plans)
        if row.patterns and len(plans) < len(row.patterns):
            note += f" ({len(plans)} of {len(row.patterns)} skeletons shipped)"
        lines.append("| " + " | ".join(str(c) for c in [
            row.label, len(recs), ok, max(alphas) if alphas else "-", min(alphas) if alphas else "-",
            "/".join(str(v) for v in row.paper), note]) + " |")
    p_n = sum(r.paper[0] for r, _, _ in rows)
    p_ok = sum(r.paper[1] for r, _, _ in rows)
    rate = f"{100 * tot_ok / tot_n:.0f} %" if tot_n else "-"
    p_rate = f"{100 * p_ok / p_n:.0f} %" if p_n else "-"
    lines.append(f"| all | {tot_n} | {tot_ok} ({rate}) | | | {p_n}/{p_ok} ({p_rate}) | |")
    return "\n".join(lines)


def _failures(recs: list[dict]) -> list[str]:
    out = []
    for r in recs:
        if r.get("feasible"):
            continue
        pose = f"x {r['x']:.3f} y {r['y']:.3f} dyaw {math.degrees(r['dyaw']):+.1f} deg"
        reason = str(r.get("reason") or r.get("error") or "")
        if len(reason) > 400:
            reason = reason[:397] + "..."
        out.append(f"- {r['id']} ({pose}), alpha {r.get('alpha')}: {r.get('failure')}: {reason}")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--workers", type=int, default=1, help="parallel processes (default 1)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the object poses (default 0)")
    ap.add_argument("--objects", default=",".join(r.key for r in ROWS),
                    help="comma-separated subset of " + ", ".join(r.key for r in ROWS))
    ap.add_argument("--no-motion", action="store_true", help="grasp partition only (no robot motion)")
    ap.add_argument("--plans-dir", type=Path, default=PLANS)
    ap.add_argument("--out", type=Path, default=None, help="write trials.jsonl and success_rate.md")
    args = ap.parse_args(argv)
    keys = [k.strip() for k in args.objects.split(",") if k.strip()]
    unknown = [k for k in keys if k not in {r.key for r in ROWS}]
    if unknown or args.workers < 1:
        ap.error(f"--objects: {unknown} not in {[r.key for r in ROWS]}" if unknown
                 else "--workers: at least 1")
    selected = [r for r in ROWS if r.key in keys]
    jobs: list[tuple[ObjectRow, Trial]] = []
    plans_by_row = {}
    for row in selected:
        plans = plans_of(row, args.plans_dir)
        plans_by_row[row.key] = plans
        if not plans:
            print(f"warning: no plan for {row.label} in {args.plans_dir}", file=sys.stderr)
        jobs += [(row, t) for t in trials_of(row, plans, args.seed)]

    work_dir = str((args.out or Path("/tmp") / "success_rate") / "clouds")
    motion = not args.no_motion
    print(f"{len(jobs)} trials, {args.workers} worker(s), motion {'on' if motion else 'off'}",
          file=sys.stderr)
    t0 = time.perf_counter()
    records: dict[str, dict] = {}
    if args.workers == 1:
        for i, (_, t) in enumerate(jobs):
            records[t.id] = run_trial(t, motion, work_dir)
            _progress(i + 1, len(jobs), records[t.id])
    else:
        with ProcessPoolExecutor(args.workers, mp_context=get_context("spawn")) as ex:
            futures = [(t, ex.submit(run_trial, t, motion, work_dir)) for _, t in jobs]
            for i, (t, f) in enumerate(futures):
                records[t.id] = f.result()
                _progress(i + 1, len(jobs), records[t.id])
    elapsed = time.perf_counter() - t0

    rows = [(row, [records[t.id] for r, t in jobs if r is row], plans_by_row[row.key])
            for row in selected]
    text = [f"# Success rate ({len(jobs)} trials, seed {args.seed}, motion "
            f"{'on' if motion else 'off'}, {elapsed:.0f} s)", "", _table(rows), "", "Failures:"]
    fails = [line for _, recs, _ in rows for line in _failures(recs)]
    text += fails or ["- none"]
    print("\n".join(text))
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        with (args.out / "trials.jsonl").open("w") as fh:
            for _, t in jobs:
                fh.write(json.dumps(records[t.id], default=str) + "\n")
        (args.out / "success_rate.md").write_text("\n".join(text) + "\n")
    return 0


def _progress(n: int, total: int, rec: dict) -> None:
    state = "ok" if rec.get("feasible") else f"FAIL ({rec.get('failure')})"
    print(f"[{n}/{total}] {rec['id']}: alpha {rec.get('alpha')}, {state}, "
          f"{rec.get('elapsed_s', 0):.1f} s", file=sys.stderr, flush=True)


if __name__ == "__main__":
    sys.exit(main())
