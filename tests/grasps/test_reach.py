"""The batched reachability screen against forward kinematics and the pose IK."""

from __future__ import annotations

import numpy as np

from regrasp_exec.grasps.reach import CERT_FRACTIONS, reachable_poses
from regrasp_exec.kinematics.ik import IKSettings, solve_pose

from ..conftest import REPO


def test_poses_of_configurations_within_the_limits_are_reachable(panda):
    rng = np.random.default_rng(3)
    lo, hi = panda.q_min, panda.q_max
    qs = lo + 0.05 * (hi - lo) + rng.random((60, 7)) * 0.9 * (hi - lo)
    poses = np.array([panda.tcp_pose(q) for q in qs])
    ok = reachable_poses(panda, poses)
    assert ok.mean() >= 0.95, ok.mean()


def test_poses_beyond_the_reach_are_not(panda):
    M = panda.tcp_pose(np.asarray(panda.spec.q_home))
    far = np.repeat(M[None], 5, axis=0)
    far[:, 0, 3] = [1.2, 1.4, 2.0, -1.5, 1.1]
    assert not reachable_poses(panda, far).any()
    assert reachable_poses(panda, M[None]).all()


def test_a_pass_is_a_pose_the_ik_reaches(panda):
    """No false positive: every pose the screen passes, the 6-D pose IK solves too."""
    rng = np.random.default_rng(4)
    M = panda.tcp_pose(np.asarray(panda.spec.q_home))
    poses = np.repeat(M[None], 30, axis=0)
    poses[:, :3, 3] = rng.uniform([0.2, -0.6, -0.1], [0.9, 0.6, 0.6], (30, 3))
    ok = reachable_poses(panda, poses)
    assert 0 < ok.sum() < len(ok)
    for k in np.flatnonzero(ok):
        sol = solve_pose(panda, poses[k], np.array([panda.spec.q_home]),
                         settings=IKSettings(n_random_seeds=30))
        assert sol.ok, k


def test_the_rotation_error_is_the_angle_up_to_a_half_turn():
    """Its norm is the angle between the orientations (0 only when equal), also near pi,
    where the skew part of ``R_t R^T`` alone vanishes."""
    import pinocchio as pin

    from regrasp_exec.grasps.reach import rotation_error as _rotation_error

    rng = np.random.default_rng(7)
    R = np.array([pin.exp3(rng.normal(size=3)) for _ in range(400)])
    axes = rng.normal(size=(400, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([rng.uniform(0, np.pi, 300), np.pi - rng.uniform(0, 1e-3, 100)])
    R_t = np.array([pin.exp3(a * t) @ r for a, t, r in zip(axes, angles, R)])
    e = _rotation_error(R, R_t)
    assert np.allclose(np.linalg.norm(e, axis=1), angles, atol=1e-9)
    assert np.allclose(e[:300], axes[:300] * angles[:300, None], atol=1e-9)
    # near pi the axis is defined up to its sign
    near = e[300:] / angles[300:, None]
    assert np.allclose(np.abs(np.einsum("bi,bi->b", near, axes[300:])), 1.0, atol=1e-6)


def test_a_pose_turned_by_a_half_turn_is_not_taken_for_the_target(panda):
    """A seed whose TCP is the target turned by pi about its approach axis has not reached it
    (the check stops before any step with one iteration)."""
    q = np.asarray(panda.spec.q_home, dtype=float)
    M = panda.tcp_pose(q)
    flip = np.diag([-1.0, -1.0, 1.0, 1.0])  # pi about z_tcp
    assert reachable_poses(panda, M[None], seeds=q[None], iterations=1).all()
    assert not reachable_poses(panda, (M @ flip)[None], seeds=q[None], iterations=1).any()


def test_deterministic(panda):
    rng = np.random.default_rng(5)
    M = panda.tcp_pose(np.asarray(panda.spec.q_home))
    poses = np.repeat(M[None], 20, axis=0)
    poses[:, :3, 3] = rng.uniform([0.3, -0.4, 0.0], [0.8, 0.4, 0.5], (20, 3))
    assert np.array_equal(reachable_poses(panda, poses), reachable_poses(panda, poses))


def test_followed_grasps_reach_every_sample_and_far_ones_do_not(panda):
    """reach.follow_grasps on the first group of cheezit_pivot3: the grasps it keeps have a
    pose IK solution (ik.solve_pose, an independent solver) at the segment's middle and end;
    the same grasps 0.6 m farther from the robot are all dropped."""
    from regrasp_exec.executive import RunOptions, run_plan
    from regrasp_exec.grasps.reach import follow_grasps
    from regrasp_exec.plan.screws import screw_displace

    st = run_plan(REPO / "plans" / "cheezit_pivot3.yaml", RunOptions(motion=False)).stages
    group, grasps = tuple(st.executed.groups[0]), st.grasps[0]
    objMtcp = np.array([g.objMtcp for g in grasps])
    along: list = []
    alive = follow_grasps(panda, st.segments, group, objMtcp, solutions=along)
    assert 0 < alive.sum() <= len(alive)
    seg = st.segments[group[-1]]
    # the solutions it hands out (one per sample) reach each kept grasp's TCP pose there
    assert len(along) == len(group) * len(CERT_FRACTIONS)
    for k in np.flatnonzero(alive)[:4]:
        for (i, f), q in zip([(i, f) for i in group for f in CERT_FRACTIONS],
                             [a[k] for a in along]):
            M = screw_displace(st.segments[i].screw, st.segments[i].start_pose, f) @ objMtcp[k]
            assert np.all(panda.q_min <= q) and np.all(q <= panda.q_max)
            err = np.linalg.norm(panda.tcp_pose(q)[:3, 3] - M[:3, 3])
            assert err <= 1e-3 + 1e-9, (k, f, err)  # reach.POS_TOL
    assert np.isnan(along[-1][~alive]).all()
    for k in np.flatnonzero(alive)[:4]:
        for f in (0.5, 1.0):
            M = screw_displace(seg.screw, seg.start_pose, f) @ objMtcp[k]
            sol = solve_pose(panda, M, np.array([panda.spec.q_home]),
                             settings=IKSettings(n_random_seeds=30))
            assert sol.ok, (k, f)
    far = objMtcp.copy()
    oMobj = st.segments[group[0]].start_pose
    far[:, :3, 3] += (np.linalg.inv(oMobj[:3, :3]) @ np.array([0.6, 0.0, 0.0]))
    assert not follow_grasps(panda, st.segments, group, far).any()


def test_a_follow_of_the_same_cells_is_computed_once(panda, monkeypatch):
    """reach._follow keeps its results by content: the widening and the certificate of a
    failed run follow the same cells of the same segment, so the second is not recomputed;
    other cells, or the same cells with another margin, are."""
    from regrasp_exec.executive import RunOptions, run_plan
    from regrasp_exec.grasps import reach

    st = run_plan(REPO / "plans" / "cheezit_pivot3.yaml", RunOptions(motion=False)).stages
    calls = []
    real = reach._follow_uncached

    def counted(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(reach, "_follow_uncached", counted)
    monkeypatch.setattr(reach, "_FOLLOWED", {})
    cells = np.asarray(st.regions[0], dtype=bool)
    kw = dict(extents=st.obj.box.extents, finger_depth=0.04, max_opening=0.08,
              table_height=st.obj.table_height, margin=0.003)
    first = reach.reachable_cells(panda, st.segments, st.candidates, cells, 0, **kw)
    again = reach.reachable_cells(panda, st.segments, st.candidates, cells.copy(), 0, **kw)
    assert first.any() and np.array_equal(first, again) and len(calls) == 1
    fewer = cells & (np.cumsum(cells) <= cells.sum() // 2)
    part = reach.reachable_cells(panda, st.segments, st.candidates, fewer, 0, **kw)
    assert len(calls) == 2 and np.array_equal(part, first & fewer)  # cells are independent
    reach.reachable_cells(panda, st.segments, st.candidates, cells, 0, **{**kw, "margin": 0.0})
    assert len(calls) == 3


def test_the_sampled_reach_check_is_no_certificate(tmp_path):
    """A box pivoted away from the robot lies at x = 0.77 m. The sampled reach check (15 deg
    approaches) says no grasp of segment 1's grasping region follows the segment, and an
    independent solver (ik.solve_pose, Gauss-Newton with continuation, 48 random seeds) on
    grasps with approaches every 7.5 deg agrees at both samples where the check drops them all
    (0 % and 10 % of the segment). Yet a grasp of that region does follow it, between the
    samples: the planner's free-angle search (the approach angle as a continuum) finds it and
    the run carries segment 1 with a cell of its region (this task was once certified
    infeasible, then planned with cells outside the region). So the sampled check certifies
    nothing (issue 26), and the motion passes the independent trajectory check."""
    import yaml

    from regrasp_exec.executive import RunOptions, run_plan, write_outputs
    from regrasp_exec.grasps.grasp_poses import body_grasps
    from regrasp_exec.grasps.reach import unreachable_certificate
    from regrasp_exec.kinematics.robots import load_robot
    from regrasp_exec.plan.screws import screw_displace

    from ..trajectory_check import check_trajectory, load_run

    plan = {"name": "far-pivot", "object": {
        "shape": "box", "size": [0.1525, 0.0648, 0.1908], "mass": 0.389,
        "pose": {"xyz": [0.601, -0.078, 0.0954], "rpy_deg": [0, 0, 190.2]}},
        "motions": [{"pivot": {"edge": "+x", "angle_deg": 90.0}},
                    {"pivot": {"edge": "-x", "angle_deg": 90.0}},
                    {"pivot": {"edge": "-y", "angle_deg": 55.0}}]}
    p = tmp_path / "far_pivot.yaml"
    p.write_text(yaml.safe_dump(plan))
    r = run_plan(p, RunOptions(motion=True))
    rep = r.report
    assert r.feasible, rep["reason"]
    st = r.stages
    robot = load_robot(st.plan.robot, st.plan.robot_base.matrix())
    grip = st.plan.robot.gripper
    cert = unreachable_certificate(
        robot, st.segments, st.candidates, st.regions, extents=st.obj.box.extents,
        finger_depth=grip.finger_depth, max_opening=grip.max_opening,
        table_height=st.obj.table_height, segment_indices=[1])
    assert cert is not None and cert.startswith("no grasp can follow segment 1"), cert
    # segment 1 is carried with a cell of its own region, found by the free-angle search
    (g1,) = [g for g in rep["motion"]["grasps_executed"] if 1 in g["segments"]]
    assert st.regions[1][g1["cand_index"]]
    assert any(s["group"] == [1] and s["found"] > 0 for s in rep["free_angle_searches"])
    write_outputs(r, tmp_path / "out")
    report, traj = load_run(tmp_path / "out")
    check = check_trajectory(report, traj)
    assert check.ok, check.summary()
    # the grasps at 7.5 deg steps of the region: none reachable at both samples
    seg = st.segments[1]
    starts = np.stack([st.segments[j].start_pose for j in range(2)])
    G, _ = body_grasps(st.candidates, st.regions[1] & st.candidates.supported,
                       st.obj.box.extents, grip.finger_depth, grip.max_opening,
                       approach_step_deg=7.5, start_poses=starts,
                       table_height=st.obj.table_height)
    assert len(G) > 100
    settings = IKSettings(n_random_seeds=48)
    picks = np.linspace(0, len(G) - 1, 16).astype(int)  # spread over cells and angles
    for g in picks:
        both = all(solve_pose(robot, screw_displace(seg.screw, seg.start_pose, f) @ G[g],
                              np.array([robot.spec.q_home]), settings=settings).ok
                   for f in (0.0, 0.1))
        assert not both, g


def test_hand_points_follow_the_tcp(panda):
    """The hand's collision corners in the TCP frame: behind the TCP (the palm at negative z),
    the fingers around it; pointing down, the hand clears the table exactly when the TCP is
    higher than the fingers reach below it."""
    from regrasp_exec.grasps.reach import hand_clears_table, hand_points

    pts = hand_points(panda, 0.06)
    assert len(pts) > 50 and pts[:, 2].min() < -0.05  # the palm is behind the TCP
    down = np.diag([1.0, -1.0, -1.0, 1.0])  # approach straight down
    tip = float(pts[:, 2].max())  # how far the fingers reach beyond the TCP along z
    for z, clear in ((tip - 0.005, False), (tip + 0.005, True), (0.3, True)):
        M = down.copy()
        M[:3, 3] = [0.5, 0.0, z]
        assert hand_clears_table(pts, M[None], 0.0)[0] == clear, z
    # the finger boxes (the last 8 x 8 corners) move out along y (the closing axis) by half
    # the change of the opening each
    narrow, wide = hand_points(panda, 0.02), hand_points(panda, 0.08)
    shift = np.abs(wide[-64:, 1]).mean() - np.abs(narrow[-64:, 1]).mean()
    assert abs(shift - 0.03) < 1e-6, shift


def test_reachable_cells_agree_with_the_certificate(panda):
    """reach.reachable_cells keeps the cells one of whose grasps survives the certificate's
    check: a subset of the cells given, and a region the certificate does not certify."""
    from regrasp_exec.executive import RunOptions
    from regrasp_exec.executive.grasp_stages import grasp_stages as _grasp_stages
    from regrasp_exec.grasps.reach import reachable_cells, unreachable_certificate
    from regrasp_exec.plan.parse import load_plan

    st = _grasp_stages(load_plan(REPO / "plans" / "cheezit_pivot3.yaml"), RunOptions(), {})
    grip = st.plan.robot.gripper
    kw = dict(extents=st.obj.box.extents, finger_depth=grip.finger_depth,
              max_opening=grip.max_opening, table_height=st.obj.table_height)
    region = st.regions[2]
    kept = reachable_cells(panda, st.segments, st.candidates, region, 2, **kw)
    assert kept.any() and not np.any(kept & ~region)
    regions = np.array(st.regions)
    regions[2] = kept
    assert unreachable_certificate(panda, st.segments, st.candidates, regions,
                                   segment_indices=[2], **kw) is None


def test_the_points_rigid_with_the_tcp_are_where_the_arm_puts_them(panda):
    """reach.hand_points (hand, fingers, last arm link) in the TCP frame, carried by the TCP
    pose of any configuration, are the collision geometry's own vertices at that
    configuration: where they are needs no inverse kinematics."""
    import pinocchio as pin

    from regrasp_exec.grasps.hand_check import rigid_with_tcp as _rigid_with_tcp
    from regrasp_exec.grasps.reach import hand_points

    model, cm = panda.model, panda.collision_model
    rigid = [k for k, go in enumerate(cm.geometryObjects)
             if _rigid_with_tcp(model, panda.tcp_frame_id, go)]
    names = [cm.geometryObjects[k].name for k in rigid]
    assert "panda_link7_0" in names and "panda_hand_0" in names and "panda_link6_0" not in names
    pts = hand_points(panda, 0.05)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = panda.q_min + rng.random(7) * (panda.q_max - panda.q_min)
        data, gdata = model.createData(), pin.GeometryData(cm)
        pin.forwardKinematics(model, data, panda.full_q(q, 0.05))
        pin.updateGeometryPlacements(model, data, cm, gdata)
        oMtcp = panda.tcp_pose(q)
        world = pts @ oMtcp[:3, :3].T + oMtcp[:3, 3]
        lowest = min(float(np.min(_world_vertices(cm.geometryObjects[k], gdata.oMg[k])[:, 2]))
                     for k in rigid)
        assert abs(world[:, 2].min() - lowest) < 1e-9


def _world_vertices(go, oMg):
    import coal

    g = go.geometry
    if isinstance(g, coal.BVHModelBase):
        v = np.asarray(g.vertices(), dtype=float)
    else:
        h = np.asarray(g.halfSide, dtype=float)
        v = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]) * h
    M = oMg.homogeneous
    return v @ M[:3, :3].T + M[:3, 3]


def test_a_hand_within_the_clearance_margin_of_the_table_is_rejected_by_every_solution(panda):
    """The certificate's table condition is the planner's: a TCP pose whose rigid points come
    1 mm above the table (the margin is 3 mm) has IK solutions, and the collision check
    rejects every one of them; 6 mm above, it accepts them."""
    from regrasp_exec.collision.check import build_scene, config_checker
    from regrasp_exec.grasps.reach import hand_clears_table, hand_points
    from regrasp_exec.kinematics.ik import IKSettings, solve_pose_all
    from regrasp_exec.plan.screws import box_vertices

    margin = 0.003
    pts = hand_points(panda, 0.08)
    scene = build_scene(panda, 0.0, box_vertices(np.eye(4), (0.05, 0.05, 0.05)))
    away = np.eye(4)
    away[2, 3] = -100.0  # the object out of the way: the robot against the table and itself
    valid = config_checker(scene, 0.08, away, held=False, object_table_allowed=True,
                           margin=margin)
    M = np.eye(4)
    M[:3, :3] = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # approach +x
    M[:3, 3] = [0.55, 0.1, 0.0]
    low = float((pts @ M[:3, :3].T)[:, 2].min())  # the lowest rigid point below the TCP
    for above, ok in ((0.001, False), (0.006, True)):
        P = M.copy()
        P[2, 3] = -low + above
        assert hand_clears_table(pts, P[None], 0.0, margin)[0] == ok
        sols = [s for s in solve_pose_all(panda, P, np.array([panda.spec.q_home]), opening=0.08,
                                          settings=IKSettings(n_random_seeds=24)) if s.ok]
        assert len(sols) >= 2
        if ok:
            assert any(valid(s.q) for s in sols)
        else:
            assert not any(valid(s.q) for s in sols)
