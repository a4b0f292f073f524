"""Which grasps the executive tries first, and the TCP path a grasp must follow.

A group's grasp candidates (:func:`grasp_poses.grasp_candidates`, ranked by the
metric) are many, and neighbouring ones fail for the same kinematic reason. The
order here covers different approach directions and different parts of the grip
face in the first tries, and adds each grasp's twin turned by pi about the
approach (the same physical grasp on another inverse-kinematics branch).
"""

from __future__ import annotations

import numpy as np

__all__ = ["order_for_robot", "screw_tcp_path", "spread", "with_flips"]


def order_for_robot(opts: list, oMobj: np.ndarray, oMbase: np.ndarray, carry_poses=None) -> list:
    """Grasps reordered so the first tries cover different approach directions.

    Neighbouring cells with the same approach direction fail for the same kinematic
    reason, so the candidates are grouped by approach direction (in the world, at
    the group's start pose), the groups ordered by how natural the approach stays
    for an arm standing at the base over the whole carry (the worst of the object
    poses in ``carry_poses``: from above best, then horizontal away from the base;
    pointing back at the base worst), and the groups interleaved best-first. Within a
    group the grasp ranking (metric margin, distance from the region's border) is kept.
    """
    if not opts:
        return []
    poses = [oMobj] if carry_poses is None else list(carry_poses)
    groups: dict[tuple, list] = {}
    for c in opts:
        a = oMobj[:3, :3] @ c.approach_body
        groups.setdefault(tuple(np.round(a, 1)), []).append(c)

    def natural(c) -> float:
        worst = np.inf
        for M in poses:
            a = M[:3, :3] @ c.approach_body
            p = (M @ c.objMtcp)[:3, 3]
            radial = p[:2] - oMbase[:2, 3]
            radial = radial / (np.linalg.norm(radial) or 1.0)
            worst = min(worst, 2.0 * max(-a[2], 0.0) + float(np.dot(a[:2], radial)))
        return worst

    score = {k: natural(v[0]) for k, v in groups.items()}
    order = sorted(groups, key=lambda k: (-round(score[k], 6), k))
    groups = {k: spread(v) for k, v in groups.items()}
    out = []
    for rank in range(max(len(v) for v in groups.values())):
        out.extend(groups[k][rank] for k in order if rank < len(groups[k]))
    return out


def spread(opts: list) -> list:
    """The same grasps, best first, then each next one the farthest from those before.

    Cells next to each other fail for the same kinematic reason; spreading the first
    tries over the face (farthest-point order of the TCP positions, ties broken by
    the ranking) finds the part of the face the arm can follow much sooner.
    """
    if len(opts) <= 2:
        return list(opts)
    P = np.array([c.objMtcp[:3, 3] for c in opts])
    out = [0]
    d = np.linalg.norm(P - P[0], axis=1)
    d[0] = -1.0
    for _ in range(len(opts) - 1):
        k = int(np.argmax(d))
        out.append(k)
        d = np.minimum(d, np.linalg.norm(P - P[k], axis=1))
        d[out] = -1.0
    return [opts[k] for k in out]


def with_flips(opts: list) -> list:
    """Each grasp followed by its twin turned by pi about the approach axis.

    The Panda's fingers are symmetric, so both are the same physical grasp, but
    they put the wrist on different inverse-kinematics branches.
    """
    import dataclasses

    Rz = np.diag([-1.0, -1.0, 1.0, 1.0])
    out = []
    for c in opts:
        out.append(c)
        out.append(dataclasses.replace(c, objMtcp=c.objMtcp @ Rz, objMpre=c.objMpre @ Rz))
    return out


def screw_tcp_path(seg, objMtcp: np.ndarray, max_step_m: float = 0.01,
                    max_step_rad: float = 0.02) -> np.ndarray:
    """TCP poses (T,4,4) of a held object following its segment's constant screw exactly.

    Sampled so that the TCP moves at most ``max_step_m`` / ``max_step_rad`` between
    samples; unlike a ScLERP between the end poses this is also right for angles > pi.
    """
    from ..plan.screws import screw_displace

    sc = seg.screw
    p = (seg.start_pose @ objMtcp)[:3, 3]
    if sc.is_translation:
        length, angle = abs(sc.distance), 0.0
    else:
        d = p - sc.point
        radius = np.linalg.norm(d - np.dot(d, sc.axis) * sc.axis)
        angle = abs(sc.angle)
        length = angle * np.hypot(radius, sc.pitch if np.isfinite(sc.pitch) else 0.0)
    n = max(1, int(np.ceil(max(length / max_step_m, angle / max_step_rad))))
    return np.array([screw_displace(sc, seg.start_pose, k / n) @ objMtcp for k in range(n + 1)])
