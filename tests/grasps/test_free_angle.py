"""The approach angle about the closing line as a continuum (grasps/free_angle.py), checked
with Pinocchio and coal directly: their own placements of the hand, their own IK."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

from ..kinematics.test_wrist_reach import _farthest

CHEEZIT_XXY = {
    "name": "cheezit-xxy", "robot": "panda",
    "object": {"shape": "box", "size": [0.16, 0.06, 0.21], "mass": 0.411,
               "pose": {"xyz": [0.5, 0.0, 0.105], "rpy_deg": [0, 0, 0]}},
    "environment": {"table_height": 0.0},
    "motions": [{"pivot": {"edge": "+x", "angle_deg": 90}},
                {"pivot": {"edge": "+x", "angle_deg": 90}},
                {"pivot": {"edge": "+y", "angle_deg": 90}}]}


@pytest.fixture(scope="module")
def xxy_stages(tmp_path_factory):
    import yaml

    from regrasp_exec.executive import RunOptions
    from regrasp_exec.executive.grasp_stages import grasp_stages
    from regrasp_exec.plan.parse import load_plan

    p = tmp_path_factory.mktemp("xxy") / "cheezit_xxy.yaml"
    p.write_text(yaml.safe_dump(CHEEZIT_XXY))
    return grasp_stages(load_plan(p), RunOptions(), {})


def _hand_geometries(robot, opening):
    """(coal geometry, tcpMg 4x4) of every collision geometry on the last joint or a finger,
    placed by Pinocchio here (not by the project's hand_check)."""
    model, cm = robot.model, robot.collision_model
    data, gdata = model.createData(), pin.GeometryData(cm)
    q = pin.neutral(model)
    q[:7] = robot.spec.q_home
    for name in robot.spec.finger_joints:
        jid = model.getJointId(name)
        q[model.joints[jid].idx_q] = opening / 2
    pin.forwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, cm, gdata)
    tcp_joint = model.frames[robot.tcp_frame_id].parentJoint
    tcpMo = pin.updateFramePlacement(model, data, robot.tcp_frame_id).inverse()
    out = []
    for k, go in enumerate(cm.geometryObjects):
        j = go.parentJoint
        if j == tcp_joint or (j > 0 and model.parents[j] == tcp_joint):
            out.append((go.geometry, (tcpMo * gdata.oMg[k]).homogeneous, j == tcp_joint))
    return out


def _tcp(c, cell, sign, theta):
    """objMtcp of contact pair ``cell`` at approach angle ``theta`` (written out here)."""
    contacts = np.asarray(c.contacts_body)[cell]
    a = int(c.axis[cell])
    b, cc = (1, 2) if a == 0 else ((0, 2) if a == 1 else (0, 1))
    z = np.zeros(3)
    z[b], z[cc] = np.cos(theta), np.sin(theta)
    y = sign * (contacts[0] - contacts[1]) / np.linalg.norm(contacts[0] - contacts[1])
    M = np.eye(4)
    M[:3, 0], M[:3, 1], M[:3, 2], M[:3, 3] = np.cross(y, z), y, z, contacts.mean(axis=0)
    return M


def test_a_bin_ruled_out_by_the_object_collides_at_every_angle_of_it(panda, xxy_stages):
    """palm_admissible rules a bin out only when the hand is in the object's box at every
    angle of the bin: coal finds a collision at angles drawn anywhere in such bins."""
    from regrasp_exec.grasps.free_angle import palm_admissible

    st = xxy_stages
    c = st.candidates
    rng = np.random.default_rng(5)
    cells = rng.choice(np.flatnonzero(np.asarray(c.width) <= 0.08), 12, replace=False)
    step = 10.0
    adm = palm_admissible(c, cells, st.obj.box.extents, panda, step_deg=step)
    out = np.argwhere(~adm)
    assert 0 < len(out) < adm.size  # some bins ruled out, not all
    box = coal.Box(*np.asarray(st.obj.box.extents, dtype=float))
    geoms = {}
    req, res = coal.CollisionRequest(), coal.CollisionResult()
    for r, s, k in out[rng.choice(len(out), min(40, len(out)), replace=False)]:
        w = float(c.width[cells[r]])
        hand = geoms.setdefault(w, _hand_geometries(panda, w))
        theta = np.radians(step * k + rng.uniform(-step / 2, step / 2))
        M = _tcp(c, cells[r], (1.0, -1.0)[s], theta)
        hit = False
        for g, tcpMg, _ in hand:
            oMg = M @ tcpMg
            res.clear()
            hit |= coal.collide(g, coal.Transform3s(oMg[:3, :3], oMg[:3, 3]), box,
                                coal.Transform3s(), req, res) > 0
        assert hit, (cells[r], s, np.degrees(theta))


def test_a_bin_ruled_out_by_the_table_is_in_the_table_at_every_angle_of_it(panda, xxy_stages):
    """table_admissible rules a bin out only when some point of the hand is in the table box
    (its top raised by the margin) at every angle of it: coal finds the hand's or a
    finger's mesh within the margin of the table box at angles drawn anywhere in such
    bins, with the object tipped onto its edge (the end of segment 0's pivot)."""
    from regrasp_exec.grasps.free_angle import TableBox, table_admissible

    st = xxy_stages
    c = st.candidates
    oMobj = st.segments[0].end_pose
    rng = np.random.default_rng(8)
    low = np.flatnonzero((np.asarray(c.width) <= 0.08)
                         & ((np.asarray(c.contacts_body).mean(axis=1) @ oMobj[:3, :3].T
                             + oMobj[:3, 3])[:, 2] < 0.06))
    cells = rng.choice(low, 12, replace=False)
    step, margin = 10.0, 0.003
    table = TableBox((0.3, 0.0, -0.05), (0.8, 0.8, 0.05))
    adm = table_admissible(c, cells, oMobj, panda, table, margin, step_deg=step)
    out = np.argwhere(~adm)
    assert 0 < len(out) < adm.size
    slab = coal.Box(1.6, 1.6, 0.1)
    tf = coal.Transform3s(np.eye(3), np.array([0.3, 0.0, -0.05]))
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    geoms = {}
    for r, s, k in out[rng.choice(len(out), min(40, len(out)), replace=False)]:
        w = float(c.width[cells[r]])
        hand = geoms.setdefault(w, _hand_geometries(panda, w))
        theta = np.radians(step * k + rng.uniform(-step / 2, step / 2))
        M = oMobj @ _tcp(c, cells[r], (1.0, -1.0)[s], theta)
        d = np.inf
        for g, tcpMg, _ in hand:
            oMg = M @ tcpMg
            res.clear()
            d = min(d, coal.distance(g, coal.Transform3s(oMg[:3, :3], oMg[:3, 3]), slab, tf,
                                     req, res))
        assert d < margin, (cells[r], s, np.degrees(theta), d)


def test_a_bin_ruled_out_by_the_reach_puts_the_last_joint_out_of_reach(panda):
    """wrist_admissible rules a bin out only when, at angles anywhere in the bin, the last
    joint's origin (placed here from Pinocchio's TCP frame placement) is farther from the
    first joint than Pinocchio puts it at any configuration found within the limits (random
    ones polished by scipy: tests/kinematics/test_wrist_reach.py), or every place of joint
    6's origin about the last joint's axis (Pinocchio's, the last joint turned through a
    full turn) is farther than Pinocchio ever puts joint 6; and a bin holding a
    configuration's own TCP orientation (Pinocchio's FK) is never ruled out."""
    from regrasp_exec.grasps.free_angle import wrist_admissible
    from regrasp_exec.kinematics.axis_ik import arm_chain

    model = panda.model
    jids = [model.getJointId(n) for n in panda.arm_joint_names]
    reach7 = _farthest(panda)  # Pinocchio's farthest last-joint origin within the limits
    reach6 = _farthest(panda, joint=5)  # and joint 6's
    # joint 6's origin in the TCP frame as the last joint turns (Pinocchio's FK)
    data = model.createData()
    ring = []
    for q7 in np.linspace(-np.pi, np.pi, 720, endpoint=False):
        q = pin.neutral(model)
        q[:7] = panda.spec.q_home
        q[6] = q7
        pin.framesForwardKinematics(model, data, q)
        ring.append(data.oMf[panda.tcp_frame_id].actInv(data.oMi[jids[5]].translation))
    ring = np.array(ring)
    shoulder = np.array(model.jointPlacements[jids[0]].translation)
    j7Mtcp = model.frames[panda.tcp_frame_id].placement.homogeneous
    rng = np.random.default_rng(3)
    n, step = 60, 5.0
    # targets: TCP points 0.6-1.1 m from the shoulder, random closing lines
    d = rng.normal(size=(n, 3))
    P = shoulder + d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(0.6, 1.1, (n, 1))
    U = rng.normal(size=(n, 3))
    U /= np.linalg.norm(U, axis=1, keepdims=True)
    Eb = np.cross(U, rng.normal(size=(n, 3)))
    Eb /= np.linalg.norm(Eb, axis=1, keepdims=True)
    Ec = np.cross(U, Eb)
    adm = wrist_admissible(arm_chain(panda), P, U, Eb, Ec, step)
    out = np.argwhere(~adm)
    assert 0 < len(out) < adm.size
    # some ruled out within the triangle inequality's bound of the joint offsets (0.879 m):
    # the tighter bound at work
    triangle = sum(np.linalg.norm(model.jointPlacements[j].translation) for j in jids[1:])
    near = 0
    for r, k in out[rng.choice(len(out), 50, replace=False)]:
        t = np.radians(step * k + rng.uniform(-step / 2, step / 2))
        z = np.cos(t) * Eb[r] + np.sin(t) * Ec[r]
        M = np.eye(4)
        M[:3, 0], M[:3, 1], M[:3, 2], M[:3, 3] = np.cross(U[r], z), U[r], z, P[r]
        o7 = (M @ np.linalg.inv(j7Mtcp))[:3, 3]
        o6 = ring @ M[:3, :3].T + M[:3, 3]
        assert (np.linalg.norm(o7 - shoulder) > reach7
                or np.linalg.norm(o6 - shoulder, axis=1).min() > reach6 + 1e-4)
        near += bool(np.linalg.norm(o7 - shoulder) < triangle)
    assert near
    lo, hi = panda.q_min, panda.q_max
    qs = lo + rng.random((40, 7)) * (hi - lo)
    T = np.array([panda.tcp_pose(q) for q in qs])
    z = T[:, :3, 2]
    adm = wrist_admissible(arm_chain(panda), T[:, :3, 3], T[:, :3, 1], z, np.cross(T[:, :3, 1], z),
                           step)
    assert adm[:, 0].all()  # theta = 0 is the configuration's own approach


def test_the_table_box_comes_from_the_collision_scene(panda):
    """The certificate's table is the scene's (a table moved in the scene moves it)."""
    from regrasp_exec.collision.collision_scene import build_scene
    from regrasp_exec.motion.certificates import scene_table_box
    from regrasp_exec.plan.screws import box_vertices

    corners = box_vertices(np.eye(4), [0.1, 0.1, 0.1])
    t = scene_table_box(build_scene(panda, 0.0, corners))
    assert np.allclose(t.center, [0.3, 0.0, -0.05]) and np.allclose(t.half, [0.8, 0.8, 0.05])
    t = scene_table_box(build_scene(panda, 0.02, corners, table_size=(1.0, 0.5, 0.2),
                                    table_center_xy=(0.4, 0.1)))
    assert np.allclose(t.center, [0.4, 0.1, -0.08]) and np.allclose(t.half, [0.5, 0.25, 0.1])


def test_the_free_angle_ik_lands_in_an_admissible_bin(panda):
    """Targets made from configurations within the limits (Pinocchio's FK): with half the
    bins admissible, the solver converges for most, always at an admissible angle, with
    the TCP and the closing axis where asked (checked with Pinocchio)."""
    from regrasp_exec.grasps.angle_bins import bin_angles
    from regrasp_exec.grasps.free_angle import solve_free_angle
    from regrasp_exec.kinematics.axis_ik import arm_chain

    chain = arm_chain(panda)
    rng = np.random.default_rng(2)
    lo, hi = panda.q_min, panda.q_max
    qs = lo + 0.1 * (hi - lo) + rng.random((40, 7)) * 0.8 * (hi - lo)
    M = np.array([panda.tcp_pose(q) for q in qs])
    p, u = M[:, :3, 3], M[:, :3, 1]
    # e_b, e_c: an orthonormal pair perpendicular to u, turned by a random angle
    eb = np.cross(u, rng.normal(size=(40, 3)))
    eb /= np.linalg.norm(eb, axis=1, keepdims=True)
    ec = np.cross(u, eb)
    step = 5.0
    K = len(bin_angles(step))
    adm = rng.random((40, K)) < 0.5
    starts = np.vstack([panda.spec.q_home, lo + 0.02 + rng.random((7, 7)) * (hi - lo - 0.04)])
    Q0 = np.repeat(starts, 40, axis=0)
    rows = np.tile(np.arange(40), len(starts))
    q, pos, rot, conv, near = solve_free_angle(chain, p[rows], u[rows], eb[rows], ec[rows],
                                               adm[rows], Q0, step, groups=rows)
    got = np.zeros(40, dtype=bool)
    for k in np.flatnonzero(conv):
        T = panda.tcp_pose(q[k])
        r = rows[k]
        assert np.linalg.norm(T[:3, 3] - p[r]) < 1e-3
        assert np.arccos(np.clip(T[:3, 1] @ u[r], -1, 1)) < 0.01
        theta = np.arctan2(T[:3, 2] @ ec[r], T[:3, 2] @ eb[r]) % (2 * np.pi)
        assert adm[r, int(np.round(theta / np.radians(step))) % K], np.degrees(theta)
        got[r] = True
    assert got.mean() >= 0.7, got.mean()


def _pin_pose_error(robot, q, M):
    """Position (m) and rotation (rad) error of the TCP at ``q`` from ``M``, by Pinocchio."""
    model = robot.model
    data = model.createData()
    qq = pin.neutral(model)
    qq[:7] = q
    pin.forwardKinematics(model, data, qq)
    cur = pin.updateFramePlacement(model, data, robot.tcp_frame_id)
    err = pin.log6(cur.actInv(pin.SE3(M[:3, :3], M[:3, 3]))).vector
    return float(np.linalg.norm(cur.translation - M[:3, 3])), float(np.linalg.norm(err[3:]))


def test_the_witness_grasp_of_segment_0_is_found_and_holds(panda, xxy_stages):
    """The issue's CheezIt task (pivots about +x, +x, +y): the grasps that follow segment 0
    lie between the 15 deg samples. The free-angle search finds some, each at one fixed
    angle; its configurations, checked with Pinocchio's FK, are within the joint limits and
    put the TCP on the grasp at every 10 % of the segment, with the hand
    (coal, placed here) 3 mm clear of the table box and the hand and the last link clear of
    the object (the fingers touch it)."""
    from regrasp_exec.collision.collision_scene import build_scene
    from regrasp_exec.grasps.free_angle import free_angle_leads
    from regrasp_exec.motion.certificates import scene_table_box
    from regrasp_exec.plan.screws import box_vertices, screw_displace

    st = xxy_stages
    ext = st.obj.box.extents
    table = scene_table_box(build_scene(panda, 0.0, box_vertices(np.eye(4), ext)))
    cells = np.flatnonzero(np.asarray(st.candidates.width) <= 0.08)
    # the cells near the -x face, low (the witness: body (-0.065, +-0.03, -0.04))
    mid = np.asarray(st.candidates.contacts_body).mean(axis=1)
    cells = cells[(mid[cells, 0] < -0.05) & (mid[cells, 2] < 0.0)]
    leads = free_angle_leads(panda, st.segments, (0,), st.candidates, cells, ext, table,
                             0.003, want=2)
    assert len(leads.cells) >= 1
    seg = st.segments[0]
    box = coal.Box(*np.asarray(ext, dtype=float))
    tbox = coal.Box(1.6, 1.6, 0.1)
    t_tf = coal.Transform3s(np.eye(3), np.array([0.3, 0.0, -0.05]))
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    lo, hi = np.asarray(panda.q_min), np.asarray(panda.q_max)
    for M, cell, q_along in zip(leads.objMtcp, leads.cells, leads.q_along):
        hand = _hand_geometries(panda, float(st.candidates.width[cell]))
        assert len(q_along) == 11
        for f, q in zip(np.linspace(0.0, 1.0, 11), q_along):
            oMobj = screw_displace(seg.screw, seg.start_pose, f)
            oMtcp = oMobj @ M
            assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)
            e_p, e_r = _pin_pose_error(panda, q, oMtcp)
            assert e_p < 1e-3 and e_r < 0.01, (cell, f, e_p, e_r)
            o_tf = coal.Transform3s(oMobj[:3, :3], oMobj[:3, 3])
            for g, tcpMg, rigid in hand:
                oMg = oMtcp @ tcpMg
                g_tf = coal.Transform3s(oMg[:3, :3], oMg[:3, 3])
                res.clear()
                assert coal.distance(g, g_tf, tbox, t_tf, req, res) >= 0.003 - 1e-4
                if rigid:
                    res.clear()
                    assert coal.distance(g, g_tf, box, o_tf, req, res) > 0.0
