"""Tests of regrasp_exec.metric.grasp_metric: candidates, the SOCP (IPOPT vs an independent CVXPY), dumps.

Agreement measure: ``|eta_ipopt - eta_ref| / max(1, |eta_ref|)`` per candidate (N or N m),
required <= 1e-3; infeasible candidates (-inf) must agree exactly.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

from regrasp_exec.exceptions import CloudError, MetricError
from regrasp_exec.metric.grasp_metric import (
    GRAVITY,
    Candidates,
    MetricParams,
    MetricResult,
    contact_frames,
    dump_metric,
    evaluate_segments,
    make_candidates,
    solve_eta,
    task_direction,
)
from regrasp_exec.perception.point_cloud import BoundingBox, ObjectModel, transform_points
from regrasp_exec.plan.parse import Motion, rpy_to_matrix
from regrasp_exec.plan.screws import Screw, Segment, plan_segments, screw_displace

cp = pytest.importorskip("cvxpy")

EXT = np.array([0.16, 0.06, 0.21])  # CheezIt-like box (m)
OPENING = 0.08
PARAMS = MetricParams(mass=0.411, mu=0.4, e_r=0.2, sigma=0.6, f_max=30.0, mu_env=0.3)
REL_TOL = 1e-3


def _pose(xyz, yaw: float = 0.0) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3] = rpy_to_matrix((0.0, 0.0, yaw))
    M[:3, 3] = xyz
    return M


def _resting_pose(yaw: float = 0.0) -> np.ndarray:
    return _pose([0.55, 0.02, EXT[2] / 2], yaw)


def _segment(kind: str, oMb: np.ndarray, ext=EXT, **kw) -> Segment:
    """One segment of the given kind at box pose ``oMb`` (table at z = 0), via screws.py."""
    if kind == "pour":  # contact-free rotation about an axis above the box
        screw = Screw.rotation(kw.get("axis", [0.0, 1.0, 0.0]), oMb[:3, 3] + [0, 0, 0.15], 0.0, 1.2)
        return Segment(
            0, "screw", "motions[0].screw", screw, oMb, screw_displace(screw, oMb),
            np.zeros((0, 3)), np.zeros(3),
        )
    motion = {
        "pivot": Motion("pivot", "motions[0].pivot", edge=kw.get("edge", "+x"), angle=np.pi / 2),
        "slide": Motion("slide", "motions[0].slide", direction=kw.get("direction", (0.0, 1.0, 0.0)),
                        distance=0.1),
        "pickup": Motion("pickup", "motions[0].pickup", height=0.1),
        "translate": Motion("translate", "motions[0].translate",
                            direction=kw.get("direction", (0.6, 0.0, 0.8)), distance=0.1),
    }[kind]
    (seg,) = plan_segments([motion], oMb, ext, 0.0)
    return seg


def _object(oMb: np.ndarray, points_body: np.ndarray | None = None) -> ObjectModel:
    pts = np.zeros((0, 3)) if points_body is None else points_body
    return ObjectModel(transform_points(pts, oMb), BoundingBox(oMb, EXT.copy()), 0.0, "test")


def _world(cands: Candidates, oMb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    R, p = oMb[:3, :3], oMb[:3, 3]
    return cands.contacts_body @ R.T + p, cands.normals_body @ R.T


def _skew(a) -> np.ndarray:
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]], dtype=float)


def _reference_eta(contacts, normals, seg: Segment, com, params: MetricParams) -> np.ndarray:
    """Independent CVXPY + Clarabel model written from DESIGN.md section 4.

    Unlike the module, the finger forces are world-frame vectors (no tangent basis):
    ``fz = n . f``, tangential part ``f - fz n``.
    """
    u = seg.screw.axis / np.linalg.norm(seg.screw.axis)
    translation = seg.screw.is_translation
    ref = np.asarray(com) if translation else seg.screw.point
    v = np.r_[u, 0, 0, 0] if translation else np.r_[0, 0, 0, u]
    sliding = np.linalg.norm(seg.env_sliding) > 0
    out = []
    for c2, n2 in zip(contacts, normals):
        t = cp.Variable()
        force = params.mass * GRAVITY
        moment = np.cross(com - ref, params.mass * GRAVITY)
        cons = []
        for c, n in zip(c2, n2):
            f, m = cp.Variable(3), cp.Variable()
            fz = n @ f
            cons += [
                cp.norm(cp.hstack([f - fz * n, m / params.e_r])) <= params.mu * fz,
                cp.abs(m) <= params.sigma * fz,
                fz >= 0,
                fz <= params.f_max,
            ]
            force = force + f
            moment = moment + _skew(c - ref) @ f + m * n
        if sliding:
            fn = cp.Variable(nonneg=True)
            d = np.array([0, 0, 1.0]) - params.mu_env * seg.env_sliding
            force = force + fn * d
            moment = moment + fn * np.cross(seg.env_points[0] - ref, d)
        else:
            for pe in seg.env_points:
                g = cp.Variable(3)
                cons += [cp.norm(g[:2]) <= params.mu_env * g[2], g[2] >= 0]
                force = force + g
                moment = moment + _skew(pe - ref) @ g
        cons += [force == t * v[:3], moment == t * v[3:]]
        prob = cp.Problem(cp.Maximize(t), cons)
        prob.solve(solver=cp.CLARABEL)
        if prob.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            out.append(-np.inf)
        else:
            assert prob.status == cp.OPTIMAL, prob.status
            out.append(float(prob.value))
    return np.array(out)


def _rel_err(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    np.testing.assert_array_equal(np.isfinite(a), np.isfinite(b))
    f = np.isfinite(b)
    return np.abs(a[f] - b[f]) / np.maximum(1.0, np.abs(b[f]))


# --------------------------------------------------------------------------- candidates


def test_candidates_on_a_known_box():
    c = make_candidates(EXT, np.zeros((0, 3)), OPENING, 0.01)
    assert isinstance(c, Candidates)
    assert c.shape == {1: (16, 21)}  # only the 0.06 m faces fit the gripper
    assert len(c) == 16 * 21 == 336
    assert c.contacts_body.shape == (336, 2, 3) and c.normals_body.shape == (336, 2, 3)
    np.testing.assert_array_equal(c.axis, 1)
    np.testing.assert_allclose(c.width, 0.06)
    np.testing.assert_allclose(c.contacts_body[:, 0, 1], 0.03)
    np.testing.assert_allclose(c.contacts_body[:, 1, 1], -0.03)
    # antipodal: same in-face coordinates, inward normals pointing at each other
    np.testing.assert_allclose(c.contacts_body[:, 0, [0, 2]], c.contacts_body[:, 1, [0, 2]])
    np.testing.assert_allclose(c.normals_body[:, 0], [[0, -1, 0]] * 336)
    np.testing.assert_allclose(c.normals_body[:, 1], [[0, 1, 0]] * 336)
    # cell centres: 16 cells of 0.01 m along x, 21 along z, row-major
    np.testing.assert_array_equal(c.cell[:3], [[0, 0], [0, 1], [0, 2]])
    np.testing.assert_allclose(c.contacts_body[0, 0], [-0.075, 0.03, -0.1])
    np.testing.assert_allclose(c.contacts_body[-1, 0], [0.075, 0.03, 0.1])
    assert not c.supported.any()  # no cloud


def test_candidates_two_face_pairs_and_uneven_cells():
    ext = np.array([0.05, 0.065, 0.2])
    c = make_candidates(ext, np.zeros((0, 3)), OPENING, 0.01)
    # axis 0 (0.05 wide): faces 0.065 x 0.2 -> 7 x 20; axis 1 (0.065 wide): 0.05 x 0.2 -> 5 x 20
    assert c.shape == {0: (7, 20), 1: (5, 20)}
    assert len(c) == 140 + 100
    np.testing.assert_allclose(c.width[c.axis == 0], 0.05)
    np.testing.assert_allclose(c.width[c.axis == 1], 0.065)
    y = np.unique(c.contacts_body[c.axis == 0, 0, 1])
    np.testing.assert_allclose(np.diff(y), 0.065 / 7)  # equal cells, not 0.01 + a remainder
    np.testing.assert_allclose(y[0], -0.065 / 2 + 0.065 / 14)
    # 0.06 / 0.01 is 6 cells despite round-off
    assert make_candidates([0.16, 0.06, 0.21], np.zeros((0, 3)), OPENING, 0.01).shape[1][0] == 16
    assert make_candidates([0.03, 0.06, 0.07], np.zeros((0, 3)), OPENING, 0.01).shape[0] == (6, 7)


def test_supported_mask_with_a_partial_cloud():
    rng = np.random.default_rng(3)
    # points on the +y face, only where x < 0; noise off the plane within 5 mm
    n = 4000
    pts = np.c_[rng.uniform(-0.08, -0.0001, n), 0.03 + rng.uniform(-0.005, 0.005, n),
                rng.uniform(-0.105, 0.105, n)]
    # points in the middle of the box (more than 0.01 m from both faces) support nothing
    mid = np.c_[rng.uniform(0, 0.08, n), rng.uniform(-0.015, 0.015, n), rng.uniform(-0.1, 0.1, n)]
    # one point on the -y face, in the cell ix=12, iz=3 (x in [0.04, 0.05), z in [-0.075, -0.065))
    back = np.array([[0.045, -0.0295, -0.07]])
    c = make_candidates(EXT, np.vstack([pts, mid, back]), OPENING, 0.01)
    ix, iz = c.cell[:, 0], c.cell[:, 1]
    expected = (ix < 8) | ((ix == 12) & (iz == 3))
    np.testing.assert_array_equal(c.supported, expected)
    # a point 0.02 m off the face plane does not count
    far = np.array([[0.045, 0.03 - 0.02, -0.07]])
    assert not make_candidates(EXT, far, OPENING, 0.01).supported.any()


def test_supported_mask_on_a_real_scan(clouds_dir):
    from regrasp_exec.perception.point_cloud import fit_bounding_box, load_cloud, remove_outliers

    pts = remove_outliers(load_cloud(clouds_dir / "cheezit_cracker_box.ply"))
    box = fit_bounding_box(pts)
    body = transform_points(pts, np.linalg.inv(box.oMb))
    c = make_candidates(box.extents, body, OPENING, 0.01)
    assert set(c.shape) == {int(np.argmin(box.extents))}
    frac = c.supported.mean()
    assert 0.2 < frac < 1.0  # a partial scan supports some cells, not all


def test_too_wide_for_the_gripper():
    with pytest.raises(CloudError) as e:
        make_candidates([0.2, 0.1, 0.3], np.zeros((0, 3)), OPENING, 0.01,
                        file="plans/x.yaml", key_path="object.size")
    err = e.value
    assert err.file == "plans/x.yaml" and err.key_path == "object.size"
    assert "narrower than the gripper opening (0.08 m)" in str(err)
    assert err.got == (0.2, 0.1, 0.3)
    with pytest.raises(CloudError) as e:  # defaults
        make_candidates([0.2, 0.1, 0.3], np.zeros((0, 3)), OPENING, 0.01)
    assert e.value.file == "object" and e.value.key_path == "object.size"


def test_contact_frames_and_task_direction():
    rng = np.random.default_rng(0)
    n = rng.normal(size=(50, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    n[:3] = np.eye(3)
    R = contact_frames(n)
    np.testing.assert_allclose(R[:, :, 2], n, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0)
    np.testing.assert_allclose(task_direction([0, 0, 2], True), [0, 0, 1, 0, 0, 0])
    np.testing.assert_allclose(task_direction([0, 2, 0], False), [0, 0, 0, 0, 1, 0])


# --------------------------------------------------------------------------- SOCP


@pytest.mark.parametrize(
    "kind, seed",
    [("pivot", 0), ("pivot", 1), ("slide", 2), ("pickup", 3), ("translate", 4), ("pour", 5)],
)
def test_ipopt_matches_independent_cvxpy(kind, seed):
    rng = np.random.default_rng(seed)
    oMb = _resting_pose(yaw=rng.uniform(-np.pi, np.pi))
    kw = {}
    if kind == "pivot":
        kw["edge"] = ["+x", "-x", "+y", "-y"][seed % 4]
    if kind == "slide":
        a = rng.uniform(0, 2 * np.pi)
        kw["direction"] = (np.cos(a), np.sin(a), 0.0)
    seg = _segment(kind, oMb, **kw)
    if kind == "pivot":
        assert seg.env_points.shape == (2, 3) and not seg.env_sliding.any()
    if kind == "slide":
        assert seg.env_points.shape == (1, 3) and seg.env_sliding.any()
    cands = make_candidates(EXT, np.zeros((0, 3)), OPENING, 0.01)
    idx = rng.choice(len(cands), size=8, replace=False)
    contacts, normals = _world(cands, oMb)
    contacts, normals = contacts[idx], normals[idx]
    com = oMb[:3, 3]
    args = (seg.screw, com, seg.env_points, seg.env_sliding, PARAMS)
    eta_ipopt = solve_eta(contacts, normals, *args, solver="ipopt")
    eta_cvx = solve_eta(contacts, normals, *args, solver="cvxpy")
    ref = _reference_eta(contacts, normals, seg, com, PARAMS)
    assert np.isfinite(ref).all()
    assert _rel_err(eta_ipopt, ref).max() <= REL_TOL
    assert _rel_err(eta_cvx, ref).max() <= 1e-6  # same solver, other model: tighter


def test_infeasible_is_minus_inf_in_both_solvers():
    # a pour of an object heavier than the fingers can hold (m g > 2 mu f_max sqrt(1 + ...))
    oMb = _resting_pose(0.3)
    seg = _segment("pour", oMb)
    heavy = MetricParams(mass=5.0)
    cands = make_candidates(EXT, np.zeros((0, 3)), OPENING, 0.01)
    idx = np.arange(0, len(cands), 67)
    contacts, normals = _world(cands, oMb)
    args = (seg.screw, oMb[:3, 3], seg.env_points, seg.env_sliding, heavy)
    eta = solve_eta(contacts[idx], normals[idx], *args, solver="ipopt")
    assert np.isneginf(eta).all()
    assert np.isneginf(solve_eta(contacts[idx], normals[idx], *args, solver="cvxpy")).all()
    assert np.isneginf(_reference_eta(contacts[idx], normals[idx], seg, oMb[:3, 3], heavy)).all()
    # a mixed batch: a pour about world x needs the finger torsion to hold the weight's
    # moment of off-centre grasps; at 2.3 kg the outermost cells cannot (m g d > torsion)
    seg = _segment("pour", oMb, axis=[1.0, 0.0, 0.0])
    mixed = MetricParams(mass=2.3)
    args = (seg.screw, oMb[:3, 3], seg.env_points, seg.env_sliding, mixed)
    idx = np.arange(0, len(cands), 17)
    e1 = solve_eta(contacts[idx], normals[idx], *args, solver="ipopt")
    e2 = _reference_eta(contacts[idx], normals[idx], seg, oMb[:3, 3], mixed)
    assert np.isneginf(e2).any() and np.isfinite(e2).any()
    assert _rel_err(e1, e2).max() <= REL_TOL
    off_centre = np.abs(cands.contacts_body[idx, 0, 0])
    assert off_centre[np.isneginf(e2)].min() > off_centre[np.isfinite(e2)].max() - 1e-9


@pytest.mark.parametrize(
    "kind, params",
    [
        ("pivot", MetricParams(mass=0.411, mu=0.0)),  # frictionless fingers
        ("pivot", MetricParams(mass=0.411, mu_env=0.0)),  # frictionless table
        ("slide", MetricParams(mass=0.411, sigma=0.0)),  # no torsion
        ("pickup", MetricParams(mass=0.411, f_max=0.0)),  # no finger force at all
    ],
)
def test_degenerate_parameters_match_the_reference(kind, params):
    oMb = _resting_pose(0.2)
    seg = _segment(kind, oMb)
    cands = make_candidates(EXT, np.zeros((0, 3)), OPENING, 0.01)
    idx = np.arange(5, len(cands), 61)
    contacts, normals = _world(cands, oMb)
    contacts, normals = contacts[idx], normals[idx]
    args = (seg.screw, oMb[:3, 3], seg.env_points, seg.env_sliding, params)
    eta = solve_eta(contacts, normals, *args, solver="ipopt")
    ref = _reference_eta(contacts, normals, seg, oMb[:3, 3], params)
    assert _rel_err(eta, ref).max() <= REL_TOL
    if params.f_max == 0:  # nothing lifts the object: the net force is its weight
        np.testing.assert_allclose(eta, -params.mass * 9.81, rtol=1e-6)


def _centre_candidate(cands: Candidates) -> int:
    """Index of a candidate whose contact line passes through the box centre (x = z = 0)."""
    d = np.linalg.norm(cands.contacts_body[:, 0, [0, 2]], axis=1)
    return int(np.argmin(d))


def test_pickup_of_a_centred_grasp_is_analytic():
    """Centred pickup: each finger lifts at most mu f_max, so eta = 2 mu f_max - m g."""
    ext = np.array([0.18, 0.06, 0.22])  # 9 x 11 cells: one cell centred on the box centre
    cands = make_candidates(ext, np.zeros((0, 3)), OPENING, 0.02)
    i = _centre_candidate(cands)
    assert np.linalg.norm(cands.contacts_body[i, 0, [0, 2]]) < 1e-12
    oMb = _pose([0.5, 0.0, 0.11], 0.4)
    seg = _segment("pickup", oMb, ext)
    contacts, normals = _world(cands, oMb)
    for mu, f_max, mass in [(0.4, 30.0, 0.411), (0.8, 30.0, 0.411), (0.4, 15.0, 0.411),
                            (0.4, 30.0, 3.0)]:
        p = MetricParams(mass=mass, mu=mu, f_max=f_max)
        eta = solve_eta(contacts[i : i + 1], normals[i : i + 1], seg.screw, oMb[:3, 3],
                        seg.env_points, seg.env_sliding, p, solver="ipopt")[0]
        assert eta == pytest.approx(2 * mu * f_max - mass * 9.81, rel=1e-5, abs=1e-5)


def test_heavier_object_is_weaker_in_a_pickup():
    oMb = _resting_pose(0.0)
    seg = _segment("pickup", oMb)
    cands = make_candidates(EXT, np.zeros((0, 3)), OPENING, 0.02)
    contacts, normals = _world(cands, oMb)
    args = (seg.screw, oMb[:3, 3], seg.env_points, seg.env_sliding)
    light = solve_eta(contacts, normals, *args, MetricParams(mass=0.4), solver="ipopt")
    heavy = solve_eta(contacts, normals, *args, MetricParams(mass=2.0), solver="ipopt")
    assert np.isfinite(light).all()
    ok = np.isfinite(heavy)
    assert ok.any()
    assert np.all(heavy[ok] < light[ok] - 1.0)
    # too heavy to lift at all: negative eta (the fingers cannot even carry the weight)
    i = _centre_candidate(cands)
    too_heavy = solve_eta(contacts[i : i + 1], normals[i : i + 1], *args,
                          MetricParams(mass=3.0), solver="ipopt")
    assert too_heavy[0] < 0 < light[i]


def test_symmetric_contacts_give_symmetric_eta():
    """Mirror x -> -x of the box: a +x pivot at cell ix equals a -x pivot at the mirrored cell."""
    oMb = _pose([0.5, 0.0, EXT[2] / 2], 0.0)
    cands = make_candidates(EXT, np.zeros((0, 3)), OPENING, 0.02)
    nx, nz = cands.shape[1]
    contacts, normals = _world(cands, oMb)
    mirror = (nx - 1 - cands.cell[:, 0]) * nz + cands.cell[:, 1]
    np.testing.assert_allclose(cands.contacts_body[mirror, :, 0], -cands.contacts_body[:, :, 0])
    sel = np.arange(0, len(cands), 3)
    msel = mirror[sel]
    etas = {}
    for edge, rows in (("+x", sel), ("-x", msel)):
        seg = _segment("pivot", oMb, edge=edge)
        etas[edge] = solve_eta(contacts[rows], normals[rows], seg.screw, oMb[:3, 3],
                               seg.env_points, seg.env_sliding, PARAMS, solver="ipopt")
    np.testing.assert_allclose(etas["+x"], etas["-x"], rtol=1e-4, atol=1e-4)
    assert np.ptp(etas["+x"]) > 0.1
    # pickup: the mirrored cell has the same eta
    seg = _segment("pickup", oMb)
    rows = np.r_[sel, msel]
    eta = solve_eta(contacts[rows], normals[rows], seg.screw, oMb[:3, 3], seg.env_points,
                    seg.env_sliding, PARAMS, solver="ipopt")
    np.testing.assert_allclose(eta[: sel.size], eta[sel.size :], rtol=1e-4, atol=1e-4)
    assert np.ptp(eta) > 1e-3  # and not trivially constant


def test_solver_choice_errors(monkeypatch):
    oMb = _resting_pose()
    seg = _segment("pickup", oMb)
    cands = make_candidates(EXT, np.zeros((0, 3)), OPENING, 0.05)
    contacts, normals = _world(cands, oMb)
    args = (contacts[:1], normals[:1], seg.screw, oMb[:3, 3], seg.env_points, seg.env_sliding,
            PARAMS)
    with pytest.raises(MetricError, match='"gurobi" not in'):
        solve_eta(*args, solver="gurobi")
    monkeypatch.setitem(sys.modules, "regrasp_exec.metric.metric_fast", None)  # import fails
    with pytest.raises(MetricError, match='solver "fast" is not available'):
        solve_eta(*args, solver="fast")


def test_metric_params():
    with pytest.raises(ValueError, match="mass"):
        MetricParams(mass=-1.0)
    with pytest.raises(ValueError, match="e_r"):
        MetricParams(mass=1.0, e_r=0.0)

    class _NS:
        def __init__(self, **kw):
            self.__dict__.update(kw)

    plan = _NS(
        object=_NS(mass=0.5),
        robot=_NS(gripper=_NS(e_r=0.1, sigma=0.5, f_max=20.0)),
        environment=_NS(friction=_NS(gripper=0.6, table=0.2)),
    )
    assert MetricParams.from_plan(plan) == MetricParams(0.5, 0.6, 0.1, 0.5, 20.0, 0.2)


# --------------------------------------------------------------------------- segments, dump


def _small_setup():
    oMb = _resting_pose(0.7)
    rng = np.random.default_rng(1)
    # a cloud covering the +y face only where z > 0
    pts = np.c_[rng.uniform(-0.08, 0.08, 3000), np.full(3000, 0.03), rng.uniform(0.0001, 0.105, 3000)]
    obj = _object(oMb, pts)
    segs = (_segment("pivot", oMb, edge="+y"), _segment("slide", oMb), _segment("pour", oMb))
    cands = make_candidates(EXT, obj.points_body, OPENING, 0.04)
    return obj, segs, cands


def test_evaluate_segments():
    obj, segs, cands = _small_setup()
    assert 0 < cands.supported.sum() < len(cands)
    res = evaluate_segments(cands, obj, segs, PARAMS, solver="ipopt")
    assert isinstance(res, MetricResult) and res.solver == "ipopt"
    assert res.eta.shape == (3, len(cands))
    assert np.isnan(res.eta[:, ~cands.supported]).all()
    assert not np.isnan(res.eta[:, cands.supported]).any()
    assert res.per_segment_time_s.shape == (3,) and (res.per_segment_time_s > 0).all()
    assert res.time_s >= res.per_segment_time_s.sum()
    np.testing.assert_array_equal(res.n_solved, cands.supported.sum())
    # each row is solve_eta at the segment's start pose
    for s, seg in enumerate(segs):
        contacts, normals = _world(cands, seg.start_pose)
        m = cands.supported
        direct = solve_eta(contacts[m], normals[m], seg.screw, seg.start_pose[:3, 3],
                           seg.env_points, seg.env_sliding, PARAMS, solver="ipopt")
        np.testing.assert_allclose(res.eta[s, m], direct, rtol=1e-6, atol=1e-6)
    cvx = evaluate_segments(cands, obj, segs, PARAMS, solver="cvxpy")
    m = cands.supported
    assert _rel_err(res.eta[:, m].ravel(), cvx.eta[:, m].ravel()).max() <= REL_TOL
    with pytest.raises(MetricError, match="box extents"):
        evaluate_segments(make_candidates([0.1, 0.05, 0.1], np.zeros((0, 3)), OPENING, 0.05),
                          obj, segs, PARAMS, solver="ipopt")


def test_fast_solver_dispatch_matches_ipopt():
    pytest.importorskip("regrasp_exec.metric.metric_fast")
    obj, segs, cands = _small_setup()
    fast = evaluate_segments(cands, obj, segs, PARAMS, solver="fast")
    ipopt = evaluate_segments(cands, obj, segs, PARAMS, solver="ipopt")
    assert fast.solver == "fast"
    m = cands.supported
    assert np.isnan(fast.eta[:, ~m]).all()
    assert _rel_err(fast.eta[:, m].ravel(), ipopt.eta[:, m].ravel()).max() <= REL_TOL


def test_dump_metric_round_trip(tmp_path):
    obj, segs, cands = _small_setup()
    res = evaluate_segments(cands, obj, segs, PARAMS, solver="ipopt")
    path = dump_metric(tmp_path / "m.npz", cands, obj, segs, PARAMS, res)
    d = np.load(path)
    n = len(cands)
    assert int(d["n_segments"]) == 3
    for name in ("mass", "mu", "e_r", "sigma", "f_max", "mu_env"):
        assert float(d[name]) == getattr(PARAMS, name)
    for i, seg in enumerate(segs):
        assert d[f"contacts_{i}"].shape == (n, 2, 3) and d[f"normals_{i}"].shape == (n, 2, 3)
        np.testing.assert_array_equal(d[f"eta_{i}"], res.eta[i])
        np.testing.assert_allclose(d[f"screw_{i}"][:3], seg.screw.axis)
        np.testing.assert_allclose(d[f"screw_{i}"][3:6], seg.screw.point)
        assert d[f"screw_{i}"][6] == seg.screw.pitch
        assert bool(d[f"translation_{i}"]) == seg.screw.is_translation
        np.testing.assert_allclose(d[f"env_points_{i}"], seg.env_points)
        np.testing.assert_allclose(d[f"env_sliding_{i}"], seg.env_sliding)
        np.testing.assert_allclose(d[f"com_{i}"], seg.start_pose[:3, 3])
        # inward normals: from each contact towards the other one
        c, nn = d[f"contacts_{i}"], d[f"normals_{i}"]
        line = c[:, 1] - c[:, 0]
        np.testing.assert_allclose(np.einsum("nk,nk->n", nn[:, 0], line), cands.width)
    # the dump is enough to recompute eta (what the benchmark does)
    i = 1
    m = d["supported"]
    assert bool(d[f"translation_{i}"])
    screw = Screw.translation(d[f"screw_{i}"][:3], 0.1)
    again = solve_eta(d[f"contacts_{i}"][m], d[f"normals_{i}"][m], screw, d[f"com_{i}"],
                      d[f"env_points_{i}"], d[f"env_sliding_{i}"], PARAMS, solver="cvxpy")
    assert _rel_err(again, d[f"eta_{i}"][m]).max() <= REL_TOL
