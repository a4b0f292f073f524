"""Grasp tries computed in forked children: the same motion as one after the other."""

from __future__ import annotations

import os
import pickle
import time

import numpy as np
import pytest

from regrasp_exec.exceptions import MotionFailure
from regrasp_exec.executive import RunOptions, run_plan
from regrasp_exec.executive import groups as groups_mod
from regrasp_exec.executive.forked import Forked, can_fork

from ..conftest import REPO

pytestmark = pytest.mark.skipif(not can_fork(), reason="no os.fork on this platform")


def test_the_child_computes_and_sends_its_result():
    job = Forked(lambda: (os.getpid(), np.arange(5.0)))
    ok, (pid, arr) = job.result()
    assert ok and pid != os.getpid()
    np.testing.assert_array_equal(arr, np.arange(5.0))
    with pytest.raises(RuntimeError):
        job.result()


def test_a_child_that_fails_sends_nothing():
    assert Forked(lambda: 1 / 0).result() == (False, None)
    assert Forked(lambda: (lambda: None)).result() == (False, None)  # does not pickle


def test_a_cancelled_child_is_gone():
    job = Forked(lambda: time.sleep(60))
    pid = job._pid
    job.cancel()
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def test_a_motion_failure_pickles_with_its_evidence():
    f = MotionFailure("carry", "joint_limit", (1, 2), "panda_joint4", "at its upper limit")
    g = pickle.loads(pickle.dumps(f))
    assert (g.phase, g.cause, g.segments, g.joint, g.detail, str(g)) == (
        f.phase, f.cause, f.segments, f.joint, f.detail, str(f))


def _without_timings(report: dict) -> dict:
    return {k: v for k, v in report.items() if k != "timings_s"}


def test_two_workers_plan_the_same_motion(monkeypatch):
    """cheezit_pivot3 compares 2 and 3 grasps in its groups (one try fails): with 2 workers
    some tries come from children, a retreat sent back by a child runs into the next
    transit, and the report and the trajectory are those of one worker, bit for bit."""
    plan = REPO / "plans" / "cheezit_pivot3.yaml"
    taken = []
    orig = groups_mod._GroupLoop._taken

    def spy(self, ahead, k):
        out = orig(self, ahead, k)
        taken.append(out is not None)
        return out

    monkeypatch.setattr(groups_mod._GroupLoop, "_taken", spy)
    one = run_plan(plan, RunOptions(workers=1))
    assert not any(taken)  # nothing forked with one worker
    taken.clear()
    two = run_plan(plan, RunOptions(workers=2))
    assert sum(taken) >= 2  # tries that came from a child
    assert one.feasible and two.feasible
    assert _without_timings(one.report) == _without_timings(two.report)
    assert one.trajectory.keys() == two.trajectory.keys()
    for key in one.trajectory:
        np.testing.assert_array_equal(one.trajectory[key], two.trajectory[key])


def test_the_next_groups_screen_from_a_child_is_the_screen(monkeypatch):
    """cheezit_pivot3's second group is screened in a child while the first group's last
    compared try runs alone (tries._Tries._prefetch_screen): that screen is taken, and the
    run is the one-worker run bit for bit."""
    plan = REPO / "plans" / "cheezit_pivot3.yaml"
    used = []
    orig = groups_mod._GroupLoop._prefetched_screen

    def spy(self, group, release):
        out = orig(self, group, release)
        used.append((group, out is not None))
        return out

    monkeypatch.setattr(groups_mod._GroupLoop, "_prefetched_screen", spy)
    two = run_plan(plan, RunOptions(workers=2))
    assert any(ok for _, ok in used)
    one = run_plan(plan, RunOptions(workers=1))
    assert _without_timings(one.report) == _without_timings(two.report)
    for key in one.trajectory:
        np.testing.assert_array_equal(one.trajectory[key], two.trajectory[key])


def test_three_workers_fork_the_tries_certain_to_be_made(monkeypatch):
    """With 3 workers cheezit_pivot3's last group forks its second and third compared tries
    at once (the comparison makes both whatever the first gives); the motion is the
    one-worker motion bit for bit."""
    from regrasp_exec.executive import tries as tries_mod

    plan = REPO / "plans" / "cheezit_pivot3.yaml"
    counts = []
    orig_taken = groups_mod._GroupLoop._taken

    def taken(self, ahead, k):
        counts.append(len(ahead))
        return orig_taken(self, ahead, k)

    monkeypatch.setattr(groups_mod._GroupLoop, "_taken", taken)
    three = run_plan(plan, RunOptions(workers=3))
    assert max(counts) >= 2  # two tries in children at once
    one = run_plan(plan, RunOptions(workers=1))
    assert _without_timings(one.report) == _without_timings(three.report)
    for key in one.trajectory:
        np.testing.assert_array_equal(one.trajectory[key], three.trajectory[key])
    # the rule: with 3 choices to find, tries k+1 and k+2 are made whatever try k gives
    assert tries_mod._certain(2, 0, 0, None, 3, 2)
    assert not tries_mod._certain(2, 0, 0, None, 2, 2)  # try 0 and 1 working would end it
    assert not tries_mod._certain(3, 0, 0, None, 3, 2)
    assert not tries_mod._certain(4, 2, 0, 0, 5, 2)  # beyond `more` tries of the first that worked


def test_the_metric_figures_drawn_on_an_idle_core_are_the_reports():
    """run_plan(early_figures=True) draws cheezit_pivot3's metric figures in a child where a
    try runs alone: the same PNGs as drawn from the run's artifacts; a figure of another
    metric is not taken for them."""
    import dataclasses

    from regrasp_exec.report.plots import plot_segment_metric, same_metric_figure

    plan = REPO / "plans" / "cheezit_pivot3.yaml"
    res = run_plan(plan, RunOptions(workers=2), early_figures=True)
    assert res.early_figures is not None and len(res.early_figures) == res.artifacts.n_segments
    for s in range(res.artifacts.n_segments):
        assert res.early_figures[f"metric_seg{s}.png"] == plot_segment_metric(res.artifacts, s, None)
    assert run_plan(plan, RunOptions(workers=1), early_figures=True).early_figures is None
    art = res.artifacts
    other = dataclasses.replace(art, regions=~np.asarray(art.regions))
    assert same_metric_figure(art, art, 0) and not same_metric_figure(art, other, 0)
    eta = np.array(art.eta, dtype=float)
    eta[1, 0] += 1.0
    assert same_metric_figure(art, dataclasses.replace(art, eta=eta), 0)  # segment 1 changed
    assert not same_metric_figure(art, dataclasses.replace(art, eta=eta), 1)
