"""Planner failures of `regrasp tasks 200 --seed 1` (issue 26), one test per class fixed.

* t0096 (CheezIt scan, three pivots): no grasp on the 5 cells of segment 1's region worked
  (the hand in the table, or in the object on the way out, or no inverse kinematics); the
  free-angle search looks at the other cells of positive metric too and finds grasps
  there; the motion passes the independent trajectory check (tests/trajectory_check.py).
* t0189 (Pringles, slide-pivot-pivot-slide-pickup): the run stopped at segment 1, so only
  segment 1 was searched for a certificate; segment 2 no grasp can follow (every contact
  pair of positive metric, both signs, every angle: the hand in the table at some sample).
  Every segment of the plan is searched now; the certificate is confirmed by the outside
  search of tools/refute_certificates.py (its own hand placement and table test).
* t0012 (Pringles scan, mix5): segment 3 is followed by 50 contact pairs only with the
  angle changing from sample to sample; held fixed in windows (grasps/angle_windows.py) no
  window passed every sample, but only because the inverse kinematics did not converge,
  which proves nothing (cert6 certified it so). With the arm's reach bounded tightly
  (kinematics/axis_ik.py: the last joint's origin within 0.8076 m of the shoulder, joint
  6's circle within 0.7196 m) the bounds rule out every window before any inverse
  kinematics: certified, and the outside search (tools/refute_certificates.py: its own
  kinematics, hand placement and IK) finds no grasp that follows the segment either.
"""

from __future__ import annotations

from types import SimpleNamespace

from tests.trajectory_check import check_trajectory, load_run

from ..conftest import load_tool


def _task(index: int, tmp_path):
    from regrasp_exec.suite.tasks import make_tasks, save_tasks

    task = make_tasks(index + 1, 1)[index]
    (p,) = save_tasks([task], tmp_path, 1)
    return task, p


def _certify(index: int, name: str, segment: int, tmp_path):
    """Task ``index`` of seed 1 (its name starting with ``name``), its certification run as
    if the motion had failed at ``segment``: ``(plan path, CertifyOutcome)``."""
    from regrasp_exec.executive import RunOptions
    from regrasp_exec.executive.grasp_stages import grasp_stages
    from regrasp_exec.motion.certificates import certify_run
    from regrasp_exec.plan.parse import load_plan

    task, p = _task(index, tmp_path)
    assert task.name.startswith(name), task.name
    stages = grasp_stages(load_plan(p), RunOptions(workers=1), {})
    return p, certify_run(stages, SimpleNamespace(failure=SimpleNamespace(segments=(segment,))))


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
    # segment 1 is carried with a cell of positive metric for it (the region's own cells
    # were all tried first; with the tighter reach bound of the eighteenth session the
    # planner finds a grasp of region cell 42, before it one outside the region)
    from regrasp_exec.metric.regions import positive_cells

    useful = positive_cells(r.stages.metric.eta, r.stages.candidates.supported)
    (used,) = [g["cand_index"] for g in r.report["motion"]["grasps_executed"]
               if 1 in g["segments"]]
    assert useful[1, int(used)], used


def test_a_segment_the_planner_did_not_reach_is_certified(tmp_path):
    # the motion as it failed before: at segment 1, never at segment 2
    p, out = _certify(189, "t0189-pringles-cylinder", 1, tmp_path)
    assert out.text is not None and out.text.startswith("no grasp can follow segment 2"), (
        out.text, out.not_certified)
    outside = load_tool("refute_certificates")
    found = outside.refute(p, 2, 2.5, 4, 5)
    assert found["pairs"] > 0 and found["survivors"] == 0, found


def test_t0012s_windows_are_ruled_out_by_the_reach_bounds_and_the_outside_search_agrees(tmp_path):
    """t0012 (Pringles scan, mix5): the free-angle follow leaves 50 contact pairs and signs of
    segment 3 reachable at every sample, each at angles that move from sample to sample;
    held fixed in windows, every window is ruled out by the bounds (no inverse kinematics
    decides anything): certified, and the outside search finds no grasp that follows the
    segment. (cert6 certified it from windows the inverse kinematics failed; cert7 left it
    undecided; the tighter reach bounds prove it.)"""
    p, out = _certify(12, "t0012-pringles-cylinder-scan", 3, tmp_path)
    assert out.text is not None and out.text.startswith("no grasp can follow segment 3"), (
        out.text, out.not_certified)
    searches = {s["search"]: s for s in out.check["searches"]}
    assert searches["certificate"]["left"] > 0  # the free follow leaves targets
    w = searches["fixed-angle windows"]
    assert w["left"] == 0 and w["undecided_targets"] == 0 and sum(w["undecided"]) == 0, w
    assert sum(w["ruled_out_by_bounds"]) > 0, w
    outside = load_tool("refute_certificates")
    found = outside.refute(p, 3, 2.5, 4, 5)
    assert found["palm_clear"] > 0 and found["survivors"] == 0, found


def test_t0165s_windows_the_ik_failed_are_out_of_the_joint_limits_reach(tmp_path):
    """t0165 (Ritz scan, mix5): segment 2's windows that the inverse kinematics fails at a
    sample were undecided (the eighteenth session: 18 targets, 155 windows); at the sample
    they fail, no configuration within the elbow's and the wrist's joint limits holds their
    grasps (kinematics/reach_proof.py, the wrist's fifth joint at its limit): certified,
    and the outside search (tools/refute_certificates.py: its own kinematics, hand
    placement and IK) finds no grasp that follows the segment. Since the twentieth session
    the proof runs before the inverse kinematics: it rules out every window there, and the
    windows cost no solve at all."""
    p, out = _certify(165, "t0165-ritz-box-scan", 2, tmp_path)
    assert out.text is not None and out.text.startswith("no grasp can follow segment 2"), (
        out.text, out.not_certified)
    w = next(s for s in out.check["searches"] if s["search"] == "fixed-angle windows"
             and s["segment"] == 2)
    assert w["undecided_targets"] == 0 and sum(w["ruled_out_by_limits"]) > 0, w
    assert w["ruled_out_before_solving"] == w["ruled_out_by_limits"] and w["solves"] == 0, w
    outside = load_tool("refute_certificates")
    found = outside.refute(p, 2, 2.5, 4, 5)
    assert found["palm_clear"] > 0 and found["survivors"] == 0, found
