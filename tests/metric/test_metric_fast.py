"""Tests of regrasp_exec.metric.metric_fast: the batched HSDE interior-point metric.

The reference is an independent CVXPY + Clarabel model written here straight
from DESIGN.md section 4 (raw contact-frame variables, world-frame table forces,
free t), one fresh problem per candidate, on random candidates of every motion
kind, including infeasible and unbounded ones.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from regrasp_exec.exceptions import MetricError, RegraspError
from regrasp_exec.metric import cone_algebra as ca
from regrasp_exec.metric import conic_ipm as ipm
from regrasp_exec.metric import metric_conic as mc
from regrasp_exec.metric import metric_fast as mf

cp = pytest.importorskip("cvxpy")

G = np.array([0.0, 0.0, -9.81])
PARAMS = dict(mass=0.411, mu=0.4, e_r=0.2, sigma=0.6, f_max=30.0, mu_env=0.3)
KINDS = ("pivot", "slide", "pickup", "pour")


def params(**kw) -> SimpleNamespace:
    return SimpleNamespace(**{**PARAMS, **kw})


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def scene(kind: str, rng: np.random.Generator, n: int) -> dict:
    """A random box resting on the table (random size, yaw, place) and n random
    antipodal candidates on its thin faces, with the segment geometry of ``kind``."""
    ext = np.array([rng.uniform(0.08, 0.2), rng.uniform(0.03, 0.08), rng.uniform(0.08, 0.25)])
    R = rot_z(rng.uniform(-np.pi, np.pi))
    com = np.array([rng.uniform(0.4, 0.6), rng.uniform(-0.2, 0.2), ext[2] / 2])
    loc = np.stack(
        [
            rng.uniform(-0.5, 0.5, n) * ext[0],
            np.full(n, ext[1] / 2),
            rng.uniform(-0.5, 0.5, n) * ext[2],
        ],
        axis=-1,
    )
    other = loc * np.array([1.0, -1.0, 1.0])
    contacts = np.stack([loc, other], axis=1) @ R.T + com
    n0 = np.array([0.0, -1.0, 0.0]) @ R.T
    normals = np.broadcast_to(np.stack([n0, -n0]), (n, 2, 3)).copy()
    kw = dict(contacts=contacts, normals=normals, com=com, params=params())
    if kind == "pivot":
        n_edge = R[:, 0] * rng.choice([-1.0, 1.0])
        u = np.cross([0.0, 0.0, 1.0], n_edge)
        mid = com + n_edge * ext[0] / 2 - np.array([0.0, 0.0, ext[2] / 2])
        env = np.stack([mid - u * ext[1] / 2, mid + u * ext[1] / 2])
        kw.update(
            screw_axis=u,
            screw_point=mid,
            translation=False,
            env_points=env,
            env_sliding=np.zeros(3),
        )
    elif kind == "slide":
        th = rng.uniform(-np.pi, np.pi)
        s = np.array([np.cos(th), np.sin(th), 0.0])
        bottom = com - np.array([0.0, 0.0, ext[2] / 2])
        kw.update(
            screw_axis=s,
            screw_point=np.zeros(3),
            translation=True,
            env_points=bottom[None],
            env_sliding=s,
        )
    elif kind == "pickup":
        kw.update(
            screw_axis=np.array([0.0, 0.0, 1.0]),
            screw_point=np.zeros(3),
            translation=True,
            env_points=np.zeros((0, 3)),
            env_sliding=np.zeros(3),
        )
    else:  # pour: rotation about a horizontal axis above the box
        th = rng.uniform(-np.pi, np.pi)
        u = np.array([np.cos(th), np.sin(th), 0.0])
        point = com + np.array(
            [rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(0.1, 0.3)]
        )
        kw.update(
            screw_axis=u,
            screw_point=point,
            translation=False,
            env_points=np.zeros((0, 3)),
            env_sliding=np.zeros(3),
        )
    return kw


def reference_eta(kw: dict) -> np.ndarray:
    """Independent CVXPY + Clarabel solve of DESIGN.md section 4, one problem per candidate."""
    p = kw["params"]
    u = np.asarray(kw["screw_axis"], float)
    u = u / np.linalg.norm(u)
    ref = kw["com"] if kw["translation"] else kw["screw_point"]
    v = np.r_[u, np.zeros(3)] if kw["translation"] else np.r_[np.zeros(3), u]
    sliding = np.linalg.norm(kw["env_sliding"]) > 0
    out = []
    for c_pair, n_pair in zip(kw["contacts"], kw["normals"]):
        t = cp.Variable()
        force, moment, cons = 0, 0, []
        for c, nrm in zip(c_pair, n_pair):
            nrm = nrm / np.linalg.norm(nrm)
            a = np.array([1.0, 0, 0]) if abs(nrm[0]) < 0.9 else np.array([0, 1.0, 0])
            t1 = np.cross(nrm, a)
            t1 /= np.linalg.norm(t1)
            t2 = np.cross(nrm, t1)
            fx, fy, fz, mz = cp.Variable(), cp.Variable(), cp.Variable(), cp.Variable()
            f = fx * t1 + fy * t2 + fz * nrm
            force = force + f
            moment = (
                moment
                + cp.hstack(
                    [
                        (c - ref)[1] * f[2] - (c - ref)[2] * f[1],
                        (c - ref)[2] * f[0] - (c - ref)[0] * f[2],
                        (c - ref)[0] * f[1] - (c - ref)[1] * f[0],
                    ]
                )
                + mz * nrm
            )
            cons += [
                cp.norm(cp.hstack([fx, fy, mz / p.e_r])) <= p.mu * fz,
                cp.abs(mz) <= p.sigma * fz,
                fz >= 0,
                fz <= p.f_max,
            ]
        for e in kw["env_points"]:
            r = e - ref
            if sliding:
                fn = cp.Variable(nonneg=True)
                s = kw["env_sliding"] / np.linalg.norm(kw["env_sliding"])
                d = np.array([0.0, 0.0, 1.0]) - p.mu_env * s
                force = force + fn * d
                moment = moment + fn * np.cross(r, d)
            else:
                g = cp.Variable(3)
                force = force + g
                moment = moment + cp.hstack(
                    [
                        r[1] * g[2] - r[2] * g[1],
                        r[2] * g[0] - r[0] * g[2],
                        r[0] * g[1] - r[1] * g[0],
                    ]
                )
                cons += [cp.norm(g[:2]) <= p.mu_env * g[2], g[2] >= 0]
        fg = p.mass * G
        wg = np.r_[fg, np.cross(kw["com"] - ref, fg)]
        cons.append(cp.hstack([force, moment]) + wg == t * v)
        prob = cp.Problem(cp.Maximize(t), cons)
        prob.solve(solver=cp.CLARABEL)
        if prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            out.append(float(prob.value))
        elif prob.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            out.append(-np.inf)
        elif prob.status in (cp.UNBOUNDED, cp.UNBOUNDED_INACCURATE):
            out.append(np.inf)
        else:  # pragma: no cover - the reference itself failed
            raise AssertionError(prob.status)
    return np.array(out)


def assert_same(eta: np.ndarray, ref: np.ndarray, rel: float = 1e-5) -> None:
    """Same infeasible/unbounded set; finite values agree to rel * (1 + |ref|)."""
    np.testing.assert_array_equal(np.isneginf(eta), np.isneginf(ref))
    np.testing.assert_array_equal(np.isposinf(eta), np.isposinf(ref))
    fin = np.isfinite(ref)
    assert np.all(np.isfinite(eta[fin]))
    np.testing.assert_allclose(
        eta[fin], ref[fin], rtol=0, atol=rel * (1 + np.abs(ref[fin]).max(initial=0))
    )


@pytest.mark.parametrize("kind", KINDS)
def test_random_candidates_match_the_cvxpy_reference(kind):
    rng = np.random.default_rng(KINDS.index(kind))
    kws = [scene(kind, rng, 6) for _ in range(3)]
    for kw in kws:
        sol = mf.solve_batch(**kw)
        assert np.all(np.isin(sol.status, [0, 3])), sol.status_names
        assert_same(sol.eta, reference_eta(kw))


@pytest.mark.parametrize("kind", KINDS)
def test_segment_range_agreement_and_regions(kind):
    """eta agrees to 1e-3 of the segment's eta range, and the eta_n >= 0.75 region is the same."""
    rng = np.random.default_rng(10 + KINDS.index(kind))
    kw = scene(kind, rng, 40)
    eta, ref = mf.solve_eta_batch(**kw), reference_eta(kw)
    assert_same(eta, ref)
    fin = np.isfinite(ref)
    span = ref[fin].max() - ref[fin].min()
    if span > 1e-6 * (1 + np.abs(ref[fin]).max()):  # a non-degenerate segment
        assert np.max(np.abs(eta[fin] - ref[fin])) <= 1e-3 * span
        region = (eta[fin] - eta[fin].min()) / (eta[fin].max() - eta[fin].min()) >= 0.75
        region_ref = (ref[fin] - ref[fin].min()) / span >= 0.75
        assert np.mean(region == region_ref) >= 0.995


def test_infeasible_and_feasible_candidates_in_one_batch():
    """Fingers pushing the same way cannot hold a poured box; mixed with good pairs."""
    rng = np.random.default_rng(3)
    kw = scene("pour", rng, 8)
    kw["normals"][::2, 1] = kw["normals"][::2, 0]  # every other pair: both normals alike
    sol = mf.solve_batch(**kw)
    ref = reference_eta(kw)
    assert np.all(np.isneginf(ref[::2])) and np.all(np.isfinite(ref[1::2]))
    assert_same(sol.eta, ref)
    assert np.all(sol.status[::2] == mf.STATUS.index("infeasible"))


def test_too_heavy_object():
    """Pouring needs the fingers to carry the weight: 10 kg is infeasible. A pickup
    stays feasible (t is free) with a negative eta: the grasp cannot lift it."""
    rng = np.random.default_rng(4)
    pour, pickup = scene("pour", rng, 4), scene("pickup", rng, 4)
    for kw in (pour, pickup):
        kw["params"] = params(mass=10.0)
    eta_pour = mf.solve_eta_batch(**pour)
    assert np.all(np.isneginf(eta_pour))
    assert_same(eta_pour, reference_eta(pour))
    eta_pick = mf.solve_eta_batch(**pickup)
    assert np.all(eta_pick < 0)
    assert_same(eta_pick, reference_eta(pickup))


def test_unbounded_is_plus_inf():
    """Static table contacts symmetric about the centre of a lifted box push it up
    without limit; off-symmetric ones are limited by the moment the fingers can
    resist (a large finite eta, reached after a long stagnant certificate ratio)."""
    rng = np.random.default_rng(5)
    kw = scene("pickup", rng, 3)
    kw["env_points"] = kw["com"] + np.array([[0.02, 0.0, -0.1], [-0.02, 0.0, -0.1]])
    eta = mf.solve_eta_batch(**kw)
    assert np.all(np.isposinf(eta))
    assert_same(eta, reference_eta(kw))
    kw["env_points"] = kw["com"] + np.array([[0.02, 0.0, -0.1], [-0.02, 0.01, -0.1]])
    eta = mf.solve_eta_batch(**kw)
    assert np.all(np.isfinite(eta)) and np.all(eta > 100)
    assert_same(eta, reference_eta(kw))


@pytest.mark.parametrize(
    "change",
    [
        dict(sigma=0.03),
        dict(sigma=0.0),
        dict(mu=0.0),
        dict(f_max=0.0),
        dict(mu_env=0.0),
        dict(e_r=0.05),
    ],
)
def test_other_parameters(change):
    """Torsion limit active (sigma < mu e_r), no torsion, frictionless pads, no grip force,
    frictionless table, short torsion length."""
    rng = np.random.default_rng(6)
    for kind in ("pivot", "pour"):
        kw = scene(kind, rng, 4)
        kw["params"] = params(**change)
        assert_same(mf.solve_eta_batch(**kw), reference_eta(kw))


def test_batch_independence_and_determinism():
    """A candidate's eta does not depend on the rest of its batch; runs repeat exactly."""
    rng = np.random.default_rng(7)
    kw = scene("pivot", rng, 30)
    full = mf.solve_eta_batch(**kw)
    again = mf.solve_eta_batch(**kw)
    np.testing.assert_array_equal(full, again)
    part = dict(kw, contacts=kw["contacts"][5:12], normals=kw["normals"][5:12])
    np.testing.assert_allclose(mf.solve_eta_batch(**part), full[5:12], rtol=1e-9, atol=1e-9)
    tiled = dict(
        kw, contacts=np.tile(kw["contacts"], (3, 1, 1)), normals=np.tile(kw["normals"], (3, 1, 1))
    )
    np.testing.assert_allclose(mf.solve_eta_batch(**tiled), np.tile(full, 3), rtol=1e-9, atol=1e-9)


def test_segments_of_one_structure_share_a_batch():
    """solve_batches gives every segment what solve_batch gives it, whether the
    segments share a batch (three pivots of different boxes) or not (a slide, a
    pickup), and each segment's time is its share of its batch."""
    rng = np.random.default_rng(17)
    segs = [scene("pivot", rng, 12), scene("slide", rng, 7), scene("pivot", rng, 9),
            scene("pickup", rng, 5), scene("pivot", rng, 1)]
    built = [mc.build_conic(**kw) for kw in segs]
    assert len({P.structure() for P in built}) == 3  # the pivots share a structure
    sols = mf.solve_batches(segs)
    etas = mf.solve_eta_batches(segs)
    assert [len(s.eta) for s in sols] == [12, 7, 9, 5, 1]
    for kw, sol, eta in zip(segs, sols, etas):
        alone = mf.solve_batch(**kw)
        np.testing.assert_allclose(sol.eta, alone.eta, rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(sol.status, alone.status)
        np.testing.assert_array_equal(eta, sol.eta)
        assert sol.time_s > 0
    assert_same(sols[2].eta, reference_eta(segs[2]))
    assert mf.solve_batches([]) == []


def test_rank_deficient_equalities_take_the_svd():
    """A candidate whose equality rows are dependent (here: two equal rows) is
    reduced by the SVD, grouped by its rank; the others by the QR; both give a
    particular solution and an orthonormal null-space basis of A x = b."""
    rng = np.random.default_rng(18)
    kw = scene("pivot", rng, 4)
    P = mc.build_conic(**kw)
    A = P.A.copy()
    A[1, -1] = A[1, -2]  # two equal rows: rank deficient, consistent (b is 0 there)
    P2 = mc.Conic(P.c, A, P.b, P.F, P.g, P.cones, P.offset)
    groups, inconsistent = ipm.reduce_equalities(P2)
    assert inconsistent.size == 0
    by_rank = {R.Z.shape[1]: idx.tolist() for idx, R in groups}
    k_full = P.A.shape[2] - P.A.shape[1]
    assert by_rank == {k_full: [0, 2, 3], k_full + 1: [1]}
    # The QR and the SVD reductions describe the same affine set {x : A x = b}.
    for idx, R in groups:
        xb = R.hh[P.F.shape[0]:].T
        for j, i in enumerate(idx):
            np.testing.assert_allclose(A[i] @ xb[j], P.b[i], atol=1e-10)
            np.testing.assert_allclose(A[i] @ R.Z[:, :, j], 0.0, atol=1e-10)
            np.testing.assert_allclose(R.Z[:, :, j].T @ R.Z[:, :, j], np.eye(R.Z.shape[1]), atol=1e-10)


def test_solution_evidence():
    rng = np.random.default_rng(8)
    sol = mf.solve_batch(**scene("slide", rng, 5))
    assert sol.eta.shape == sol.status.shape == sol.iterations.shape == sol.merit.shape == (5,)
    assert sol.time_s > 0
    assert set(sol.status_names) <= {"optimal", "inaccurate"}
    assert np.all(sol.merit < mf.LOOSE_TOL) and np.all(sol.iterations > 0)


def test_empty_batch():
    rng = np.random.default_rng(9)
    kw = scene("pivot", rng, 1)
    kw.update(contacts=np.zeros((0, 2, 3)), normals=np.zeros((0, 2, 3)))
    assert mf.solve_eta_batch(**kw).shape == (0,)


@pytest.mark.parametrize(
    "bad",
    [
        dict(normals=np.zeros((2, 2, 3))),
        dict(contacts=np.zeros((3, 2, 3))),
        dict(screw_axis=np.zeros(3)),
        dict(params=params(mu=-0.1)),
        dict(params=params(e_r=0.0)),
        dict(params=SimpleNamespace(mass=1.0)),
        dict(env_points=np.zeros((2, 3)), env_sliding=np.array([1.0, 0, 0])),
    ],
)
def test_bad_input_raises_metric_error(bad):
    rng = np.random.default_rng(11)
    kw = scene("pivot", rng, 2)
    kw.update(bad)
    with pytest.raises(MetricError) as info:
        mf.solve_eta_batch(**kw)
    assert isinstance(info.value, RegraspError)


def test_nt_scaling_and_step_length():
    """W z = W^-1 s = lambda; the closed-form step to the cone boundary matches bisection."""
    rng = np.random.default_rng(12)
    cones = mc.Cones(n_lin=3, groups=((3, 2, 4),))
    N, m = 6, cones.m

    def interior():
        u = rng.normal(size=(m, N))
        u[:3] = np.abs(u[:3]) + 0.1
        for j in range(2):
            o = 3 + 4 * j
            u[o] = np.linalg.norm(u[o + 1 : o + 4], axis=0) + rng.uniform(0.01, 2.0, N)
        return u

    s, z = interior(), interior()
    sc = ca.nt_scaling(s, z, cones)
    np.testing.assert_allclose(ca.apply_scaling(sc, z[:, None], cones)[:, 0], sc.lam, atol=1e-12)
    np.testing.assert_allclose(
        ca.apply_scaling(sc, s[:, None], cones, inverse=True)[:, 0], sc.lam, atol=1e-12
    )
    d = rng.normal(size=(m, N)) * 3
    alpha = ca.max_step(sc.lam, d, cones)
    for i in range(N):
        lo, hi = 0.0, 100.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            ok = ca.min_eig((sc.lam[:, i] + mid * d[:, i])[:, None], cones)[0] >= 0
            lo, hi = (mid, hi) if ok else (lo, mid)
        assert alpha[i] == pytest.approx(lo, rel=1e-9)


def test_grasp_metric_fast_solver_uses_this_module():
    gm = pytest.importorskip("regrasp_exec.metric.grasp_metric")
    rng = np.random.default_rng(13)
    kw = scene("pivot", rng, 5)
    screw = SimpleNamespace(
        axis=kw["screw_axis"], point=kw["screw_point"], pitch=0.0, is_translation=False
    )
    eta = gm.solve_eta(
        kw["contacts"],
        kw["normals"],
        screw,
        kw["com"],
        kw["env_points"],
        kw["env_sliding"],
        gm.MetricParams(**PARAMS),
        solver="fast",
    )
    np.testing.assert_array_equal(eta, mf.solve_eta_batch(**kw))
