"""ArmKinematics' inner loop (evaluate, null_gradient, the damped least squares, step) against
the textbook forms it was written from, to the bit, on random configurations and targets."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from regrasp_exec.kinematics.ik_step import DEFAULT_SETTINGS, ArmKinematics, as_se3


@pytest.fixture(scope="module")
def kin(panda):
    return ArmKinematics(panda, 0.08, DEFAULT_SETTINGS)


def ref_evaluate(kin, q, oMt):
    q_full = kin.q_full.copy()
    q_full[kin.qi] = q
    data = kin.model.createData()
    pin.computeJointJacobians(kin.model, data, q_full)
    oMc = pin.updateFramePlacement(kin.model, data, kin.fid)
    J = pin.getFrameJacobian(kin.model, data, kin.fid, pin.LOCAL)
    cMt = oMc.actInv(oMt)
    err = pin.log6(cMt).vector
    return err, J[:, kin.vi], np.linalg.norm(cMt.translation), np.linalg.norm(err[3:])


def ref_null_gradient(kin, q, gain):
    s = kin.s
    off = q - kin.mid
    margin = kin.half - np.abs(off)
    w = np.exp(-(margin - margin.min()) / s.null_temperature)
    w /= w.sum()
    z = -gain * w * np.sign(off) * np.exp(-margin.min() / s.null_temperature)
    z -= s.center_gain * off
    return z


def ref_dls(kin, J, e, z):
    s = kin.s
    U, S, Vt = np.linalg.svd(J, full_matrices=False)
    smin = S[-1]
    lam2 = 0.0
    if smin < s.sigma_damp:
        lam2 = (1.0 - (smin / s.sigma_damp) ** 2) * s.lambda_max**2
    d = 1.0 / (S * S + lam2)
    if z is None:
        dq = Vt.T @ (S * d * (U.T @ e))
    else:
        dq = Vt.T @ (S * d * (U.T @ e) - S * S * d * (Vt @ z)) + z
    big = np.abs(dq).max()
    if big > s.max_step:
        dq *= s.max_step / big
    return dq, float(smin)


def random_cases(kin, n, seed):
    """Configurations anywhere in the limits (some on them), targets near and far,
    Jacobians near singular (the wrist stretched)."""
    rng = np.random.default_rng(seed)
    for k in range(n):
        q = rng.uniform(kin.lo, kin.hi)
        if k % 5 == 0:
            q[rng.integers(7)] = kin.hi[0] if k % 2 else kin.lo[0]
            q = np.clip(q, kin.lo, kin.hi)
        if k % 7 == 0:
            q[5] = kin.lo[5] + 1e-3 * rng.random()  # near a limit: saturated steps
        dq = rng.normal(size=7) * 10.0 ** rng.uniform(-4, 0)
        oMt = as_se3(kin.robot.tcp_pose(np.clip(q + dq, kin.lo, kin.hi)))
        yield q, oMt, rng.normal(size=7) * 0.01


def same(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def test_evaluate_is_the_textbook_error_and_jacobian_to_the_bit(kin):
    for q, oMt, _ in random_cases(kin, 300, 1):
        got, ref = kin.evaluate(q, oMt), ref_evaluate(kin, q, oMt)
        assert same(got[0], ref[0]) and same(got[1], ref[1])
        assert got[1].strides == ref[1].strides  # the same layout for the BLAS products after
        assert got[2] == ref[2] and got[3] == ref[3]


def test_null_gradient_and_dls_are_the_textbook_forms_to_the_bit(kin):
    n_damped = 0
    for q, oMt, z in random_cases(kin, 600, 2):
        assert same(kin.null_gradient(q, 0.01), ref_null_gradient(kin, q, 0.01))
        assert same(kin.null_gradient(q, 0.05), ref_null_gradient(kin, q, 0.05))
        err, J, _, _ = kin.evaluate(q, oMt)
        for zz in (None, z, kin.null_gradient(q, 0.01)):
            dq, smin = kin._dls(J, err, zz)
            dq_ref, smin_ref = ref_dls(kin, J, err, zz)
            assert same(dq, dq_ref) and smin == smin_ref
        n_damped += smin < kin.s.sigma_damp
    assert n_damped > 10  # the damped branch was compared too


def test_step_with_saturation_matches_the_textbook_dls(kin, monkeypatch):
    """step() on the fast _dls and on the textbook one: the same configurations, pushes and
    singular values, also where joints saturate."""
    cases = list(random_cases(kin, 400, 3))
    got = []
    for q, oMt, z in cases:
        err, J, _, _ = kin.evaluate(q, oMt)
        got.append(kin.step(q, err, J * 30.0, z))  # large steps: many joints saturate
    monkeypatch.setattr(ArmKinematics, "_dls", lambda self, J, e, z: ref_dls(self, J, e, z))
    n_sat = 0
    for (q, oMt, z), (qn, blocked, smin) in zip(cases, got):
        err, J, _, _ = kin.evaluate(q, oMt)
        qr, br, sr = kin.step(q, err, J * 30.0, z)
        assert same(qn, qr) and smin == sr
        assert (blocked is None) == (br is None)
        if blocked is not None:
            n_sat += 1
            assert same(blocked, br)
    assert n_sat > 30


def test_chain_fk_is_the_textbook_chain_to_the_bit(panda):
    """axis_ik.chain_fk against the product of the joints' transforms written out (the
    columns rotated from copies), on random batches."""
    from regrasp_exec.kinematics.axis_ik import arm_chain, chain_fk

    chain = arm_chain(panda)
    rng = np.random.default_rng(5)
    for B in (1, 3, 40):
        q = rng.uniform(chain.q_min, chain.q_max, size=(B, 7))
        R = np.broadcast_to(np.eye(3), (B, 3, 3)).copy()
        p = np.zeros((B, 3))
        origins, axes = np.empty((B, 7, 3)), np.empty((B, 7, 3))
        c, s = np.cos(q), np.sin(q)
        for k in range(7):
            M = chain.placements[k]
            p = p + (R.reshape(-1, 3) @ M[:3, 3]).reshape(B, 3)
            R = (R.reshape(-1, 3) @ M[:3, :3]).reshape(B, 3, 3)
            a = int(chain.axes[k])
            i, j = (a + 1) % 3, (a + 2) % 3
            origins[:, k], axes[:, k] = p, R[:, :, a]
            ci, cj = R[:, :, i].copy(), R[:, :, j].copy()
            R[:, :, i] = c[:, k, None] * ci + s[:, k, None] * cj
            R[:, :, j] = c[:, k, None] * cj - s[:, k, None] * ci
        p = p + (R.reshape(-1, 3) @ chain.tcp[:3, 3]).reshape(B, 3)
        R = (R.reshape(-1, 3) @ chain.tcp[:3, :3]).reshape(B, 3, 3)
        got = chain_fk(chain, q)
        for x, y in zip(got, (R, p, origins, axes)):
            assert same(x, y)
        assert np.allclose(got[1][0], panda.tcp_pose(q[0])[:3, 3], atol=1e-12)
