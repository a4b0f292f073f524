"""Tests of regrasp_exec.motion.carry.plan_carry: the layered IK graph along a dense TCP path.

Every path here is made from a joint-space curve of the real Panda (so it is known to be
feasible) or leaves the arm's reach (so it is known not to be); the checks are
independent of the planner: forward kinematics of its answer (by tests/trajectory_check.py's
own model of the robot), the joint limits, the joint steps, and a stronger multi-start IK for
where the reach ends.
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from regrasp_exec.kinematics import ik, ik_path
from regrasp_exec.motion.carry import DEFAULT_CARRY, plan_carry

from ..trajectory_check import arm_world, tcp_poses

STEP_M, STEP_RAD = 0.01, 0.02  # path sampling plan_carry expects
POS_TOL, ROT_TOL = 5e-4, 5e-3  # 0.5 mm / 0.005 rad
MAX_JUMP = 0.3  # rad between consecutive samples


@pytest.fixture(scope="module")
def q_home(panda) -> np.ndarray:
    return np.array(panda.spec.q_home)


def pose_step(M0: np.ndarray, M1: np.ndarray) -> tuple[float, float]:
    """Position (m) and rotation (rad) distance between two poses."""
    return (float(np.linalg.norm(M1[:3, 3] - M0[:3, 3])),
            float(np.linalg.norm(pin.log3(M0[:3, :3].T @ M1[:3, :3]))))


def dense_fk_path(robot, curve, n0: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """``(q (T,7), oMtcp (T,4,4))`` of a joint curve on [0, 1], sampled finely enough that
    consecutive TCP poses are at most 1 cm / 0.02 rad apart."""
    n = n0
    while True:
        qs = curve(np.linspace(0.0, 1.0, n))
        P = np.array([robot.tcp_pose(q) for q in qs])
        steps = np.array([pose_step(P[i], P[i + 1]) for i in range(n - 1)])
        if steps[:, 0].max() <= STEP_M and steps[:, 1].max() <= STEP_RAD:
            return qs, P
        n = int(n * 1.3) + 1


def assert_follows(robot, res, P: np.ndarray) -> None:
    """``res`` is a successful tracking of ``P``: FK matches, limits kept, no jump."""
    assert res.ok, res.failure
    assert res.failure is None and res.failed_index is None
    assert res.q.shape == (len(P), 7)
    fk = tcp_poses(arm_world(robot.spec, robot.oMbase), res.q)  # not the planner's model
    err = np.array([pose_step(F, M) for F, M in zip(fk, P)])
    assert err[:, 0].max() <= POS_TOL, f"position error {err[:, 0].max() * 1e3:.3f} mm"
    assert err[:, 1].max() <= ROT_TOL, f"rotation error {err[:, 1].max():.4f} rad"
    assert np.all(res.q >= robot.q_min) and np.all(res.q <= robot.q_max)
    jump = np.abs(np.diff(res.q, axis=0)).max()
    assert jump <= MAX_JUMP, f"joint jump {jump:.3f} rad"
    # the reported numbers are those of the returned path
    assert res.max_pos_error == pytest.approx(err[:, 0].max(), abs=1e-7)
    assert res.min_joint_margin == pytest.approx(ik.joint_margins(robot, res.q).min(), abs=1e-12)


# --------------------------------------------------------------------------- feasible


@pytest.fixture(scope="module")
def wavy(panda, q_home):
    """q_home plus small sinusoids (every joint at least 0.3 rad inside its limits)."""
    amp = np.array([0.3, 0.25, 0.3, 0.2, 0.3, 0.3, 0.4])
    phase = 0.7 * np.arange(7)

    def curve(s):
        s = np.asarray(s)[:, None]
        return q_home + amp * (np.sin(2 * np.pi * s + phase) - np.sin(phase))

    qs, P = dense_fk_path(panda, curve)
    assert ik.joint_margins(panda, qs).min() > 0.3  # the test's own premise
    return qs, P


def test_follows_a_feasible_path(panda, q_home, wavy):
    _, P = wavy
    res = plan_carry(panda, P, seeds=np.array([q_home]))
    assert_follows(panda, res, P)


def test_deterministic(panda, q_home, wavy):
    _, P = wavy
    a = plan_carry(panda, P, seeds=np.array([q_home]))
    b = plan_carry(panda, P, seeds=np.array([q_home]))
    assert a.ok and b.ok
    assert np.array_equal(a.q, b.q)
    assert a.max_pos_error == b.max_pos_error and a.min_joint_margin == b.min_joint_margin


# Joint 7 sweeps 5.5 rad of its 5.8 rad range (+2.75 -> -2.75, 0.147 rad from its limits at
# both ends) while the other joints move a little.
SWEEP_QA = np.array([1.09, -0.05, -0.65, -2.31, 0.42, 2.28, 2.75])
SWEEP_QB = np.array([0.96, -0.22, -0.57, -2.13, 0.70, 2.07, -2.75])


def sweep_path(robot, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The joint-7 sweep at ``n`` samples (a cosine time law) and its TCP poses."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    qs = SWEEP_QA + (SWEEP_QB - SWEEP_QA) * (0.5 - 0.5 * np.cos(np.pi * s))
    P = np.array([robot.tcp_pose(q) for q in qs])
    steps = np.array([pose_step(P[i], P[i + 1]) for i in range(n - 1)])
    assert steps[:, 0].max() <= STEP_M and steps[:, 1].max() <= STEP_RAD  # premise
    assert ik.joint_margins(robot, qs).min() > 0.1
    return qs, P


def test_chooses_the_branch_a_single_tracker_misses(panda, q_home):
    """Started from the home seed, the pose IK of the first sample picks its largest-margin
    solution, with joint 7 near its lower limit: the local tracker runs into that limit.
    The layered planner, given the same home seed, must find the branch the curve is on."""
    _, P = sweep_path(panda, 441)
    first = ik.solve_pose(panda, P[0], q_home)
    assert first.ok
    single = ik_path.track_path(panda, first.q, P, phase="carry")
    assert not single.ok and single.failure.cause == "joint_limit"
    assert single.failure.joint == "panda_joint7"

    res = plan_carry(panda, P, seeds=np.array([q_home]))
    assert_follows(panda, res, P)
    # it starts on another branch than the single tracker (joint 7 at the other end)
    assert abs(res.q[0, 6] - first.q[6]) > 3.0


def test_same_sweep_sampled_more_densely(panda, q_home):
    """The same feasible sweep at 509 samples instead of 441."""
    _, P = sweep_path(panda, 509)
    res = plan_carry(panda, P, seeds=np.array([q_home]))
    assert_follows(panda, res, P)


def test_same_sweep_with_more_nodes_per_layer(panda, q_home):
    """The same feasible sweep at 509 samples with 16 nodes per layer instead of 8."""
    _, P = sweep_path(panda, 509)
    res = plan_carry(panda, P, seeds=np.array([q_home]),
                     settings=replace(DEFAULT_CARRY, max_nodes=16))
    assert_follows(panda, res, P)


# --------------------------------------------------------------------------- infeasible


def straight_line(M0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Poses (T,4,4) from ``M0`` to position ``p1``, orientation kept, 1 cm apart."""
    T = int(np.ceil(np.linalg.norm(p1 - M0[:3, 3]) / STEP_M)) + 1
    P = np.repeat(M0[None], T, axis=0)
    P[:, :3, 3] = M0[:3, 3] + np.linspace(0.0, 1.0, T)[:, None] * (p1 - M0[:3, 3])
    return P


def test_path_out_of_reach_names_the_sample(panda, q_home):
    """From the home pose (hand down) straight out to 1.3 m from the base."""
    M0 = panda.tcp_pose(q_home)
    P = straight_line(M0, np.array([1.3, 0.0, M0[2, 3]]))
    T = len(P)
    res = plan_carry(panda, P, seeds=np.array([q_home]), phase="carry", segments=(2,))
    assert not res.ok
    assert res.q.shape == (0, 7)
    f = res.failure
    assert f.phase == "carry" and f.segments == (2,)
    # The arm leaves its reach stretched out, where the Jacobian is singular: ik's
    # classifier calls that 'singularity' as often as 'unreachable' (see test_ik).
    assert f.cause in ("unreachable", "singularity")
    m = re.search(r"sample (\d+) of (\d+)", f.detail)
    assert m, f.detail
    assert int(m.group(1)) == res.failed_index and int(m.group(2)) == T

    # Where the reach really ends, by a stronger multi-start pose IK (24 random seeds).
    strong = replace(ik.DEFAULT_SETTINGS, n_random_seeds=24)
    first_out = next(k for k in range(30, T) if not ik.solve_pose(panda, P[k], q_home,
                                                                   settings=strong).ok)
    point, radius = ik.reach_bound(panda)
    beyond_bound = int(np.argmax(np.linalg.norm(P[:, :3, 3] - point, axis=1) > radius))
    assert 30 < first_out < beyond_bound  # premise: the path starts in reach and leaves it
    # the first layer at or after the first unreachable sample
    assert first_out <= res.failed_index <= first_out + DEFAULT_CARRY.layer_every
    assert not ik.solve_pose(panda, P[res.failed_index], q_home, settings=strong).ok


def test_a_build_stopped_at_an_empty_layer_is_decided_by_the_samples_before(panda, q_home):
    """The layers are built forward: a path that leaves the reach stops the build at the
    first layer out of it, having looked only at the samples up to it (``decided_by``), so a
    path with the same samples up to there and another end fails the same; a failure of the
    whole path (layers that disconnect) says nothing of that kind."""
    M0 = panda.tcp_pose(q_home)
    P = straight_line(M0, np.array([1.3, 0.0, M0[2, 3]]))
    res = plan_carry(panda, P, seeds=np.array([q_home]))
    assert not res.ok
    k = res.failed_index
    assert res.decided_by == k + 1 < len(P) - 5
    # the same samples up to k, then back toward the start (another end, another length)
    other = np.concatenate([P[: k + 1], straight_line(P[k], M0[:3, 3])[1:-3]])
    again = plan_carry(panda, other, seeds=np.array([q_home]))
    assert not again.ok and again.failed_index == k and again.decided_by == k + 1
    assert again.failure.cause == res.failure.cause
    assert again.failure.detail.split(" of ")[0] == res.failure.detail.split(" of ")[0]

    from regrasp_exec.motion.carry import _plan_layers

    data = np.load(Path(__file__).parents[1] / "data" / "carry_disconnect.npz")
    P, seeds, opening = data["path"], data["seeds"], float(data["opening"])
    coarse = _plan_layers(panda, P, seeds, "carry", (1,), opening, DEFAULT_CARRY,
                          ik.DEFAULT_SETTINGS, None, None)
    assert not coarse.ok and coarse.disconnected and coarse.tracking.decided_by is None
    # ... it names the gap: the first layer no branch from the start reaches
    assert coarse.tracking.gap == coarse.tracking.failed_index
    assert "disconnect" in coarse.failure.detail
    assert res.gap is None  # (an empty layer is no gap)


def test_path_beyond_the_reach_bound_is_unreachable(panda, q_home):
    """A path that starts beyond the triangle-inequality bound of the reach."""
    M0 = panda.tcp_pose(q_home)
    M0[:3, 3] = [1.3, 0.0, 0.4]
    P = straight_line(M0, np.array([1.4, 0.0, 0.4]))
    res = plan_carry(panda, P, seeds=np.array([q_home]), phase="approach")
    assert not res.ok
    assert res.failure.cause == "unreachable" and res.failure.phase == "approach"
    assert res.failed_index == 0
    assert f"sample 0 of {len(P)}" in res.failure.detail


def test_denser_layers_when_the_layers_disconnect(panda):
    """A real carry (a Spam box pivoted by a random task, tests/data/carry_disconnect.npz)
    whose layers 4 samples apart find no branch within the jump bound, while layers 2
    samples apart do: plan_carry falls back to the denser layers and follows the path."""
    from regrasp_exec.motion.carry import _plan_layers

    data = np.load(Path(__file__).parents[1] / "data" / "carry_disconnect.npz")
    P, seeds, opening = data["path"], data["seeds"], float(data["opening"])
    coarse = _plan_layers(panda, P, seeds, "carry", (1,), opening, DEFAULT_CARRY,
                          ik.DEFAULT_SETTINGS, None, None)
    assert not coarse.ok and coarse.disconnected
    assert "disconnect" in coarse.failure.detail
    res = plan_carry(panda, P, seeds, segments=(1,), opening=opening)
    assert_follows(panda, res, P)


def test_denser_layers_when_the_tracking_fails(panda):
    """A real carry (a CheezIt box pivoted twice, a held-out task of the 48-trial sweep's
    kind, tests/data/carry_tracking.npz) whose layers 4 samples apart connect but whose
    dense tracking fails between two chosen nodes on every branch chosen, while layers 2
    samples apart let it through: plan_carry falls back to the denser layers."""
    from regrasp_exec.motion.carry import _plan_layers

    data = np.load(Path(__file__).parents[1] / "data" / "carry_tracking.npz")
    P, seeds, opening = data["path"], data["seeds"], float(data["opening"])
    coarse = _plan_layers(panda, P, seeds, "carry", (1, 2), opening, DEFAULT_CARRY,
                          ik.DEFAULT_SETTINGS, None, None)
    assert not coarse.ok and coarse.disconnected
    assert coarse.failure.cause == "tracking" and "dense tracking" in coarse.failure.detail
    res = plan_carry(panda, P, seeds, segments=(1, 2), opening=opening)
    assert_follows(panda, res, P)


def test_a_layer_merges_near_duplicates_added_together(panda, q_home, wavy):
    """Solutions closer than ``distinct`` on every joint are one node, whether the first
    was in the layer before or added in the same call; one farther on any joint is not."""
    from regrasp_exec.kinematics.ik_step import DEFAULT_SETTINGS
    from regrasp_exec.motion.carry import _Layers

    _, P = wavy
    layers = _Layers(panda, P, 0.08, DEFAULT_SETTINGS, DEFAULT_CARRY)
    d = DEFAULT_CARRY.distinct
    q0 = q_home.copy()
    near = q0 + 0.6 * d
    far = q0.copy()
    far[3] += 1.5 * d
    assert layers._add(0, [q0, near, far, far + 0.5 * d]) == 2
    assert [n.q.tolist() for n in layers.nodes[0]] == [q0.tolist(), far.tolist()]
    assert layers._add(0, [near, far - 0.5 * d]) == 0
    assert layers._add(0, []) == 0
    assert len(layers.nodes[0]) == 2


# ------------------------------------------------------------- self-motion escape

DOWN = np.diag([1.0, -1.0, -1.0])  # TCP z pointing down
OPENING = 0.08
# A box over the shoulder, where the elbow of the home configuration's branch is (about
# [0.03, 0, 0.65] for the hand down at x = 0.5 m, z = 0.35 m): the elbow clears it only
# swung to one side, on the same self-motion.
ELBOW_BOX_AT = np.array([0.03, 0.0, 0.66])
ELBOW_BOX_EXT = np.array([0.25, 0.3, 0.15])
# few random restarts: the solutions found are those of home and four restarts
FEW_SEEDS = replace(DEFAULT_CARRY, end_seeds=2, fresh_seeds=1, strong_seeds=4)


def _down(p) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3] = DOWN
    M[:3, 3] = p
    return M


def test_escape_along_the_self_motion_clears_an_elbow_box(panda, panda_spec, q_home):
    """Every inverse-kinematics solution the layers find at the path's first pose puts the
    elbow into the box (the build without the escape fails there, with that cause); walked
    along their self-motion they clear it, and the carry plans. Its path is checked by
    tests/trajectory_check.py's own model and coal world (not the planner's collision
    check), densely interpolated: clear of the box and, by the safety margin, of the table
    and the arm itself."""
    from regrasp_exec.collision.check import build_scene, config_checker
    from regrasp_exec.plan.screws import box_vertices

    from ..trajectory_check import build_world, config_clearance

    P = np.array([_down([0.5, y, 0.35]) for y in np.linspace(-0.05, 0.05, 11)])
    oMbox = np.eye(4)
    oMbox[:3, 3] = ELBOW_BOX_AT
    scene = build_scene(panda, 0.0, box_vertices(np.eye(4), ELBOW_BOX_EXT))
    margin = panda_spec.clearance_margin
    valid = config_checker(scene, OPENING, oMbox, held=False, object_table_allowed=True,
                           margin=margin)
    assert not valid(q_home)  # premise: the box where home's elbow is

    res = plan_carry(panda, P, q_home[None], opening=OPENING, valid=valid, settings=FEW_SEEDS)
    assert_follows(panda, res, P)
    without = plan_carry(panda, P, q_home[None], opening=OPENING, valid=valid,
                         settings=replace(FEW_SEEDS, escape=False))
    assert not without.ok
    assert without.failure.cause == "collision" and without.failed_index == 0
    assert "every inverse-kinematics solution found" in without.failure.detail
    world = build_world({"table_height": 0.0, "object": {"box_extents": list(ELBOW_BOX_EXT)}},
                        spec=panda_spec, oMbase=panda.oMbase)
    dense = [res.q[:1]]
    for a, b in zip(res.q[:-1], res.q[1:]):
        n = max(1, int(np.ceil(np.abs(b - a).max() / 0.005)))
        dense.append(a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a))
    box_m = robot_m = np.inf
    for q in np.concatenate(dense):
        c = config_clearance(world, q, OPENING, oMbox)
        box_m, robot_m = min(box_m, c.object_m), min(robot_m, c.self_m, c.table_m)
    assert box_m > 0.0 and robot_m >= margin, (box_m, robot_m)


def _smallest_pose_error(world, oMt: np.ndarray, seeds: np.ndarray) -> float:
    """Smallest ``pos + 0.1 rot`` error (m) to ``oMt`` that this test's own damped least squares
    (tests/trajectory_check.py's model and limits, Pinocchio directly; not the planner's IK)
    reaches from ``seeds`` within the joint limits."""
    model, data = world.model, world.model.createData()
    iq = np.asarray(world.arm_q)
    target = pin.SE3(oMt[:3, :3].copy(), oMt[:3, 3].copy())
    best = np.inf
    for q_arm in seeds:
        q = pin.neutral(model)
        q[iq] = q_arm
        for _ in range(300):
            pin.forwardKinematics(model, data, q)
            M = pin.updateFramePlacement(model, data, world.tcp_frame)
            # the error in the world frame, as the world-aligned Jacobian
            e = np.concatenate([target.translation - M.translation,
                                M.rotation @ pin.log3(M.rotation.T @ target.rotation)])
            best = min(best, float(np.linalg.norm(e[:3]) + 0.1 * np.linalg.norm(e[3:])))
            J = pin.computeFrameJacobian(model, data, q, world.tcp_frame,
                                         pin.LOCAL_WORLD_ALIGNED)[:, iq]
            dq = J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(6), e)
            q[iq] = np.clip(q[iq] + dq, world.q_min, world.q_max)
    return best


def test_an_empty_layer_says_how_far_its_best_attempt_stayed(panda, q_home):
    """A layer without any solution names the position and rotation error its best attempt
    stopped at (so a pose out of reach by centimetres, as seed 4242's cluttered t0082 at its
    sample 84, 6.8 mm, reads differently from a near miss, as seed 1's t0114 lead at the end
    of its carry, 0.7 mm where the carry's tolerance is 0.5 mm); checked against this test's
    own multi-start least squares: the pose is out of the tolerance, and about as far as
    named."""
    M0 = panda.tcp_pose(q_home)
    P = straight_line(M0, np.array([1.3, 0.0, M0[2, 3]]))
    res = plan_carry(panda, P, seeds=np.array([q_home]))
    assert not res.ok
    m = re.search(r"the best of (\d+) attempts stops ([\d.]+) mm / ([\d.]+) rad from the pose, "
                  r"the tolerance 0.5 mm / 0.005 rad", res.failure.detail)
    assert m, res.failure.detail
    named = float(m.group(2)) * 1e-3 + 0.1 * float(m.group(3))
    world = arm_world(panda.spec, panda.oMbase)
    rng = np.random.default_rng(3)
    seeds = np.vstack([q_home, world.q_min + rng.random((15, 7)) * (world.q_max - world.q_min)])
    smallest = _smallest_pose_error(world, P[res.failed_index], seeds)
    assert smallest > 5e-4  # out of the tolerance: no solution there
    # and the error named is about that far (both are local searches of the same minimum:
    # measured 30.1 mm named, 30.9 mm by this search)
    assert abs(named - smallest) <= 0.1 * smallest, (named, smallest)
