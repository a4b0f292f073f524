"""Certified failures: does a check show the task itself impossible, to a stated resolution?

When the motion fails, :func:`certify_run` looks for a certificate in this order: the
metric finds no partition; a segment none of whose cells of positive metric (the cells
that resist its task at all, in its grasping region or not) can be held where its grasp
could close (:func:`graspability_certificate`); a chain of segments the object can be
neither let go nor put down between, with no cell of positive metric in all of them; no
partition with any common holdable cell of positive metric; no grasp of a failed
segment's executed region keeps its hand out of the table and stays reachable over the
segment (:func:`reach.unreachable_certificate`); the 5-D relaxation of
:func:`certify.certify_task`. The first three hold for every grasp the metric allows; the
last two are relative to the executed regions (the plan's grasping regions, or for a
segment whose region cannot be held, its best holdable cells: ``Stages.regions_executed``)
and say their resolution. None found: the planner gave up (``certified: false``).
"""

from __future__ import annotations

import numpy as np

from ..metric.regions import GAMMA_ANY, positive_cells
from ..plan.screws import rest_problem

__all__ = ["certify_run", "graspability_certificate"]



def certify_run(stages, motion) -> str | None:
    """The certificate that the task itself is infeasible, or None (the planner gave up).

    A partition that does not exist is the grasp metric's verdict on the task (some
    segment has no grasp in its region): certified by the partition's reason. Else the
    graspability checks, then the reach checks on every cell of positive metric of a
    segment (:func:`reach.unreachable_certificate`, then :func:`certify.certify_task`): a
    sample where none of them can be reached within the joint limits.
    """
    if not stages.partition.feasible:
        return f"the grasp metric finds no partition: {stages.partition.reason}"
    text = graspability_certificate(stages)
    if text is not None:
        return text
    from ..grasps.reach import unreachable_certificate
    from ..kinematics.robots import load_robot
    from .certify import certify_task

    plan = stages.plan
    robot = load_robot(plan.robot, plan.robot_base.matrix())
    grip = plan.robot.gripper
    failed = [i for i in (motion.failure.segments if motion.failure is not None else ())
              if i < len(stages.segments)]
    # every cell that resists a segment's task (positive metric), in its region or not: a
    # certificate on these holds for every grasp the metric allows
    regions = positive_cells(stages.metric.eta, stages.candidates.supported)
    text = unreachable_certificate(
        robot, stages.segments, stages.candidates, regions, cells_name="cells of positive metric",
        extents=stages.obj.box.extents, finger_depth=grip.finger_depth,
        max_opening=grip.max_opening, table_height=stages.obj.table_height,
        segment_indices=failed or None, margin=plan.robot.clearance_margin)
    if text is not None:
        return text
    cert = certify_task(robot, stages.segments, stages.candidates, regions,
                        extents=stages.obj.box.extents, finger_depth=grip.finger_depth,
                        max_opening=grip.max_opening, cells_name="cells of positive metric")
    return None if cert is None else cert.text


def graspability_certificate(stages) -> str | None:
    """A segment none of whose useful cells can be held where a grasp could begin.

    A cell is useful for segment i when its metric is positive: the grasp resists the
    task's wrench (the grasping region, ``eta_n >= thresholds.eta``, is a choice among
    those, and a segment whose region cannot be held is executed with other useful
    cells: :func:`regions.holdable_regions`). The grasp that serves segment i is closed
    at the start of some segment j <= i (where its group begins). A cell that at every
    such start pose is wider than the opening, deeper than the fingers reach along every
    approach about its closing line (sampled every 15 deg), or puts a finger tip into
    the table at every such approach, cannot serve segment i. When that holds for every
    useful cell of some segment, no grasp can do the task. The chain and partition
    checks below use the useful cells in the same way.
    """
    from ..grasps.grasp_poses import APPROACH_STEP_DEG, graspable_mask
    from ..metric.partition import minimal_partition

    grip = stages.plan.robot.gripper
    starts = np.stack([s.start_pose for s in stages.segments])
    ok = graspable_mask(stages.candidates, starts, stages.obj.box.extents,
                        stages.obj.table_height, grip.finger_depth, grip.max_opening,
                        physical_only=True)
    ever = np.logical_or.accumulate(ok, axis=0)  # held at some start pose j <= i
    useful = positive_cells(stages.metric.eta, stages.candidates.supported)
    for i, seg in enumerate(stages.segments):
        region = useful[i]
        if region.any() and not (region & ever[i]).any():
            return (f"segment {i} ({seg.kind}): none of the {int(region.sum())} cells whose "
                    f"metric is positive (that resist the task at all) can be held at the "
                    f"start pose of any segment 0..{i}: "
                    f"each is wider than {grip.max_opening * 100:.0f} cm, deeper than the "
                    f"fingers reach ({grip.finger_depth * 100:.0f} cm) or puts a finger tip "
                    f"into the table, at every approach about its closing line (sampled every "
                    f"{APPROACH_STEP_DEG:.0f} deg)")
    # Where the object can be neither let go nor put down (tilted on an edge, or tilted in
    # the air), one grasp must hold it across the boundary: the segments on both sides
    # form a chain that one grasp serves, so their regions must share a cell.
    from ..metric.regions import group_cells

    ext, table = stages.obj.box.extents, stages.obj.table_height
    chain = [0]
    for b in range(len(stages.segments) - 1):
        M = stages.segments[b].end_pose
        tilted = float(np.arccos(np.clip(np.max(np.abs(M[2, :3])), -1.0, 1.0))) > np.radians(3.0)
        if rest_problem(M, ext, table) is not None and tilted:
            chain.append(b + 1)
            if not group_cells(useful, tuple(chain)).any():
                return (f"after segment {b} the object is tilted ({rest_problem(M, ext, table)}): it "
                        f"can be neither let go nor put down on a face, so one grasp must hold it "
                        f"through segments {chain}, but no cell has a positive metric in all of "
                        f"them")
        else:
            chain = [b + 1]
    # Every partition into groups, each closing its grasp at its first segment's start on
    # a cell common to all its regions that can be held there (any gamma > 0).
    phys = minimal_partition(useful, GAMMA_ANY, start_mask=ok)
    if not phys.feasible:
        return (f"no partition of the segments into groups that share a cell of positive "
                f"metric that the fingers can hold at the group's first start pose (finger depth "
                f"{grip.finger_depth * 100:.0f} cm, finger tips above the table, approaches "
                f"every {APPROACH_STEP_DEG:.0f} deg, any gamma > 0): {phys.reason}")
    return None
