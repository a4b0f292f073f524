"""Tests of regrasp_exec.timing.fingers: how the fingers move along a retreat, transit and approach
timed as one motion (the motion's collision checks are exercised by
the runs of tests/executive/test_trajectory.py)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from regrasp_exec.plan.plan_types import GripperSpec
from regrasp_exec.timing.fingers import (
    OPEN_FIRST_M,
    FingerSchedule,
    finger_plans,
    reachable_opening,
)

GRIP = GripperSpec()
T_LEAD, T_PRE, T_END = 0.2, 1.1, 1.35  # retreat end, pre-grasp, approach end (s)


def _lead(width=0.05, opening=0.07):
    return SimpleNamespace(width=width, opening=opening)


def _samples(sched: FingerSchedule):
    t = np.arange(0.0, T_END + 1e-9, 1e-3)
    return t, sched.at(t)


def test_fastest_plan_opens_on_during_the_retreat_and_closes_while_approaching():
    plans = finger_plans(GRIP, _lead(), 0.06, 0.042, T_LEAD, T_PRE, T_END)
    assert len(plans) == 3
    (open_to, sched), (full, _), (full2, last) = plans
    assert open_to == pytest.approx(0.05 + OPEN_FIRST_M) and full == full2 == 0.07
    t, w = _samples(sched)
    assert w[0] == pytest.approx(open_to) and w[-1] == pytest.approx(0.042)
    moving = np.flatnonzero(np.abs(np.diff(w)) > 0)
    assert t[moving[0]] == 0.0  # the fingers move from the retreat's start
    assert np.abs(np.diff(w)).max() / 1e-3 <= GRIP.speed * (1 + 1e-9)
    # reaching the next opening before the pre-grasp, closing only afterwards
    assert np.all(w[(t > T_LEAD) & (t < T_PRE)] >= 0.06 - 1e-12)
    # the last plan: fully open, then the move to 0.06 at the transit's start, no closing
    t, w = _samples(last)
    assert np.all(w[t <= T_LEAD] == 0.07) and w[-1] == pytest.approx(0.06)


def test_late_plans_change_the_opening_at_the_transits_end():
    plans = finger_plans(GRIP, _lead(), 0.06, 0.042, T_LEAD, T_PRE, T_END, late=True)
    assert [o for o, _ in plans] == [0.07, 0.07]  # fully open, no opening on
    t, w = _samples(plans[1][1])
    assert np.all(w[t <= T_PRE - GRIP.motion_time(0.07, 0.06) + 1e-9] == 0.07)
    assert w[np.searchsorted(t, T_PRE)] == pytest.approx(0.06)  # done at the pre-grasp


def test_a_way_not_done_at_the_pre_grasp_is_left_out():
    """Closing from 7 cm to 3 cm takes 0.45 s: with 0.23 s of transit only the way that
    starts at the retreat's start (from 5.2 cm) is done at the pre-grasp."""
    t_pre = T_LEAD + 0.5 * GRIP.motion_time(0.07, 0.03)
    plans = finger_plans(GRIP, _lead(), 0.03, None, T_LEAD, t_pre, t_pre + 0.2)
    assert [o for o, _ in plans] == [pytest.approx(0.05 + OPEN_FIRST_M)]
    assert finger_plans(GRIP, _lead(), 0.03, None, T_LEAD, t_pre, t_pre + 0.2, late=True) == []


def test_without_a_retreat_only_the_close_moves():
    plans = finger_plans(GRIP, None, 0.06, 0.042, 0.0, T_PRE, T_END)
    assert [o for o, _ in plans] == [None, None]
    t, w = _samples(plans[0][1])
    assert w[0] == 0.06 and w[-1] == pytest.approx(0.042)
    assert np.all(w[t <= T_END - GRIP.motion_time(0.06, 0.042) + 1e-9] == 0.06)


@pytest.mark.parametrize("seconds", [0.01, 0.05, 0.1, 0.2, 0.5])
def test_reachable_opening_is_the_move_that_takes_that_long(seconds):
    d = reachable_opening(GRIP, seconds)
    assert GRIP.motion_time(0.0, d) == pytest.approx(seconds)
