"""How far any point of a robot link (or of the held object) can move per joint step.

Along the straight joint-space line from ``q_a`` to ``q_b`` no point of a geometry ``g``
attached after joint ``i`` moves more than ``sum_i R_ig |q_b,i - q_a,i|``, where ``R_ig``
bounds the distance from joint ``i``'s origin to any point of ``g`` for every configuration:
the chain's joint offsets plus the geometry's own radius (a finger's offset includes its
full travel). :func:`collision.check_path` uses the bound between its checked
configurations (the "swept bound" of its module doc).
"""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin

from .collision_scene import CollisionScene

__all__ = ["held_reach", "link_reach"]


# id(geometry model) -> (geometry model, reach (G,7), finger (G,)): see link_reach
_LINK_REACH: dict[int, tuple[pin.GeometryModel, np.ndarray, np.ndarray]] = {}


def _radius(geometry, placement: pin.SE3) -> float:
    """Largest distance of the geometry's points from its parent joint's origin (m)."""
    if isinstance(geometry, coal.ConvexBase):
        V = np.asarray(geometry.points())
    elif isinstance(geometry, coal.BVHModelBase):
        V = np.asarray(geometry.vertices())
    elif isinstance(geometry, coal.Box):
        h = np.asarray(geometry.halfSide)
        V = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h
    elif isinstance(geometry, coal.Sphere):
        return float(np.linalg.norm(placement.translation) + geometry.radius)
    else:  # pragma: no cover - the Panda has meshes and boxes only
        raise TypeError(f"no radius for {type(geometry).__name__}")
    return float(np.linalg.norm(V @ placement.rotation.T + placement.translation, axis=1).max())


def link_reach(scene: CollisionScene) -> tuple[np.ndarray, np.ndarray]:
    """Per geometry g and arm joint i, ``R_ig`` (G,7); and each geometry's finger travel factor (G,).

    ``R_ig`` bounds the distance from joint i's origin to any point of g, for every
    configuration: the offsets of the joints between them plus g's radius about its own
    joint (a finger's offset includes its full travel). 0 when g does not move with joint i
    (the base link, the table, the object). A finger moves by half the opening change
    (factor 0.5).
    """
    gm = scene.geom_model
    hit = _LINK_REACH.get(id(gm))
    if hit is not None:
        return hit[1], hit[2]
    robot = scene.robot
    model = robot.model
    arm_ids = [j for j in range(1, model.njoints) if model.idx_qs[j] in set(robot.arm_q_idx.tolist())]
    finger_ids = {j for j in range(1, model.njoints) if model.idx_qs[j] in set(robot.finger_q_idx.tolist())}
    travel = 0.5 * robot.spec.gripper.max_opening
    G = gm.ngeoms
    R = np.zeros((G, len(arm_ids)))
    finger = np.zeros(G)
    for g in scene._robot_geom_ids:
        obj = gm.geometryObjects[g]
        j = obj.parentJoint
        if j == 0:
            continue
        r = _radius(obj.geometry, obj.placement)
        chain = [j]
        while model.parents[chain[-1]] != 0:
            chain.append(model.parents[chain[-1]])
        if j in finger_ids:
            finger[g] = 0.5
        dist = r
        for k in chain:  # from g's own joint back to the base
            if k in arm_ids:
                R[g, arm_ids.index(k)] = dist
            dist += float(np.linalg.norm(model.jointPlacements[k].translation))
            if k in finger_ids:
                dist += travel
    _LINK_REACH[id(gm)] = (gm, R, finger)
    return R, finger


def held_reach(scene: CollisionScene, q_full: np.ndarray, oMobj: np.ndarray) -> np.ndarray:
    """``R_i`` (7,) of the held object: its farthest vertex from the last arm joint, then the chain."""
    robot = scene.robot
    model = robot.model
    last, n, chain, data = _arm_chain(robot)
    pin.forwardKinematics(model, data, q_full)
    V = scene.object_vertices_body @ oMobj[:3, :3].T + oMobj[:3, 3]
    r = float(np.linalg.norm(V - data.oMi[last].translation, axis=1).max())
    out = np.zeros(n)
    dist = r
    for i, offset in chain:  # from the last arm joint back to the base
        if i is not None:
            out[i] = dist
        dist += offset
    return out


# id(model) -> (model, (last arm joint, arm joints, [(arm index or None, joint offset (m))],
# pin.Data))
_ARM_CHAIN: dict[int, tuple] = {}


def _arm_chain(robot):
    """The last arm joint, the number of arm joints, the joints from the last back to the
    base (each one's arm index, None for a joint not of the arm, and the length of its
    placement's offset), and a pin.Data, once per model (forward kinematics overwrites what
    the Data held)."""
    model = robot.model
    hit = _ARM_CHAIN.get(id(model))
    if hit is not None and hit[0] is model:
        return hit[1]
    arm_ids = [j for j in range(1, model.njoints) if model.idx_qs[j] in set(robot.arm_q_idx.tolist())]
    last = arm_ids[-1]
    chain = []
    k = last
    while k != 0:
        chain.append((arm_ids.index(k) if k in arm_ids else None,
                      float(np.linalg.norm(model.jointPlacements[k].translation))))
        k = model.parents[k]
    out = (last, len(arm_ids), tuple(chain), model.createData())
    _ARM_CHAIN[id(model)] = (model, out)
    return out
