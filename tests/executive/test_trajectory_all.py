"""The independent trajectory check (tests/trajectory_check.py) on every shipped plan."""

from __future__ import annotations

import pytest

from regrasp_exec.executive import RunOptions, run_plan, write_outputs

from ..conftest import REPO
from ..trajectory_check import check_trajectory, load_run

PLANS = sorted((REPO / "plans").glob("*.yaml"))


@pytest.mark.parametrize("path", PLANS, ids=[p.stem for p in PLANS])
def test_shipped_plan_trajectory_passes_the_independent_check(path, tmp_path):
    result = run_plan(path, RunOptions(motion=True))
    if not result.feasible:
        pytest.fail(f"{path.stem} is infeasible: {result.report['reason']}")
    write_outputs(result, tmp_path)
    report, traj = load_run(tmp_path)
    check = check_trajectory(report, traj)
    assert check.ok, check.summary()
