"""The time law's torque bound (timing/torque.py, topp.py): a fast joint-2 swing of the
stretched-out arm with a 1 kg box in the hand needs more than the effort limit when timed
by velocity, acceleration and jerk alone, and stays under the bound when timed with it.
The torques are recomputed here with Pinocchio's RNEA on the robot's own model with the
box's inertia added at the TCP, not with the module's coefficients."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from regrasp_exec.timing.retiming import retime_path
from regrasp_exec.timing.torque import TORQUE_SHARE, Payload, torque_bound

from ..conftest import REPO

MASS = 1.0
EXTENTS = (0.10, 0.08, 0.20)
# the box's centre 8 cm beyond the TCP along its approach axis, turned about it
objMtcp = np.eye(4)
objMtcp[:3, :3] = pin.rpy.rpyToMatrix(0.0, 0.0, 0.4)
objMtcp[:3, 3] = objMtcp[:3, :3] @ np.array([0.0, 0.0, -0.08])


def _rnea_with_box(robot, q, qd, qdd):
    """Arm torques (T,7) of the samples, the box a rigid body at the TCP (Pinocchio here)."""
    model = pin.Model(robot.model)
    tcp = robot.model.frames[robot.tcp_frame_id]
    tcpMobj = pin.SE3(np.linalg.inv(objMtcp))
    ex = np.asarray(EXTENTS)
    body = pin.Inertia.FromBox(MASS, *ex)  # about the box centre, box axes
    model.appendBodyToJoint(tcp.parentJoint, body, tcp.placement * tcpMobj)
    data = model.createData()
    out = np.empty_like(q)
    for k in range(len(q)):
        qf, vf, af = pin.neutral(model), np.zeros(model.nv), np.zeros(model.nv)
        qf[robot.arm_q_idx], vf[robot.arm_v_idx], af[robot.arm_v_idx] = q[k], qd[k], qdd[k]
        out[k] = pin.rnea(model, data, qf, vf, af)[robot.arm_v_idx]
    return out


@pytest.fixture(scope="module")
def fr3():
    from regrasp_exec.kinematics.robots import load_robot
    from regrasp_exec.plan.parse import load_robot_spec

    return load_robot(load_robot_spec(REPO / "robots" / "fr3.yaml"))


@pytest.mark.parametrize("which", ["panda", "fr3"])
def test_torque_bound_keeps_rnea_under_the_effort_limit(which, panda, fr3):
    robot = panda if which == "panda" else fr3
    effort = np.asarray(robot.model.effortLimit)[robot.arm_v_idx]
    np.testing.assert_allclose(effort, [87, 87, 87, 87, 12, 12, 12])  # both URDFs
    qa = np.array([0.0, -0.3, 0.0, -0.5, 0.0, 1.6, 0.78])
    qb = qa + np.array([0.8, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    P = np.linspace(qa, qb, 30)
    lim = (robot.v_max, robot.a_max, robot.j_max)
    free = retime_path(P, *lim)
    payload = Payload.box(MASS, EXTENTS, objMtcp)
    bounded = retime_path(P, *lim, torque=torque_bound(robot, payload))
    r_free = np.abs(_rnea_with_box(robot, free.q, free.qd, free.qdd)) / effort
    r_bound = np.abs(_rnea_with_box(robot, bounded.q, bounded.qd, bounded.qdd)) / effort
    # without the bound joint 2 needs more than its 87 N m; with it, at most 90 % + 0.5 %
    assert r_free[:, 1].max() > 1.0, r_free.max(axis=0)
    assert r_bound.max() <= TORQUE_SHARE * 1.005, r_bound.max(axis=0)
    # the samples' own finite differences give the same torques (the law is what is executed)
    qd_fd = np.gradient(bounded.q, bounded.dt, axis=0)
    qdd_fd = np.gradient(qd_fd, bounded.dt, axis=0)
    r_fd = np.abs(_rnea_with_box(robot, bounded.q, qd_fd, qdd_fd)) / effort
    assert r_fd[2:-2].max() <= TORQUE_SHARE * 1.01, r_fd.max(axis=0)
    # slower only where it must be: faster than the free law slowed down uniformly until
    # it keeps the same bound (tau = lambda^2 (tau_free - g) + g)
    tau_free = _rnea_with_box(robot, free.q, free.qd, free.qdd)
    g = _rnea_with_box(robot, free.q, 0 * free.qd, 0 * free.qdd)
    D, room_hi, room_lo = tau_free - g, TORQUE_SHARE * effort - g, TORQUE_SHARE * effort + g
    lam2 = np.min(np.where(D > 0, room_hi / np.maximum(D, 1e-12), room_lo / np.maximum(-D, 1e-12)))
    uniform = free.duration / np.sqrt(min(lam2, 1.0))
    assert free.duration < bounded.duration < uniform, (free.duration, bounded.duration, uniform)
    assert bounded.torque_ratio == pytest.approx(r_bound.max() / TORQUE_SHARE, abs=0.01)
    # the other limits still hold
    for d, lim_k in ((bounded.qd, lim[0]), (bounded.qdd, lim[1]), (bounded.qddd, lim[2])):
        assert np.all(np.abs(d) <= lim_k * 1.001)


def test_torque_bound_without_payload_is_the_arm_alone(panda):
    """Without a payload the bound is the arm's own; the box only adds torque in a static pose."""
    q = np.array([[0.0, 0.9, 0.0, -0.4, 0.0, 1.6, 0.78]])
    z = np.zeros_like(q)
    alone = torque_bound(panda).torques(q, z, z)[0]
    held = torque_bound(panda, Payload.box(MASS, EXTENTS, objMtcp)).torques(q, z, z)[0]
    np.testing.assert_allclose(held, _rnea_with_box(panda, q, z, z)[0], atol=1e-9)
    assert abs(held[1]) > abs(alone[1]) + 0.5 * MASS * 9.81 * 0.3  # the box's weight on joint 2


def _hand_torque_about_closing_line(robot, q, tcpMobj, mass, I_obj, dt):
    """Newton-Euler of the held box from its own motion (finite differences of the forward
    kinematics): the hand's torque on it about the closing line (the TCP's y axis), (T,)."""
    from regrasp_exec.timing.phases import fk_tcp

    T = fk_tcp(robot, q)
    oMobj = T @ tcpMobj
    c = oMobj[:, :3, 3]
    a = np.gradient(np.gradient(c, dt, axis=0), dt, axis=0)
    R = oMobj[:, :3, :3]
    dR = np.gradient(R, dt, axis=0)
    W = dR @ np.swapaxes(R, 1, 2)  # skew(omega), world
    w = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=1)
    alpha = np.gradient(w, dt, axis=0)
    Iw = R @ I_obj @ np.swapaxes(R, 1, 2)
    M_c = np.einsum("tij,tj->ti", Iw, alpha) + np.cross(w, np.einsum("tij,tj->ti", Iw, w))
    F = mass * (a - np.array([0.0, 0.0, -9.81]))
    M_p = M_c + np.cross(c - T[:, :3, 3], F)
    return np.einsum("ti,ti->t", M_p, T[:, :3, 1])


def test_grip_bound_keeps_the_torque_about_the_closing_line(panda):
    """A box hanging 12 cm below the TCP of the hand pointing down, swung about the base
    by joint 1: the torque the pads must hold about the closing line (Newton-Euler of the
    box in the test, from the forward kinematics) exceeds the grip's bound when timed
    without it, and stays under it when timed with it."""
    from regrasp_exec.timing.torque import GRIP_SHARE

    ex = (0.06, 0.06, 0.12)
    objMtcp_ = np.eye(4)
    objMtcp_[:3, 3] = [0.0, 0.0, -0.12]  # the box 12 cm below the TCP, along its approach
    tcpMobj = np.linalg.inv(objMtcp_)
    mass = 0.5
    I_obj = np.diag([ex[1] ** 2 + ex[2] ** 2, ex[0] ** 2 + ex[2] ** 2, ex[0] ** 2 + ex[1] ** 2])
    I_obj = I_obj * mass / 12.0
    # the hand pointing down, its closing line radial: the swing's acceleration turns the box
    qa = np.array([-0.8, -0.785, 0.0, -2.356, 0.0, 1.571, 2.356])
    qb = qa + np.array([1.6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    P = np.linspace(qa, qb, 30)
    lim = (panda.v_max, panda.a_max, panda.j_max)
    free = retime_path(P, *lim)
    tau_free = _hand_torque_about_closing_line(panda, free.q, tcpMobj, mass, I_obj, free.dt)
    cap = 1.0 * np.abs(tau_free).max()  # the bound (half of it) is half the free law's peak
    bounded = retime_path(P, *lim, torque=torque_bound(
        panda, Payload.box(mass, ex, objMtcp_, grip_torsion=cap)))
    tau_b = _hand_torque_about_closing_line(panda, bounded.q, tcpMobj, mass, I_obj, bounded.dt)
    assert np.abs(tau_free).max() > 1.9 * GRIP_SHARE * cap
    assert np.abs(tau_b[3:-3]).max() <= GRIP_SHARE * cap * 1.03, (np.abs(tau_b).max(), cap)
    # half the torque: slower where it accelerates (at most sqrt(2) there), not elsewhere
    assert free.duration < bounded.duration < np.sqrt(2.0) * free.duration


def test_the_batched_inverse_dynamics_are_pinocchios_per_sample_bit_for_bit(panda):
    """TorqueBound's passes over the samples (the arm's joints written into full vectors
    once, one RNEA a sample) give each sample's RNEA of its own vectors, bit for bit, with
    and without a payload on the grip's joint."""
    rng = np.random.default_rng(4)
    q = rng.uniform(panda.q_min, panda.q_max, (40, 7))
    d1, d2 = rng.normal(0, 1.0, (40, 7)), rng.normal(0, 3.0, (40, 7))
    for bound in (torque_bound(panda), torque_bound(panda, Payload.box(
            MASS, EXTENTS, objMtcp, grip_torsion=0.8))):
        model = bound.model
        data = model.createData()

        def one(qk, vk, ak, bound=bound, model=model, data=data):
            qf, vf, af = bound.q_full.copy(), np.zeros(model.nv), np.zeros(model.nv)
            qf[bound.arm_q_idx], vf[bound.arm_v_idx], af[bound.arm_v_idx] = qk, vk, ak
            return pin.rnea(model, data, qf, vf, af)[bound.out_v_idx]

        z = np.zeros(7)
        want = np.array([[one(q[k], z, z), one(q[k], z, d1[k]), one(q[k], d1[k], d2[k])]
                         for k in range(len(q))])
        got = bound._rnea3(q, d1, d2)
        for i in range(3):
            assert np.array_equal(got[i], want[:, i])
        assert np.array_equal(bound.torques(q, d1, d2), want[:, 2])
        assert bound.torques(q[:0], d1[:0], d2[:0]).shape == (0, len(bound.out_v_idx))
