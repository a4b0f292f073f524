"""Sweeps (regrasp_exec.suite.sweep): trials, resumption after a kill, process vs Ray backends,
random task suites, the summary's columns and certified failures."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from regrasp_exec.suite.sweep import (
    SweepOptions,
    _certified,
    describe_object,
    make_trials,
    run_sweep,
    run_trial,
    summary_tables,
)

from ..conftest import REPO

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
    assert rec["object"] == "box 0.158x0.060x0.210" and rec["kind"] == rec["object"]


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
    assert "| box 0.158x0.060x0.210 | slide,pivot,pickup | 2 |" in md
    assert "| box 0.097x0.050x0.082 | pickup,screw | 2 |" in md
    assert (tmp_path / "summary.csv").read_text().startswith(
        "object,skeleton,trials,feasible,certified infeasible,planner failures,alpha,"
        "median robot time (s),failure causes")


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
    from regrasp_exec.suite.sweep import _run_process

    trials = make_trials(PLANS[:1], 3, seed=0)
    got = []
    _run_process(trials, SweepOptions(workers=1, motion=False), str(tmp_path), got.append,
                 trial_fn=crashing_trial)
    by_id = {r["id"]: r for r in got}
    assert sorted(by_id) == sorted(t.id for t in trials) and len(got) == 3
    crashed = by_id[trials[1].id]
    assert crashed["feasible"] is False and crashed["failure"].startswith("error:")
    assert by_id[trials[0].id]["feasible"] and by_id[trials[2].id]["feasible"]


def test_object_descriptions():
    from regrasp_exec.plan.parse import load_plan

    plans = REPO / "plans"
    assert describe_object(load_plan(plans / "pringles_pour.yaml").object) == \
        "cylinder r0.0375 h0.250"
    assert describe_object(load_plan(plans / "ritz_pivot3.yaml").object) == \
        "scan of box 0.190x0.050x0.140"
    assert describe_object(load_plan(plans / "ritz_cloud_pivot3.yaml").object) == \
        "cloud ritz_scan.ply"


def test_certified_is_read_from_the_report():
    assert _certified({"feasible": True, "certified": False}) == (None, None)
    assert _certified({"feasible": False}) == (False, None)  # not (yet) in the report
    assert _certified({"feasible": False, "certified": True, "certificate": "no IK"}) == \
        (True, "no IK")
    nested = {"feasible": False, "motion": {"failure": {"certified": True, "certificate": "c"}}}
    assert _certified(nested) == (True, "c")


def _rec(kind, skeleton, feasible, certified=None, alpha=1, failure=None, duration=None):
    return {"kind": kind, "object": kind, "skeleton": skeleton, "feasible": feasible,
            "certified": None if feasible else certified, "alpha": alpha,
            "failure": None if feasible else failure, "duration_s": duration}


def test_summary_counts_certified_and_planner_failures_apart():
    recs = [_rec("cheezit box", "pivot3", True, duration=6.0),
            _rec("cheezit box", "pivot3", False, True, 2, "no_ik in carry"),
            _rec("cheezit box", "pivot3", False, False, 3, "singularity in carry"),
            _rec("spam box", "pickup-pour", False, False, None, "no grasp partition: x"),
            _rec("spam box", "pivot3", True, duration=5.0)]
    md = summary_tables(recs)
    header = ("trials | feasible | certified infeasible | planner failures | alpha | "
              "median robot time (s) | failure causes |")
    for title in ("By object and skeleton", "By skeleton", "By object", "Failure causes"):
        assert f"## {title}" in md
    assert md.count(header) == 3
    assert "| cheezit box | pivot3 | 3 | 1 | 1 | 1 | 1-3 | 6.00 | no_ik in carry x1; " \
           "singularity in carry x1 |" in md
    assert "| pivot3 | 4 | 2 | 1 | 1 | 1-3 | 5.50 |" in md  # by skeleton: the median of 6 and 5
    assert "| spam box | 2 | 1 | 0 | 1 | 1 | 5.00 |" in md  # by object
    assert "| spam box | pickup-pour | 1 | 0 | 0 | 1 | - | - | no grasp partition: x x1 |" in md
    assert "| all | 5 | 2 | 1 | 2 | 1-3 | 5.50 |" in md
    assert "| singularity in carry | 1 | 0 |" in md and "| no_ik in carry | 1 | 1 |" in md


def test_random_task_sweep_writes_and_runs_the_tasks(tmp_path):
    from regrasp_exec.suite.tasks import make_tasks

    opts = SweepOptions(seed=4, workers=1, motion=False, out=tmp_path, random_tasks=2)
    s = run_sweep([], opts)
    assert s.done == 2 and s.total == 2
    written = sorted(p.name for p in (tmp_path / "tasks").glob("*.yaml"))
    tasks = make_tasks(2, 4)
    assert written == sorted(t.file_name for t in tasks)
    recs = {r["id"]: r for r in _records(tmp_path / "trials.jsonl")}
    for t in tasks:
        r = recs[f"{t.file_name[:-5]}#s4"]
        assert r["kind"] == t.kind and r["skeleton"] == t.skeleton and r["perturb"] is False
        assert r["object"] != t.kind.split()[0] and r["error"] is None, r
        assert r["certified"] in (None, False, True)
        assert (r["certified"] is None) == r["feasible"]
    md = (tmp_path / "summary.md").read_text()
    assert "2 random tasks (seed 4" in md and "## By skeleton" in md
    assert (tmp_path / "failures.txt").read_text().startswith("# plan\tcause")
    assert run_sweep([], opts).skipped == 2  # a rerun regenerates the same tasks and skips them
    with pytest.raises(Exception, match="not both"):
        run_sweep(PLANS, opts)


def test_cli_random_tasks_take_no_poses_and_no_plans(tmp_path, capsys):
    from regrasp_exec.cli import main

    out = str(tmp_path / "o")
    assert main(["sweep", "--random-tasks", "2", "--poses", "3", "--out", out]) == 2
    assert "no --poses with --random-tasks" in capsys.readouterr().err
    assert main(["sweep", *map(str, PLANS), "--random-tasks", "2", "--out", out]) == 2
    assert main(["sweep", "--out", out]) == 2
    assert "at least one plan file" in capsys.readouterr().err


def test_a_depth_image_plan_moves_as_its_cut_out_cloud(tmp_path):
    """A camera plan (depth image, camera pose) sweeps: the trial's object is the points cut
    out of the scene, saved in the base frame, with the scene keys dropped."""
    plan = REPO / "plans" / "camera_cheezit_pivot3.yaml"
    trial = make_trials([plan], 1, seed=0)[0]
    rec = run_trial(trial, False, str(tmp_path))
    assert rec["error"] is None and rec["feasible"], rec
    assert rec["object"].startswith("depth image ")


def test_sweep_grasp_choices_reach_the_trials_and_run_s_reproduce_a_run():
    from regrasp_exec.executive import RunOptions

    light = SweepOptions().run_options()
    assert (light.grasp_choices, light.last_grasp_choices, light.last_choice_tries) == (1, 2, 1)
    assert light.motion
    # a sweep with regrasp run's choices runs each trial as regrasp run would
    assert SweepOptions(grasp_choices=2, last_grasp_choices=3).run_options() == RunOptions()
    assert not SweepOptions(motion=False).run_options().motion
    assert SweepOptions(relax=True).run_options().relax and not light.relax


def test_sweep_summary_states_the_grasp_choices(tmp_path):
    run_sweep(PLANS[:1], SweepOptions(poses=1, seed=0, motion=False, out=tmp_path,
                                      grasp_choices=2, last_grasp_choices=3))
    first = (tmp_path / "summary.md").read_text().splitlines()[2]
    assert "feasible grasps compared per group 2, for the last 3)" in first
    run_sweep(PLANS[:1], SweepOptions(poses=1, seed=0, motion=False, out=tmp_path / "r",
                                      relax=True))
    first = (tmp_path / "r" / "summary.md").read_text().splitlines()[2]
    assert "for the last 2; joint paths relaxed (--relax))" in first


def test_sweep_rejects_zero_grasp_choices(tmp_path):
    r = subprocess.run([sys.executable, "-m", "regrasp_exec.cli", "sweep", str(PLANS[0]),
                        "--last-grasp-choices", "0", "--out", str(tmp_path / "s")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "--last-grasp-choices" in r.stderr and "at least 1 grasp compared" in r.stderr


def test_sweep_robot_option_runs_each_plan_on_that_robot(tmp_path):
    """``--robot fr3``: every trial's plan gets the FR3's robot file (and its base, the plan
    not placing one); a name without a robot file stops the sweep before it starts."""
    from regrasp_exec.cli import main
    from regrasp_exec.plan.parse import load_plan
    from regrasp_exec.suite.sweep import make_trials, with_robot

    plan_path = REPO / "plans" / "cheezit_pivot3.yaml"
    trials = make_trials([plan_path], 2, 0, robot="fr3")
    assert [t.robot for t in trials] == ["fr3", "fr3"]
    plan = load_plan(plan_path)
    moved = with_robot(plan, "fr3")
    assert plan.robot.name == "panda" and moved.robot.name == "fr3"
    assert moved.robot.arm_joints[0] == "fr3_joint1" and moved.robot_base == moved.robot.base
    assert moved.object == plan.object and moved.motions == plan.motions
    code = main(["sweep", str(plan_path), "--poses", "1", "--robot", "ur5",
                 "--out", str(tmp_path / "s")])
    assert code == 2 and not (tmp_path / "s" / "trials.jsonl").exists()


def test_summary_counts_obstacle_certificates_apart_with_clutter():
    """With obstacles in the trials, the tables say how many certificates an obstacle in
    the object's own way gave, and the feasible share of the trials not certified."""
    recs = [_rec("cheezit box", "pivot3", True, duration=6.0),
            _rec("cheezit box", "pivot3", False, True, 2, "object motion into an obstacle"),
            _rec("cheezit box", "pivot3", False, False, 3, "collision in approach"),
            _rec("cheezit box", "pivot3", True, duration=5.0)]
    for r in recs:
        r["obstacles"] = 3
    recs[1]["obstacle_certified"] = True
    md = summary_tables(recs)
    assert ("trials | feasible | certified infeasible | of which by an obstacle | "
            "feasible of not certified | planner failures |") in md
    assert "| pivot3 | 4 | 2 | 1 | 1 | 2/3 (67 %) | 1 | 1-3 | 5.50 |" in md
    plain = summary_tables([{**r, "obstacles": 0} for r in recs])
    assert "of which by an obstacle" not in plain


def test_grasp_metric_of_leaves_out_the_segments_the_executive_added():
    """A pickup-pour's motion has one more segment (the way back) than the metric has rows:
    the sweep's physics record takes the smallest over the segments that have one (it
    crashed with an IndexError on every pour task of the held-out sweeps)."""
    import numpy as np

    from regrasp_exec.suite.sweep import grasp_metric_of

    eta = np.array([[0.5, 0.9], [0.7, 0.2]])  # 2 segments x 2 candidates
    assert grasp_metric_of(eta, {"segments": [0, 1, 2], "cand_index": 0}) == 0.5
    assert grasp_metric_of(eta, {"segments": [1, 2], "cand_index": 1}) == 0.2
    assert grasp_metric_of(eta, {"segments": [2], "cand_index": 1}) is None
