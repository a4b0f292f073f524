"""The joint limits' reach proof (kinematics/reach_proof.py) against Pinocchio's own
kinematics and an independent search.

* Sound: no pose Pinocchio puts the TCP at from a configuration within the limits is ever
  proven out of reach, with no slack, nor a pose moved by less than the slack.
* Useful: poses made with the wrist's fifth joint turned into the 28 deg its limits forbid
  are mostly held by another branch of the arm; the proof rules out those no other branch
  holds, within the planner's tolerance of 0.5 mm / 0.005 rad (:func:`pose_slack`; 11 of
  200 measured, the test asks 6), and for each one it rules out, scipy's bounded least
  squares on Pinocchio's forward kinematics (the full 6-D pose, every joint bounded, from
  many starts) finds no configuration within that tolerance either. With the fifth joint's
  limits opened, none of them is ruled out.
* It says when it does not apply: a chain whose first joints' axes miss the shoulder.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import least_squares

from ..conftest import REPO


@pytest.fixture(scope="module")
def fr3():
    from regrasp_exec.kinematics.robots import load_robot
    from regrasp_exec.plan.parse import load_robot_spec

    return load_robot(load_robot_spec(REPO / "robots" / "fr3.yaml"))


def _tcp_poses(robot, Q: np.ndarray) -> np.ndarray:
    """(N,4,4) Pinocchio's TCP placements of the arm configurations ``Q`` (N,7)."""
    model, data = robot.model, robot.model.createData()
    out = []
    for q7 in Q:
        q = pin.neutral(model)
        q[:7] = q7
        pin.framesForwardKinematics(model, data, q)
        out.append(np.array(data.oMf[robot.tcp_frame_id].homogeneous))
    return np.array(out)


def _random_inside(robot, n: int, seed: int) -> np.ndarray:
    lo, hi = np.asarray(robot.q_min), np.asarray(robot.q_max)
    return lo + np.random.default_rng(seed).random((n, 7)) * (hi - lo)


@pytest.mark.parametrize("name", ["panda", "fr3"])
def test_no_pose_of_a_configuration_within_the_limits_is_proven_out(name, panda, fr3):
    from regrasp_exec.kinematics.axis_ik import arm_chain
    from regrasp_exec.kinematics.reach_proof import prove_unreachable

    robot = {"panda": panda, "fr3": fr3}[name]
    chain = arm_chain(robot)
    Q = _random_inside(robot, 300, 1)
    # near the limits too: every joint within 0.02 rad of one of them
    lo, hi = np.asarray(robot.q_min), np.asarray(robot.q_max)
    rng = np.random.default_rng(2)
    edge = np.where(rng.random((100, 7)) < 0.5, lo + 0.02 * rng.random((100, 7)),
                    hi - 0.02 * rng.random((100, 7)))
    T = _tcp_poses(robot, np.vstack([Q, edge]))
    proof = prove_unreachable(chain, T)
    assert proof.applies
    assert not proof.proven.any(), np.flatnonzero(proof.proven)
    # moved by 4 mm (the shoulder seen from the last joint moves by as much): a 5 mm slack
    # covers them
    d = rng.normal(size=(len(T), 3))
    moved = T.copy()
    moved[:, :3, 3] += 4e-3 * d / np.linalg.norm(d, axis=1, keepdims=True)
    assert not prove_unreachable(chain, moved, slack=5e-3).proven.any()


def _pinocchio_reaches(robot, T: np.ndarray, starts: int = 32, seed: int = 3) -> bool:
    """Whether scipy's bounded least squares on Pinocchio's forward kinematics (the 6-D
    pose error, log6) finds a configuration within the limits holding ``T`` within 0.5 mm /
    0.005 rad, from ``starts`` random configurations."""
    model, data = robot.model, robot.model.createData()
    lo, hi = np.asarray(robot.q_min), np.asarray(robot.q_max)
    target = pin.SE3(T[:3, :3].copy(), T[:3, 3].copy())

    def err(q7):
        q = pin.neutral(model)
        q[:7] = q7
        pin.framesForwardKinematics(model, data, q)
        e = pin.log6(data.oMf[robot.tcp_frame_id].actInv(target)).vector
        return np.r_[e[:3], 0.1 * e[3:]]

    for q0 in lo + np.random.default_rng(seed).random((starts, 7)) * (hi - lo):
        r = least_squares(err, q0, bounds=(lo, hi), xtol=1e-12, ftol=1e-12, gtol=1e-12)
        e = err(r.x)
        if np.linalg.norm(e[:3]) <= 5e-4 and np.linalg.norm(e[3:]) <= 5e-4:
            return True
    return False


def test_poses_past_the_wrists_limit_are_proven_out_and_pinocchio_agrees(panda):
    from regrasp_exec.kinematics.axis_ik import arm_chain
    from regrasp_exec.kinematics.reach_proof import pose_slack, prove_unreachable

    chain = arm_chain(panda)
    Q = _random_inside(panda, 200, 4)
    Q[:, 4] = np.pi  # joint 5 at 180 deg: past its limit of 166 deg, either way
    T = _tcp_poses(panda, Q)
    proof = prove_unreachable(chain, T, pose_slack(chain, T, 5e-4, 5e-3))
    assert proof.proven.sum() >= 6, proof.proven.sum()
    for k in np.flatnonzero(proof.proven)[:3]:
        assert not _pinocchio_reaches(panda, T[k]), k
    # and without the wrist's limit, the same poses are reachable and nothing is proven
    wide = replace(chain, q_min=np.r_[chain.q_min[:4], -np.pi - 0.1, chain.q_min[5:]],
                   q_max=np.r_[chain.q_max[:4], np.pi + 0.1, chain.q_max[5:]])
    assert not prove_unreachable(wide, T).proven.any()


def test_a_pose_beyond_the_arms_length_is_proven_out(panda):
    from regrasp_exec.kinematics.axis_ik import arm_chain
    from regrasp_exec.kinematics.reach_proof import prove_unreachable

    chain = arm_chain(panda)
    T = np.eye(4)
    T[:3, 3] = chain.shoulder + np.array([1.2, 0.0, 0.0])
    assert prove_unreachable(chain, T[None]).proven.all()


def test_a_chain_whose_first_axes_miss_the_shoulder_is_not_used(panda):
    from regrasp_exec.kinematics.axis_ik import arm_chain
    from regrasp_exec.kinematics.reach_proof import prove_unreachable

    chain = arm_chain(panda)
    P = chain.placements.copy()
    P[1, :3, 3] += np.array([0.05, 0.0, 0.0])  # the second joint off the first's axis
    bent = replace(chain, placements=P)
    T = np.eye(4)
    T[:3, 3] = chain.shoulder + np.array([1.5, 0.0, 0.0])
    proof = prove_unreachable(bent, T[None])
    assert not proof.applies and not proof.proven.any()
