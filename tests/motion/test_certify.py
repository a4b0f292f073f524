"""Tests of regrasp_exec.motion.certify: a certificate must be true.

* the batched kinematics is Pinocchio's, the reach bound is a true bound;
* the 5-D IK finds what forward kinematics reached;
* certified tasks built from a real plan (far away; tipped out of reach by a pivot; the
  closing line pointing at the robot) are confirmed by a denser, independent search:
  full 6-D TCP poses at every cell, every 5 degrees about the closing line, both flips,
  many random seeds (a batched solver of this file, and ``ik.solve_pose``), and the
  executive's own motion planner finds no motion;
* no shipped plan (all feasible) gets a certificate.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import yaml

from regrasp_exec.executive import RunOptions, run_plan
from regrasp_exec.kinematics.ik import IKSettings, reach_bound, solve_pose
from regrasp_exec.kinematics.robots import load_robot
from regrasp_exec.motion import certify
from regrasp_exec.plan.parse import parse_plan
from regrasp_exec.plan.screws import screw_displace

from ..conftest import REPO

PLANS = sorted((REPO / "plans").glob("*.yaml"))
BASE_PLAN = REPO / "plans" / "cheezit_pivot3.yaml"


# ----------------------------------------------------------------------------- helpers


def variant(pose=None, motions=None, grid=None, x=None):
    """cheezit_pivot3 with another pose / motions / grid: a Plan object."""
    data = yaml.safe_load(BASE_PLAN.read_text())
    if pose is not None:
        data["object"]["pose"] = pose
    if x is not None:
        data["object"]["pose"]["xyz"][0] = x
    if motions is not None:
        data["motions"] = motions
    if grid is not None:
        data["grid"] = grid
    return parse_plan(data, BASE_PLAN)


def stages_of(plan):
    """The grasp stages as the executive runs them, and the robot."""
    st = run_plan(plan, RunOptions(motion=False)).stages
    return st, load_robot(st.plan.robot, st.plan.robot_base.matrix())


def certify_stages(st, robot, **kw):
    g = st.plan.robot.gripper
    return certify.certify_task(
        robot, st.segments, st.candidates, st.regions, extents=st.obj.box.extents,
        max_opening=g.max_opening, **kw)


def region_cells(st, segment: int, robot) -> np.ndarray:
    """The cells a certificate of ``segment`` covers: its region, supported, holdable at some
    approach (the hand's vertices out of the box)."""
    g = st.plan.robot.gripper
    sel = st.regions[segment] & st.candidates.supported
    return np.flatnonzero(sel & certify.holdable_anywhere(
        robot, st.candidates, np.flatnonzero(sel), st.obj.box.extents, g.max_opening))


def line_poses(st, segment: int, fraction: float, cell: int, signs=(1.0, -1.0),
               step_deg: float = 5.0) -> np.ndarray:
    """Full TCP poses (T,4,4) holding ``cell`` at ``fraction`` of ``segment``: the approach every
    ``step_deg`` about the closing line, for each closing sign (flip) in ``signs``."""
    seg = st.segments[segment]
    oMobj = screw_displace(seg.screw, seg.start_pose, fraction)
    c = st.candidates.contacts_body[cell]
    y0 = (c[0] - c[1]) / np.linalg.norm(c[0] - c[1])
    z0 = np.cross(y0, np.eye(3)[int(np.argmin(np.abs(y0)))])
    z0 /= np.linalg.norm(z0)
    out = []
    for y in (s * y0 for s in signs):
        for t in np.deg2rad(np.arange(0.0, 360.0, step_deg)):
            z = np.cos(t) * z0 + np.sin(t) * np.cross(y, z0)
            M = np.eye(4)
            M[:3, 0], M[:3, 1], M[:3, 2], M[:3, 3] = np.cross(y, z), y, z, c.mean(axis=0)
            out.append(oMobj @ M)
    return np.array(out)


def cell_poses(st, cert, robot) -> np.ndarray:
    """Full TCP poses (T,4,4) at the certified sample: every cell of the region the hand can
    hold, the approach every 5 degrees about the closing line, both flips."""
    cells = region_cells(st, cert.segment, robot)
    assert len(cells) == cert.cells
    return np.concatenate([line_poses(st, cert.segment, cert.fraction, i) for i in cells])


def dense_pose_search(chain, targets: np.ndarray, n_seeds: int, seed: int = 123,
                      iterations: int = 100, stall: int = 10, chunk: int = 20000,
                      stop_at_first: bool = False):
    """Batched 6-D IK (this file's own damped least squares on the full pose error) from the
    home configuration and ``n_seeds`` random ones per target, joints clipped to the limits.
    An attempt whose error has not dropped by 5 % in ``stall`` iterations is abandoned.
    ``stop_at_first``: return at the first target found.

    Returns:
        ``(found (T,) bool, q (T,7) where found)``.
    """
    rng = np.random.default_rng(seed)
    lo, hi = chain.q_min, chain.q_max
    seeds = np.vstack([chain.q_home, lo + rng.random((n_seeds, 7)) * (hi - lo)])
    K, T = len(seeds), len(targets)
    found = np.zeros(T, dtype=bool)
    q_found = np.zeros((T, 7))
    per = max(1, chunk // K)
    for a in range(0, T, per):
        tg = np.repeat(targets[a:a + per], K, axis=0)
        owner = np.repeat(np.arange(a, a + len(tg) // K), K)
        q = np.tile(seeds, (len(tg) // K, 1))
        best = np.full(len(q), np.inf)
        since = np.zeros(len(q), dtype=int)
        for _ in range(iterations):
            R, p, origins, axes = certify.chain_fk(chain, q)
            e_p = tg[:, :3, 3] - p
            e_w = 0.5 * np.cross(R, tg[:, :3, :3], axis=1).sum(axis=2)
            cos = np.clip((np.einsum("bij,bij->b", R, tg[:, :3, :3]) - 1.0) / 2.0, -1.0, 1.0)
            pos, rot = np.linalg.norm(e_p, axis=1), np.arccos(cos)
            ok = (pos < certify.POS_TOL) & (rot < certify.AXIS_TOL)
            found[owner[ok]], q_found[owner[ok]] = True, q[ok]
            cost = pos + 0.1 * rot
            better = cost < 0.95 * best
            best, since = np.where(better, cost, best), np.where(better, 0, since + 1)
            keep = ~ok & ~found[owner] & (since < stall)
            if not keep.any() or (stop_at_first and found.any()):
                break
            q, tg, owner, best, since = q[keep], tg[keep], owner[keep], best[keep], since[keep]
            p, origins, axes, e_p, e_w = p[keep], origins[keep], axes[keep], e_p[keep], e_w[keep]
            J = np.concatenate([np.cross(axes, p[:, None] - origins), axes], axis=2)
            J = J.transpose(0, 2, 1)
            e = np.concatenate([e_p, e_w], axis=1)
            A = J @ J.transpose(0, 2, 1) + 1e-4 * np.eye(6)
            dq = np.einsum("bji,bj->bi", J, np.linalg.solve(A, e[:, :, None])[:, :, 0])
            dq *= np.minimum(1.0, 0.3 / np.abs(dq).max(axis=1, keepdims=True))
            q = np.clip(q + dq, lo, hi)
        if stop_at_first and found.any():
            break
    return found, q_found


def test_dense_pose_search_finds_reachable_poses(panda):
    """The confirming search is able to find a pose when there is one (else it proves nothing)."""
    chain = certify.arm_chain(panda)
    rng = np.random.default_rng(5)
    Q = panda.q_min + rng.random((30, 7)) * (panda.q_max - panda.q_min)
    targets = np.array([panda.tcp_pose(q) for q in Q])
    found, q = dense_pose_search(chain, targets, n_seeds=20)
    assert found.all()
    for T, qk in zip(targets, q):
        assert np.linalg.norm(panda.tcp_pose(qk)[:3, 3] - T[:3, 3]) < certify.POS_TOL


def assert_no_motion(st, robot, cert, n_seeds: int = 20):
    """The denser, independent confirmation of a certificate: 6-D poses at every cell, every
    5 degrees about the closing line and both flips, ``n_seeds`` + 1 starts each (72 x that
    many per cell and sign instead of the certificate's restarts + 1), then ``ik.solve_pose``
    with 200 random seeds at the cell nearest to the shoulder (two approaches per flip)."""
    targets = cell_poses(st, cert, robot)
    chain = certify.arm_chain(robot)
    found, q = dense_pose_search(chain, targets, n_seeds)
    for k in np.flatnonzero(found):  # a find would refute the certificate: show it with Pinocchio
        M = robot.tcp_pose(q[k])
        pytest.fail(f"pose {k} reached: error {np.linalg.norm(M[:3, 3] - targets[k][:3, 3]):.2e} m")
    k = int(np.argmin(np.linalg.norm(targets[:, :3, 3] - chain.shoulder, axis=1)))
    n = 360 // 5  # poses per flip; a cell's poses: n angles with flip +, then n with flip -
    first = k - k % (2 * n)
    settings = IKSettings(n_random_seeds=200)
    for T in targets[[first, first + n // 2, first + n, first + 3 * n // 2]]:
        assert not solve_pose(robot, T, settings=settings).ok
    return targets


# ----------------------------------------------------------------------------- kinematics


def test_chain_fk_is_pinocchios_also_with_a_moved_base(panda, panda_spec):
    rng = np.random.default_rng(0)
    oMbase = pin.SE3(pin.rpy.rpyToMatrix(0.1, -0.2, 0.7), np.array([0.3, -0.1, 0.05])).homogeneous
    for robot in (panda, load_robot(panda_spec, oMbase)):
        chain = certify.arm_chain(robot)
        Q = robot.q_min + rng.random((50, 7)) * (robot.q_max - robot.q_min)
        R, p, _, _ = certify.chain_fk(chain, Q)
        for k, q in enumerate(Q):
            M = robot.tcp_pose(q)
            assert np.allclose(R[k], M[:3, :3], atol=1e-12)
            assert np.allclose(p[k], M[:3, 3], atol=1e-12)


def test_reach_bound_is_iks_and_true(panda):
    chain = certify.arm_chain(panda)
    point, radius = reach_bound(panda)
    assert np.allclose(chain.shoulder, point) and chain.reach == pytest.approx(radius, abs=1e-12)
    rng = np.random.default_rng(1)
    Q = panda.q_min + rng.random((20000, 7)) * (panda.q_max - panda.q_min)
    Q[:, 3] = panda.q_max[3]  # the elbow as straight as it goes: the far end of the workspace
    _, p, _, _ = certify.chain_fk(chain, Q)
    dist = np.linalg.norm(p - chain.shoulder, axis=1)
    assert dist.max() <= chain.reach
    assert dist.max() > 0.8 * chain.reach  # the bound is not vacuous


def test_5d_ik_finds_what_forward_kinematics_reached(panda):
    chain = certify.arm_chain(panda)
    rng = np.random.default_rng(2)
    Q = panda.q_min + rng.random((40, 7)) * (panda.q_max - panda.q_min)
    for q_true in Q:
        M = panda.tcp_pose(q_true)
        sign = rng.choice([-1.0, 1.0])  # the other sign of the closing line: found with both_signs
        sol = certify.solve_axis(chain, M[:3, 3], sign * M[:3, 1], restarts=16, both_signs=True)
        assert sol.ok and sol.pos_error < certify.POS_TOL and sol.axis_error < certify.AXIS_TOL
        assert np.all(sol.q >= panda.q_min) and np.all(sol.q <= panda.q_max)
        F = panda.tcp_pose(sol.q)  # checked with Pinocchio, not with the solver's kinematics
        assert np.linalg.norm(F[:3, 3] - M[:3, 3]) < certify.POS_TOL
        assert abs(F[:3, 1] @ M[:3, 1]) > np.cos(certify.AXIS_TOL)


def test_5d_ik_rejects_a_target_beyond_reach(panda):
    chain = certify.arm_chain(panda)
    p = chain.shoulder + np.array([chain.reach + 0.03, 0.0, 0.0])
    sol = certify.solve_axis(chain, p, [0.0, 0.0, 1.0], restarts=16, both_signs=True)
    assert not sol.ok and sol.pos_error > 0.025


def test_the_certificates_drop_no_cell_by_the_finger_depth_rule(panda, tmp_path):
    """Issue 26's CheezIt witness grasp (contacts (0.435, +-0.03, 0.065), approach 50 deg
    from straight down) clears the box by coal with this file's own placement of the hand,
    yet its contacts are 15 mm below the nearest face: with the fingers' depth set to 5 mm
    the bounding-box rule (``reachable_by_fingers``, ``graspable_mask``) drops the cell at
    every start pose (the certificates used to). The certificates' cell filters
    (certify_task's, graspability's) keep it."""
    import dataclasses

    import coal

    from regrasp_exec.executive.grasp_stages import grasp_stages
    from regrasp_exec.grasps.grasp_poses import graspable_mask, reachable_by_fingers
    from regrasp_exec.metric.regions import positive_cells
    from regrasp_exec.motion import certificates
    from regrasp_exec.plan.parse import load_plan

    from ..grasps.test_free_angle import CHEEZIT_XXY, _hand_geometries, _tcp

    p = tmp_path / "xxy.yaml"
    p.write_text(yaml.safe_dump(CHEEZIT_XXY))
    st = grasp_stages(load_plan(p), RunOptions(), {})
    robot = st.plan.robot
    st = dataclasses.replace(st, plan=dataclasses.replace(st.plan, robot=dataclasses.replace(
        robot, gripper=dataclasses.replace(robot.gripper, finger_depth=0.005))))
    c, ext, g = st.candidates, st.obj.box.extents, st.plan.robot.gripper
    mid = np.asarray(c.contacts_body).mean(axis=1)
    k = int(np.flatnonzero(np.all(np.abs(mid - [-0.065, 0.0, -0.04]) < 1e-6, axis=1)
                           & (np.asarray(c.axis) == 1))[0])
    # the witness: hand (not the fingers, which touch) apart from the box; every mesh of
    # the hand and fingers 3 mm above the table (a 1.6 x 1.6 m slab under z = 0)
    theta = np.arctan2(-0.643, 0.766) % (2 * np.pi)  # z_tcp = (0.766, 0, -0.643)
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    table = coal.Transform3s(np.eye(3), np.array([0.3, 0.0, -0.05]))
    clear = []
    for sign in (1.0, -1.0):
        M = st.segments[0].start_pose @ _tcp(c, k, sign, theta)
        d_box, d_table = np.inf, np.inf
        for geo, tMg, on_tcp in _hand_geometries(panda, float(c.width[k])):
            G = M @ tMg
            tf = coal.Transform3s(G[:3, :3].copy(), G[:3, 3].copy())
            if on_tcp:
                res.clear()
                d_box = min(d_box, coal.distance(geo, tf, coal.Box(*ext), coal.Transform3s(
                    st.segments[0].start_pose[:3, :3].copy(),
                    st.segments[0].start_pose[:3, 3].copy()), req, res))
            res.clear()
            d_table = min(d_table, coal.distance(geo, tf, coal.Box(1.6, 1.6, 0.1), table, req,
                                                 res))
        clear.append(d_box > 0.0 and d_table > 0.003)
    assert any(clear)
    starts = np.stack([s.start_pose for s in st.segments])
    useful = positive_cells(st.metric.eta, st.candidates.supported)
    assert useful[0, k]
    # the old rule: the cell dropped, and no useful cell of segment 0 left
    assert not reachable_by_fingers(c, ext, g.finger_depth, g.max_opening)[k]
    old = graspable_mask(c, starts, ext, st.obj.table_height, g.finger_depth, g.max_opening,
                         physical_only=True, continuous=True)
    assert not old[:, k].any()
    # the certificates' filters keep it, and certify nothing on it
    chk = certify._Checker(panda, st.segments, c, useful, ext, g.max_opening, 16, 0)
    assert chk.cells[0, k]
    ctx = certificates._context(st)
    assert ctx.holdable()[k]
    assert certificates.graspability_certificate(st, ctx) is None


# ----------------------------------------------------------------------------- certified tasks


def test_far_away_task_is_certified_and_no_pose_is_reachable():
    """The object at x = 1.2 m: every TCP point is beyond the (true, see above) reach bound."""
    st, robot = stages_of(variant(x=1.2))
    cert = certify_stages(st, robot)
    assert cert is not None and cert.kind == "unreachable" and cert.segment == 0
    assert cert.restarts == 0 and "farther from the shoulder than the arm's reach" in cert.text
    targets = cell_poses(st, cert, robot)
    chain = certify.arm_chain(robot)
    assert np.all(np.linalg.norm(targets[:, :3, 3] - chain.shoulder, axis=1) > chain.reach)
    settings = IKSettings(n_random_seeds=200)
    for T in targets[:: len(targets) // 50]:
        assert not solve_pose(robot, T, settings=settings).ok
    assert not run_plan(st.plan, RunOptions()).feasible


def test_pivot_that_tips_the_grasp_out_of_reach_is_certified_and_has_no_motion():
    """Reachable at the start; tipped away about its far edge, no grasp of the region can follow."""
    plan = variant(pose={"xyz": [0.78, 0.0, 0.105], "rpy_deg": [0, 0, 90]},
                   motions=[{"pivot": {"edge": "+x", "angle_deg": 90}}], grid=0.03)
    st, robot = stages_of(plan)
    cert = certify_stages(st, robot)
    assert cert is not None and cert.kind == "unreachable"
    assert cert.segment == 0 and 0.0 < cert.fraction
    assert f"at {cert.fraction * 100:.0f}% of segment 0 (pivot)" in cert.text
    assert certify_stages(st, robot, hint=(0, 0.0), samples_per_segment=2).fraction == 1.0
    assert certify_stages(st, robot, hint=(0, 0.9)).fraction == 0.9  # the hint is checked first
    with pytest.raises(ValueError, match="hint"):
        certify_stages(st, robot, hint=(1, 0.5))
    # the start is reachable: the certificate is about the pivot, not about the place
    g = st.plan.robot.gripper
    chk = certify._Checker(robot, st.segments, st.candidates, st.regions, st.obj.box.extents,
                           g.max_opening, 16, 0)
    assert chk.sample(0, 0.0) is None
    assert_no_motion(st, robot, cert)
    assert not run_plan(st.plan, RunOptions()).feasible


def test_closing_line_toward_the_robot_out_of_reach_is_certified_and_has_no_motion():
    """At x = 0.85 m every cell is inside the reach sphere, but with the closing line pointing at
    the robot the hand cannot come from the robot's side: only the IK certifies it."""
    st, robot = stages_of(variant(x=0.85, grid=0.03))
    cert = certify_stages(st, robot)
    assert cert is not None and cert.kind == "unreachable" and cert.restarts == 16
    assert "farther" not in cert.text  # nothing dismissed by the sphere
    assert_no_motion(st, robot, cert)
    assert not run_plan(st.plan, RunOptions()).feasible


def test_slide_along_the_edge_of_the_workspace_no_cell_held_throughout():
    """The box slides 0.6 m along y at x = 0.8 m: at every sample some cell is reachable (the end
    of the box nearer the robot), but not the same one; no grasp can follow the slide."""
    plan = variant(pose={"xyz": [0.8, -0.3, 0.105], "rpy_deg": [0, 0, 90]},
                   motions=[{"slide": {"direction": [0, 1, 0], "distance": 0.6}}], grid=0.03)
    st, robot = stages_of(plan)
    cert = certify_stages(st, robot)
    assert cert is not None and cert.kind == "unreachable_throughout" and cert.segment == 0
    assert "0%, 25%, 50%, 75%, 100%" in cert.text
    g = st.plan.robot.gripper
    chk = certify._Checker(robot, st.segments, st.candidates, st.regions, st.obj.box.extents,
                           g.max_opening, 16, 0)
    fractions = np.linspace(0.0, 1.0, 5)
    assert all(chk.sample(0, f) is None for f in fractions)  # each sample alone is feasible
    # dense confirmation: every cell and flip has a sample where no pose is reached
    chain = certify.arm_chain(robot)
    cells = region_cells(st, 0, robot)
    assert len(cells) == cert.cells
    for cell in cells:
        for sign in (1.0, -1.0):
            assert any(not dense_pose_search(chain, line_poses(st, 0, f, cell, (sign,)), 20,
                                             stop_at_first=True)[0].any()
                       for f in fractions), (cell, sign)
    assert not run_plan(st.plan, RunOptions()).feasible


def test_empty_region_and_unreachable_fingers_are_certified_without_kinematics(panda):
    st, robot = stages_of(variant())
    regions = st.regions.copy()
    regions[1] = False
    g = st.plan.robot.gripper
    kw = dict(extents=st.obj.box.extents, max_opening=g.max_opening)
    cert = certify.certify_task(robot, st.segments, st.candidates, regions, **kw)
    assert (cert.kind, cert.segment, cert.restarts) == ("no_region", 1, 0)
    assert "empty grasping region" in cert.text
    kw["max_opening"] = 0.001  # every cell wider than the opening
    cert = certify.certify_task(robot, st.segments, st.candidates, st.regions, **kw)
    assert (cert.kind, cert.segment) == ("fingers", 0)
    assert f"none of the {int(st.regions[0].sum())} cells" in cert.text


# ------------------------------------------------------------------------ no false certificates


@pytest.mark.parametrize("path", PLANS, ids=[p.stem for p in PLANS])
def test_no_shipped_plan_is_certified(path):
    st, robot = stages_of(path)
    assert certify_stages(st, robot, samples_per_segment=3) is None


def test_certificate_is_deterministic():
    st, robot = stages_of(variant(x=0.85, grid=0.03))
    a, b = certify_stages(st, robot), certify_stages(st, robot)
    assert a == b
