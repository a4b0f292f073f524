"""Approach-angle bins ruled out by the cell's obstacles (grasps/obstacle_bins.py) and the
obstacles' distance bound (Obstacle.distance_bound), checked with coal directly: its own
distances between the shapes, the hand's meshes placed by Pinocchio here."""

from __future__ import annotations

import coal
import numpy as np
import pytest

from .test_free_angle import _hand_geometries, _tcp, xxy_stages  # noqa: F401, F811 (a fixture)


def _obstacles():
    """A turned box and a cylinder beside the CheezIt box (x 0.42-0.58, y -0.03-0.03), and a
    camera hull of a box's points in front of it."""
    from regrasp_exec.perception.obstacles import cluster_obstacles, plan_obstacles
    from regrasp_exec.plan import ObstacleSpec, PoseSpec

    plan = plan_obstacles([
        ObstacleSpec("box", "b", PoseSpec((0.50, 0.13, 0.10), (0.0, 0.0, np.radians(20))),
                     (0.10, 0.06, 0.20)),
        ObstacleSpec("cylinder", "c", PoseSpec((0.47, -0.12, 0.12)), (0.04, 0.24))], "x")
    g = np.stack(np.meshgrid(np.linspace(0.64, 0.70, 7), np.linspace(-0.05, 0.05, 7),
                             np.linspace(0.0, 0.18, 10)), -1).reshape(-1, 3)
    return plan + cluster_obstacles([(0, g)], 0.0, len(plan))


class _Nearest:
    """coal's distance from the hand's and fingers' meshes (placed by Pinocchio here) of the
    grasp of pair ``cell``, sign ``sign``, approach ``theta``, the object at ``oMobj``, to the
    nearest of ``obs``."""

    def __init__(self, panda, candidates, obs):
        self.panda, self.c, self.obs = panda, candidates, obs
        self.req, self.res, self.geoms = coal.DistanceRequest(), coal.DistanceResult(), {}

    def __call__(self, cell, sign, theta, oMobj) -> float:
        w = float(self.c.width[cell])
        hand = self.geoms.setdefault(w, _hand_geometries(self.panda, w))
        M = oMobj @ _tcp(self.c, cell, sign, theta)
        d = np.inf
        for g, tcpMg, _ in hand:
            oMg = M @ tcpMg
            for ob in self.obs:
                self.res.clear()
                d = min(d, coal.distance(g, coal.Transform3s(oMg[:3, :3], oMg[:3, 3]),
                                         ob.geometry, ob.transform, self.req, self.res))
        return d


def _coal_distance(shape, tf, p):
    """coal's signed distance of point p to a shape (a sphere of 0.1 mm radius, less it)."""
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    res.clear()
    return coal.distance(coal.Sphere(1e-4), coal.Transform3s(np.eye(3), p), shape, tf, req,
                         res) + 1e-4


def test_the_distance_bound_is_coals_distance_or_above_it():
    """Box and cylinder: coal's distance outside (within 1e-5 m); inside, minus the depth;
    a hull: exact inside, no bound outside; an octree's cells: never below coal's distance
    to the octree."""
    from regrasp_exec.perception.obstacles import stray_obstacle

    rng = np.random.default_rng(3)
    obs = _obstacles()
    for ob in obs:
        c, r = ob.centre, ob.radius
        P = c + rng.uniform(-1.5 * r, 1.5 * r, size=(300, 3))
        d = ob.distance_bound(P)
        inside = ob.contains(P)
        assert inside.any() and (~inside).any()
        if ob.kind == "hull":
            assert np.all(np.isinf(d[~inside])) and np.all(d[inside] < 0)
        for p, di, ins in zip(P, d, inside):
            if ins:
                assert di < 0
                continue
            if ob.kind != "hull":
                assert di == pytest.approx(_coal_distance(ob.geometry, ob.transform, p), abs=1e-5)
    # inside a box the depth is the distance to the nearest face, written out here
    box = obs[0]
    p_local = np.array([[0.01, 0.02, -0.05]])
    p = p_local @ box.oMo[:3, :3].T + box.oMo[:3, 3]
    assert box.distance_bound(p)[0] == pytest.approx(-(0.03 - 0.02), abs=1e-12)
    pts = rng.uniform([0.3, 0.2, 0.0], [0.4, 0.3, 0.1], size=(400, 3))
    tree = stray_obstacle(pts, 0.01, 0)
    Q = rng.uniform([0.25, 0.15, -0.05], [0.45, 0.35, 0.15], size=(60, 3))
    for q, dq in zip(Q, tree.distance_bound(Q)):
        if dq > 0:
            assert dq >= _coal_distance(tree.geometry, tree.transform, q) - 1e-5


def test_a_bin_ruled_out_by_an_obstacle_is_near_it_at_every_angle_of_it(panda, xxy_stages):  # noqa: F811
    """obstacle_admissible rules a bin out only when the hand is nearer than the margin to an
    obstacle at every angle of it: coal finds the hand's or a finger's mesh within the margin
    of one of the obstacles at angles drawn anywhere in such bins; and a bin it keeps at
    the bin's centre where coal finds the hand farther than the margin plus the bin's sweep
    from every obstacle."""
    from regrasp_exec.grasps.obstacle_bins import obstacle_admissible

    st = xxy_stages
    c = st.candidates
    obs = _obstacles()
    oMobj = st.segments[0].start_pose
    rng = np.random.default_rng(11)
    cells = rng.choice(np.flatnonzero(np.asarray(c.width) <= 0.08), 16, replace=False)
    step, margin = 10.0, 0.003
    adm = obstacle_admissible(c, cells, oMobj, panda, obs, margin, step_deg=step)
    out, kept = np.argwhere(~adm), np.argwhere(adm)
    assert 0 < len(out) < adm.size
    hand_to = _Nearest(panda, c, obs)

    def nearest(r, s, theta):
        return hand_to(cells[r], (1.0, -1.0)[s], theta, oMobj)

    for r, s, k in out[rng.choice(len(out), min(40, len(out)), replace=False)]:
        theta = np.radians(step * k + rng.uniform(-step / 2, step / 2))
        d = nearest(r, s, theta)
        assert d < margin, (cells[r], s, np.degrees(theta), d)
    # the hand's largest distance from the closing line, times the half bin: how far a
    # point moves within a bin
    sweep = 0.25 * np.radians(step / 2)
    far = [nearest(r, s, np.radians(step * k))
           for r, s, k in kept[rng.choice(len(kept), min(60, len(kept)), replace=False)]]
    assert any(d > margin + sweep for d in far)  # a real choice: some bins stay open


def test_a_window_ruled_out_by_an_obstacle_is_near_it_at_every_angle_of_it(panda, xxy_stages):  # noqa: F811
    """window_bounds.obstacle_in_window (the fixed-angle windows' obstacle bound) rules a
    window out only when, at some object pose, the hand is nearer than the margin to an
    obstacle at every angle of it: coal finds the hand's or a finger's mesh within the margin
    of one of the obstacles at that pose at angles drawn anywhere in the window; and a window
    it keeps has, at each pose, an angle where coal finds the hand clear of every obstacle
    by more than the margin (some do)."""
    from regrasp_exec.grasps.window_bounds import obstacle_in_window

    st = xxy_stages
    c = st.candidates
    obs = _obstacles()
    poses = np.array([st.segments[0].start_pose, st.segments[0].end_pose])
    rng = np.random.default_rng(23)
    n = 120
    cells = rng.choice(np.flatnonzero(np.asarray(c.width) <= 0.08), n)
    signs = rng.choice([1.0, -1.0], n)
    angles = rng.uniform(0, 2 * np.pi, n)
    half, margin = np.radians(3.75), 0.003
    out = obstacle_in_window(panda, c, cells, signs, angles, half, poses, obs, margin)
    assert 0 < out.sum() < n, out.sum()
    hand_to = _Nearest(panda, c, obs)

    def nearest(k, oMobj, theta):
        return hand_to(cells[k], signs[k], theta, oMobj)

    for k in np.flatnonzero(out):
        thetas = angles[k] + np.concatenate([[-half, half], rng.uniform(-half, half, 3)])
        # at some pose (the bound's), every angle drawn is within the margin
        assert any(all(nearest(k, M, t) < margin for t in thetas) for M in poses), (
            cells[k], signs[k], np.degrees(angles[k]))
    kept = np.flatnonzero(~out)
    clear = [all(nearest(k, M, angles[k]) > margin + 0.25 * half for M in poses)
             for k in kept[rng.choice(len(kept), min(30, len(kept)), replace=False)]]
    assert any(clear)  # a real choice: some windows stay open
