"""Tests of kinematics/self_motion.py: walking the self-motion of a TCP pose to a
configuration a check accepts.

The configurations returned are checked by tests/trajectory_check.py's own model of the
robot (forward kinematics), not by the planner's."""

from __future__ import annotations

import numpy as np

from regrasp_exec.kinematics.ik_step import DEFAULT_SETTINGS, ArmKinematics, as_se3
from regrasp_exec.kinematics.self_motion import EscapeSettings, self_motion_escape

from ..trajectory_check import arm_world, tcp_poses


def _pose_error(A: np.ndarray, B: np.ndarray) -> tuple[float, float]:
    dR = A[:3, :3].T @ B[:3, :3]
    ang = float(np.arccos(np.clip((np.trace(dR) - 1.0) / 2.0, -1.0, 1.0)))
    return float(np.linalg.norm(A[:3, 3] - B[:3, 3])), ang


def test_walks_to_an_accepted_configuration_at_the_same_pose(panda):
    """From home, a check that accepts joint 1 only 0.4 rad or more away from home's: the
    self-motion gets there (joint 1 turns with the elbow), at the same TCP pose, within the
    limits, in both directions."""
    q0 = np.array(panda.spec.q_home)
    oMt = panda.tcp_pose(q0)
    kin = ArmKinematics(panda, 0.08, DEFAULT_SETTINGS)

    def valid(q):
        return abs(q[0] - q0[0]) >= 0.4

    found = self_motion_escape(kin, as_se3(oMt), q0, valid)
    assert found
    fk = tcp_poses(arm_world(panda.spec, panda.oMbase), np.array(found))
    for q, F in zip(found, fk):
        assert valid(q)
        assert np.all(q >= panda.q_min) and np.all(q <= panda.q_max)
        pos, rot = _pose_error(F, oMt)
        assert pos <= DEFAULT_SETTINGS.pos_tol and rot <= DEFAULT_SETTINGS.rot_tol, (pos, rot)
    signs = {np.sign(q[0] - q0[0]) for q in found}
    assert signs == {-1.0, 1.0}  # one way and the other


def test_bounded_when_nothing_is_accepted(panda):
    q0 = np.array(panda.spec.q_home)
    kin = ArmKinematics(panda, 0.08, DEFAULT_SETTINGS)
    calls = []

    def never(q):
        calls.append(1)
        return False

    s = EscapeSettings(max_steps=10)
    assert self_motion_escape(kin, as_se3(panda.tcp_pose(q0)), q0, never, s) == []
    assert 0 < len(calls) <= 2 * s.max_steps
