"""A second try with cells of lower metric where no cell of a region can follow its segment.

The grasping region of a segment is a quality threshold (``eta_n >= thresholds.eta``);
when the motion fails and no grasp of some failed segment's executed region can follow
that segment (the exhaustive reach check of :func:`reach.reachable_cells`: the hand out of
the table and the TCP reachable within the joint limits at every sample), the cells of
positive metric that do follow it are just as able to do the task. :func:`widened` gives
the stages with such segments' regions replaced by the best of those cells
(:func:`regions.holdable_regions` with "holdable" meaning "follows the segment"), the
executed partition and the grasps recomputed; the run plans the motion once more on them.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .grasp_stages import group_grasps


def widened(stages, motion):
    """The stages with unreachable regions replaced by reachable cells, or None.

    Args:
        stages: The :class:`pipeline.Stages` of a run whose motion failed.
        motion: Its :class:`phases.MotionResult` (the failure names the segments).

    Returns:
        New stages (``regions_executed``, ``executed``, ``grasps`` and
        ``partition_difference`` replaced), or None when there is nothing to widen. A
        failed segment's region that no grasp can follow is replaced by the best cells
        of positive metric that can; when every failed segment's region has cells that
        follow it, each such region is widened to every cell of positive metric that
        follows its segment (once: a second call finds nothing to add).
    """
    from ..grasps.reach import reachable_cells
    from ..kinematics.robots import load_robot
    from ..metric.partition import minimal_partition
    from ..metric.regions import GAMMA_ANY, holdable_regions, positive_cells

    plan, segs = stages.plan, stages.segments
    failed = sorted({i for i in (motion.failure.segments if motion.failure is not None else ())
                     if i < len(segs)})
    if not failed:
        return None
    current = np.array(stages.regions if stages.regions_executed is None
                       else stages.regions_executed, dtype=bool)
    eta = np.asarray(stages.metric.eta, dtype=float)
    supported = np.asarray(stages.candidates.supported, dtype=bool)
    useful = positive_cells(eta, supported)
    robot = load_robot(plan.robot, plan.robot_base.matrix())
    grip = plan.robot.gripper
    ext, table = stages.obj.box.extents, stages.obj.table_height
    follows = np.ones_like(current)
    kw = dict(extents=ext, finger_depth=grip.finger_depth, max_opening=grip.max_opening,
              table_height=table, margin=plan.robot.clearance_margin)
    # which cells of positive metric follow each failed segment (a cell's check does not
    # depend on the other cells checked with it, so the region's own cells are among them)
    useful_follows = {i: reachable_cells(robot, segs, stages.candidates, useful[i] | current[i],
                                         i, **kw) for i in failed}
    for i in failed:
        if (useful_follows[i] & current[i]).any():
            continue  # some cell of the region follows: the planner, not the region, failed
        follows[i] = useful_follows[i] & useful[i]
    regions, replaced = holdable_regions(eta, supported, current, follows, plan.thresholds.eta)
    grown: list[tuple[int, int]] = []
    if not replaced:
        # every failed segment's region has cells that follow it, and still no motion was
        # found: every cell of positive metric that follows the segment may serve it (the
        # region's own cells keep their place first in the grasp order, by eta_n)
        for i in failed:
            f = useful_follows[i] & useful[i]
            if (f & ~current[i]).any():
                regions[i] = current[i] | f
                grown.append((i, int(current[i].sum())))
    if not replaced and not grown:
        return None
    mask = stages.graspable
    executed = minimal_partition(regions, plan.thresholds.gamma, start_mask=mask)
    if not executed.feasible:
        executed = minimal_partition(regions, GAMMA_ANY, start_mask=mask)
    if not executed.feasible:
        return None
    grasps = group_grasps(stages.candidates, executed, stages.eta_n, segs, ext, table, grip,
                          stages.from_below)
    why = "; ".join(
        f"no grasp of segment {i}'s region ({int(current[i].sum())} cells) can follow the "
        f"segment within the joint limits (exhaustive reach check), so it is executed with the "
        f"{int(regions[i].sum())} best cells of positive metric that can"
        for i in replaced)
    why = "; ".join(filter(None, [why] + [
        f"no motion was found with segment {i}'s region ({n} cells), so it is executed with "
        f"every cell of positive metric that follows it within the joint limits "
        f"({int(regions[i].sum())} cells)" for i, n in grown]))
    difference = "; ".join(filter(None, [stages.partition_difference, why]))
    return dataclasses.replace(stages, regions_executed=regions, executed=executed,
                               grasps=grasps, partition_difference=difference)
