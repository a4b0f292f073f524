"""Tests of collision.py: the Panda, the table and the object through coal."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

from regrasp_exec.collision.check import (
    MAX_STEP_JOINT,
    MAX_STEP_M,
    MAX_STEP_RAD,
    build_scene,
    check_path,
    densify,
)
from regrasp_exec.exceptions import MotionFailure

from ..trajectory_check import arm_world, tcp_poses

DOWN = np.diag([1.0, -1.0, -1.0])  # TCP z pointing down, closing direction along world -y
SEED = np.array([0.0, 0.3, 0.0, -2.2, 0.0, 2.5, 0.785])


def box_corners(ext) -> np.ndarray:
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    return signs * np.asarray(ext) / 2


def pose(p, R=DOWN) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = p
    return M


def ik(robot, oMt, q0, iters=100) -> np.ndarray:
    """A small Gauss-Newton IK for the tests (ik.py is another stage)."""
    q = np.array(q0, dtype=float)
    data = robot.model.createData()
    target = pin.SE3(oMt)
    for _ in range(iters):
        full = robot.full_q(q, 0.0)
        pin.forwardKinematics(robot.model, data, full)
        M = pin.updateFramePlacement(robot.model, data, robot.tcp_frame_id)
        err = pin.log6(M.actInv(target)).vector
        if np.linalg.norm(err) < 1e-10:
            break
        J = pin.computeFrameJacobian(robot.model, data, full, robot.tcp_frame_id, pin.LOCAL)
        J = J[:, robot.arm_v_idx]
        q = q + J.T @ np.linalg.solve(J @ J.T + 1e-9 * np.eye(6), err)
    assert np.allclose(robot.tcp_pose(q), oMt, atol=1e-6)
    return q


FAR = pose([0.0, 0.7, 0.05], np.eye(3))  # object parked out of the way


@pytest.fixture(scope="module")
def scene(panda):
    return build_scene(panda, 0.0, box_corners([0.03, 0.06, 0.03]))


def test_scene_does_not_touch_the_robot_model(panda, scene):
    assert panda.collision_model.ngeoms == 17
    assert all(isinstance(g.geometry, (coal.BVHModelBase, coal.Box))
               for g in panda.collision_model.geometryObjects)
    assert scene.geom_model.ngeoms == 19
    assert scene.table_allowed_links == ("panda_link0",)
    names = set(scene.pair_names)
    assert ("panda_link0_0", "table") not in names
    assert ("panda_link2_0", "table") in names
    assert ("table", "object") in names
    assert len(scene.held_pairs) == 9  # hand + 8 finger boxes


def test_pair_geometries_are_the_models_pairs(scene):
    pairs = scene.geom_model.collisionPairs
    got = scene.pair_geometries()
    assert got.shape == (len(pairs), 2)
    assert [tuple(r) for r in got.tolist()] == [(c.first, c.second) for c in pairs]
    names = [o.name for o in scene.geom_model.geometryObjects]
    assert [(names[a], names[b]) for a, b in got.tolist()] == list(scene.pair_names)
    assert scene.pair_geometries() is got  # read once


def test_active_pairs_once_per_situation(scene):
    for held in (False, True):
        for ot in (False, True):
            got = scene.active_pairs(held, ot)
            assert np.array_equal(got, scene._active_pairs(held, ot))
            assert scene.active_pairs(held, ot) is got and not got.flags.writeable
    assert len(scene.active_pairs(True, True)) == len(scene.active_pairs(False, True)) - 9


def test_held_reach_is_the_chain_walk(panda, scene):
    """held_reach with its chain read once against the walk up the chain at every call."""
    from regrasp_exec.collision.swept_reach import held_reach

    model = panda.model
    arm_ids = [j for j in range(1, model.njoints) if model.idx_qs[j] in set(panda.arm_q_idx.tolist())]
    rng = np.random.default_rng(4)
    for _ in range(20):
        q = panda.full_q(rng.uniform(panda.q_min, panda.q_max), 0.04)
        oMo = pose(rng.uniform(-0.5, 0.5, 3), pin.exp3(rng.normal(size=3)))
        data = model.createData()
        pin.forwardKinematics(model, data, q)
        V = scene.object_vertices_body @ oMo[:3, :3].T + oMo[:3, 3]
        dist = float(np.linalg.norm(V - data.oMi[arm_ids[-1]].translation, axis=1).max())
        want = np.zeros(len(arm_ids))
        k = arm_ids[-1]
        while k != 0:
            if k in arm_ids:
                want[arm_ids.index(k)] = dist
            dist += float(np.linalg.norm(model.jointPlacements[k].translation))
            k = model.parents[k]
        assert held_reach(scene, q, oMo).tobytes() == want.tobytes()


def test_home_pose_is_free(panda, panda_spec, scene):
    rep = check_path(scene, np.array(panda_spec.q_home), 0.08, FAR, held=False,
                     object_table_allowed=True, phase="transit")
    assert rep.ok and rep.failure is None and rep.first_collision is None
    assert rep.min_clearance > 0.05
    assert all(rep.closest_pair)
    assert rep.checked == 1


def test_hand_in_table_collides_and_names_the_pair(panda, scene):
    q_free = ik(panda, pose([0.5, 0.0, 0.05]), SEED)
    q_in = ik(panda, pose([0.5, 0.0, -0.005]), SEED)
    rep = check_path(scene, q_free, 0.08, FAR, False, True)
    assert rep.ok and 0.02 < rep.min_clearance < 0.05
    assert "table" in rep.closest_pair
    rep = check_path(scene, q_in, 0.08, FAR, False, True, phase="approach", segments=(2,))
    assert not rep.ok
    assert rep.first_collision == 0
    assert rep.min_clearance < -0.005
    a, b = rep.closest_pair
    assert b == "table" and a.startswith(("panda_leftfinger", "panda_rightfinger", "panda_hand"))
    assert isinstance(rep.failure, MotionFailure)
    assert rep.failure.cause == "collision" and rep.failure.phase == "approach"
    assert rep.failure.segments == (2,)
    assert f"{a} vs table at sample 0" in rep.failure.detail and "mm" in rep.failure.detail


def test_path_into_table_reports_first_colliding_sample(panda, scene):
    zs = np.linspace(0.1, -0.01, 12)
    path = np.array([ik(panda, pose([0.5, 0.0, z]), SEED) for z in zs])
    rep = check_path(scene, path, 0.08, FAR, False, True)
    assert not rep.ok
    # finger boxes reach 9.5 mm below the TCP: the first sample with z < 0.0095
    expected = int(np.argmax(zs < 0.0095))
    assert rep.first_collision == expected
    assert expected - 1 < rep.first_collision_at <= expected
    before = check_path(scene, path[:expected], 0.08, FAR, False, True)
    assert before.ok and before.min_clearance > 0.0


def test_held_object_between_fingers_is_allowed_elbow_is_not(panda, scene):
    q = ik(panda, pose([0.5, 0.0, 0.2]), SEED)
    oMt = panda.tcp_pose(q)
    oMo = oMt.copy()
    oMo[:3, 3] -= 0.01 * oMt[:3, 2]  # 1 cm back from the TCP, between the pads
    held = check_path(scene, q, 0.058, oMo, held=True, object_table_allowed=False)
    assert held.ok and held.min_clearance > 0.0
    assert "object" not in held.closest_pair or not held.closest_pair[0].startswith(
        ("panda_hand", "panda_leftfinger", "panda_rightfinger"))
    free = check_path(scene, q, 0.058, oMo, held=False, object_table_allowed=False)
    assert not free.ok
    assert free.closest_pair[1] == "object"
    assert free.closest_pair[0].startswith(("panda_leftfinger", "panda_rightfinger"))
    # The same object at the elbow, still "held": not allowed.
    data = panda.model.createData()
    pin.forwardKinematics(panda.model, data, panda.full_q(q, 0.058))
    oMe = np.eye(4)
    oMe[:3, 3] = data.oMi[4].translation
    elbow = check_path(scene, q, 0.058, oMe, held=True, object_table_allowed=False)
    assert not elbow.ok
    assert elbow.closest_pair[0] in ("panda_link3_0", "panda_link4_0")
    assert "vs object" in elbow.failure.detail


def test_held_object_follows_the_hand_between_samples(panda, scene):
    """Held: the object keeps its pose in the TCP frame on interpolated configurations."""
    qa = ik(panda, pose([0.45, -0.1, 0.2]), SEED)
    qb = ik(panda, pose([0.45, 0.1, 0.25]), SEED)
    Ma, Mb = panda.tcp_pose(qa), panda.tcp_pose(qb)
    off = np.eye(4)
    off[2, 3] = -0.01
    q, _, objs, _ = densify(panda, np.array([qa, qb]), np.full(2, 0.058),
                            np.array([Ma @ off, Mb @ off]), held=True)
    assert len(q) > 10
    for qi, Mo in zip(q, objs):
        np.testing.assert_allclose(np.linalg.inv(panda.tcp_pose(qi)) @ Mo, off, atol=1e-9)
    rep = check_path(scene, np.array([qa, qb]), 0.058, np.array([Ma @ off, Mb @ off]), True, False)
    assert rep.ok and rep.checked == len(q)


def test_object_table_contact(panda, scene):
    q = ik(panda, pose([0.5, 0.0, 0.2]), SEED)
    resting = pose([0.5, 0.3, 0.015], np.eye(3))  # bottom face on the table
    rep = check_path(scene, q, 0.08, resting, False, object_table_allowed=False)
    assert rep.ok and abs(rep.min_clearance) < 1e-6  # touching within the tolerance
    sunk = pose([0.5, 0.3, 0.005], np.eye(3))
    rep = check_path(scene, q, 0.08, sunk, False, object_table_allowed=False)
    assert not rep.ok and rep.closest_pair == ("table", "object")
    assert rep.failure.detail.startswith("table vs object")
    assert check_path(scene, q, 0.08, sunk, False, object_table_allowed=True).ok


def test_high_table_allows_link1(panda, panda_spec):
    sc = build_scene(panda, 0.25, box_corners([0.05, 0.05, 0.05]))
    assert sc.table_allowed_links == ("panda_link0", "panda_link1")
    rep = check_path(sc, np.array(panda_spec.q_home), 0.08, pose([0.5, 0.0, 0.3], np.eye(3)),
                     False, True)
    assert rep.ok


def test_interpolation_density(panda):
    qa = ik(panda, pose([0.5, -0.3, 0.3]), SEED)
    qb = ik(panda, pose([0.4, 0.3, 0.1]), SEED)
    qb[6] += 0.5
    obj = np.array([pose([0.5, 0.3, 0.1], np.eye(3)), pose([0.6, 0.3, 0.1], np.eye(3))])
    q, op, objs, at = densify(panda, np.array([qa, qb]), np.array([0.0, 0.08]), obj, held=False)
    assert np.allclose(q[0], qa) and np.allclose(q[-1], qb)
    assert np.all(np.diff(at) > 0) and at[0] == 0 and at[-1] == 1
    assert np.abs(np.diff(q, axis=0)).max() <= MAX_STEP_JOINT + 1e-12
    M = tcp_poses(arm_world(panda.spec, panda.oMbase), q)  # the TCP by the tests' own model
    dp = np.linalg.norm(np.diff(M[:, :3, 3], axis=0), axis=1)
    dr = [np.linalg.norm(pin.log3(a[:3, :3].T @ b[:3, :3])) for a, b in zip(M[:-1], M[1:])]
    assert dp.max() <= MAX_STEP_M + 1e-9 and max(dr) <= MAX_STEP_RAD + 1e-9
    assert np.linalg.norm(np.diff(objs[:, :3, 3], axis=0), axis=1).max() <= MAX_STEP_M + 1e-9
    assert np.all(np.diff(op) >= 0) and op[-1] == 0.08
    # The TCP path between the two samples is ~0.64 m long: at least 64 steps.
    assert len(q) >= 65


def test_collision_between_samples_is_found(panda, scene):
    """Two free samples with the object in between: the interpolation finds the hit."""
    qa = ik(panda, pose([0.5, -0.25, 0.1]), SEED)
    qb = ik(panda, pose([0.5, 0.25, 0.1]), SEED)
    # at the TCP of the joint-space midpoint: the fingers sweep through it
    obstacle = pose(panda.tcp_pose(0.5 * (qa + qb))[:3, 3], np.eye(3))
    assert check_path(scene, qa, 0.08, obstacle, False, True).ok
    assert check_path(scene, qb, 0.08, obstacle, False, True).ok
    rep = check_path(scene, np.array([qa, qb]), 0.08, obstacle, False, True, phase="transit")
    assert not rep.ok and rep.first_collision == 1 and 0.0 < rep.first_collision_at < 1.0
    assert "between samples 0 and 1" in rep.failure.detail


def test_input_validation(scene, panda):
    with pytest.raises(ValueError):
        check_path(scene, np.zeros((3, 6)), 0.08, FAR, False, True)
    with pytest.raises(ValueError):
        check_path(scene, np.zeros((3, 7)), 0.08, np.tile(FAR, (2, 1, 1)), False, True)
    with pytest.raises(ValueError):
        build_scene(panda, 0.0, np.zeros((2, 3)))


def test_safety_margin_covers_the_table_not_the_object(panda, scene):
    """A hand 2 mm above the table fails a 3 mm margin; fingers 2 mm from the object do not."""
    hand_low = ik(panda, pose([0.5, 0.0, 0.0]), SEED)  # TCP at the table top
    rep0 = check_path(scene, hand_low, 0.08, FAR, held=False, object_table_allowed=True)
    lowest = rep0.min_clearance
    assert rep0.closest_pair[1] == "table" or rep0.closest_pair[0] == "table"
    # raise the hand until its lowest point is 2 mm above the table
    q = ik(panda, pose([0.5, 0.0, 0.002 - min(lowest, 0.0)]), hand_low)
    rep = check_path(scene, q, 0.08, FAR, held=False, object_table_allowed=True)
    assert 0.0 < rep.min_clearance < 0.003
    assert not check_path(scene, q, 0.08, FAR, held=False, object_table_allowed=True,
                          margin=0.003).ok
    assert check_path(scene, q, 0.08, FAR, held=False, object_table_allowed=True, margin=0.001).ok


def test_margin_does_not_stop_the_check_early(panda, scene):
    """A path (fingers closed) that starts 1.5 mm above the object (inside the margin, allowed for the
    object), lifts away, then drives the hand into the table is still caught."""
    q_near = ik(panda, pose([0.5, 0.0, 0.30]), SEED)
    obj = pose([0.5, 0.0, 0.20], np.eye(3))
    for _ in range(6):  # raise the object under the fingers until they are 1.5 mm apart
        d = check_path(scene, q_near, 0.0, obj, held=False, object_table_allowed=True).min_clearance
        obj[2, 3] += 0.8 * (d - 0.0015)
    near = check_path(scene, q_near, 0.0, obj, held=False, object_table_allowed=True)
    assert near.ok and near.closest_pair[1] == "object" and 0.001 < near.min_clearance < 0.002
    q_up = ik(panda, pose([0.5, 0.0, 0.45]), q_near)
    q_table = ik(panda, pose([0.45, 0.3, -0.01]), q_up)  # far from the object, into the table
    for margin in (0.0, 0.003):
        rep = check_path(scene, np.array([q_near, q_up, q_table]), 0.0, obj, held=False,
                         object_table_allowed=True, margin=margin)
        assert not rep.ok and "table" in rep.failure.detail, margin


def test_swept_bound_finds_a_hit_the_samples_step_over(panda, scene, monkeypatch):
    """With samples far apart (coarse steps), the swept bound still finds the obstacle between."""
    from regrasp_exec.collision import densify

    qa = ik(panda, pose([0.5, -0.25, 0.1]), SEED)
    qb = ik(panda, pose([0.5, 0.25, 0.1]), SEED)
    obstacle = pose(panda.tcp_pose(0.5 * (qa + qb))[:3, 3], np.eye(3))
    for name in ("MAX_STEP_M", "MAX_STEP_RAD", "MAX_STEP_JOINT"):
        monkeypatch.setattr(densify, name, 10.0)  # densify adds nothing
    rep = check_path(scene, np.array([qa, qb]), 0.08, obstacle, False, True)
    assert not rep.ok and rep.bisections > 0
    assert "between samples 0 and 1" in rep.failure.detail
    free = check_path(scene, np.array([qa, qb]), 0.08, FAR, False, True)
    assert free.ok and free.bisections > 0 and free.swept_slack >= 0.0
    assert free.coverage == "swept-bound"


def test_swept_slack_and_deviation(panda, scene):
    q_free = ik(panda, pose([0.5, 0.0, 0.05]), SEED)  # hand 2-5 cm above the table
    q_up = ik(panda, pose([0.5, 0.0, 0.25]), q_free)
    rep = check_path(scene, np.array([q_free, q_up]), 0.08, FAR, False, True, margin=0.003)
    assert rep.ok and 0.0 <= rep.swept_slack <= rep.min_clearance - 0.003
    assert rep.reach.shape == (7,) and np.all(rep.reach >= 0) and rep.reach[0] > 0.5
    assert rep.covers(np.zeros(7)) and not rep.covers(np.full(7, 0.05))
    # a deviation the clearance cannot absorb makes the same path fail
    dev = (rep.min_clearance - 0.003) / rep.reach.sum() * 2.0
    worse = check_path(scene, np.array([q_free, q_up]), 0.08, FAR, False, True, margin=0.003,
                       deviation=dev)
    assert not worse.ok and "deviation" in worse.failure.detail


def test_deviation_per_interval_counts_only_where_it_is(panda, scene):
    """A deviation given per interval grows the requirement only on that interval (and at
    its two samples): the same deviation that fails the path next to the table passes it
    on the interval far up."""
    q_low = ik(panda, pose([0.5, 0.0, 0.05]), SEED)  # hand 2-5 cm above the table
    q_mid = ik(panda, pose([0.5, 0.0, 0.25]), q_low)
    q_top = ik(panda, pose([0.5, 0.0, 0.45]), q_mid)
    path = np.array([q_low, q_mid, q_top])
    rep = check_path(scene, path, 0.08, FAR, False, True, margin=0.003)
    assert rep.ok
    d = (rep.min_clearance - 0.003) / rep.reach.sum() * 2.0  # too much next to the table
    assert not check_path(scene, path, 0.08, FAR, False, True, margin=0.003, deviation=d).ok
    low = np.zeros((2, 7))
    low[0] = d
    top = np.zeros((2, 7))
    top[1] = d
    assert not check_path(scene, path, 0.08, FAR, False, True, margin=0.003, deviation=low).ok
    up = check_path(scene, path, 0.08, FAR, False, True, margin=0.003, deviation=top)
    assert up.ok and up.swept_slack >= 0.0
    with pytest.raises(ValueError, match="per interval"):
        check_path(scene, path, 0.08, FAR, False, True, deviation=np.zeros((3, 7)))


def test_distances_computed_before_are_reused_unchanged(panda):
    """A path checked again on the same scene (another deviation, as the retiming does)
    takes the pair distances of its configurations from the scene's rows: the same report
    as the first check and as a fresh scene's, no configuration computed twice."""
    zs = np.linspace(0.12, 0.03, 10)
    path = np.array([ik(panda, pose([0.5, 0.05, z]), SEED) for z in zs])
    scene_a = build_scene(panda, 0.0, box_corners([0.03, 0.06, 0.03]))
    first = check_path(scene_a, path, 0.08, FAR, False, True, margin=0.002)
    rows = sum(len(r) for r in scene_a.distance_rows.values())
    assert rows == first.checked
    again = check_path(scene_a, path, 0.08, FAR, False, True, margin=0.002, deviation=0.001)
    # only the configurations the first check did not have (more bisections) are new
    assert again.checked >= first.checked
    assert sum(len(r) for r in scene_a.distance_rows.values()) == (
        rows + again.checked - first.checked)
    fresh = check_path(build_scene(panda, 0.0, box_corners([0.03, 0.06, 0.03])), path, 0.08,
                       FAR, False, True, margin=0.002, deviation=0.001)
    for rep in (first, again):
        assert rep.ok and rep.min_clearance == fresh.min_clearance
        assert rep.closest_pair == fresh.closest_pair
    assert again.swept_slack == fresh.swept_slack and again.checked == fresh.checked
    # other pairs (the object held): rows of their own
    held = check_path(scene_a, path, 0.08, FAR, True, True, margin=0.002)
    assert held.ok and len(scene_a.distance_rows) == 2


def _report_key(rep):
    """What a check decides and reports (the pair distances' solver may differ by 1e-6 m)."""
    return (rep.ok, rep.first_collision, rep.first_collision_at, rep.closest_pair, rep.checked,
            rep.bisections, None if rep.failure is None else rep.failure.detail)


def _at(p) -> np.ndarray:
    M = np.eye(4)
    M[:3, 3] = p
    return M


def _mesh_box(index, centre, size):
    """A box as a triangle mesh obstacle (a BVH, as a mesh file makes)."""
    from regrasp_exec.perception.obstacles import Obstacle

    V = box_corners(size)
    F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    m = coal.BVHModelOBBRSS()
    m.beginModel(len(F), len(V))
    m.addVertices(np.ascontiguousarray(V))
    m.addTriangles(np.ascontiguousarray(F))
    m.endModel()
    return Obstacle(index, "mesh", _at(centre), tuple(size), "test", m, V, F)


@pytest.fixture(scope="module")
def cluttered(panda):
    """The test object, a mesh pillar and a box and a cylinder where the arm works."""
    from regrasp_exec.perception.obstacles import Obstacle

    pillar = _mesh_box(0, [0.55, 0.12, 0.12], (0.05, 0.05, 0.24))
    can = Obstacle(1, "cylinder", _at([0.45, -0.2, 0.08]), (0.03, 0.16), "test",
                   coal.Cylinder(0.03, 0.16), np.zeros((0, 3)))
    wall = _mesh_box(2, [0.62, -0.1, 0.15], (0.02, 0.2, 0.3))
    return build_scene(panda, 0.0, box_corners([0.05, 0.08, 0.12]),
                       obstacles=(pillar, can, wall))


def test_skipping_pairs_reaches_the_exhaustive_verdict_on_random_paths(panda, cluttered):
    """Random paths around the object and the obstacles, free or not, held or not, with a
    margin and a deviation: the check that leaves out the mesh obstacles' pairs where the
    swept bound keeps them clear decides and reports what the check of every pair at every
    configuration does, and computes fewer distances."""
    rng = np.random.default_rng(5)
    obj = pose([0.5, 0.0, 0.06], np.eye(3))
    q0 = ik(panda, pose([0.5, 0.0, 0.2]), SEED)
    fails = frees = 0
    n_skip = n_all = 0
    for n in range(14):
        path = q0 + np.cumsum(rng.normal(0.0, 0.18, (3, 7)), axis=0)
        path = np.clip(path, panda.q_min, panda.q_max)
        held = n % 4 == 3
        kw = dict(margin=0.003 * (n % 2), deviation=0.002 * (n % 3 == 0), stop_at_first=n % 5 != 4,
                  reuse=False)
        opening = rng.uniform(0.0, 0.08, len(path))
        a = check_path(cluttered, path, opening, obj, held, n % 3 == 1, **kw, skip=False)
        b = check_path(cluttered, path, opening, obj, held, n % 3 == 1, **kw)
        assert _report_key(a) == _report_key(b), n
        assert abs(a.min_clearance - b.min_clearance) <= 2e-6, n
        if a.ok:
            assert abs(a.swept_slack - b.swept_slack) <= 2e-6, n
        fails += not a.ok
        frees += a.ok
        n_skip += b.distances
        n_all += a.distances
    assert fails >= 3 and frees >= 3  # both verdicts are exercised
    assert n_skip < 0.9 * n_all  # the mesh pairs were left out where clear


def test_skipping_pairs_relies_on_the_swept_bound(panda):
    """The hand driven from 30 cm above a mesh slab 2 cm into it and back up: both checks
    fail at the same configuration, the skipping one computing fewer distances. With a
    swept bound ten times too small the fingers' pairs with the slab are not computed again
    on the way down and the skipping check passes the collision: the bound is what makes
    leaving pairs out sound."""
    from regrasp_exec.collision import check as check_mod

    slab = build_scene(panda, 0.0, box_corners([0.03, 0.06, 0.03]),
                       obstacles=(_mesh_box(0, [0.5, 0.0, 0.02], (0.3, 0.3, 0.04)),))
    zs = np.concatenate([np.linspace(0.30, 0.02, 8), np.linspace(0.02, 0.30, 8)[1:]])
    path = np.array([ik(panda, pose([0.5, 0.0, z]), SEED) for z in zs])
    a = check_path(slab, path, 0.08, FAR, False, True, reuse=False, skip=False)
    b = check_path(slab, path, 0.08, FAR, False, True, reuse=False)
    assert not a.ok and "obstacle0" in a.failure.detail
    assert _report_key(a) == _report_key(b) and b.distances < a.distances
    true_reach = check_mod.link_reach

    def too_small(sc):
        R, finger = true_reach(sc)
        return 0.1 * R, finger

    monkeypatch = pytest.MonkeyPatch()
    try:
        monkeypatch.setattr(check_mod, "link_reach", too_small)
        wrong = check_path(slab, path, 0.08, FAR, False, True, reuse=False)
        assert wrong.ok  # unsound: the collision is missed
        assert not check_path(slab, path, 0.08, FAR, False, True, reuse=False, skip=False).ok
    finally:
        monkeypatch.undo()
