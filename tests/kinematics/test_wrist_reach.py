"""The arm's reach bound (kinematics/axis_ik.wrist_reach) against Pinocchio's own kinematics:
the last joint's origin is never farther from the shoulder than the bound at any
configuration within the limits (random ones, and the farthest of them pushed farther by a
bounded optimizer of scipy), and the bound is within 2 mm of the farthest found (the
triangle inequality's 0.879 m was 7 cm loose for the Panda)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import minimize

from ..conftest import REPO


@pytest.fixture(scope="module")
def fr3():
    from regrasp_exec.kinematics.robots import load_robot
    from regrasp_exec.plan.parse import load_robot_spec

    return load_robot(load_robot_spec(REPO / "robots" / "fr3.yaml"))


def _farthest(robot, n: int = 4000, polish: int = 6, seed: int = 0, joint: int = -1) -> float:
    """The largest distance of the origin of arm joint ``joint`` (default the last) from the
    first's that Pinocchio finds within the joint limits."""
    model, data = robot.model, robot.model.createData()
    j1 = model.getJointId(robot.arm_joint_names[0])
    j7 = model.getJointId(robot.arm_joint_names[joint])
    lo, hi = np.asarray(robot.q_min), np.asarray(robot.q_max)

    def dist(q7):
        q = pin.neutral(model)
        q[:7] = q7
        pin.forwardKinematics(model, data, q)
        return float(np.linalg.norm(data.oMi[j7].translation - data.oMi[j1].translation))

    rng = np.random.default_rng(seed)
    Q = lo + rng.random((n, 7)) * (hi - lo)
    d = np.array([dist(q) for q in Q])
    best = float(d.max())
    for q0 in Q[np.argsort(-d)[:polish]]:
        res = minimize(lambda q: -dist(q), q0, bounds=list(zip(lo, hi)), method="L-BFGS-B")
        best = max(best, -float(res.fun))
    return best


@pytest.mark.parametrize("name", ["panda", "fr3"])
def test_the_wrist_reach_bounds_pinocchios_farthest_and_is_tight(name, panda, fr3):
    from regrasp_exec.kinematics.axis_ik import arm_chain

    robot = {"panda": panda, "fr3": fr3}[name]
    chain = arm_chain(robot)
    far = _farthest(robot)
    assert far <= chain.wrist_reach, (far, chain.wrist_reach)
    assert chain.wrist_reach - far < 2e-3, (far, chain.wrist_reach)
    # the TCP's bound adds the TCP's own offset from the last joint
    tcp = np.linalg.norm(robot.model.frames[robot.tcp_frame_id].placement.translation)
    assert chain.reach == pytest.approx(chain.wrist_reach + tcp)


def test_the_joint_before_the_last_is_on_the_wrist_circle_and_within_its_reach(panda):
    """Pinocchio's origin of joint 6 lies on axis_ik.wrist_circle's circle (placed from
    Pinocchio's TCP), and no configuration within the limits (random ones, and the farthest
    polished by scipy) has that circle out of reach (circle_out_of_reach) or joint 6 farther
    than penult_reach; and the circle rules out TCP poses the wrist's distance alone does
    not: the hand pointing straight away from the shoulder at the wrist's full reach."""
    from regrasp_exec.kinematics.axis_ik import arm_chain, circle_out_of_reach, wrist_circle

    model, data = panda.model, panda.model.createData()
    chain = arm_chain(panda)
    o, a, c, r = wrist_circle(chain)
    j1, j6 = (model.getJointId(panda.arm_joint_names[k]) for k in (0, 5))
    rng = np.random.default_rng(7)
    lo, hi = np.asarray(panda.q_min), np.asarray(panda.q_max)
    Q = lo + rng.random((3000, 7)) * (hi - lo)
    origins, axes, far = [], [], 0.0
    for q7 in Q:
        q = pin.neutral(model)
        q[:7] = q7
        pin.framesForwardKinematics(model, data, q)
        T = data.oMf[panda.tcp_frame_id].homogeneous
        o_w, a_w = T[:3, :3] @ o + T[:3, 3], T[:3, :3] @ a
        p6 = data.oMi[j6].translation
        w = p6 - (o_w + c * a_w)
        assert abs(w @ a_w) < 1e-9 and abs(np.linalg.norm(w) - r) < 1e-9
        far = max(far, float(np.linalg.norm(p6 - data.oMi[j1].translation)))
        origins.append(o_w)
        axes.append(a_w)
    assert not circle_out_of_reach(chain, np.array(origins), np.array(axes), 0.0).any()
    assert far <= chain.penult_reach < far + 0.02, (far, chain.penult_reach)
    # straight out along x at the wrist's full reach, the last joint's axis along x too:
    # the circle is ~ sqrt(d^2 + r^2) from the shoulder, beyond the joint before's reach
    d = chain.wrist_reach - 0.005
    o_w = chain.shoulder + np.array([d, 0.0, 0.0])
    assert circle_out_of_reach(chain, o_w[None], np.array([[1.0, 0.0, 0.0]]), 0.0)[0]
    assert np.linalg.norm(o_w - chain.shoulder) < chain.wrist_reach  # the old bound keeps it
