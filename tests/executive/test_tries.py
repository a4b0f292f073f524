"""Which grasps a group tries (executive/tries.py): the reach screen in chunks."""

from __future__ import annotations

import numpy as np

from ..conftest import REPO


def test_the_screen_in_chunks_keeps_the_first_grasps_of_the_whole_screen():
    """``_screen(enough=k)`` screens the ordered grasps a chunk at a time until k pass: the
    grasps it passes, their hints and ways are the first k of the screen of all the grasps
    at once (a grasp's screen does not depend on the others in its batch), with fewer
    grasps screened."""
    from regrasp_exec.executive import RunOptions
    from regrasp_exec.executive.grasp_stages import grasp_stages
    from regrasp_exec.executive.planner import _MotionPlanner
    from regrasp_exec.executive.tries import SCREEN_CHUNK
    from regrasp_exec.plan.parse import load_plan

    plan = load_plan(REPO / "plans" / "cheezit_pivot3.yaml")
    st = grasp_stages(plan, RunOptions(), {})
    group, opts = tuple(st.executed.groups[1]), st.grasps[1]
    planner = _MotionPlanner(st, RunOptions(workers=1), None)
    whole = planner._screen(group, planner._ordered(group, opts))
    full = planner.screened[-1]
    lazy = planner._screen(group, planner._ordered(group, opts), enough=12)
    part = planner.screened[-1]
    assert full["screened"] == full["grasps"] > 2 * SCREEN_CHUNK
    assert part["screened"] < full["grasps"] and part["reachable"] >= 12
    n = part["reachable"]
    assert [(int(c.cand_index), c.objMtcp.tobytes()) for c in lazy[:n]] == [
        (int(c.cand_index), c.objMtcp.tobytes()) for c in whole[:n]]
    for a, b in zip(lazy[:n], whole[:n]):
        np.testing.assert_array_equal(planner.hints[a], planner.hints[b])
        assert planner.exits[a] == planner.exits[b]
