"""Sweeps (regrasp_exec.sweep): trials, resumption after a kill, process vs Ray backends."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from regrasp_exec.sweep import SweepOptions, make_trials, run_sweep, run_trial

from .conftest import REPO

PLANS = [REPO / "plans" / "cheezit_slide_pivot_pickup.yaml", REPO / "plans" / "spam_pour.yaml"]


def _records(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_trials_are_seeded_and_in_reach():
    a = make_trials(PLANS, 5, seed=3)
    b = make_trials(PLANS, 5, seed=3)
    c = make_trials(PLANS, 5, seed=4)
    assert a == b and a != c
    assert len(a) == 10 and len({t.id for t in a}) == 10
    for t in a:
        assert 0.42 <= t.x <= 0.62 and -0.15 <= t.y <= 0.15 and abs(t.dyaw) <= np.radians(40)


def test_trial_moves_object_and_task(tmp_path):
    t = make_trials(PLANS[:1], 1, seed=0)[0]
    rec = run_trial(t, motion=False, work_dir=str(tmp_path))
    assert rec["error"] is None, rec
    assert rec["alpha"] >= 1 and rec["skeleton"] == "slide,pivot,pickup"


def test_crashing_trial_is_recorded(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text((REPO / "plans" / "spam_pour.yaml").read_text())
    trial = make_trials([bad], 1, seed=0)[0]
    bad.write_text("not: a plan\n")  # broken after the sweep was planned
    rec = run_trial(trial, motion=False, work_dir=str(tmp_path))
    assert rec["feasible"] is False and rec["error"] and rec["failure"].startswith("error:")


def test_sweep_summary_and_rerun_skips(tmp_path):
    opts = SweepOptions(poses=2, seed=1, workers=1, motion=False, out=tmp_path)
    s1 = run_sweep(PLANS, opts)
    assert s1.done == 4 and s1.skipped == 0
    s2 = run_sweep(PLANS, opts)
    assert s2.done == 0 and s2.skipped == 4
    assert len(_records(tmp_path / "trials.jsonl")) == 4
    md = (tmp_path / "summary.md").read_text()
    assert "| cheezit-slide-pivot-pickup |" in md or "cheezit" in md
    assert (tmp_path / "summary.csv").read_text().startswith("object,skeleton,trials,feasible")


def test_killed_sweep_resumes_without_loss_or_duplicates(tmp_path):
    out = tmp_path / "sw"
    cmd = [sys.executable, "-m", "regrasp_exec.cli", "sweep", *map(str, PLANS), "--poses", "4",
           "--seed", "2", "--no-motion", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    jsonl = out / "trials.jsonl"
    deadline = time.time() + 240
    while time.time() < deadline:
        if jsonl.exists() and len(jsonl.read_text().splitlines()) >= 2:
            break
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = _records(jsonl)
    assert 2 <= len(before) < 8, "the sweep must be interrupted half-way for this test"
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    after = _records(jsonl)
    ids = [x["id"] for x in after]
    assert len(ids) == len(set(ids)) == 8
    assert after[: len(before)] == before  # nothing lost, nothing rewritten
    assert f"({len(before)} already in" in r.stdout


def test_ray_backend_matches_process_backend(tmp_path):
    pytest.importorskip("ray")
    keys = ("id", "feasible", "alpha", "partition", "gamma", "failure")
    a = run_sweep(PLANS, SweepOptions(poses=2, seed=5, workers=2, backend="process", motion=False,
                                      out=tmp_path / "p"))
    b = run_sweep(PLANS, SweepOptions(poses=2, seed=5, workers=2, backend="ray", motion=False,
                                      out=tmp_path / "r"))
    assert a.done == b.done == 4
    ra = sorted(({k: r[k] for k in keys} for r in _records(tmp_path / "p" / "trials.jsonl")),
                key=lambda r: r["id"])
    rb = sorted(({k: r[k] for k in keys} for r in _records(tmp_path / "r" / "trials.jsonl")),
                key=lambda r: r["id"])
    assert ra == rb
    assert (tmp_path / "r" / "summary.md").read_text().split("\n", 3)[3] == \
        (tmp_path / "p" / "summary.md").read_text().split("\n", 3)[3]


def crashing_trial(trial, motion, work_dir):
    """A trial function whose second trial kills its process (as a segfault would)."""
    if trial.pose_index == 1:
        os._exit(11)
    return {"id": trial.id, "feasible": True, "alpha": 1}


def test_a_crashing_worker_loses_only_its_trial(tmp_path):
    from regrasp_exec.sweep import _run_process

    trials = make_trials(PLANS[:1], 3, seed=0)
    got = []
    _run_process(trials, SweepOptions(workers=1, motion=False), str(tmp_path), got.append,
                 trial_fn=crashing_trial)
    by_id = {r["id"]: r for r in got}
    assert sorted(by_id) == sorted(t.id for t in trials) and len(got) == 3
    crashed = by_id[trials[1].id]
    assert crashed["feasible"] is False and crashed["failure"].startswith("error:")
    assert by_id[trials[0].id]["feasible"] and by_id[trials[2].id]["feasible"]
