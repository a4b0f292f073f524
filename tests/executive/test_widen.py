"""executive/widen.py: where a motion failed although its segment's region has cells that
follow the segment, the region is widened to every cell of positive metric that follows it,
once."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np

from regrasp_exec.exceptions import MotionFailure
from regrasp_exec.executive import RunOptions, run_plan
from regrasp_exec.executive.widen import widened
from regrasp_exec.grasps.reach import reachable_cells

from ..conftest import REPO


def test_a_failed_segment_whose_region_follows_it_is_widened_once(panda):
    """Segment 1 of cheezit_pivot3 fails (a stand-in failure): its region grows by the cells
    that follow it and have a positive metric. Every cell's metric is positive there, so
    every other follower outside the region is given a negative one first: those must stay
    out."""
    st = run_plan(REPO / "plans" / "cheezit_pivot3.yaml", RunOptions(motion=False)).stages
    failed = SimpleNamespace(failure=MotionFailure("carry", "collision", (1,), None, "stand-in"))
    before = np.asarray(st.regions_executed if st.regions_executed is not None else st.regions)
    supported = np.asarray(st.candidates.supported, dtype=bool)
    grip = st.plan.robot.gripper
    # "follows": the exhaustive reach check (grasps.reach, tested in tests/grasps/test_reach.py),
    # on every supported cell (a cell's check does not depend on the others checked with it)
    follows = reachable_cells(panda, st.segments, st.candidates, supported, 1,
                              extents=st.obj.box.extents, finger_depth=grip.finger_depth,
                              max_opening=grip.max_opening, table_height=st.obj.table_height,
                              margin=st.plan.robot.clearance_margin)
    outside = np.flatnonzero(follows & ~before[1])
    assert len(outside) >= 4  # the premise: the region can grow
    eta = np.array(st.metric.eta, dtype=float)
    assert np.all(eta[1, supported] > 0)
    eta[1, outside[::2]] = -1.0  # followers that cannot resist the task
    st = dataclasses.replace(st, metric=dataclasses.replace(st.metric, eta=eta))
    wide = widened(st, failed)
    assert wide is not None
    after = np.asarray(wide.regions_executed)
    positive = supported & np.isfinite(eta[1]) & (eta[1] > 0)  # from the raw metric
    assert np.array_equal(after[1], before[1] | (follows & positive))  # region and followers
    assert after[1][outside[1::2]].all() and not after[1][outside[::2]].any()
    assert (supported & ~follows & ~after[1]).any()  # cells that do not follow stay out
    assert np.array_equal(np.delete(after, 1, axis=0), np.delete(before, 1, axis=0))
    assert "every cell of positive metric that follows it" in wide.partition_difference
    assert widened(wide, failed) is None  # nothing more to add: the run's loop ends
