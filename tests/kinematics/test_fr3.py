"""The Franka Research 3 (robots/fr3.yaml): its files, limits, links and self-collision pairs."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import yaml

from regrasp_exec.kinematics.robots import load_robot, robot_files
from regrasp_exec.plan.parse import load_robot_spec

from ..conftest import REPO

FR3 = REPO / "robots" / "fr3.yaml"


@pytest.fixture(scope="module")
def fr3():
    return load_robot(load_robot_spec(FR3))


def test_fr3_files_are_in_the_repository_with_their_licence(fr3):
    urdf, srdf, root = robot_files(fr3.spec)
    assert root == REPO / "robots" and urdf.parent == REPO / "robots" / "fr3"
    notice = (urdf.parent / "NOTICE").read_text()
    assert "Apache License, Version 2.0" in notice and "Franka Robotics GmbH" in notice
    assert "Apache License" in (urdf.parent / "LICENSE").read_text()
    # every mesh the URDF names is there (Pinocchio loaded them: one geometry per link)
    names = {g.name.rsplit("_", 1)[0] for g in fr3.collision_model.geometryObjects}
    assert {f"fr3_link{i}" for i in range(8)} | {"fr3_hand"} <= names


def test_fr3_limits_are_franka_published_ones(fr3):
    """The model's limits are the robot file's, Franka's "Limits for Franka Research 3"
    (not the URDF's wider ones: joint 1 +-2.9007 there, +-2.7437 published)."""
    raw = yaml.safe_load(FR3.read_text())["limits"]
    q = fr3.arm_q_idx
    assert np.array_equal(fr3.model.lowerPositionLimit[q], raw["q_min"])
    assert np.array_equal(fr3.model.upperPositionLimit[q], raw["q_max"])
    assert raw["q_min"][5] == 0.5445 and raw["q_max"][3] == -0.1518 and raw["q_max"][0] == 2.7437
    assert raw["a_max"] == [10.0] * 7 and raw["j_max"] == [5000.0] * 7
    assert fr3.spec.arm_joints == tuple(f"fr3_joint{i}" for i in range(1, 8))


def test_fr3_kinematics_is_the_pandas(fr3, panda):
    """Franka gives the FR3 the Panda's Denavit-Hartenberg parameters and flange-to-TCP
    offset: the TCP poses agree wherever both robots can go."""
    rng = np.random.default_rng(3)
    lo = np.maximum(fr3.q_min, panda.q_min)
    hi = np.minimum(fr3.q_max, panda.q_max)
    for _ in range(20):
        q = rng.uniform(lo, hi)
        assert np.allclose(fr3.tcp_pose(q), panda.tcp_pose(q), atol=1e-9)


def test_fr3_disabled_self_collision_pairs_never_touch(fr3):
    """The SRDF disables a pair only where it is adjacent or never touches: on random
    configurations within the limits, no disabled pair of non-adjacent links collides
    (fingers open at least 1 cm: the two finger tips touch only when nearly closed)."""
    spec = fr3.spec
    urdf, srdf, _ = robot_files(spec)
    model = fr3.model
    full = pin.GeometryModel(fr3.collision_model)
    full.addAllCollisionPairs()
    enabled = {(p.first, p.second) for p in fr3.collision_model.collisionPairs}
    gd, data = pin.GeometryData(full), model.createData()
    rng = np.random.default_rng(0)
    disabled = [k for k, p in enumerate(full.collisionPairs) if (p.first, p.second) not in enabled]
    assert len(disabled) > 20
    objs = full.geometryObjects

    def adjacent(p) -> bool:
        a, b = objs[p.first].parentJoint, objs[p.second].parentJoint
        return a == b or model.parents[a] == b or model.parents[b] == a

    for _ in range(300):
        q = fr3.full_q(rng.uniform(fr3.q_min, fr3.q_max), rng.uniform(0.01, 0.08))
        pin.computeCollisions(model, data, full, gd, q, False)
        for k in disabled:
            p = full.collisionPairs[k]
            if not adjacent(p):
                assert not gd.collisionResults[k].isCollision(), (objs[p.first].name,
                                                                  objs[p.second].name)


def test_fr3_links_drive_the_collision_scene_and_the_mujoco_model(fr3):
    from regrasp_exec.collision.collision_scene import build_scene
    from regrasp_exec.physics.sim_model import build_model

    box = np.array([[x, y, z] for x in (-0.03, 0.03) for y in (-0.03, 0.03) for z in (-0.05, 0.05)])
    scene = build_scene(fr3, 0.0, box)
    held = {scene.pair_names[k][0].rsplit("_", 1)[0] for k in scene.held_pairs}
    assert held == {"fr3_hand", "fr3_leftfinger", "fr3_rightfinger"}
    assert "fr3_link0" in scene.table_allowed_links
    oMo = np.eye(4)
    oMo[:3, 3] = [0.5, 0.0, 0.05]
    sim = build_model(fr3.spec, np.eye(4), 0.0, [0.06, 0.06, 0.1], oMo, 0.3, 0.4, 0.3)
    m = sim.model
    assert [m.joint(j).name for j in fr3.spec.arm_joints] == list(fr3.spec.arm_joints)
    for side in sim.finger_geoms:  # the four collision boxes of each finger
        assert len(side) == 4
    # the arm's effort limits are the FR3 URDF's (87 / 12 N m)
    assert list(sim.torque_limit) == [87.0] * 4 + [12.0] * 3
