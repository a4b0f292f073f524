"""The reach screen: which of a group's grasps can possibly follow its carry.

A group has a few hundred grasp candidates and the carry planner (:mod:`carry`) costs a
tenth of a second or more per candidate, so the executive first screens them all, in
batches (:mod:`reach`): the hand must stay out of the table at every key pose of the carry
and out of every obstacle at every key pose (no IK needed: :func:`hand_clears_obstacles`), then every key pose - the grasp, every fifth of each segment of the group,
a way in at the start and a way out at the end - must be reachable within the joint
limits. The solutions found seed the carry planner. Deterministic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..plan.screws import screw_displace
from .reach import hand_clears_table, hand_points, reachable_poses, screen_seeds

__all__ = ["EXIT_WAYS", "SCREEN_FRACTIONS", "STRONG_ITERATIONS", "STRONG_SEEDS", "ScreenResult",
           "exit_pose", "hand_clears_obstacles", "screen_grasps"]

SCREEN_FRACTIONS = (0.2, 0.4, 0.6, 0.8, 1.0)  # key poses of a segment in the reach screen
STRONG_SEEDS = 16  # seeds of every solve of a strong screen
STRONG_ITERATIONS = 60  # damped least-squares iterations of a strong screen's solves


@dataclass(frozen=True, eq=False)
class ScreenResult:
    """What the screen found.

    Attributes:
        passed: The grasps whose key poses all pass, in their given order.
        failed: The others, in their given order.
        hints: Per passed grasp, (K,7) the configurations that reached its key poses (nan
            where none was solved), seeds of the carry planner.
        ways: Per passed grasp, (way in, way out): indices into :data:`EXIT_WAYS`.
    """

    passed: tuple
    failed: tuple
    hints: tuple
    ways: tuple


EXIT_WAYS = ("back along the approach", "along +x_tcp", "along -x_tcp", "straight up")


def exit_pose(M: np.ndarray, d: float, way: int) -> np.ndarray:
    """Where the hand is ``d`` away from TCP pose ``M`` on way ``way`` of :data:`EXIT_WAYS`.

    The open fingers leave (or reach) a grasp by sliding out along the approach, along
    the grip faces (x_tcp, across the closing direction), or straight up; which one
    collides is left to the collision checks.
    """
    T = np.eye(4)
    if way == 0:
        T[2, 3] = -d
    elif way in (1, 2):
        T[0, 3] = d if way == 1 else -d
    else:
        out = M.copy()
        out[2, 3] += d
        return out
    return M @ T



def hand_clears_obstacles(points_tcp: np.ndarray, oMtcp: np.ndarray, obstacles) -> np.ndarray:
    """(P,) bool: at each TCP pose (P,4,4) no hand point (:func:`reach.hand_points`, vertices
    of the geometry rigid with the TCP) lies inside an obstacle (:meth:`Obstacle.contains`).

    A vertex of the hand inside an obstacle is a collision whatever the arm does; a pose
    that passes is not thereby free (the collision checks decide).
    """
    oMtcp = np.asarray(oMtcp, dtype=float).reshape(-1, 4, 4)
    ok = np.ones(len(oMtcp), dtype=bool)
    if not len(points_tcp) or not obstacles:
        return ok
    reach = float(np.linalg.norm(points_tcp, axis=1).max())
    for ob in obstacles:
        near = np.flatnonzero(np.linalg.norm(oMtcp[:, :3, 3] - ob.centre, axis=1)
                              <= reach + ob.radius)
        if not len(near):
            continue
        P = np.einsum("pij,vj->pvi", oMtcp[near, :3, :3], points_tcp) + oMtcp[near, None, :3, 3]
        inside = ob.contains(P.reshape(-1, 3)).reshape(len(near), -1).any(axis=1)
        ok[near[inside]] = False
    return ok


def screen_grasps(robot, segments, group: tuple[int, ...], grasps: list, q_home: np.ndarray,
                  table_height: float, clearance_margin: float,
                  release: bool = True, strong: bool = False,
                  obstacles: tuple = ()) -> ScreenResult:
    """The grasps of ``group`` split into those whose key poses all pass and the others.

    First, without any IK, a grasp whose hand (:func:`reach.hand_points`, fingers closed on
    the grasp) comes within ``clearance_margin`` of the table at a key pose of the carry is
    out.

    Key poses of a grasp, in this order: the grasp, every fifth of each segment of the
    group, then a way in at the start and a way out at the end (the first of
    :data:`EXIT_WAYS` whose end is reachable). :func:`reach.reachable_poses` checks
    one key pose of every grasp still in the race per batched solve, seeded with the
    grasp's solution at the key pose before; a grasp out at one pose is not solved
    further. The grasps that pass keep their order (the screen's seeds are few, so a
    fail is only a hint). With ``release`` False (the robot keeps holding at the end) no
    way out is needed. ``obstacles``: a grasp with a hand point inside one at any key pose
    (the grasp itself included) is out too. ``strong``: every key pose and way from :data:`STRONG_SEEDS`
    seeds (and the grasp's own solution before) with :data:`STRONG_ITERATIONS` iterations,
    for a group whose screened grasps all failed.
    """
    grasps = list(grasps)
    if not grasps:
        return ScreenResult((), (), (), ())
    segs = segments
    oMobj0 = segs[group[0]].start_pose
    objs = [oMobj0] + [screw_displace(segs[i].screw, segs[i].start_pose, f)
                       for i in group for f in SCREEN_FRACTIONS]
    tcp = np.array([c.objMtcp for c in grasps])
    pre = np.array([c.objMpre for c in grasps])
    dist = np.linalg.norm(pre[:, :3, 3] - tcp[:, :3, 3], axis=1)
    keys = [M[None] @ tcp for M in objs]
    # the hand (fingers closed on the grasp) must clear the table at every key pose of
    # the carry: that needs no inverse kinematics
    alive = np.ones(len(grasps), dtype=bool)
    table, margin = table_height, clearance_margin
    widths = np.round([float(c.width) for c in grasps], 4)
    for w in np.unique(widths):
        sel = np.flatnonzero(widths == w)
        hand = hand_points(robot, w)
        for poses in keys[1:]:
            alive[sel] &= hand_clears_table(hand, poses[sel], table, margin)
        for poses in keys:
            alive[sel] &= hand_clears_obstacles(hand, poses[sel], obstacles)
    q_prev = np.full((len(grasps), 7), np.nan)
    hints = np.full((len(grasps), len(keys) + 2, 7), np.nan)
    strong_seeds = screen_seeds(robot, n_random=STRONG_SEEDS - 2, seed=1) if strong else None
    solve_kw = {"iterations": STRONG_ITERATIONS} if strong else {}
    for k, poses in enumerate(keys):
        a = np.flatnonzero(alive)
        if not len(a):
            break
        sols = np.full((len(a), 7), np.nan)
        # after the first key pose, each grasp's own solution at the key pose before
        # (and home) is a good enough start
        seeds = strong_seeds if strong else (None if k == 0 else q_home)
        ok = reachable_poses(robot, poses[a], seeds=seeds, solutions=sols,
                             pose_seeds=q_prev[a], **solve_kw)
        alive[a[~ok]] = False
        q_prev[a[ok]] = sols[ok]
        hints[a[ok], k] = sols[ok]
    # the way in (to the grasp at the start) and the way out (from the grasp at the end):
    # the first of the exit directions whose end is reachable
    ways = np.zeros((len(grasps), 2), dtype=int)
    ends = ((objs[0], 0), (objs[-1], len(keys) - 1))
    for w, (M, qk) in enumerate(ends if release else ends[:1]):  # holding: no way out
        found = ~alive.copy()
        for way in range(len(EXIT_WAYS)):
            a = np.flatnonzero(~found)
            if not len(a):
                break
            poses = np.array([exit_pose(M @ tcp[g], dist[g], way) for g in a])
            sols = np.full((len(a), 7), np.nan)
            ok = reachable_poses(robot, poses, seeds=strong_seeds, solutions=sols,
                                 pose_seeds=hints[a, qk], **solve_kw)
            ways[a[ok], w] = way
            hints[a[ok], len(keys) + w] = sols[ok]
            found[a[ok]] = True
        alive &= found
    keep = np.flatnonzero(alive)
    return ScreenResult(tuple(grasps[k] for k in keep),
                        tuple(g for g, k in zip(grasps, alive) if not k),
                        tuple(hints[k] for k in keep),
                        tuple((int(ways[k, 0]), int(ways[k, 1])) for k in keep))
