"""The grasp stages of a run: geometry, metric, partition and grasp poses (DESIGN.md section 2),
before any robot motion."""

from __future__ import annotations

import time

import numpy as np

from ..plan.parse import Plan
from .options import RunOptions, Stages

__all__ = ["cell_obstacles", "object_geometry", "grasp_stages", "group_grasps"]

def object_geometry(plan: Plan):
    from ..perception.point_cloud import build_object
    from ..plan.screws import plan_segments

    obj = build_object(plan.object, plan.environment.table_height)
    segments = plan_segments(
        plan.motions, obj.box.oMb, obj.box.extents, obj.table_height, file=str(plan.path)
    )
    return obj, segments


def metric_params(plan: Plan, options: RunOptions):
    """The grasp metric's parameters: the paper's soft finger (``gripper.e_r``, ``sigma``,
    ``f_max``), or with ``options.hand_metric`` the hand's pads (``e_r`` the pads' torsion
    lever, ``f_max`` the grasp force; ``sigma`` stays, its bound then slack)."""
    from ..metric.grasp_metric import MetricParams

    grip = plan.robot.gripper
    hand = bool(getattr(options, "hand_metric", False))
    return MetricParams(
        mass=plan.object.mass,
        mu=plan.environment.friction.gripper,
        e_r=grip.pad_radius if hand else grip.e_r,
        sigma=grip.sigma,
        f_max=grip.grasp_force if hand else grip.f_max,
        mu_env=plan.environment.friction.table,
    )


def cell_obstacles(plan: Plan, obj) -> tuple:
    """The cell's obstacles: ``environment.obstacles``, then (``object.clutter: obstacles``)
    one per camera cluster that is not the object, each its hull from the table up.

    Raises:
        PlanError: A mesh that cannot be read, or a plan obstacle that overlaps the object
            at its start pose or the robot's base link (``environment.obstacles[i]``).
    """
    import coal

    from ..collision.object_sweep import SWEEP_TOL_M
    from ..exceptions import PlanError
    from ..perception.obstacles import cluster_obstacles, plan_obstacles

    obs = plan_obstacles(plan.environment.obstacles, str(plan.path))
    if plan.object.clutter == "obstacles" and obj.clutter:
        obs = obs + cluster_obstacles(obj.clutter, obj.table_height, len(obs))
    box = coal.Box(*np.asarray(obj.box.extents, dtype=float))
    M = obj.box.oMb
    tf = coal.Transform3s(M[:3, :3].copy(), M[:3, 3].copy())
    for spec, ob in zip(plan.environment.obstacles, obs):
        d = coal.distance(box, tf, ob.geometry, ob.transform, coal.DistanceRequest(),
                          coal.DistanceResult())
        if d < -SWEEP_TOL_M:
            raise PlanError(plan.path, spec.key_path, "an obstacle clear of the object at its "
                            "start pose (object.pose)", f"they overlap by {-d * 1e3:.1f} mm")
    if plan.environment.obstacles:
        from ..collision.collision_scene import base_overlap
        from ..kinematics.robots import load_robot

        hit = base_overlap(load_robot(plan.robot, plan.robot_base.matrix()),
                           obs[:len(plan.environment.obstacles)])
        if hit is not None:
            ob, depth = hit
            raise PlanError(plan.path, plan.environment.obstacles[ob.index].key_path,
                            "an obstacle clear of the robot's base link (it never moves)",
                            f"they overlap by {depth * 1e3:.1f} mm")
    return obs


def grasp_stages(plan: Plan, options: RunOptions, timings: dict) -> Stages:
    from ..grasps.grasp_poses import explain_ungraspable, graspable_mask
    from ..metric.grasp_metric import evaluate_segments, make_candidates
    from ..metric.partition import explain_partition_difference, minimal_partition
    from ..metric.regions import GAMMA_ANY, grasping_regions, holdable_regions

    t0 = time.perf_counter()
    obj, segments = object_geometry(plan)
    obstacles = cell_obstacles(plan, obj)
    grip = plan.robot.gripper
    cands = make_candidates(
        obj.box.extents, obj.points_body, grip.max_opening, plan.grid,
        file=str(plan.path), key_path="object",
    )
    timings["geometry"] = time.perf_counter() - t0

    params = metric_params(plan, options)
    t0 = time.perf_counter()
    metric = evaluate_segments(cands, obj, segments, params, solver=options.metric_solver)
    timings["metric"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    eta_n, regions = grasping_regions(metric.eta, cands.supported, plan.thresholds.eta)
    partition = minimal_partition(regions, plan.thresholds.gamma)
    # The same partition over the cells the fingers can grasp at each group's start.
    ext, table = obj.box.extents, obj.table_height
    graspable = graspable_mask(cands, np.stack([s.start_pose for s in segments]), ext, table,
                               grip.finger_depth, grip.max_opening)
    # A region the fingers cannot hold anywhere is executed with the best cells they can.
    held_regions, replaced = holdable_regions(
        metric.eta, cands.supported, regions, np.logical_or.accumulate(graspable, axis=0),
        plan.thresholds.eta)
    executed = minimal_partition(held_regions, plan.thresholds.gamma, start_mask=graspable)

    def why(s, cells):
        return explain_ungraspable(cands, cells, segments[s].start_pose, ext, table,
                                   grip.finger_depth, grip.max_opening)

    difference = explain_partition_difference(partition, executed, held_regions, graspable,
                                              why=why)
    if replaced:
        difference = "; ".join(filter(None, [
            _replaced_text(regions, held_regions, replaced, metric.eta, plan.thresholds.eta),
            difference]))
    from_below = False
    if not executed.feasible:
        # No graspable partition at the plan's gamma: one whose groups share any graspable
        # cell (gamma > 0) is still a way to do the task, with less margin.
        low = minimal_partition(held_regions, GAMMA_ANY, start_mask=graspable)
        if not low.feasible:
            # ... and failing that, grasps approached from below too, where the fingers
            # can physically be (the collision checks decide whether the hand fits)
            below = graspable_mask(cands, np.stack([s.start_pose for s in segments]), ext,
                                   table, grip.finger_depth, grip.max_opening,
                                   physical_only=True)
            below_regions, below_replaced = holdable_regions(
                metric.eta, cands.supported, regions, np.logical_or.accumulate(below, axis=0),
                plan.thresholds.eta)
            low = minimal_partition(below_regions, GAMMA_ANY, start_mask=below)
            from_below = low.feasible
            graspable, held_regions = below, below_regions
            if from_below and below_replaced != replaced:
                difference = "; ".join(filter(None, [_replaced_text(
                    regions, held_regions, below_replaced, metric.eta,
                    plan.thresholds.eta), difference]))
        if low.feasible:
            executed = low
            difference = (f"{difference}; executing instead the graspable partition "
                          f"{[list(g) for g in low.groups]} whose groups share fewer cells "
                          f"(gamma {min(min(g) for g in low.gammas):.2f} < "
                          f"{plan.thresholds.gamma})"
                          + ("; with approaches from below allowed" if from_below else ""))
    timings["partition"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    grasps = (group_grasps(cands, executed, eta_n, segments, ext, table, grip, from_below)
              if executed.feasible else ())
    timings["grasps"] = time.perf_counter() - t0
    return Stages(plan, obj, tuple(segments), cands, metric, eta_n, regions, partition,
                  tuple(grasps), graspable, executed, difference, from_below, held_regions,
                  obstacles)


def group_grasps(cands, executed, eta_n, segments, ext, table, grip, from_below) -> tuple:
    """Per group of the partition ``executed``: its grasps on the group's cells
    (:func:`grasp_poses.grasp_candidates`, closed at the group's first start pose)."""
    from ..grasps.grasp_poses import grasp_candidates

    return tuple(
        grasp_candidates(cands, inter, eta_n[list(group)], ext, segments[group[0]].start_pose,
                         table, grip.finger_depth, grip.max_opening, from_below=from_below)
        for group, inter in zip(executed.groups, executed.intersections))


def _replaced_text(regions, held_regions, replaced, eta, eta_th: float) -> str:
    """One sentence on the segments executed with holdable cells instead of their region."""
    parts = []
    for i in replaced:
        cells = held_regions[i]
        parts.append(f"segment {i}'s grasping region ({int(regions[i].sum())} cells) has no "
                     f"cell the fingers can hold, so it is executed with the "
                     f"{int(cells.sum())} best holdable cells (eta_n >= {eta_th:g} of the range "
                     f"up to the best holdable cell; eta {float(eta[i, cells].min()):.3g} to "
                     f"{float(eta[i, cells].max()):.3g}, all > 0: each still resists the task)")
    return "; ".join(parts)
