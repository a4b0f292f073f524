"""Tests of regrasp_exec.motion.relax: a whole joint path relaxed along the self-motion.

The wandering path is made here: a smooth joint curve of the real Panda, then its samples
pushed along the self-motion by a broad bump (the Jacobian's null space, re-projected onto
each sample's TCP pose: :func:`tests.motion.test_smoothing.detour`), which leaves the TCP path
as it was and makes the joint path longer without any kink. The checks are independent of
the relaxation: forward kinematics of the answer, the joint limits, the weighted length, and
the time law of :mod:`retiming` along both paths.
"""

from __future__ import annotations

import numpy as np
import pytest

from regrasp_exec.motion.relax import _null_directions, _tridiagonal, relax_self_motion
from regrasp_exec.motion.smoothing import kinks
from regrasp_exec.timing.retiming import retime_path
from tests.motion.test_smoothing import detour, null_move, pose_error, smooth_curve


def weighted_steps(robot, q) -> float:
    """The relaxation's objective: squared joint steps weighted by 1 / sqrt(a_max)."""
    d = np.diff(q, axis=0) / np.sqrt(robot.a_max)
    return float(np.sum(d * d))


@pytest.fixture(scope="module")
def wandering(panda):
    q, P = smooth_curve(panda)
    bump = 0.4 * np.sin(np.linspace(0.0, np.pi, len(q)))  # up to 0.4 rad along the self-motion and back
    qw = detour(panda, q, P, bump)
    assert max(pose_error(panda, x, M)[0] for x, M in zip(qw, P)) < 1e-6  # the premise
    assert not kinks(qw)  # no sharp turn: the kink smoother leaves it alone
    assert weighted_steps(panda, qw) > 1.2 * weighted_steps(panda, q)
    return q, qw, P


def test_relaxed_path_keeps_the_tcp_and_the_limits(panda, wandering):
    _, qw, P = wandering
    out = relax_self_motion(panda, P, qw, 0.04)
    assert out is not None and out.shape == qw.shape
    err = np.array([pose_error(panda, x, M) for x, M in zip(out, P)])
    assert err[:, 0].max() <= 5e-5 and err[:, 1].max() <= 5e-4
    margin = np.minimum(out - panda.q_min, panda.q_max - out).min(axis=1)
    before = np.minimum(qw - panda.q_min, panda.q_max - qw).min(axis=1)
    assert np.all(margin >= np.minimum(0.1, before) - 1e-3)
    assert np.abs(np.diff(out, axis=0)).max() <= 0.3


def test_relaxed_path_is_shorter_and_faster(panda, wandering):
    """The detour is taken out: the relaxed path is about as short as the curve the bump was
    put on (the shortest path is only weakly determined along the self-motion, so not the
    same samples), and the time law along it is about half as long."""
    q, qw, P = wandering
    out = relax_self_motion(panda, P, qw, 0.04)
    assert weighted_steps(panda, out) < 1.05 * weighted_steps(panda, q)
    assert weighted_steps(panda, out) < 0.4 * weighted_steps(panda, qw)
    lim = (panda.v_max, panda.a_max, panda.j_max)
    assert retime_path(out, *lim).duration < 0.7 * retime_path(qw, *lim).duration


def test_anchor_pulls_the_first_sample(panda, wandering):
    """With the arm's configuration before the path as anchor, the path starts nearer to it
    (the transit there is shorter)."""
    _, qw, P = wandering
    anchor = null_move(panda, qw[0], P[0], -0.3)  # same TCP pose, 0.3 rad along the self-motion
    free = relax_self_motion(panda, P, qw, 0.04)
    pulled = relax_self_motion(panda, P, qw, 0.04, anchor=anchor)
    assert np.linalg.norm(pulled[0] - anchor) < np.linalg.norm(free[0] - anchor) - 0.05


def test_exact_samples_polished(panda, wandering):
    q, _, P = wandering
    out = relax_self_motion(panda, P, q, 0.04, exact=(0, len(q) - 1))
    for i in (0, len(q) - 1):
        e = pose_error(panda, out[i], P[i])
        assert e[0] <= 5e-5 and e[1] <= 5e-4


def test_unreachable_sample_is_refused(panda, wandering):
    """A sample whose pose is out of the arm's reach cannot be brought back within the
    tolerance: no relaxed path (the caller keeps the path it had)."""
    q, _, P = wandering
    far = P.copy()
    far[30, :3, 3] += [2.0, 0.0, 0.0]
    assert relax_self_motion(panda, far, q, 0.04) is None


def test_null_directions():
    rng = np.random.default_rng(3)
    J = rng.normal(size=(20, 6, 7))
    n = _null_directions(J)
    assert np.abs(np.einsum("tij,tj->ti", J, n)).max() < 1e-12
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    ref = np.linalg.svd(J)[2][:, -1, :]
    assert np.allclose(np.abs(np.einsum("ti,ti->t", n, ref)), 1.0)


def test_tridiagonal_matches_a_dense_solve():
    rng = np.random.default_rng(4)
    n = 40
    off = rng.uniform(-1.0, 1.0, n - 1)
    diag = np.abs(off).max() * 2.0 + rng.uniform(1.0, 2.0, n)
    A = np.diag(diag) + np.diag(off, 1) + np.diag(off, -1)
    b = rng.normal(size=n)
    assert np.allclose(_tridiagonal(off, diag, off, b), np.linalg.solve(A, b))
