"""Certificates that hold (issue 26): the two tasks once certified infeasible on the segment
whose grasps lie between the planner's 15 deg approach samples are not certified there; a
motion that is found passes the independent trajectory check (tests/trajectory_check.py);
the CheezIt x, x, y task's segment 2, which no grasp can follow (the hand in the table),
is certified, as the outside search confirms, and so is its segment 1 on the plan cut
after it (the joint limits' proof). Long: each plans a whole failing task."""

from __future__ import annotations

import yaml

from tests.trajectory_check import check_trajectory, load_run

from ..grasps.test_free_angle import CHEEZIT_XXY


def _run(plan_path, out):
    from regrasp_exec.executive import RunOptions, run_plan, write_outputs

    r = run_plan(plan_path, RunOptions(workers=1))
    write_outputs(r, out)
    return r


def _assert_held(r, out):
    rep = r.report
    assert rep["certified"] is not True, rep.get("certificate")
    if r.feasible:
        report, traj = load_run(out)
        res = check_trajectory(report, traj)
        assert res.ok, res.failures[:5]
    else:  # the run says why it certifies nothing
        assert "certificate_check" in rep and rep["certificate_check"]["searches"]


def test_the_cheezit_pivots_about_x_x_y_follow_segment_0_and_certify_only_segment_2(tmp_path):
    """CheezIt 0.16 x 0.06 x 0.21 m at (0.5, 0, 0.105), yaw 0, pivots +x, +x, +y: a grasp
    at an approach about 50 deg from straight down follows segment 0 (the issue's witness),
    and the planner finds one (the free-angle follower tries). No certificate may name
    segment 0; one on segment 2 is what the outside search confirms (the next test)."""
    p = tmp_path / "cheezit_xxy.yaml"
    p.write_text(yaml.safe_dump(CHEEZIT_XXY))
    r = _run(p, tmp_path / "out")
    rep = r.report
    if rep["certified"] is True:
        assert rep["certificate"].startswith("no grasp can follow segment 2"), rep["certificate"]
    else:
        _assert_held(r, tmp_path / "out")
    # segment 0 is done by some grasp now (it was where the run used to stop)
    groups = rep["motion"]["groups_executed"]
    assert any(0 in g for g in groups), groups


def test_the_cheezit_x_x_y_segment_2_is_certified_and_the_outside_search_agrees(tmp_path):
    """Segment 2 (the pivot about +y): every contact pair of positive metric, both signs,
    every approach angle, puts a vertex of the hand within 3 mm of the table at some sample
    (or the wrist beyond the arm's reach): certified, and the outside search
    (tools/refute_certificates.py: its own hand placement, table test and IK, 2.5 deg)
    finds no grasp clear of the table at every sample either."""
    from types import SimpleNamespace

    from regrasp_exec.executive import RunOptions
    from regrasp_exec.executive.grasp_stages import grasp_stages
    from regrasp_exec.motion.certificates import certify_run
    from regrasp_exec.plan.parse import load_plan

    from ..conftest import load_tool

    p = tmp_path / "cheezit_xxy.yaml"
    p.write_text(yaml.safe_dump(CHEEZIT_XXY))
    stages = grasp_stages(load_plan(p), RunOptions(workers=1), {})
    out = certify_run(stages, SimpleNamespace(failure=SimpleNamespace(segments=(2,))))
    assert out.text is not None and out.text.startswith("no grasp can follow segment 2"), (
        out.text, out.not_certified)
    outside = load_tool("refute_certificates")
    found = outside.refute(p, 2, 2.5, 4, 5)
    assert found["pairs"] > 0 and found["survivors"] == 0, found


def test_random_task_48_of_seed_31_is_not_certified(tmp_path):
    """`regrasp tasks 100 --seed 31`, task t0048 (Pringles scan, pivot-slide-pivot-pivot-
    pivot): once certified "no grasp can follow segment 2"; not any more."""
    from regrasp_exec.suite.tasks import make_tasks, save_tasks

    task = make_tasks(49, 31)[48]
    assert task.name.startswith("t0048-pringles-cylinder-scan"), task.name
    (p,) = save_tasks([task], tmp_path, 31)
    r = _run(p, tmp_path / "out")
    _assert_held(r, tmp_path / "out")


def test_the_cheezit_segment_1_windows_failed_by_the_inverse_kinematics_are_ruled_out_by_a_proof(
        tmp_path):
    """Where the CheezIt x, x, y run used to stop (segment 1): the free follow leaves
    contact pairs, the fixed-angle windows pass none, and some fail only by the inverse
    kinematics. That alone rules nothing out (cert6 certified "no grasp can follow segment 1"
    from such windows); until the nineteenth session they were undecided (the cross-check's
    moved pairs, a quarter cell from the grid's) and the segment not certified. Now a
    window that fails a sample is checked by the joint limits' proof there
    (kinematics/reach_proof.py: no configuration within the elbow's and the wrist's limits
    holds its grasp at any angle of it, within the planner's IK tolerance): it rules out
    every one of them, and the outside search (tools/refute_certificates.py: its own
    kinematics, hand placement and IK, 96768 grasps of which 5807 clear the table and the
    box) finds no grasp that follows the segment either. The plan is cut after segment 1
    (its segments 0 and 1 are the x, x, y plan's own), so segment 2's certificate by the
    bounds (the test above) does not answer first."""
    from types import SimpleNamespace

    from regrasp_exec.executive import RunOptions
    from regrasp_exec.executive.grasp_stages import grasp_stages
    from regrasp_exec.motion.certificates import certify_run
    from regrasp_exec.plan.parse import load_plan

    from ..conftest import load_tool

    p = tmp_path / "cheezit_xx.yaml"
    p.write_text(yaml.safe_dump({**CHEEZIT_XXY, "motions": CHEEZIT_XXY["motions"][:2]}))
    stages = grasp_stages(load_plan(p), RunOptions(workers=1), {})
    out = certify_run(stages, SimpleNamespace(failure=SimpleNamespace(segments=(1,))))
    assert out.text is not None and out.text.startswith("no grasp can follow segment 1"), (
        out.text, out.not_certified)
    w = [s for s in out.check["searches"] if s["search"].endswith("windows")]
    assert w and all(s["segment"] == 1 and s["left"] == 0 for s in w), w
    assert all(s["undecided_targets"] == 0 and sum(s["undecided"]) == 0 for s in w), w
    assert any(sum(s["ruled_out_by_limits"]) > 0 for s in w), w
    outside = load_tool("refute_certificates")
    found = outside.refute(p, 1, 2.5, 4, 5)
    assert found["palm_clear"] > 0 and found["survivors"] == 0, found
