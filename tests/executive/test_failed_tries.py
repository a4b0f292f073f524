"""The failed grasp tries of a run's plans, kept by their inputs (executive/attempt.py
``try_grasp``): a plan made again (a run whose first plan fails plans again) returns the
failures of the same tries without computing them, to the same motion."""

from __future__ import annotations

import numpy as np

from ..conftest import REPO


def test_a_plan_made_again_reuses_its_failed_tries_to_the_same_motion(monkeypatch):
    from regrasp_exec.executive import RunOptions
    from regrasp_exec.executive.attempt import _Attempts
    from regrasp_exec.executive.grasp_stages import grasp_stages
    from regrasp_exec.executive.pipeline import plan_motion
    from regrasp_exec.plan.parse import load_plan

    st = grasp_stages(load_plan(REPO / "plans" / "cheezit_pivot3.yaml"), RunOptions(), {})
    options = RunOptions(workers=1)
    made = []
    real = _Attempts._try_grasp

    def counted(self, *args, **kwargs):
        made.append(args[:2])
        return real(self, *args, **kwargs)

    monkeypatch.setattr(_Attempts, "_try_grasp", counted)
    tried: dict = {}
    first = plan_motion(st, options, failed_tries=tried)
    n_first, n_failed = len(made), len(tried)
    assert first.feasible and n_failed == len(first.attempts) > 0  # premise: some fail
    again = plan_motion(st, options, failed_tries=tried)
    assert len(made) - n_first == n_first - n_failed  # only the tries that worked
    assert again.attempts == first.attempts
    assert [p.name for p in again.phases] == [p.name for p in first.phases]
    np.testing.assert_array_equal(again.trajectory["q"], first.trajectory["q"])
    # without the kept failures, every try is made
    alone = plan_motion(st, options)
    assert len(made) - 2 * n_first + n_failed == n_first
    np.testing.assert_array_equal(alone.trajectory["q"], first.trajectory["q"])
