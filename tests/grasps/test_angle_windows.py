"""The approach angle held fixed in windows (grasps/angle_windows.py, grasps/window_bounds.py),
checked with Pinocchio and coal directly: their own placements of the hand and the arm."""

from __future__ import annotations

from types import SimpleNamespace

import coal
import numpy as np
import pinocchio as pin

from .test_free_angle import _hand_geometries, _tcp, xxy_stages  # noqa: F401 (fixture)


def test_a_window_ruled_out_by_the_palm_collides_at_every_angle_of_it(panda, xxy_stages):  # noqa: F811
    """palm_in_box rules a window out only when the palm (the meshes on the last joint,
    placed here by Pinocchio) is in the object's box at every angle of it: coal finds a
    collision at angles drawn anywhere in such windows; some windows are not ruled out."""
    from regrasp_exec.grasps.window_bounds import palm_in_box

    st = xxy_stages
    c = st.candidates
    rng = np.random.default_rng(4)
    cells = rng.choice(np.flatnonzero(np.asarray(c.width) <= 0.08), 60)
    signs = rng.choice([1.0, -1.0], 60)
    half = np.radians(1.25)
    angles = rng.uniform(0, 2 * np.pi, 60)
    out = palm_in_box(panda, c, cells, signs, angles, half, st.obj.box.extents)
    assert 0 < out.sum() < len(out), out.sum()
    box = coal.Box(*np.asarray(st.obj.box.extents, dtype=float))
    req, res = coal.CollisionRequest(), coal.CollisionResult()
    for k in np.flatnonzero(out):
        palm = [(g, M) for g, M, on_joint in _hand_geometries(panda, float(c.width[cells[k]]))
                if on_joint]
        for t in angles[k] + rng.uniform(-half, half, 4):
            M = _tcp(c, cells[k], signs[k], t)
            hit = False
            for g, tcpMg in palm:
                oMg = M @ tcpMg
                res.clear()
                hit |= coal.collide(g, coal.Transform3s(oMg[:3, :3], oMg[:3, 3]), box,
                                    coal.Transform3s(), req, res) > 0
            assert hit, (cells[k], signs[k], np.degrees(t))


def test_a_window_ruled_out_by_the_table_is_in_the_table_at_every_angle_of_it(panda, xxy_stages):  # noqa: F811
    """table_in_window rules a window out only when some mesh of the hand (placed here) is
    within the margin of the table box at every angle of it, with the object tipped onto its
    edge (the end of segment 0's pivot)."""
    from regrasp_exec.grasps.free_angle import TableBox
    from regrasp_exec.grasps.window_bounds import table_in_window

    st = xxy_stages
    c = st.candidates
    oMobj = st.segments[0].end_pose
    rng = np.random.default_rng(9)
    low = np.flatnonzero((np.asarray(c.width) <= 0.08)
                         & ((np.asarray(c.contacts_body).mean(axis=1) @ oMobj[:3, :3].T
                             + oMobj[:3, 3])[:, 2] < 0.06))
    n = 80
    cells, signs = rng.choice(low, n), rng.choice([1.0, -1.0], n)
    angles, half, margin = rng.uniform(0, 2 * np.pi, n), np.radians(1.25), 0.003
    table = TableBox((0.3, 0.0, -0.05), (0.8, 0.8, 0.05))
    out = table_in_window(panda, c, cells, signs, angles, half, oMobj[None], table, margin)
    assert 0 < out.sum() < n, out.sum()
    slab = coal.Box(1.6, 1.6, 0.1)
    tf = coal.Transform3s(np.eye(3), np.array([0.3, 0.0, -0.05]))
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    for k in np.flatnonzero(out):
        hand = _hand_geometries(panda, float(c.width[cells[k]]))
        for t in angles[k] + rng.uniform(-half, half, 4):
            M = oMobj @ _tcp(c, cells[k], signs[k], t)
            d = np.inf
            for g, tcpMg, _ in hand:
                oMg = M @ tcpMg
                res.clear()
                d = min(d, coal.distance(g, coal.Transform3s(oMg[:3, :3], oMg[:3, 3]), slab,
                                         tf, req, res))
            assert d < margin, (cells[k], signs[k], np.degrees(t), d)


def _planted(panda, q_star, k: int, step_deg: float, outside: float):
    """A contact pair and object pose whose grasp at approach angle ``theta*`` is the TCP of
    ``q_star`` (Pinocchio's FK), with ``theta*`` ``outside`` rad beyond the upper edge of
    bin ``k``: ``(pairs, oMobj)``."""
    model, data = panda.model, panda.model.createData()
    q = pin.neutral(model)
    q[:7] = q_star
    pin.framesForwardKinematics(model, data, q)
    oMtcp = data.oMf[panda.tcp_frame_id].homogeneous
    y, z = oMtcp[:3, 1], oMtcp[:3, 2]
    theta = np.radians(step_deg * k + step_deg / 2) + outside
    v = np.cross(y, z)
    e1 = np.cos(theta) * z - np.sin(theta) * v
    e2 = np.cross(y, e1)
    oMobj = np.eye(4)
    oMobj[:3, 0], oMobj[:3, 1], oMobj[:3, 2], oMobj[:3, 3] = y, e1, e2, oMtcp[:3, 3]
    pairs = SimpleNamespace(contacts_body=np.array([[[0.03, 0, 0], [-0.03, 0, 0]]]),
                            axis=np.array([0]), width=np.array([0.06]))
    return pairs, oMobj


def test_a_near_miss_is_polished_into_a_witness(panda, monkeypatch):
    """A planted grasp: the TCP of a configuration (Pinocchio), its approach angle 0.005 rad
    beyond the window (a near miss within 0.01 rad). With no iterations but the polish, the
    start at that configuration ends near; polished, it converges inside the window (a
    witness: ``exact``), and Pinocchio puts the TCP on the contacts' midpoint with the
    angle in the window. Unpolished it stays undecided (alive, not exact); 0.02 rad beyond
    (outside the margin) it is not a near miss."""
    from regrasp_exec.grasps import free_angle
    from regrasp_exec.grasps.free_angle import TableBox, follow_free_angle

    monkeypatch.setattr(free_angle, "PROBE_ITERATIONS", 0)
    monkeypatch.setattr(free_angle, "ITERATIONS", 0)
    q_star = np.array([0.3, 0.4, -0.2, -1.9, 0.3, 2.2, 0.5])
    step, k = 2.5, 20
    table = TableBox((0.3, 0.0, -0.05), (0.8, 0.8, 0.05))

    def run(outside, polish):
        pairs, oMobj = _planted(panda, q_star, k, step, outside)
        mask = np.zeros((1, 2, 144), dtype=bool)
        mask[0, 0, k] = True
        hints = np.tile(q_star, (2, 1, 1))
        return follow_free_angle(panda, oMobj[None], pairs, [0], (0.06, 0.1, 0.1), table,
                                 0.003, step_deg=step, restarts=0, palm=mask, bounds=False,
                                 near=(1e-3, 0.01), polish=polish, hints=hints), pairs, oMobj

    ff, pairs, oMobj = run(0.005, 400)
    assert ff.alive[0] and ff.exact[0]
    theta = ff.angles[0, 0]
    assert abs(np.degrees(theta) - step * k) <= step / 2 + 1e-6
    model, data = panda.model, panda.model.createData()
    q = pin.neutral(model)
    q[:7] = ff.q[0, 0]
    pin.framesForwardKinematics(model, data, q)
    assert np.linalg.norm(data.oMf[panda.tcp_frame_id].translation - oMobj[:3, 3]) < 1e-3
    assert np.all(ff.q[0, 0] >= panda.q_min - 1e-9) and np.all(ff.q[0, 0] <= panda.q_max + 1e-9)
    ff, _, _ = run(0.005, 0)
    assert ff.alive[0] and not ff.exact[0]
    ff, _, _ = run(0.02, 0)
    assert not ff.alive[0]


def _windows_of_planted(panda, q_star, shift=(0.0, 0.0, 0.0), hint=True):
    """The windows (:func:`angle_windows.follow_windows`) of one planted target: the grasp
    at the centre of bin 21 of 2.5 deg is the TCP of ``q_star`` (Pinocchio), the object
    moved by ``shift`` (m, world); the free follow's bins 20..22 left (one 7.5 deg window),
    ``q_star`` its solution (the window's start) when ``hint``. A thin box (the palm clear
    of it) and the table 1 m below: no bound but the reach can rule the window out."""
    from regrasp_exec.grasps.angle_windows import follow_windows
    from regrasp_exec.grasps.free_angle import FreeFollow, TableBox

    step, k = 2.5, 21
    pairs, oMobj = _planted(panda, q_star, k, step, -np.radians(step) / 2)
    oMobj[:3, 3] += np.asarray(shift)
    bins = np.zeros((2, 144), dtype=bool)
    bins[0, 20:23] = True
    q = np.full((2, 1, 7), np.nan)
    if hint:
        q[0, 0] = q_star
    follow = FreeFollow(np.array([0, 0]), np.array([1.0, -1.0]), np.array([True, False]),
                        np.array([hint, False]), np.full((2, 1), np.nan), q, 0, 0, step, 0,
                        np.array([False, True]), bins)
    table = TableBox((0.3, 0.0, -1.05), (0.8, 0.8, 0.05))
    win = follow_windows(panda, oMobj[None], pairs, follow, (0.06, 0.02, 0.02), table, 0.003,
                         restarts=0)
    return win, oMobj


def test_a_window_the_inverse_kinematics_alone_fails_is_undecided_not_ruled_out(panda, monkeypatch):
    """A window holding a grasp that works (the TCP of a configuration within the limits,
    checked with Pinocchio): followed from that configuration it passes every width down to
    0.1 deg. With the solver crippled (no iterations, no start but home) every window fails
    by the inverse kinematics: it is undecided, the target neither left nor ruled out, and
    the windows prove nothing (``proven`` False): no certificate can come of them."""
    from regrasp_exec.grasps import angle_windows, free_angle

    q_star = np.array([0.3, 0.4, -0.2, -1.9, 0.3, 2.2, 0.5])
    assert np.all(q_star > panda.q_min) and np.all(q_star < panda.q_max)
    win, oMobj = _windows_of_planted(panda, q_star)
    model, data = panda.model, panda.model.createData()
    q = pin.neutral(model)
    q[:7] = q_star
    pin.framesForwardKinematics(model, data, q)
    assert np.linalg.norm(data.oMf[panda.tcp_frame_id].translation - oMobj[:3, 3]) < 1e-9
    assert win.left[0] and win.exact[0] and not win.proven
    assert [lv.step_deg for lv in win.levels] == [7.5, 2.5, 0.5, 0.1]

    monkeypatch.setattr(free_angle, "PROBE_ITERATIONS", 0)
    monkeypatch.setattr(free_angle, "ITERATIONS", 0)
    monkeypatch.setattr(angle_windows, "POLISH", 0)
    win, _ = _windows_of_planted(panda, q_star, hint=False)
    assert win.levels[0].windows == 1 and win.levels[0].undecided == 1
    assert not win.left[0] and win.undecided[0]
    assert not win.ruled_out[0] and not win.proven


def test_a_window_out_of_the_arms_reach_is_ruled_out_by_the_bound(panda):
    """The same planted grasp with the object 2.5 m farther out: the reach bound rules the
    window out before any inverse kinematics (proven), and indeed Pinocchio puts the TCP
    no farther than 1.2 m from the first joint at 5000 random configurations within the
    limits, while every angle of the window puts it beyond 2 m."""
    q_star = np.array([0.3, 0.4, -0.2, -1.9, 0.3, 2.2, 0.5])
    win, oMobj = _windows_of_planted(panda, q_star, shift=(2.5, 0.0, 0.0))
    assert win.levels[0].windows == 0 and win.levels[0].ruled_by_bounds == 1
    assert win.ruled_out[0] and win.proven and win.solves == 0
    model, data = panda.model, panda.model.createData()
    rng = np.random.default_rng(3)
    far = 0.0
    for _ in range(5000):
        q = pin.neutral(model)
        q[:7] = panda.q_min + rng.random(7) * (panda.q_max - panda.q_min)
        pin.framesForwardKinematics(model, data, q)
        far = max(far, np.linalg.norm(data.oMf[panda.tcp_frame_id].translation
                                      - data.oMi[1].translation))
    assert far < 1.2 < 2.0 < np.linalg.norm(oMobj[:3, 3] - data.oMi[1].translation)


def test_a_window_out_of_the_joint_limits_reach_is_ruled_out_before_any_inverse_kinematics(panda):
    """A planted grasp made with joint 5 at 180 deg (past its 166 deg limit): the joint
    limits' proof rules its 7.5 deg window out before any inverse kinematics (no solve at
    all), and indeed Pinocchio's bounded least squares (every joint within its limits, 16
    starts) holds none of five angles across the window within the planner's 0.5 mm /
    0.005 rad. A planted grasp within the limits (the test above) is followed instead."""
    from ..kinematics.test_reach_proof import _pinocchio_reaches

    q_star = np.array([1.306, -0.5, 0.583, -1.554, np.pi, 2.651, 1.497])
    win, oMobj = _windows_of_planted(panda, q_star, hint=False)
    lv = win.levels[0]
    assert lv.step_deg == 7.5 and lv.windows == 1 and lv.ruled_by_limits == 1
    assert win.solves == 0 and win.ruled_out[0] and win.proven
    pairs, _ = _planted(panda, q_star, 21, 2.5, -np.radians(2.5) / 2)
    for t in np.radians(2.5 * 21) + np.radians(3.75) * np.linspace(-1, 1, 5):
        assert not _pinocchio_reaches(panda, oMobj @ _tcp(pairs, 0, 1.0, t), starts=16), t
    inside = np.array([0.3, 0.4, -0.2, -1.9, 0.3, 2.2, 0.5])
    win, _ = _windows_of_planted(panda, inside)
    assert win.solves > 0 and win.left[0] and win.levels[0].ruled_by_limits == 0
