"""executive/widen.py: where a motion failed although its segment's region has cells that
follow the segment, the region is widened to every cell of positive metric that follows it,
once."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from regrasp_exec.exceptions import MotionFailure
from regrasp_exec.executive import RunOptions, run_plan
from regrasp_exec.executive.widen import widened
from regrasp_exec.grasps.reach import reachable_cells
from regrasp_exec.metric.regions import positive_cells

from ..conftest import REPO


def test_a_failed_segment_whose_region_follows_it_is_widened_once(panda):
    st = run_plan(REPO / "plans" / "cheezit_pivot3.yaml", RunOptions(motion=False)).stages
    failed = SimpleNamespace(failure=MotionFailure("carry", "collision", (1,), None, "stand-in"))
    wide = widened(st, failed)
    assert wide is not None
    before = np.asarray(st.regions_executed if st.regions_executed is not None else st.regions)
    after = np.asarray(wide.regions_executed)
    grip = st.plan.robot.gripper
    follows = reachable_cells(panda, st.segments, st.candidates,
                              positive_cells(st.metric.eta, st.candidates.supported)[1], 1,
                              extents=st.obj.box.extents, finger_depth=grip.finger_depth,
                              max_opening=grip.max_opening, table_height=st.obj.table_height,
                              margin=st.plan.robot.clearance_margin)
    assert np.array_equal(after[1], before[1] | follows)  # the region and every follower
    assert after[1].sum() > before[1].sum()
    assert np.array_equal(np.delete(after, 1, axis=0), np.delete(before, 1, axis=0))
    assert "every cell of positive metric that follows it" in wide.partition_difference
    assert widened(wide, failed) is None  # nothing more to add: the run's loop ends
