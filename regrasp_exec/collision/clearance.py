"""How far the planned motion stays from the obstacles, phase by phase (for the report).

:func:`obstacle_clearances` evaluates the timed trajectory (``trajectory.npz``'s arrays)
in the planner's scene: at every ``stride``-th sample of each phase (and its last) the
signed distance of every robot link (the base excepted) and of the object to every
obstacle, the smallest per phase and which pair. It reports; it decides nothing (the
collision checks of :mod:`.collision` did, densely, with their swept bound).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .collision_scene import CollisionScene

__all__ = ["CLEARANCE_STRIDE", "obstacle_clearances"]

CLEARANCE_STRIDE = 10
"""Every how many trajectory samples (1 ms each) the clearance is evaluated."""


def obstacle_clearances(scene: CollisionScene, trajectory: dict, n_phases: int,
                        stride: int = CLEARANCE_STRIDE) -> tuple[list, list]:
    """Per phase, ``{"distance": m, "obstacle": index, "body": geometry name, "samples"}`` of
    the smallest distance to any obstacle (None for a phase without samples); and per
    obstacle (in ``scene.obstacles`` order), ``{"distance", "body", "phase"}`` of the
    smallest distance of anything to it over the whole trajectory."""
    pairs = np.concatenate([scene.robot_obstacle_pairs, scene.object_obstacle_pairs])
    out: list[dict | None] = [None] * n_phases
    per_ob: list[dict | None] = [None] * len(scene.obstacles)
    if not len(pairs):
        return out, per_ob
    robot, gm = scene.robot, scene.geom_model
    model = robot.model
    data, gd = model.createData(), pin.GeometryData(gm)
    gd.deactivateAllCollisionPairs()
    for k in pairs:
        gd.activateCollisionPair(int(k))
    index = {gid: ob.index for gid, ob in zip(scene.obstacle_ids, scene.obstacles)}
    slot = {gid: n for n, gid in enumerate(scene.obstacle_ids)}
    gm_pairs = [gm.collisionPairs[int(k)] for k in pairs]
    sides = [(cp.second, cp.first) if cp.second in index else (cp.first, cp.second)
             for cp in gm_pairs]
    q, grip = np.asarray(trajectory["q"]), np.asarray(trajectory["gripper"])
    obj, phase = np.asarray(trajectory["object_pose"]), np.asarray(trajectory["phase"])
    top = robot.spec.gripper.max_opening
    for p in range(n_phases):
        idx = np.flatnonzero(phase == p)
        if not len(idx):
            continue
        idx = np.unique(np.concatenate([idx[::stride], idx[-1:]]))
        best, best_pair = math.inf, -1
        for i in idx:
            pin.updateGeometryPlacements(model, data, gm, gd,
                                         robot.full_q(q[i], float(np.clip(grip[i], 0.0, top))))
            gd.oMg[scene.object_id] = pin.SE3(obj[i])
            pin.computeDistances(gm, gd)
            for n, k in enumerate(pairs):
                d = float(gd.distanceResults[int(k)].min_distance)
                o, b = sides[n]
                if d < best:
                    best, best_pair = d, n
                s = slot[o]
                if per_ob[s] is None or d < per_ob[s]["distance"]:
                    per_ob[s] = {"distance": d, "body": gm.geometryObjects[b].name, "phase": p}
        o, b = sides[best_pair]
        out[p] = {"distance": round(best, 5), "obstacle": index[o],
                  "body": gm.geometryObjects[b].name, "samples": int(len(idx))}
    for c in per_ob:
        if c is not None:
            c["distance"] = round(c["distance"], 5)
    return out, per_ob
