"""Tests of transit.py: straight line first, via points, OMPL RRT-Connect, failures, determinism.

Real robot (the Panda of robots/panda.yaml) and real collision scenes (coal), with a
box object: a small box out of the way, and a 1 m tall pillar standing between two
configurations that the arm can only reach around.

The paths found are checked independently of the planner: :func:`free_path` densifies
them here (``DENSE_STEP`` rad per joint) and measures every configuration in the world of
tests/trajectory_check.py (its own Pinocchio model and coal shapes from the URDF/SRDF, its
own table and object box), not with ``collision.check``.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

from regrasp_exec.collision.check import build_scene, check_path, config_checker
from regrasp_exec.kinematics.ik import IKSettings, solve_pose
from regrasp_exec.motion.transit import RRTSettings, plan_transit, shortcut, via_paths
from regrasp_exec.plan.screws import box_vertices

from ..trajectory_check import build_world, config_clearance

DOWN = np.diag([1.0, -1.0, -1.0])  # TCP z pointing down
OPENING = 0.08
PILLAR_EXT = np.array([0.2, 0.2, 1.0])
PILLAR_AT = np.array([0.5, 0.0, 0.5])
DENSE_STEP = 0.005  # rad per joint between two configurations of the independent check


def pose(p, R=DOWN) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = p
    return M


def config_at(robot, spec, p) -> np.ndarray:
    """An IK solution with the hand down at ``p``, on the branch of home turned toward it."""
    q0 = np.array(spec.q_home)
    q0[0] = np.arctan2(p[1], p[0])
    sol = solve_pose(robot, pose(p), q0[None], settings=IKSettings(n_random_seeds=0))
    assert sol.ok, sol.failure
    return sol.q


class Scene:
    """A box object on the table, with the checks an executive would close over."""

    def __init__(self, robot, spec, ext, at):
        self.robot, self.spec = robot, spec
        self.scene = build_scene(robot, 0.0, box_vertices(np.eye(4), ext))
        self.oMobj = pose(at, np.eye(3))
        self.top_z = float(box_vertices(self.oMobj, ext)[:, 2].max())
        self.margin = spec.clearance_margin
        self.world = build_world({"table_height": 0.0, "object": {"box_extents": list(ext)}},
                                 spec=spec, oMbase=robot.oMbase)

    def check(self, qs, stop_at_first=True):
        return check_path(self.scene, np.asarray(qs), OPENING, self.oMobj, held=False,
                          object_table_allowed=True, phase="transit", margin=self.margin,
                          stop_at_first=stop_at_first)

    def fast(self):
        return config_checker(self.scene, OPENING, self.oMobj, held=False,
                              object_table_allowed=True, margin=self.margin)

    def plan(self, qa, qb, **kw):
        kw.setdefault("check_config", self.fast())
        return plan_transit(self.robot, self.check, qa, qb, q_home=np.array(self.spec.q_home),
                            top_z=self.top_z, opening=OPENING, **kw)


def free_path(scene: Scene, qs) -> tuple[float, float]:
    """The path's independent clearances: ``(robot with the table and itself, robot with the
    object)``, the smallest over the path's samples and configurations interpolated in joint
    space between them, at most ``DENSE_STEP`` rad apart in every joint (m)."""
    qs = np.asarray(qs, dtype=float)
    dense = [qs[:1]]
    for a, b in zip(qs[:-1], qs[1:]):
        n = max(1, int(np.ceil(np.abs(b - a).max() / DENSE_STEP)))
        dense.append(a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a))
    robot_m = object_m = np.inf
    for q in np.concatenate(dense):
        c = config_clearance(scene.world, q, OPENING, scene.oMobj)
        robot_m, object_m = min(robot_m, c.self_m, c.table_m), min(object_m, c.object_m)
    return robot_m, object_m


def assert_free(scene: Scene, qs) -> None:
    """Free by the independent check: the margin from the table and the arm itself, and no
    contact with the object (the planner's requirements, collision.check_path's doc)."""
    robot_m, object_m = free_path(scene, qs)
    assert robot_m >= scene.margin and object_m > 0.0, (robot_m, object_m)


@pytest.fixture(scope="module")
def small(panda, panda_spec):
    return Scene(panda, panda_spec, [0.06, 0.06, 0.1], [0.45, 0.35, 0.05])


@pytest.fixture(scope="module")
def pillar(panda, panda_spec):
    return Scene(panda, panda_spec, PILLAR_EXT, PILLAR_AT)


@pytest.fixture(scope="module")
def around(panda, panda_spec, pillar):
    """Hand down at 5 cm, on either side of the pillar."""
    qa = config_at(panda, panda_spec, [0.5, -0.3, 0.05])
    qb = config_at(panda, panda_spec, [0.5, 0.3, 0.05])
    return qa, qb


def test_straight_line_when_free(panda, panda_spec, small):
    qa = np.array(panda_spec.q_home)
    qb = config_at(panda, panda_spec, [0.45, -0.2, 0.15])
    r = small.plan(qa, qb)
    assert r.ok and r.method == "straight" and r.failure is None
    np.testing.assert_array_equal(r.q, [qa, qb])
    assert r.report.ok and r.validity_checks == 0
    assert_free(small, r.q)


def test_around_a_pillar_needs_rrtconnect(panda, panda_spec, pillar, around):
    qa, qb = around
    assert pillar.check([qa]).ok and pillar.check([qb]).ok
    # the straight line goes deep through the pillar, and so does every via point
    assert pillar.check([qa, qb], stop_at_first=False).min_clearance < -0.05
    assert free_path(pillar, [qa, qb])[1] < -0.05  # so says the independent check
    vias = via_paths(panda, qa, qb, np.array(panda_spec.q_home), pillar.top_z, OPENING)
    assert [m for m, _ in vias] == ["via_home", "hover", "lift_hover"]
    for _, make in vias:
        qs = make()
        assert qs is None or not pillar.check(qs).ok  # hover 1.1 m up: out of reach
    assert pillar.check([qa, panda_spec.q_home, qb], stop_at_first=False).min_clearance < -0.05

    r = pillar.plan(qa, qb)
    assert r.ok and r.method == "rrtconnect" and r.failure is None, r.attempts
    assert [a.split(":")[0] for a in r.attempts[:4]] == ["straight", "via_home", "hover",
                                                         "lift_hover"]
    np.testing.assert_array_equal(r.q[0], qa)
    np.testing.assert_array_equal(r.q[-1], qb)
    assert np.all(r.q >= panda.q_min) and np.all(r.q <= panda.q_max)
    # an independent dense check of the whole path (tests/trajectory_check.py's world)
    assert_free(pillar, r.q)
    assert 0 < r.validity_checks <= RRTSettings().max_checks


def test_runs_are_identical(pillar, around, panda, panda_spec):
    qa, qb = around
    a = pillar.plan(qa, qb, seed=3)
    # an unrelated plan in between must not change the next one (OMPL is re-seeded)
    pillar.plan(qb, qa, seed=11)
    b = pillar.plan(qa, qb, seed=3)
    assert a.ok and b.ok
    np.testing.assert_array_equal(a.q, b.q)
    assert a.validity_checks == b.validity_checks and a.attempts == b.attempts


def test_slow_default_check_gives_the_same_answer(pillar, around):
    """Without ``check_config`` the dense check is used on single configurations."""
    qa, qb = around
    slow = pillar.plan(qa, qb, seed=3, check_config=None)
    fast = pillar.plan(qa, qb, seed=3)
    np.testing.assert_array_equal(slow.q, fast.q)


def test_goal_in_collision_is_named(panda, panda_spec, pillar, around):
    qa, _ = around
    inside = config_at(panda, panda_spec, [0.5, 0.0, 0.3])  # hand inside the pillar
    r = pillar.plan(qa, inside)
    assert not r.ok and r.failure is not None
    assert r.failure.phase == "transit" and r.failure.cause == "collision"
    assert "goal configuration" in r.failure.detail and "object" in r.failure.detail
    assert not r.report.ok and r.validity_checks == 0


def test_budget_exhausted_is_a_planner_failure(pillar, around):
    qa, qb = around
    r = pillar.plan(qa, qb, settings=RRTSettings(max_checks=40))
    assert not r.ok and r.failure.cause == "planner" and r.failure.phase == "transit"
    assert "RRT-Connect" in r.failure.detail and r.method == "straight"
    np.testing.assert_array_equal(r.q, [qa, qb])
    assert 40 <= r.validity_checks < 1000  # stops on the count (checked once per iteration)


def test_without_ompl_the_via_result_says_so(monkeypatch, pillar, around):
    qa, qb = around
    monkeypatch.setitem(sys.modules, "ompl", None)  # import ompl -> ImportError
    r = pillar.plan(qa, qb)
    assert not r.ok and r.failure.cause == "planner" and "ompl is not installed" in r.failure.detail
    assert r.method == "straight" and len(r.attempts) == 5


def test_config_checker_agrees_with_check_path(panda, panda_spec, pillar):
    rng = np.random.default_rng(0)
    Q = panda.q_min + rng.random((300, 7)) * (panda.q_max - panda.q_min)
    fast = pillar.fast()
    got = np.array([fast(q) for q in Q])
    ref = np.array([pillar.check([q]).ok for q in Q])
    np.testing.assert_array_equal(got, ref)
    assert 0.2 < got.mean() < 0.95  # both outcomes occur
    # object sunk into the table, table contact not allowed: nothing is valid
    sunk = pose([0.5, 0.3, 0.02], np.eye(3))
    f2 = config_checker(pillar.scene, OPENING, sunk, held=False, object_table_allowed=False)
    assert not f2(np.array(panda_spec.q_home))
    assert not check_path(pillar.scene, panda_spec.q_home, OPENING, sunk, held=False,
                          object_table_allowed=False).ok


def test_shortcut_shortens_and_stays_valid():
    """A toy 7-D problem: a slab |x0| < 0.3 blocks unless |x1| > 1."""

    def valid(q):
        return not (abs(q[0]) < 0.3 and abs(q[1]) < 1.0)

    zig = np.zeros((9, 7))
    zig[:, 0] = np.linspace(-1, 1, 9)
    zig[:, 1] = [0, 0.6, 1.2, 1.4, 1.5, 1.4, 1.2, 0.6, 0]
    zig[:, 2] = [0, 0.3, -0.3, 0.3, -0.3, 0.3, -0.3, 0.3, 0]
    step = 0.01
    assert all(valid(q) for q in zig)
    out = shortcut(zig, valid, step, np.random.default_rng(0), 40)
    length = lambda p: float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())  # noqa: E731
    assert length(out) < length(zig) and len(out) < len(zig)
    np.testing.assert_array_equal(out[[0, -1]], zig[[0, -1]])
    for a, b in zip(out[:-1], out[1:]):
        k = int(np.ceil(np.linalg.norm(b - a) / step))
        assert all(valid(a + (j / k) * (b - a)) for j in range(k + 1))
    again = shortcut(zig, valid, step, np.random.default_rng(0), 40)
    np.testing.assert_array_equal(out, again)


def test_faster_transit_replaces_a_roundabout_via_path(panda, panda_spec, small):
    """A free via-point path that goes far round (through a configuration 1 rad off on
    three joints) is replaced by a shortened RRT-Connect path that is faster at the speed
    limits and free by an independent dense check; a straight line is kept as it is."""
    from regrasp_exec.motion.transit import TransitResult, faster_transit, time_bound

    qa = np.array(panda_spec.q_home)
    qb = config_at(panda, panda_spec, [0.45, -0.2, 0.15])
    detour = 0.5 * (qa + qb) + np.array([0.0, -0.6, 0.0, -0.4, 1.0, 0.6, 1.0])
    via = np.array([qa, detour, qb])
    rep = small.check(via)
    assert rep.ok  # the premise: the roundabout way is free too
    found = TransitResult(via, True, rep, "via_home", 0.0, None, ("via_home: free",))
    out = faster_transit(panda, found, small.check, small.fast(), seed=1)
    assert out.method == "rrtconnect" and out.ok
    assert time_bound(panda, out.q) < time_bound(panda, via)
    np.testing.assert_array_equal(out.q[0], qa)
    np.testing.assert_array_equal(out.q[-1], qb)
    assert_free(small, out.q)
    assert out.attempts[-1].startswith("rrtconnect compared") and out.attempts[-1].endswith("faster")

    line = plan_transit(panda, small.check, qa, qb, q_home=qa, top_z=small.top_z,
                        opening=OPENING)
    assert line.method == "straight"
    assert faster_transit(panda, line, small.check, small.fast()) is line
