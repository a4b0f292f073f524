"""Tests of hand_check.py: the collisions that follow from the TCP pose alone agree with the
dense check of a configuration at that pose."""

from __future__ import annotations

import numpy as np
import pytest

from regrasp_exec.collision.check import build_scene, check_path
from regrasp_exec.grasps.hand_check import HAND_SLACK_M, hand_pairs, hand_path_hit

from ..collision.test_collision import SEED, box_corners, ik, pose

EXT = (0.06, 0.06, 0.12)


def obj_at(x, y, z):
    return pose([x, y, z], np.eye(3))


@pytest.fixture(scope="module")
def scene(panda):
    return build_scene(panda, 0.0, box_corners(EXT))


def test_hand_pairs_are_the_rigid_geometry_against_object_and_table(scene):
    names = {scene.pair_names[k] for k, _, _ in hand_pairs(scene, 0.08)}
    rigid = {a for a, _ in names} | {b for _, b in names}
    assert {"object", "table"} <= rigid
    assert any(n.startswith("panda_hand") for n in rigid)
    assert any(n.startswith("panda_leftfinger") for n in rigid)
    assert not any(n.startswith(("panda_link5", "panda_link6", "panda_link3")) for n in rigid)
    assert hand_pairs(scene, 0.08) is hand_pairs(scene, 0.08)  # cached per opening


@pytest.mark.parametrize("dz, dy, hits", [
    (0.05, 0.0, False), (0.0, 0.0, False),  # the open fingers (8 cm) straddle the 6 cm box
    (0.0, 0.02, True),  # 2 cm off centre: a finger on the box
    (-0.04, 0.0, True), (-0.08, 0.02, True),  # the palm in the box
])
def test_hit_at_a_pose_iff_the_dense_check_of_a_configuration_there_fails(panda, scene, dz, dy,
                                                                          hits):
    """The hand coming down over the box's top (0.12 m high): the pre-check and the
    dense check of an IK configuration at the same TCP pose say the same."""
    oMobj = obj_at(0.5, 0.0, 0.06)
    oMtcp = pose([0.5, dy, 0.12 + dz])
    q = ik(panda, oMtcp, SEED)
    dense = check_path(scene, q, 0.08, oMobj, held=False, object_table_allowed=True,
                       phase="approach", margin=0.003)
    hit = hand_path_hit(scene, oMtcp[None], 0.08, oMobj, 0.003, "approach", (1,))
    if hit is not None:
        assert not dense.ok
        assert hit.phase == "approach" and hit.cause == "collision" and hit.segments == (1,)
        assert "vs object at sample 0 (depth" in hit.detail
    else:
        assert dense.ok or dense.min_clearance > -HAND_SLACK_M
    assert (hit is None) == (dense.ok or dense.min_clearance >= -HAND_SLACK_M)
    assert (hit is not None) == hits


def test_first_colliding_pose_of_an_approach_and_the_table(panda, scene):
    oMobj = obj_at(0.5, 0.0, 0.06)
    path = np.array([pose([0.5, 0.0, z]) for z in np.linspace(0.30, 0.02, 15)])
    hit = hand_path_hit(scene, path, 0.08, oMobj, 0.003, "approach")
    assert hit is not None
    # the palm comes down onto the box top; the first hit is where the dense check finds it
    qs = np.array([ik(panda, M, SEED) for M in path])
    dense = check_path(scene, qs, 0.08, oMobj, held=False, object_table_allowed=True, margin=0.003)
    assert not dense.ok
    first = int(hit.detail.split("at sample ")[1].split()[0])
    assert dense.first_collision <= first
    assert hand_path_hit(scene, path[:dense.first_collision], 0.08, oMobj, 0.003, "approach") \
        is None
    far = obj_at(0.2, 0.6, 0.06)
    assert hand_path_hit(scene, path, 0.08, far, 0.003, "approach") is None
    low = np.array([pose([0.5, 0.3, 0.004])])  # the finger tips in the table
    hit = hand_path_hit(scene, low, 0.08, far, 0.003, "retreat")
    assert hit is not None and "vs table" in hit.detail and hit.phase == "retreat"


@pytest.fixture(scope="module")
def cell_scene(panda):
    """The cell plan's obstacles (a turned box, a cylinder, a mesh bin) and a camera
    cluster's hull, with the object box."""
    from regrasp_exec.perception.obstacles import cluster_obstacles, plan_obstacles
    from regrasp_exec.plan.parse import load_plan

    from ..conftest import REPO

    plan = load_plan(REPO / "plans" / "cell_cheezit_pivot3.yaml")
    obs = plan_obstacles(plan.environment.obstacles, str(plan.path))
    pts = np.random.default_rng(3).uniform([-0.04, -0.03, 0.0], [0.04, 0.03, 0.15], (200, 3))
    obs += cluster_obstacles([(1, pts + [0.55, -0.35, 0.0])], 0.0, len(obs))
    assert [o.kind for o in obs] == ["box", "cylinder", "mesh", "hull"]
    return build_scene(panda, 0.0, box_corners(EXT), obstacles=obs), obs


def _poses_near(centres, n, rng, spread=0.15):
    """``n`` TCP poses of random orientation within ``spread`` of the given points."""
    import pinocchio as pin

    out = np.tile(np.eye(4), (n, 1, 1))
    for i in range(n):
        out[i, :3, :3] = pin.exp3(rng.normal(size=3) * 2.0)
        out[i, :3, 3] = centres[i % len(centres)] + rng.uniform(-spread, spread, 3)
    out[:, 2, 3] = np.maximum(out[:, 2, 3], 0.0)
    return out


def test_the_distance_bounds_are_below_coal_and_change_no_result(cell_scene, monkeypatch):
    """The bounds that spare coal queries (:func:`hand_check._distance_bounds`) never exceed
    coal's distance of the pair, for every kind of obstacle, and the hand check with them
    finds the same first collision (pose, pair, depth) as querying every pair; most pairs
    with obstacles are spared."""
    import coal

    from regrasp_exec.grasps import hand_check

    scene, obs = cell_scene
    rng = np.random.default_rng(0)
    oMobj = obj_at(0.5, 0.0, 0.06)
    poses = _poses_near([o.oMo[:3, 3] for o in obs] + [oMobj[:3, 3]], 600, rng)
    obj_tf = coal.Transform3s(oMobj[:3, :3].copy(), oMobj[:3, 3].copy())
    spared = queried = 0
    for opening in (0.02, 0.08):
        checks = hand_check._hand_checks(scene, opening)
        assert len(checks.rows) == len(hand_pairs(scene, opening))
        bounds = hand_check._distance_bounds(poses, checks, oMobj)
        assert np.isfinite(bounds).all()  # every kind here has a bound
        for n, (k, geom, tcpMg, other, tf) in enumerate(checks.rows):
            tf = obj_tf if tf is None else tf
            for i in range(0, len(poses), 3):
                M = poses[i] @ tcpMg
                d = coal.distance(geom, coal.Transform3s(M[:3, :3].copy(), M[:3, 3].copy()),
                                  other, tf, coal.DistanceRequest(), coal.DistanceResult())
                assert bounds[i, n] <= d + 1e-6, (scene.pair_names[k], d, bounds[i, n])
        ob_pairs = [n for n, row in enumerate(checks.rows)
                    if set(scene.pair_names[row[0]]) & {f"obstacle{o.index}" for o in obs}]
        assert len(ob_pairs) == 4 * len(checks.rows) // 6  # 4 obstacles, table, object
        spared += int((bounds[:, ob_pairs] > 0.02).sum())
        queried += bounds[:, ob_pairs].size
    assert spared > 0.5 * queried, (spared, queried)

    def every_pair(oMtcp, checks, oMobj):
        return np.full((len(oMtcp), len(checks.rows)), -np.inf)

    paths = [poses[j:j + 5] for j in range(0, len(poses), 5)]
    paths.append(np.array([pose([0.45, 0.0, z]) for z in (0.45, 0.40, 0.35)]))  # clear
    found = [[str(hand_path_hit(scene, p, w, oMobj, 0.02, "approach", (0,))) for p in paths]
             for w in (0.02, 0.08)]
    monkeypatch.setattr(hand_check, "_distance_bounds", every_pair)
    assert found == [[str(hand_path_hit(scene, p, w, oMobj, 0.02, "approach", (0,)))
                      for p in paths] for w in (0.02, 0.08)]
    assert any("obstacle" in f for f in found[0]) and any(f == "None" for f in found[0])
