"""The executive end to end: every shipped plan, the paper's results, feasibility reasons."""

from __future__ import annotations

import numpy as np
import pytest

from regrasp_exec.exceptions import MotionFailure
from regrasp_exec.executive import RunOptions, run_plan

from ..conftest import REPO

PLANS = sorted((REPO / "plans").glob("*.yaml"))
REAL = sorted((REPO / "tests" / "plans").glob("*.yaml"))
PIVOT3 = [p for p in PLANS + REAL if p.stem.endswith("pivot3") and "cloud" not in p.stem]


@pytest.mark.parametrize("path", PLANS + REAL, ids=[p.stem for p in PLANS + REAL])
def test_every_plan_gives_a_partition(path):
    r = run_plan(path, RunOptions(motion=False))
    rep = r.report
    assert r.feasible and rep["alpha"] == len(rep["partition"]) >= 1
    covered = sorted(i for g in rep["partition"] for i in g)
    assert covered == list(range(len(rep["segments"])))
    for group, gammas in zip(rep["partition"], rep["gamma"]):
        assert group == list(range(group[0], group[-1] + 1))  # contiguous
        assert min(gammas) >= 0.25
    for g in rep["grasps"]:  # a grasp pose, or none because no cell of it can be reached
        assert (g["ee_pose"] is None) == (g["options"] == 0)


@pytest.mark.parametrize("path", PIVOT3, ids=[p.stem for p in PIVOT3])
def test_pivot3_needs_two_grasps_as_in_the_paper(path):
    """Paper VI-A: {pivot, pivot, pivot} gives alpha = 2, Z = {{1,2},{3}} or {{1},{2,3}}."""
    rep = run_plan(path, RunOptions(motion=False)).report
    assert rep["alpha"] == 2
    assert rep["partition"] in ([[0, 1], [2]], [[0], [1, 2]])


def test_cheezit_slide_skeletons_as_in_the_paper():
    """Paper VI-A: {slide, pivot, slide} alpha 2; {slide, pivot, pickup} alpha 1 or 2 (CheezIt)."""
    sps = run_plan(REPO / "plans" / "cheezit_slide_pivot_slide.yaml", RunOptions(motion=False))
    spp = run_plan(REPO / "plans" / "cheezit_slide_pivot_pickup.yaml", RunOptions(motion=False))
    assert sps.report["alpha"] == 2
    assert spp.report["alpha"] in (1, 2)


def test_alpha_is_minimal_and_threshold_matters():
    from regrasp_exec.metric.partition import minimal_partition

    r = run_plan(REPO / "plans" / "cheezit_pivot3.yaml", RunOptions(motion=False))
    regions = r.stages.regions
    assert minimal_partition(regions, 0.0).alpha <= r.report["alpha"]
    assert minimal_partition(regions, 1.0).alpha >= r.report["alpha"]


@pytest.mark.parametrize("path", PLANS, ids=[p.stem for p in PLANS])
def test_every_shipped_plan_moves_or_says_why(path):
    r = run_plan(path, RunOptions(motion=True))
    m = r.report["motion"]
    assert m is not None
    if m["feasible"]:
        t = r.trajectory
        assert t is not None and t["q"].shape == (len(t["t"]), 7)
        assert np.allclose(np.diff(t["t"]), 0.001)
        names = {p["name"] for p in m["phases"]}
        assert {"transit", "approach", "close", "carry"} <= names
        carried = sorted({s for p in m["phases"] if p["name"] == "carry" for s in p["segments"]})
        assert carried == list(range(len(r.report["segments"])))
        for p in m["phases"]:
            assert p["ok"] and p["min_joint_margin"] >= 0.0
            if p["name"] == "carry":
                assert p["max_path_error"] <= 1e-3 and p["max_path_error_rad"] <= 0.01
    else:
        f = m["failure"]
        assert f["cause"] in MotionFailure.CAUSES and f["phase"]
        assert f["cause"] in m["reason"] and r.exit_code == 1


def test_infeasible_motion_names_phase_cause_and_joint(tmp_path):
    """A pour far out of reach: the report says which phase failed and why."""
    text = (REPO / "plans" / "spam_pour.yaml").read_text()
    import yaml

    plan = yaml.safe_load(text)
    plan["object"]["pose"]["xyz"] = [1.05, 0.0, plan["object"]["pose"]["xyz"][2]]
    point = plan["motions"][1]["screw"]["point"]
    plan["motions"][1]["screw"]["point"] = [point[0] + 0.55, point[1], point[2]]
    p = tmp_path / "far.yaml"
    p.write_text(yaml.safe_dump(plan))
    r = run_plan(p, RunOptions(motion=True))
    m = r.report["motion"]
    assert not r.feasible and r.exit_code == 1 and r.trajectory is None
    assert m["failure"]["cause"] in ("unreachable", "joint_limit", "singularity")
    assert m["failure"]["phase"] in m["reason"]
    # the object is in the air after the pickup: the group is not split there (a regrasp
    # would let it fall); with no grasp for both segments it is put down on the table
    # between them (the reverse of the pickup) and regrasped there, which fails too
    assert [s["group"] for s in m["splits"]] == [[0, 1]]
    place, lift = (s["index"] for s in m["inserted_segments"])
    assert m["splits"][0]["into"] == [[0, place], [lift, 1]]
    assert f"group [0, {place}]" in m["reason"]
    assert m["attempts"] and all("cause" in a for a in m["attempts"])


def test_regrasp_in_the_air_puts_the_object_down(tmp_path):
    """Pick up, then turn about a horizontal axis: the two regions share no cell, so the
    robot cannot regrasp in the air. It lowers the object onto the table (the reverse of
    the pickup), regrasps it there and lifts it back; the report lists the inserted steps
    and the trajectory passes the independent check."""
    import sys

    import yaml

    sys.path.insert(0, str(REPO / "tests"))
    from trajectory_check import check_trajectory

    plan = {"name": "pick-and-turn", "object": {
        "shape": "box", "size": [0.1, 0.06, 0.2], "mass": 0.3,
        "pose": {"xyz": [0.5, 0.0, 0.1], "rpy_deg": [0, 0, 0]}},
        "motions": [{"pickup": {"height": 0.08}},
                    {"screw": {"axis": [0, 1, 0], "point": [0.55, 0.0, 0.28], "pitch": 0.0,
                               "angle_deg": 90}}]}
    p = tmp_path / "pick_and_turn.yaml"
    p.write_text(yaml.safe_dump(plan))
    r = run_plan(p, RunOptions(motion=True))
    rep, m = r.report, r.report["motion"]
    assert rep["alpha_executed"] == 2
    assert r.feasible, rep["reason"]
    ins = m["inserted_segments"]
    assert [s["kind"] for s in ins] == ["place", "pickup"] and [s["index"] for s in ins] == [2, 3]
    # the put-down ends on the table where the lift starts, under the pickup's end pose
    place_end, lift_start = np.array(ins[0]["end_pose"]), np.array(ins[1]["start_pose"])
    assert np.allclose(place_end, lift_start, atol=1e-6)
    assert abs(place_end[2, 3] - 0.1) < 1e-3
    assert m["groups_executed"] == [[0, 2], [3, 1]]
    res = check_trajectory(rep, r.trajectory)
    assert res.ok, res.summary()


def _edge_then_pickup(tmp_path):
    import yaml

    plan = {"name": "edge-then-pickup", "object": {
        "shape": "box", "size": [0.1007, 0.0508, 0.0815], "mass": 0.388,
        "pose": {"xyz": [0.65, 0.159, 0.04075], "rpy_deg": [0, 0, 198.5]}},
        "motions": [{"slide": {"direction": [-0.4578, -0.8891, 0.0], "distance": 0.073}},
                    {"pivot": {"edge": "-y", "angle_deg": 49.0}},
                    {"pickup": {"height": 0.1}}]}
    p = tmp_path / "edge_then_pickup.yaml"
    p.write_text(yaml.safe_dump(plan))
    return run_plan(p, RunOptions(motion=True))


def test_tilted_on_an_edge_with_no_common_region_cell_is_held_by_a_positive_one(tmp_path):
    """A box pivoted 49 deg rests on an edge: it can be neither let go nor put down, so one
    grasp must serve the pivot and the pickup after it. Their grasping regions share no
    cell (this task was once certified infeasible for it), but cells of positive metric in
    both resist both tasks: one of them holds the box through, and the motion checks out."""
    import sys

    from regrasp_exec.metric.regions import group_cells

    sys.path.insert(0, str(REPO / "tests"))
    from trajectory_check import check_trajectory

    r = _edge_then_pickup(tmp_path)
    rep = r.report
    assert not group_cells(r.stages.regions, (1, 2)).any()  # the premise
    assert r.feasible and rep["certified"] is None
    m = rep["motion"]
    assert [1, 2] in m["groups_executed"]
    (merge,) = [x for x in m["merges"] if x["into"] == [1, 2]]
    assert "positive metric" in merge["reason"]
    # the grasp that serves both: a cell of positive metric in each
    gi = m["groups_executed"].index([1, 2])
    cell = m["grasps_executed"][gi]["cand_index"]
    assert np.all(r.stages.metric.eta[[1, 2], cell] > 0)
    res = check_trajectory(rep, r.trajectory)
    assert res.ok, res.summary()


def test_a_tilted_chain_with_no_common_positive_cell_is_certified(tmp_path):
    """The certificate of the chain is about cells of positive metric: with the pickup's
    metric made negative on every cell positive in the pivot, no grasp can hold the box
    through both, and the certificate says so (and is true of the metric it read)."""
    import dataclasses

    from regrasp_exec.motion.certificates import graspability_certificate

    r = _edge_then_pickup(tmp_path)
    assert r.feasible
    eta0 = np.array(r.stages.metric.eta, dtype=float)
    assert graspability_certificate(r.stages) is None  # the task as planned: no certificate

    def certificate(eta):
        return graspability_certificate(
            dataclasses.replace(r.stages, metric=dataclasses.replace(r.stages.metric, eta=eta)))

    eta = eta0.copy()
    eta[2, eta[1] > 0] = -1.0
    text = certificate(eta)
    assert text is not None and "neither let go nor put down" in text and "[1, 2]" in text
    # it is about that condition: with one common positive cell back (the one the run's
    # motion held the box through both segments with) there is no certificate
    m = r.report["motion"]
    cell = m["grasps_executed"][m["groups_executed"].index([1, 2])]["cand_index"]
    eta[2, cell] = eta0[2, cell]
    assert eta[1, cell] > 0 and eta[2, cell] > 0
    assert certificate(eta) is None

def test_grasp_choices_keep_the_fastest_motion():
    """With two feasible grasps compared per group, the motion is at most as long as with
    the first feasible one, and each group's kept grasp is among those that worked."""
    plan = REPO / "plans" / "cheezit_pivot3.yaml"
    one = run_plan(plan, RunOptions(grasp_choices=1, last_grasp_choices=1))
    two = run_plan(plan, RunOptions(grasp_choices=2, choice_tries=1, last_grasp_choices=2,
                                    last_choice_tries=1))
    assert one.feasible and two.feasible
    d1, d2 = one.report["motion"]["duration_s"], two.report["motion"]["duration_s"]
    assert d2 <= d1 + 1e-9
    assert len(two.report["motion"]["attempts"]) >= len(one.report["motion"]["attempts"])
    for g in two.report["motion"]["grasps_executed"]:
        times = {c["cand_index"]: c["robot_time_s"] for c in g["compared"]}
        assert 1 <= len(g["compared"]) <= 2 and g["cand_index"] in times
        assert times[g["cand_index"]] == min(times.values())
    assert any(len(g["compared"]) == 2 for g in two.report["motion"]["grasps_executed"])
    assert all(len(g["compared"]) == 1 for g in one.report["motion"]["grasps_executed"])
    # the last group (no later group depends on its choice) compares more by default
    more = run_plan(plan, RunOptions(grasp_choices=2, choice_tries=1))
    assert more.feasible
    last = more.report["motion"]["grasps_executed"][-1]["compared"]
    assert 2 < len(last) <= RunOptions().last_grasp_choices
    assert two.report["motion"]["grasps_executed"][-1]["compared"] == last[:2]  # same tries first
    assert more.report["motion"]["duration_s"] <= d2 + 1e-9


def test_strong_screen_rescues_a_group_whose_quick_screen_passes_nothing(tmp_path, monkeypatch):
    """The Ritz scan pivoted toward the robot at the sweep's pose 3 of seed 2: the quick
    reach screen passes one of group 0's 334 grasps, and it and the two unscreened tries
    fail; the strong screen (16 seeds at every key pose and way) passes many more, one of
    which then plans the whole motion, which the independent check accepts."""
    import sys

    from regrasp_exec import executive
    from regrasp_exec.plan.parse import load_plan
    from regrasp_exec.suite.sweep import _moved_plan, make_trials

    sys.path.insert(0, str(REPO / "tests"))
    from trajectory_check import check_trajectory

    plan_path = REPO / "plans" / "ritz_cloud_pivot3.yaml"
    trial = next(t for t in make_trials([plan_path], 4, 2) if t.pose_index == 3)
    plan = _moved_plan(load_plan(trial.plan), trial, tmp_path)
    rescued, screens = [], []
    orig_rescue, orig_screen = executive._MotionPlanner._rescue_tries, executive._MotionPlanner._screen

    def rescue(self, *a, **kw):
        out = orig_rescue(self, *a, **kw)
        rescued.extend(int(c.cand_index) for c in out)
        return out

    def screen(self, *a, **kw):
        out = orig_screen(self, *a, **kw)
        screens.append(dict(self.screened[-1]))
        return out

    monkeypatch.setattr(executive._MotionPlanner, "_rescue_tries", rescue)
    monkeypatch.setattr(executive._MotionPlanner, "_screen", screen)
    r = run_plan(plan, RunOptions())
    assert r.feasible, r.report["reason"]
    first = [s for s in screens if s["group"] == [0]]
    assert first[0]["strong"] is False and first[0]["reachable"] <= 1
    assert any(s["strong"] and s["reachable"] > 10 for s in first)
    g0 = r.report["motion"]["grasps_executed"][0]
    assert g0["segments"] == [0] and g0["cand_index"] in rescued
    res = check_trajectory(r.report, r.trajectory)
    assert res.ok, res.summary()


def test_relaxed_paths_are_faster_and_pass_the_independent_check(tmp_path):
    """RunOptions.relax: the same task, a shorter robot time, and the trajectory passes
    tests/trajectory_check.py (limits, the screws, collisions) like the default one."""
    from regrasp_exec.executive import write_outputs

    from ..trajectory_check import check_trajectory, load_run

    plan = REPO / "plans" / "cheezit_pivot3.yaml"
    base = run_plan(plan, RunOptions(grasp_choices=1, last_grasp_choices=1))
    fast = run_plan(plan, RunOptions(grasp_choices=1, last_grasp_choices=1, relax=True))
    assert base.feasible and fast.feasible
    assert fast.report["motion"]["duration_s"] < 0.95 * base.report["motion"]["duration_s"]
    write_outputs(fast, tmp_path)
    report, traj = load_run(tmp_path)
    check = check_trajectory(report, traj)
    assert check.ok, check.summary()
