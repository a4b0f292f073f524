"""Planner failures of `regrasp tasks 200 --seed 1` (issue 26), one test per class fixed.

* t0096 (CheezIt scan, three pivots): no grasp on the 5 cells of segment 1's region works
  (the hand in the table, or in the object on the way out, or no inverse kinematics); the
  free-angle search now looks at the other cells of positive metric too and finds grasps
  there, one of which the motion uses; it passes the independent trajectory check
  (tests/trajectory_check.py).
* t0189 (Pringles, slide-pivot-pivot-slide-pickup): the run stopped at segment 1, so only
  segment 1 was searched for a certificate; segment 2 no grasp can follow (every contact
  pair of positive metric, both signs, every angle: the hand in the table at some sample).
  Every segment of the plan is searched now; the certificate is confirmed by the outside
  search of tools/refute_certificates.py (its own hand placement and table test).
* t0012 (Pringles scan, mix5): segment 3 is followed by 50 contact pairs only with the
  angle changing from sample to sample; held fixed in windows (grasps/angle_windows.py) no
  window passes every sample, but only because the inverse kinematics did not converge:
  that proves nothing, so it is not certified (it once was), and certificate_check counts
  the undecided windows. The outside search finds no grasp either: a planner failure the
  project cannot certify.
"""

from __future__ import annotations

import importlib.util
from types import SimpleNamespace

import numpy as np

from tests.trajectory_check import check_trajectory, load_run

from ..conftest import REPO


def _task(index: int, tmp_path):
    from regrasp_exec.suite.tasks import make_tasks, save_tasks

    task = make_tasks(index + 1, 1)[index]
    (p,) = save_tasks([task], tmp_path, 1)
    return task, p


def test_the_free_angle_search_looks_beyond_the_region(tmp_path):
    from regrasp_exec.executive import RunOptions, run_plan, write_outputs

    task, p = _task(96, tmp_path)
    assert task.name.startswith("t0096-cheezit-box-scan"), task.name
    r = run_plan(p, RunOptions(workers=1))
    write_outputs(r, tmp_path / "out", human=False)
    assert r.feasible, r.report.get("reason")
    report, traj = load_run(tmp_path / "out")
    res = check_trajectory(report, traj)
    assert res.ok, res.failures[:5]
    searched = [s for s in r.report["free_angle_searches"]
                if s["group"] == [1] and s["of"] == "positive metric"]
    assert searched and searched[0]["found"] > 0, r.report["free_angle_searches"]
    # segment 1 is carried with a cell outside its region
    region = set(np.flatnonzero(r.stages.regions[1]).tolist())
    (used,) = [g["cand_index"] for g in r.report["motion"]["grasps_executed"]
               if 1 in g["segments"]]
    assert int(used) not in region, (used, sorted(region))


def test_a_segment_the_planner_did_not_reach_is_certified(tmp_path):
    from regrasp_exec.executive import RunOptions
    from regrasp_exec.executive.grasp_stages import grasp_stages
    from regrasp_exec.motion.certificates import certify_run
    from regrasp_exec.plan.parse import load_plan

    task, p = _task(189, tmp_path)
    assert task.name.startswith("t0189-pringles-cylinder"), task.name
    stages = grasp_stages(load_plan(p), RunOptions(workers=1), {})
    # the motion as it failed before: at segment 1, never at segment 2
    failed = SimpleNamespace(failure=SimpleNamespace(segments=(1,)))
    out = certify_run(stages, failed)
    assert out.text is not None and out.text.startswith("no grasp can follow segment 2"), (
        out.text, out.not_certified)
    spec = importlib.util.spec_from_file_location("refute",
                                                  REPO / "tools" / "refute_certificates.py")
    outside = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(outside)
    found = outside.refute(p, 2, 2.5, 4, 5)
    assert found["pairs"] > 0 and found["survivors"] == 0, found


def test_windows_failed_by_the_inverse_kinematics_alone_make_no_certificate(tmp_path):
    """t0012 (Pringles scan, mix5): the free-angle follow leaves 50 contact pairs and signs of
    segment 3 reachable at every sample, each at angles that move from sample to sample;
    with the angle held fixed in windows none passes every sample, and no bound rules a
    window out: every one is undecided (the inverse kinematics did not converge), so the
    segment is not certified, and the reason and certificate_check say what was searched
    and what is undecided. (cert6 certified it from these same windows.)"""
    from regrasp_exec.executive import RunOptions
    from regrasp_exec.executive.grasp_stages import grasp_stages
    from regrasp_exec.motion.certificates import certify_run
    from regrasp_exec.plan.parse import load_plan

    task, p = _task(12, tmp_path)
    assert task.name.startswith("t0012-pringles-cylinder-scan"), task.name
    stages = grasp_stages(load_plan(p), RunOptions(workers=1), {})
    failed = SimpleNamespace(failure=SimpleNamespace(segments=(3,)))
    out = certify_run(stages, failed)
    assert out.text is None, out.text
    assert "undecided" in out.not_certified and "held fixed in windows" in out.not_certified
    searches = {s["search"]: s for s in out.check["searches"]}
    assert searches["certificate"]["left"] > 0  # the free follow leaves targets
    w = searches["fixed-angle windows"]
    assert w["left"] == 0 and w["undecided_targets"] > 0 and sum(w["undecided"]) > 0, w
    assert w["widths_deg"][0] == 7.5 and w["near_mm"] == 1.0 and w["near_rad"] == 0.01
