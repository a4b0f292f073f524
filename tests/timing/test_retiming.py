"""Tests of retiming.py and topp.py: time-optimal, jerk-limited time laws, checked by
re-differentiating the 1 kHz samples (and against closed-form optima)."""

from __future__ import annotations

import ast

import numpy as np
import pytest

from regrasp_exec.timing import ruckig_law
from regrasp_exec.timing.phase_timing import screw_breaks
from regrasp_exec.timing.retiming import (
    PathGeometry,
    polyline_distance,
    retime_path,
    retime_point_to_point,
    simplify,
)
from regrasp_exec.timing.topp import CubicPath, Profile, time_optimal, topp_grid

FD_SLACK = 1.01  # finite differences of the 1 kHz samples: 1 % allowance


@pytest.fixture(scope="module")
def limits(panda):
    return panda.v_max, panda.a_max, panda.j_max


def assert_within_limits(tr, v, a, j):
    dt = tr.dt
    np.testing.assert_allclose(np.diff(tr.t), dt, atol=1e-12)
    assert tr.duration == pytest.approx((len(tr.t) - 1) * dt, abs=1e-9)
    vel = np.diff(tr.q, axis=0) / dt
    acc = np.diff(tr.q, 2, axis=0) / dt**2
    jerk = np.diff(tr.q, 3, axis=0) / dt**3
    assert np.all(np.abs(vel) <= v * FD_SLACK), (np.abs(vel) / v).max()
    assert np.all(np.abs(acc) <= a * FD_SLACK), (np.abs(acc) / a).max()
    assert np.all(np.abs(jerk) <= j * FD_SLACK), (np.abs(jerk) / j).max()
    # ruckig's own derivatives (chain rule) agree with the samples and the limits
    assert np.all(np.abs(tr.qd) <= v * (1 + 1e-9))
    assert np.all(np.abs(tr.qdd) <= a * (1 + 1e-9))
    assert np.all(np.abs(tr.qddd) <= j * (1 + 1e-9))
    mid_v = 0.5 * (tr.qd[1:] + tr.qd[:-1])
    assert np.abs(vel - mid_v).max() <= 0.25 * a.max() * dt + 1e-9
    assert np.abs(acc - tr.qdd[1:-1]).max() <= j.max() * dt


def assert_at_rest_at_ends(tr, qa, qb):
    np.testing.assert_allclose(tr.q[0], qa, atol=1e-12)
    np.testing.assert_allclose(tr.q[-1], qb, atol=1e-12)
    for k in (0, -1):
        assert np.abs(tr.qd[k]).max() < 1e-9 and np.abs(tr.qdd[k]).max() < 1e-9
    # re-differentiated: the first and last steps are tiny (jerk-limited start)
    assert np.abs(tr.q[1] - tr.q[0]).max() < 1e-5
    assert np.abs(tr.q[-1] - tr.q[-2]).max() < 1e-5


def assert_derivatives_agree(path, atol_d1: float, n: int = 200001):
    """``path.evaluate``'s first and second derivatives match central differences of its
    samples on a fine grid; returns ``(q, d1, d2, d3)`` there. The third derivative jumps
    at knots and blend ends, so a central difference of ``d1`` is off by up to h |q'''|."""
    s = np.linspace(0.0, path.length, n)
    q, d1, d2, d3 = path.evaluate(s)
    h = s[1] - s[0]
    np.testing.assert_allclose(np.gradient(q, h, axis=0)[1:-1], d1[1:-1], atol=atol_d1)
    np.testing.assert_allclose(np.gradient(d1, h, axis=0)[1:-1], d2[1:-1],
                               atol=h * np.abs(d3).max())
    return q, d1, d2, d3


def smooth_path(q0, n=200) -> np.ndarray:
    """A smooth joint path, like a dense IK solution of a carried screw motion."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    return q0 + np.hstack([0.4 * np.sin(np.pi * s), 0.3 * s, -0.2 * s**2, 0.25 * np.sin(2 * s),
                           0.3 * s**3, -0.2 * s, 0.5 * s])


def test_point_to_point_joint1(panda, panda_spec, limits):
    qa = np.array(panda_spec.q_home)
    qb = qa.copy()
    qb[0] += 0.3
    tr = retime_point_to_point(qa, qb, *limits)
    assert_within_limits(tr, *limits)
    assert_at_rest_at_ends(tr, qa, qb)
    # the other joints never move; 0.3 rad of joint 1 (2.175 rad/s, 15 rad/s^2)
    assert np.abs(tr.q[:, 1:] - qa[1:]).max() < 1e-12
    assert 0.2 < tr.duration < 0.4  # about 0.285 s


def test_point_to_point_is_a_straight_line(panda_spec, limits):
    qa = np.array(panda_spec.q_home)
    qb = qa + np.array([0.8, 0.3, -0.4, 0.3, 0.5, -0.3, 0.6])
    tr = retime_point_to_point(qa, qb, *limits)
    assert_within_limits(tr, *limits)
    assert_at_rest_at_ends(tr, qa, qb)
    assert polyline_distance(tr.q, np.array([qa, qb])).max() < 1e-9
    # phase synchronization: the path parameter is monotone
    w = (tr.q - qa) @ (qb - qa) / np.dot(qb - qa, qb - qa)
    assert np.all(np.diff(w) >= -1e-12)
    # a 1-DoF retiming of the same line is as fast (within a few samples)
    tr1 = retime_path(np.array([qa, qb]), *limits)
    assert abs(tr1.duration - tr.duration) < 0.01


def test_smooth_path_is_the_spline_through_the_samples(panda_spec, limits):
    P = smooth_path(np.array(panda_spec.q_home))
    tr = retime_path(P, *limits)
    assert_within_limits(tr, *limits)
    assert_at_rest_at_ends(tr, P[0], P[-1])
    assert tr.stops == () and tr.method == "topp"
    # the spline passes through every sample (the robot comes within one step of each)
    step = np.abs(np.diff(tr.q, axis=0)).max()
    assert np.linalg.norm(tr.q[:, None, :] - P[None], axis=2).min(axis=0).max() <= step
    # and stays within its reported deviation of the polyline (dense samples: tiny)
    dist = polyline_distance(tr.q, P).max()
    assert dist <= 1.05 * np.linalg.norm(tr.deviation) + 1e-9
    assert tr.deviation.max() < 1e-4
    # progress along the path never reverses
    assert np.all(np.diff(tr.s) >= -1e-12)
    assert tr.s[-1] == pytest.approx(tr.knots[-1], abs=1e-12)
    # faster than the earlier law (one ruckig profile per piece, for the worst point)
    old = retime_path(P, *limits, method="ruckig")
    assert tr.duration < old.duration
    assert max(tr.ratios) >= 0.95  # some limit is reached: nothing left on the table


def test_straight_line_is_time_optimal(panda_spec, limits):
    """On a line the velocity/acceleration optimum is the trapezoid; jerk adds a few ms."""
    v, a, j = limits
    q0 = np.array(panda_spec.q_home)
    u = np.array([0.6, -0.3, 0.5, 0.2, -0.4, 0.1, 0.3])
    u /= np.linalg.norm(u)
    for L in (0.05, 0.4, 2.0):
        tr = retime_path(np.array([q0, q0 + L * u]), *limits)
        assert_within_limits(tr, *limits)
        V, A = np.min(v / np.abs(u)), np.min(a / np.abs(u))
        best = L / V + V / A if L > V * V / A else 2.0 * np.sqrt(L / A)
        assert best <= tr.duration <= best * 1.03 + 0.012, (L, tr.duration, best)
        # ruckig's jerk-limited optimum for the same line
        p2p = retime_point_to_point(q0, q0 + L * u, *limits)
        assert tr.duration <= p2p.duration + 0.012


def test_breaks_stop_exactly_there(panda_spec, limits):
    P = smooth_path(np.array(panda_spec.q_home), n=60)
    tr = retime_path(P, *limits, breaks=(20, 41))
    assert tr.stops == (20, 41)
    assert_within_limits(tr, *limits)
    for b in (20, 41):
        k = int(np.argmin(np.linalg.norm(tr.q - P[b], axis=1)))
        assert np.linalg.norm(tr.q[k] - P[b]) < 1e-12
        assert np.abs(tr.qd[k]).max() < 1e-9 and np.abs(tr.qdd[k]).max() < 1e-9
    assert tr.duration > retime_path(P, *limits).duration  # stopping costs time


def test_sharp_corner_stops_exactly_at_the_corner(panda_spec, limits):
    q0 = np.array(panda_spec.q_home)
    corner = q0 + [0.3, 0, 0, 0, 0, 0, 0]
    P = np.array([q0, q0 + [0.15, 0, 0, 0, 0, 0, 0], corner, corner + [0, 0.3, 0, 0, 0, 0, 0]])
    tr = retime_path(P, *limits)
    assert tr.stops == (2,)
    assert_within_limits(tr, *limits)
    assert_at_rest_at_ends(tr, P[0], P[-1])
    k = int(np.argmin(np.linalg.norm(tr.q - corner, axis=1)))
    assert np.linalg.norm(tr.q[k] - corner) < 1e-12
    assert np.abs(tr.qd[k]).max() < 1e-9
    assert polyline_distance(tr.q, P).max() < 1e-12  # straight pieces: exactly on it


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_polylines(panda_spec, limits, seed):
    rng = np.random.default_rng(seed)
    q0 = np.array(panda_spec.q_home)
    # a gently bending random walk with a few kinks
    steps = np.cumsum(rng.normal(0.0, 0.01, (60, 7)), axis=0) + rng.normal(0.0, 0.05, 7)
    P = q0 + np.cumsum(steps * 0.2, axis=0)
    tr = retime_path(P, *limits)
    assert_within_limits(tr, *limits)
    assert_at_rest_at_ends(tr, P[0], P[-1])
    assert polyline_distance(tr.q, P).max() <= 1.05 * np.linalg.norm(tr.deviation) + 1e-9
    old = retime_path(P, *limits, method="ruckig")
    assert_within_limits(old, *limits)
    assert tr.duration <= old.duration


def test_repeated_and_single_samples(panda_spec, limits):
    q0 = np.array(panda_spec.q_home)
    tr = retime_path(np.array([q0, q0, q0]), *limits)
    assert tr.duration == 0.0 and tr.q.shape == (1, 7)
    assert retime_point_to_point(q0, q0, *limits).duration == 0.0
    q1 = q0 + 0.1
    tr = retime_path(np.array([q0, q0, q1, q1]), *limits)
    assert_at_rest_at_ends(tr, q0, q1)
    assert tr.stops == ()


def test_bad_input(panda_spec, limits):
    q0 = np.array(panda_spec.q_home)
    v, a, j = limits
    with pytest.raises(ValueError):
        retime_path(np.array([q0, q0 + 0.1]), -v, a, j)
    with pytest.raises(ValueError):
        retime_path(np.array([q0, q0 * np.nan]), v, a, j)
    with pytest.raises(ValueError):
        retime_point_to_point(q0, q0[:6], v, a, j)
    with pytest.raises(ValueError):
        retime_path(np.array([q0, q0 + 0.1]), v, a, j, method="toppra")


def test_blend_geometry_is_c2_and_within_tolerance():
    P = np.array([[0.0, 0.0], [1.0, 0.0], [1.5, 0.8], [2.5, 0.9]])
    tol = 1e-3
    g = PathGeometry.build(P, tol)
    q, d1, d2, d3 = assert_derivatives_agree(g, atol_d1=1e-5)
    # q'' is continuous: no jumps between neighbouring evaluations
    assert np.abs(np.diff(d2, axis=0)).max() < 1e-2 * np.abs(d2).max()
    assert polyline_distance(q, P).max() <= tol * (1 + 1e-9)
    assert polyline_distance(q, P).max() >= 0.5 * tol  # the blends use the tolerance
    b1, b2, b3 = g.derivative_bounds()
    assert np.all(np.abs(d1) <= b1 + 1e-12)
    assert np.all(np.abs(d2) <= b2 + 1e-9) and np.all(np.abs(d3) <= b3 + 1e-6)


def test_simplify_keeps_within_eps():
    rng = np.random.default_rng(5)
    t = np.linspace(0, 1, 400)[:, None]
    P = np.hstack([np.sin(3 * t), np.cos(2 * t), t**2]) + rng.normal(0, 1e-6, (400, 3))
    keep, dev = simplify(P, 1e-4)
    assert 0.0 < dev <= 1e-4
    assert keep[0] == 0 and keep[-1] == 399 and len(keep) < 200
    assert polyline_distance(P, P[keep]).max() <= 1e-4
    dense = np.linspace(0, 1, 5)[:, None]
    Q = np.concatenate([a + dense * (b - a) for a, b in zip(P[keep][:-1], P[keep][1:])])
    assert polyline_distance(Q, P).max() <= 1e-4


def _uses_intermediate_waypoints(source: str) -> list[int]:
    """Lines of ``source`` that touch ruckig's ``intermediate_positions`` (an attribute, a
    name, or the string a ``setattr``/``getattr`` would use); docstrings do not count."""
    return [n.lineno for n in ast.walk(ast.parse(source))
            if (isinstance(n, ast.Attribute) and n.attr == "intermediate_positions")
            or (isinstance(n, ast.Name) and n.id == "intermediate_positions")
            or (isinstance(n, ast.Constant) and n.value == "intermediate_positions")]


def test_no_intermediate_waypoints(repo):
    """Ruckig's intermediate waypoints call a remote service in the open-source build: no
    module of the package sets them (ruckig is driven from timing/ruckig_law.py and others)."""
    used = {str(p.relative_to(repo)): lines for p in sorted((repo / "regrasp_exec").rglob("*.py"))
            if (lines := _uses_intermediate_waypoints(p.read_text()))}
    assert not used, used
    assert _uses_intermediate_waypoints("inp.intermediate_positions = [[0.0] * 7]") == [1]
    assert _uses_intermediate_waypoints('setattr(inp, "intermediate_positions", [])') == [1]
    assert _uses_intermediate_waypoints('"""intermediate_positions is never set."""') == []


def test_sampling_matches_ruckig_at_time(panda_spec, limits):
    """The vectorized evaluation of ruckig's profiles equals Trajectory.at_time."""
    import ruckig

    qa = np.array(panda_spec.q_home)
    qb = qa + np.array([0.5, 0.0, -0.2, 0.1, 0.0, 0.3, -0.4])  # two joints stay put
    n = len(qa)
    otg = ruckig.Ruckig(n, 0.001)
    inp = ruckig.InputParameter(n)
    inp.current_position, inp.target_position = qa.tolist(), qb.tolist()
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = (x.tolist() for x in limits)
    inp.synchronization = ruckig.Synchronization.Phase
    inp.duration_discretization = ruckig.DurationDiscretization.Discrete
    traj = ruckig.Trajectory(n)
    otg.calculate(inp, traj)
    t, p, v, a, _ = ruckig_law._sample(traj, n, 0.001)
    for k in range(0, len(t), 37):
        pk, vk, ak = traj.at_time(float(t[k]))
        np.testing.assert_allclose(p[k], pk, atol=1e-12)
        np.testing.assert_allclose(v[k], vk, atol=1e-9)
        np.testing.assert_allclose(a[k], ak, atol=1e-7)
    tr = retime_point_to_point(qa, qb, *limits)
    np.testing.assert_allclose(tr.q, p[:-1].tolist() + [qb], atol=1e-12)


def test_cubic_path_is_c2_through_its_samples():
    rng = np.random.default_rng(3)
    P = np.cumsum(rng.normal(0.0, 0.05, (12, 3)), axis=0)
    g = CubicPath.through(P)
    q, d1, d2, d3 = g.evaluate(g.S)
    np.testing.assert_allclose(q, P, atol=1e-12)
    assert np.abs(d2[[0, -1]]).max() < 1e-12  # natural ends
    q, d1, d2, d3 = assert_derivatives_agree(g, atol_d1=1e-6)
    assert np.abs(np.diff(d2, axis=0)).max() < 1e-3 * np.abs(d2).max()  # q'' continuous
    dev = g.chord_deviation()
    assert dev.max() > 0
    assert polyline_distance(q[::50], P).max() <= np.linalg.norm(dev) * 1.05


def test_topp_grid_matches_the_closed_form_on_a_line():
    """|q'| constant, no curvature: x = sd^2 = min(V^2, 2 A s, 2 A (L - s))."""
    L, N = 1.0, 400
    s = np.linspace(0.0, L, N + 1)
    u = np.array([0.8, 0.6])
    d1 = np.tile(u, (N + 1, 1))
    z = np.zeros_like(d1)
    v, a, j = np.array([1.0, 2.0]), np.array([4.0, 9.0]), np.array([1e4, 1e4])
    x = topp_grid(d1, z, z, np.diff(s), v, a, j)
    V, A = np.min(v / u), np.min(a / u)
    np.testing.assert_allclose(x, np.minimum.reduce([np.full_like(s, V * V), 2 * A * s,
                                                     2 * A * (L - s)]), atol=1e-9)
    prof = Profile.from_grid(s, x, 0.0)
    assert prof.duration == pytest.approx(L / V + V / A, rel=1e-3)


def test_averaging_window_bounds_the_path_jerk(limits):
    """sddd of the averaged profile is the spread of sdd over the window divided by it."""
    g = CubicPath.through(np.array([[0.0] * 7, [0.5] * 7]))
    v, a, j = limits
    law = time_optimal(g, v, a, j)
    assert law.s[0] == 0.0 and law.s[-1] == pytest.approx(g.length)
    assert np.all(np.diff(law.s) >= -1e-15)
    assert max(law.ratios) <= 0.995 + 1e-9
    dq = np.diff(law.s, 3) / 1e-9
    assert np.abs(dq).max() <= np.abs(law.sddd).max() * 1.01


def test_screw_breaks_find_where_the_screw_changes():
    from regrasp_exec.plan.screws import Screw, screw_displace

    M0 = np.eye(4)
    M0[:3, 3] = [0.5, 0.0, 0.2]
    pivot = Screw(axis=np.array([1.0, 0.0, 0.0]), point=np.array([0.5, 0.1, 0.0]), pitch=0.0,
                  angle=1.0, distance=0.0)
    slide = Screw(axis=np.array([0.0, 1.0, 0.0]), point=np.zeros(3), pitch=np.inf, angle=0.0,
                  distance=0.1)
    a = np.array([screw_displace(pivot, M0, f) for f in np.linspace(0, 1, 20)])
    b = np.array([screw_displace(slide, a[-1], f) for f in np.linspace(0, 1, 11)])
    assert screw_breaks(a) == ()
    assert screw_breaks(np.concatenate([a, b[1:]])) == (19,)
    again = np.array([screw_displace(slide, b[-1], f) for f in np.linspace(0, 1, 5)])
    assert screw_breaks(np.concatenate([b, again[1:]])) == ()  # the same screw goes on


def _report(slack: float):
    from regrasp_exec.collision.check import CollisionReport

    return CollisionReport(ok=True, min_clearance=0.01, closest_pair=("panda_link7", "table"),
                           first_collision=None, failure=None, swept_slack=slack,
                           reach=np.ones(7))


def test_a_timed_path_is_checked_again_when_its_spline_strays_beyond_the_check(panda):
    """The spline through the checked samples strays from their chords; a report whose
    slack does not cover that deviation makes ``retimed_path`` check again with it (per
    interval between samples); when that check fails too, the phase says so."""
    from regrasp_exec.exceptions import MotionFailure
    from regrasp_exec.timing.phase_timing import retimed_path
    from regrasp_exec.timing.phases import fk_tcp

    q_path = smooth_path(np.asarray(panda.spec.q_home, float), n=40)
    ends = fk_tcp(panda, q_path[[0, -1]])  # a TCP reference (the path error is reported)
    asked = []

    def recheck(deviation):
        asked.append(np.array(deviation))
        return [_report(1.0)]

    covered = retimed_path(panda, "carry", 0, (0,), q_path, 0.06, np.eye(4), _report(1.0),
                           ends, None, recheck=recheck)
    assert not asked and covered.coverage == "swept-bound"  # slack 1 m covers it
    ph = retimed_path(panda, "carry", 0, (0,), q_path, 0.06, np.eye(4), _report(0.0), ends,
                      None, recheck=recheck)
    assert len(asked) == 1 and asked[0].shape == (len(q_path) - 1, 7) and asked[0].max() > 0
    assert ph.coverage == "swept-bound"
    unchecked = retimed_path(panda, "carry", 0, (0,), q_path, 0.06, np.eye(4), _report(0.0),
                             ends, None)
    assert unchecked.coverage == "swept-bound, deviation not covered"
    touch = MotionFailure("carry", "collision", (0,), None, "the spline touches the table")
    weak = retimed_path(panda, "carry", 0, (0,), q_path, 0.06, np.eye(4), _report(0.0), ends,
                        None, recheck=lambda d: touch)
    assert weak.coverage == "swept-bound, deviation not covered"


def test_interval_deviation_bounds_the_followed_path_on_each_interval(panda_spec, limits):
    """Per interval between input samples, the followed path stays within
    ``interval_deviation`` of that interval's chord (measured here on the 1 kHz samples,
    by their path parameter); its largest row is ``deviation``; a repeated sample's empty
    interval takes its neighbours'."""
    P = smooth_path(np.array(panda_spec.q_home), n=30)
    P = np.insert(P, 10, P[10], axis=0)  # sample 10 repeated: interval 10 is empty
    tr = retime_path(P, *limits, corner=None)
    dev = tr.interval_deviation
    assert dev.shape == (len(P) - 1, 7)
    np.testing.assert_allclose(dev.max(axis=0), tr.deviation, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(dev[10], np.maximum(dev[9], dev[11]))
    k = np.clip(np.searchsorted(tr.knots, tr.s, side="right") - 1, 0, len(P) - 2)
    h = tr.knots[k + 1] - tr.knots[k]
    f = np.where(h > 0, (tr.s - tr.knots[k]) / np.where(h > 0, h, 1.0), 0.0)
    chord = P[k] + f[:, None] * (P[k + 1] - P[k])
    off = np.abs(tr.q - chord)
    assert np.all(off <= dev[k] * 1.02 + 1e-9), (off / np.maximum(dev[k], 1e-12)).max()
    assert dev.max() > 0 and dev.min() >= 0


def test_a_path_timed_again_gets_the_same_law_as_its_own_copy():
    """retime_path computes a path it timed before once (its memo): the same law bit for
    bit as a fresh computation, in arrays of its own (changing one changes no other)."""
    from regrasp_exec.timing import retiming

    rng = np.random.default_rng(7)
    P = np.cumsum(rng.normal(0.0, 0.2, (5, 7)), axis=0)
    v, a, j = np.full(7, 2.0), np.full(7, 10.0), np.full(7, 5000.0)
    retiming._MEMO.clear()
    first = retime_path(P, v, a, j)
    again = retime_path(P, v, a, j)
    retiming._MEMO.clear()
    fresh = retime_path(P, v, a, j)
    for f in ("t", "q", "qd", "qdd", "qddd", "s", "knots", "deviation", "interval_deviation"):
        assert np.array_equal(getattr(again, f), getattr(fresh, f)), f
        assert np.array_equal(getattr(first, f), getattr(fresh, f)), f
    assert again.q is not first.q
    again.q[:] = 0.0
    assert np.array_equal(retime_path(P, v, a, j).q, fresh.q)
    other = retime_path(P, 0.5 * v, a, j)  # other limits, another law
    assert other.duration > fresh.duration


def _screw_breaks_one_by_one(M, tol):
    """screw_breaks written out sample by sample (each inverse, product and norm alone)."""
    import pinocchio as pin

    xi = np.array([pin.log6(pin.SE3(M[k + 1] @ np.linalg.inv(M[k]))).vector
                   for k in range(len(M) - 1)])
    w, v = np.linalg.norm(xi[:, 3:], axis=1), np.linalg.norm(xi[:, :3], axis=1)
    scale = np.where(w > 1e-7, w, v)
    moving = scale > 1e-12
    u = np.where(moving[:, None], xi / np.where(moving, scale, 1.0)[:, None], 0.0)
    out, last = [], None
    for k in range(len(u)):
        if not moving[k]:
            continue
        if last is not None and np.linalg.norm(u[k] - u[last]) > tol:
            out.append(k)
        last = k
    return tuple(out), u


def test_screw_breaks_at_once_are_those_sample_by_sample():
    """The batched screw breaks equal the sample-by-sample ones, also with the tolerance
    set to one of the turns exactly (a turn not beyond it) and with rests in the path."""
    import pinocchio as pin

    rng = np.random.default_rng(17)
    for trial in range(6):
        M = [np.eye(4)]
        for k in range(120):
            if k % 25 == 0:
                twist = rng.normal(0.0, 0.02, 6)  # a new screw
            step = twist + (rng.normal(0.0, 2e-4, 6) if trial % 2 else 0.0)
            M.append(M[-1] if k % 37 == 5 else pin.exp6(pin.Motion(step)).homogeneous @ M[-1])
        M = np.array(M)
        want, u = _screw_breaks_one_by_one(M, 1e-3)
        assert screw_breaks(M, 1e-3) == want and len(want) >= 3
        moving = np.flatnonzero(np.linalg.norm(u, axis=1) > 0)
        turns = [np.linalg.norm(u[b] - u[a]) for a, b in zip(moving[:-1], moving[1:])]
        for tol in (turns[7], turns[30], 0.0):
            assert screw_breaks(M, tol) == _screw_breaks_one_by_one(M, tol)[0]
