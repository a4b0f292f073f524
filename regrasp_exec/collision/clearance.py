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
                        stride: int = CLEARANCE_STRIDE) -> list[dict | None]:
    """Per phase, ``{"distance": m, "obstacle": index, "body": geometry name}`` of the
    smallest distance to any obstacle, or None without obstacles or samples."""
    pairs = np.concatenate([scene.robot_obstacle_pairs, scene.object_obstacle_pairs])
    out: list[dict | None] = [None] * n_phases
    if not len(pairs):
        return out
    robot, gm = scene.robot, scene.geom_model
    model = robot.model
    data, gd = model.createData(), pin.GeometryData(gm)
    gd.deactivateAllCollisionPairs()
    for k in pairs:
        gd.activateCollisionPair(int(k))
    index = {gid: ob.index for gid, ob in zip(scene.obstacle_ids, scene.obstacles)}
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
            for k in pairs:
                d = gd.distanceResults[int(k)].min_distance
                if d < best:
                    best, best_pair = float(d), int(k)
        cp = gm.collisionPairs[best_pair]
        o, b = (cp.second, cp.first) if cp.second in index else (cp.first, cp.second)
        out[p] = {"distance": round(best, 5), "obstacle": index[o],
                  "body": gm.geometryObjects[b].name, "samples": int(len(idx))}
    return out
