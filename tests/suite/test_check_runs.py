"""A sweep that keeps its runs (``--keep-runs``) and ``tools/check_runs.py``, the independent
trajectory check of every kept run: a clear motion passes, one that runs into an obstacle
fails with the check that found it."""

from __future__ import annotations

import importlib.util
import json
import shutil
import sys

import numpy as np
import pytest
import yaml

from regrasp_exec.suite.sweep import SweepOptions, make_trials, run_dir_name, run_sweep

from ..conftest import REPO


def _tool(name: str):
    spec = importlib.util.spec_from_file_location(name, REPO / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # (its dataclasses look their module up)
    spec.loader.exec_module(module)
    return module


check_runs = _tool("check_runs")
PLAN = REPO / "plans" / "cheezit_pivot3.yaml"
# two obstacles of tools/bench_obstacles.py's five: the run passes them at a few mm
OBSTACLES = [
    {"box": {"size": [0.06, 0.20, 0.18], "pose": {"xyz": [0.68, 0.05, 0.09],
                                                   "rpy_deg": [0, 0, 10]}}},
    {"cylinder": {"radius": 0.035, "height": 0.20, "pose": {"xyz": [0.36, -0.32, 0.10]}}},
]


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """A one-trial sweep of the example with two obstacles, its runs kept."""
    root = tmp_path_factory.mktemp("kept")
    data = yaml.safe_load(PLAN.read_text())
    data["environment"]["obstacles"] = OBSTACLES
    plan = root / "cheezit_pivot3_obstacles.yaml"
    plan.write_text(yaml.safe_dump(data, sort_keys=False))
    out = root / "sweep"
    summary = run_sweep([plan], SweepOptions(poses=1, seed=0, workers=1, out=out,
                                             keep_runs=True))
    return summary, out, plan


def test_a_sweep_keeps_each_feasible_trial_s_run(sweep):
    summary, out, _ = sweep
    assert summary.feasible == 1, (out / "failures.txt").read_text()
    (rec,) = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    assert rec["feasible"] and rec["obstacles"] == 2
    run = out / "runs" / rec["kept"]
    assert rec["kept"] == run_dir_name(rec["id"]) and "#" not in rec["kept"]
    report = json.loads((run / "report.json").read_text())
    with np.load(run / "trajectory.npz") as z:
        assert {"t", "q", "gripper", "phase", "object_pose"} <= set(z.files)
        assert len(z["t"]) > 1000
    # the trial's run: its object moved to the trial's pose, the report says so
    assert report["feasible"] and report["plan"].endswith("#0")
    assert report["motion"]["duration_s"] == rec["duration_s"]


def test_no_run_is_kept_without_keep_runs_or_for_an_infeasible_trial(tmp_path):
    from regrasp_exec.suite.sweep import run_trial

    trial = make_trials([PLAN], 1, seed=0)[0]
    rec = run_trial(trial, False, str(tmp_path), keep_dir=str(tmp_path / "runs"))
    assert "kept" not in rec and not (tmp_path / "runs").exists()  # no motion, no trajectory


def test_check_runs_passes_the_kept_runs(sweep, capsys):
    _, out, _ = sweep
    assert check_runs.main([str(out)]) == 0
    text = capsys.readouterr().out
    assert "1 runs checked: 1 pass, 0 fail" in text
    row = next(line for line in text.splitlines() if line.startswith("| cheezit"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "pass" and cells[3] == "2"
    assert 0.0 < float(cells[4]) < 0.1  # the arm passes an obstacle within 10 cm
    assert "smallest obstacle distance over all runs" in text


def test_check_runs_fails_a_run_that_goes_through_an_obstacle(sweep, tmp_path, capsys):
    """The kept run again, its plan with a third obstacle where the object is half way
    through the first carry: the check fails it on a collision with that obstacle (and the
    untouched run still passes)."""
    _, out, plan = sweep
    (good,) = check_runs.find_runs([out])
    bad = tmp_path / "runs" / "through_an_obstacle"
    shutil.copytree(good, bad)
    report = json.loads((bad / "report.json").read_text())
    with np.load(bad / "trajectory.npz") as z:
        phase, obj = z["phase"], z["object_pose"]
    carry = next(i for i, p in enumerate(report["motion"]["phases"]) if p["name"] == "carry")
    k = np.flatnonzero(phase == carry)
    oMo = obj[k[len(k) // 2]]
    data = yaml.safe_load(plan.read_text())
    data["environment"]["obstacles"].append(
        {"box": {"size": [0.03, 0.03, 0.03], "pose": {"xyz": oMo[:3, 3].tolist()}}})
    moved = tmp_path / "plan_with_a_third_obstacle.yaml"
    moved.write_text(yaml.safe_dump(data, sort_keys=False))
    report["plan_file"] = str(moved)
    report["scene"]["obstacles"].append({"kind": "box", "source": "plan environment.obstacles[2].box",
                                         "pose": {"xyz": oMo[:3, 3].tolist()},
                                         "size": [0.03, 0.03, 0.03]})
    (bad / "report.json").write_text(json.dumps(report))
    checks = {c.name: c for c in map(check_runs.check_run, check_runs.find_runs([out, tmp_path]))}
    assert {n: c.ok for n, c in checks.items()} == {good.name: True, bad.name: False}
    failed = checks[bad.name]
    assert failed.failing_check == "collision" and failed.obstacles == 3
    assert any("plan obstacle 2 (box)" in f for f in failed.failures), failed.failures
    assert failed.min_obstacle_clearance < 0.0
    assert check_runs.main([str(out), str(tmp_path)]) == 1
    text = capsys.readouterr().out
    assert "2 runs checked: 1 pass, 1 fail (collision 1)" in text
    assert "| through_an_obstacle | FAIL (collision) |" in text


def test_check_runs_without_runs_says_so(tmp_path, capsys):
    assert check_runs.main([str(tmp_path)]) == 2
    assert "sweep with --keep-runs" in capsys.readouterr().err


def test_cli_sweep_takes_keep_runs(tmp_path, capsys):
    from regrasp_exec.cli import main

    out = tmp_path / "s"
    assert main(["sweep", str(PLAN), "--poses", "1", "--no-motion", "--keep-runs",
                 "--out", str(out)]) == 0
    assert f"runs: the feasible trials' report.json and trajectory.npz in {out / 'runs'}" \
        in capsys.readouterr().out
