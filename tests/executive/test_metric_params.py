"""The grasp metric's parameters: the paper's soft finger by default, the hand's pads with
``RunOptions(hand_metric=True)``."""

from __future__ import annotations

import pytest

from regrasp_exec.executive import RunOptions
from regrasp_exec.executive.grasp_stages import metric_params
from regrasp_exec.plan.parse import load_plan

from ..conftest import REPO


def test_hand_metric_uses_the_pads_and_the_grasp_force():
    plan = load_plan(REPO / "plans" / "cheezit_pivot3.yaml")
    grip = plan.robot.gripper
    paper = metric_params(plan, RunOptions())
    hand = metric_params(plan, RunOptions(hand_metric=True))
    assert (paper.e_r, paper.f_max) == (grip.e_r, grip.f_max) == (0.2, 30.0)
    assert hand.e_r == pytest.approx(0.0069, abs=1e-4) and hand.f_max == grip.grasp_force == 70.0
    assert hand.mu == paper.mu == plan.environment.friction.gripper
