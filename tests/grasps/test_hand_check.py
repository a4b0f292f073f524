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


def test_leaving_out_clear_pairs_gives_the_same_answer_on_random_paths(panda):
    """Random TCP paths (turning, descending, some into the object, a mesh pillar or the
    table): the check that leaves out the pairs the motion cannot bring to their
    requirement gives what the check of every pair at every pose gives, failure text
    included; an underestimated reach (the bound made wrong) misses a collision."""
    from regrasp_exec.grasps import hand_check

    from ..collision.test_collision import _mesh_box

    pillar = _mesh_box(0, [0.45, 0.15, 0.1], (0.04, 0.04, 0.2))
    sc = build_scene(panda, 0.0, box_corners(EXT), obstacles=(pillar,))
    rng = np.random.default_rng(11)
    oMobj = obj_at(0.5, 0.0, 0.06)
    hits = 0
    for n in range(24):
        start = rng.uniform([0.35, -0.2, 0.1], [0.6, 0.25, 0.4])
        end = rng.uniform([0.35, -0.2, -0.01], [0.6, 0.25, 0.25])
        turn = rng.uniform(-1.0, 1.0)
        path = []
        for f in np.linspace(0.0, 1.0, 40):
            c, s_ = np.cos(turn * f), np.sin(turn * f)
            R = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]]) @ np.diag([1.0, -1.0, -1.0])
            path.append(pose((1 - f) * start + f * end, R))
        path = np.array(path)
        a = hand_path_hit(sc, path, 0.08, oMobj, 0.003, "approach", skip=False)
        b = hand_path_hit(sc, path, 0.08, oMobj, 0.003, "approach")
        assert (a is None) == (b is None), n
        if a is not None:
            assert a.detail == b.detail, n
            hits += 1
    assert 5 <= hits <= 20  # both answers are exercised
    # the hand turning in place beside the pillar until it reaches into it: with its reach
    # taken ten times too small the pillar's pairs are left out too long, and the answer
    # changes (a later sample, or none)
    R = [np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
         @ np.diag([1.0, -1.0, -1.0]) for a in np.linspace(np.pi / 2, 0.0, 30)]
    spun = np.array([pose([0.45, 0.08, 0.12], r) for r in R])
    exhaustive = hand_path_hit(sc, spun, 0.08, oMobj, 0.003, "approach", skip=False)
    assert exhaustive is not None and "obstacle0" in exhaustive.detail
    assert hand_path_hit(sc, spun[:1], 0.08, oMobj, 0.003, "approach") is None
    assert hand_path_hit(sc, spun, 0.08, oMobj, 0.003, "approach").detail == exhaustive.detail
    true_reach = hand_check._reach
    try:
        hand_check._reach = lambda g, M: 0.1 * true_reach(g, M)
        wrong = hand_path_hit(sc, spun, 0.08, oMobj, 0.003, "approach")
    finally:
        hand_check._reach = true_reach
    assert wrong is None or wrong.detail != exhaustive.detail
