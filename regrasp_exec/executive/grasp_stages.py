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


HOME_SELF_MARGIN_M = 0.01
"""Camera points this close to the robot's links at its home configuration are the robot's own
(a camera sees the arm), not an obstacle."""


def cell_obstacles(plan: Plan, obj, removed: list | None = None) -> tuple:
    """The cell's obstacles: ``environment.obstacles``, then (``object.clutter: obstacles``)
    one per camera cluster that is not the object, each its hull from the table up, and an
    octree of the camera's stray points (with the points of clusters whose hull is flat, or
    that do not stand on the table; none within the margin of the object's fitted box).

    The motion starts at the robot's home configuration (``q_home``, fingers open): a camera
    obstacle that overlaps the robot there is the robot seen by the camera and is left out
    (a stray octree loses only its connected pieces that come within :data:`HOME_SELF_MARGIN_M`
    of a link); each one
    left out is appended to ``removed`` (``{"source", "reason"}``, ``report.json``
    ``scene.removed``).

    Raises:
        PlanError: A mesh that cannot be read, or a plan obstacle that overlaps the object
            at its start pose, the robot's base link, or the robot at its home configuration
            (``environment.obstacles[i]``).
    """
    import coal

    from ..collision.collision_scene import base_overlap, link_overlaps
    from ..collision.object_sweep import SWEEP_TOL_M
    from ..exceptions import PlanError
    from ..kinematics.robots import load_robot
    from ..perception.obstacles import cluster_obstacles, plan_obstacles, stray_obstacle
    from ..perception.scene import STRAY_CELL, STRAY_OBJECT_MARGIN

    removed = [] if removed is None else removed
    obs = plan_obstacles(plan.environment.obstacles, str(plan.path))
    n_plan = len(obs)
    box = coal.Box(*np.asarray(obj.box.extents, dtype=float))
    M = obj.box.oMb
    tf = coal.Transform3s(M[:3, :3].copy(), M[:3, 3].copy())
    for spec, ob in zip(plan.environment.obstacles, obs):
        d = coal.distance(box, tf, ob.geometry, ob.transform, coal.DistanceRequest(),
                          coal.DistanceResult())
        if d < -SWEEP_TOL_M:
            raise PlanError(plan.path, spec.key_path, "an obstacle clear of the object at its "
                            "start pose (object.pose)", f"they overlap by {-d * 1e3:.1f} mm")
    camera = ()
    if plan.object.clutter == "obstacles" and (obj.clutter or len(obj.stray)):
        flat: list = []
        camera = cluster_obstacles(obj.clutter, obj.table_height, n_plan, flat)
        stray_pts = np.vstack([np.asarray(obj.stray, dtype=float).reshape(-1, 3)] + flat)
        # nor inside the object's fitted box (its unseen side) or within the margin of it
        local = (stray_pts - M[:3, 3]) @ M[:3, :3]
        inside = np.all(np.abs(local) <= 0.5 * np.asarray(obj.box.extents) + STRAY_OBJECT_MARGIN,
                        axis=1)
        stray_pts = stray_pts[~inside]
        stray = stray_obstacle(stray_pts, STRAY_CELL, n_plan + len(camera))
        camera = camera + ((stray,) if stray is not None else ())
    if not obs and not camera:
        return obs
    robot = load_robot(plan.robot, plan.robot_base.matrix())
    if obs:
        hit = base_overlap(robot, obs)
        if hit is not None:
            ob, depth = hit
            raise PlanError(plan.path, plan.environment.obstacles[ob.index].key_path,
                            "an obstacle clear of the robot's base link (it never moves)",
                            f"they overlap by {depth * 1e3:.1f} mm")
    q_home = robot.full_q(np.asarray(plan.robot.q_home, dtype=float),
                          plan.robot.gripper.max_opening)
    for ob, link, depth in link_overlaps(robot, obs, q_home):
        raise PlanError(plan.path, plan.environment.obstacles[ob.index].key_path,
                        "an obstacle clear of the robot at its home configuration (the "
                        f"motion starts there: robot q_home of {plan.robot.name})",
                        f"it overlaps link {link} by {depth * 1e3:.1f} mm")
    kept = []
    hits = {id(ob): (link, depth) for ob, link, depth in link_overlaps(robot, camera, q_home)}
    for ob in camera:
        if id(ob) not in hits:
            kept.append(ob)
            continue
        link, depth = hits[id(ob)]
        if ob.kind == "octree":
            ob2, n_out = _octree_off_robot(robot, ob, q_home, stray_pts, STRAY_CELL)
            removed.append({"source": ob.source, "reason": f"{n_out} of its points, in pieces "
                            f"that come within {HOME_SELF_MARGIN_M * 1e3:g} mm of the robot at "
                            f"q_home (link {link}, {depth * 1e3:.1f} mm deep): the robot itself"})
            if ob2 is not None:
                kept.append(ob2)
            continue
        removed.append({"source": ob.source, "reason": f"overlaps the robot at q_home (link "
                        f"{link} by {depth * 1e3:.1f} mm): the robot itself"})
    from dataclasses import replace

    camera = tuple(replace(ob, index=n_plan + k) for k, ob in enumerate(kept))
    return obs + camera


def _octree_off_robot(robot, ob, q, points: np.ndarray, resolution: float):
    """The stray octree ``ob`` rebuilt without the connected pieces of its points (points
    within 1.5 ``resolution`` of each other) that come within :data:`HOME_SELF_MARGIN_M` of a
    robot link at ``q`` (the robot seen by the camera): ``(obstacle or None, points left out)``."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    from ..collision.collision_scene import points_near_links
    from ..perception.obstacles import stray_obstacle

    P = np.asarray(points, dtype=float)
    pairs = cKDTree(P).query_pairs(1.5 * resolution, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(P),) * 2)
    _, piece = connected_components(graph, directed=False)
    keys, first, inv = np.unique(np.floor(P / resolution).astype(np.int64), axis=0,
                                 return_index=True, return_inverse=True)
    near = points_near_links(robot, q, (keys + 0.5) * resolution,
                             HOME_SELF_MARGIN_M + 0.5 * np.sqrt(3.0) * resolution)
    robot_pieces = np.unique(piece[np.isin(inv.ravel(), np.flatnonzero(near))])
    out = np.isin(piece, robot_pieces)
    return stray_obstacle(P[~out], resolution, ob.index), int(out.sum())


def grasp_stages(plan: Plan, options: RunOptions, timings: dict) -> Stages:
    from ..grasps.grasp_poses import explain_ungraspable, graspable_mask
    from ..metric.grasp_metric import evaluate_segments, make_candidates
    from ..metric.partition import explain_partition_difference, minimal_partition
    from ..metric.regions import GAMMA_ANY, grasping_regions, holdable_regions

    t0 = time.perf_counter()
    obj, segments = object_geometry(plan)
    removed: list = []
    obstacles = cell_obstacles(plan, obj, removed)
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
                  obstacles, tuple(removed))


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
