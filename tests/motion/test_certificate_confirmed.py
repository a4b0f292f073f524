"""A certificate of the free-angle reach check, confirmed by a search that shares no code
with it: the outside search's forward kinematics and hand placement
(tools/refute_certificates.py: read from the Pinocchio model, composed there), its own damped
least squares, its own random approach angles, its own hand and table test."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..conftest import load_tool

# the forward kinematics and hand placement of the outside search (tools/refute_certificates.py): the joint
# placements read from the Pinocchio model and composed there, no code of the package's
_outside = load_tool("refute_certificates")
_chain, _fk = _outside._chain, _outside._fk


def _log(R):
    """Rotation vectors (B,3) of rotation matrices (B,3,3) (pinocchio.log3 per row)."""
    return np.array([pin.log3(r) for r in R])


def _ik(chain, targets, seeds, lo, hi, iterations=80):
    """Which targets (P,4,4) some seed reaches to 1 mm / 0.01 rad within [lo, hi]."""
    P, S = len(targets), len(seeds)
    tg = np.repeat(targets, S, axis=0)
    q = np.tile(seeds, (P, 1))
    owner = np.repeat(np.arange(P), S)
    ok = np.zeros(P, dtype=bool)
    for _ in range(iterations):
        T, ax, org = _fk(chain, q)
        e_p = tg[:, :3, 3] - T[:, :3, 3]
        e_r = _log(tg[:, :3, :3] @ T[:, :3, :3].transpose(0, 2, 1))
        done = (np.linalg.norm(e_p, axis=1) < 1e-3) & (np.linalg.norm(e_r, axis=1) < 0.01)
        ok[owner[done]] = True
        keep = ~ok[owner]
        q, tg, owner, T, ax, org = q[keep], tg[keep], owner[keep], T[keep], ax[keep], org[keep]
        e_p, e_r = e_p[keep], e_r[keep]
        if not len(q):
            break
        Jv = np.cross(ax, T[:, None, :3, 3] - org).transpose(0, 2, 1)
        J = np.concatenate([Jv, ax.transpose(0, 2, 1)], axis=1)
        e = np.concatenate([e_p, e_r], axis=1)
        A = J @ J.transpose(0, 2, 1) + 1e-3 * np.eye(6)
        dq = np.einsum("bji,bj->bi", J, np.linalg.solve(A, e[:, :, None])[:, :, 0])
        dq *= np.minimum(1.0, 0.3 / np.maximum(np.abs(dq).max(axis=1, keepdims=True), 1e-12))
        q = np.clip(q + dq, lo, hi)
    return ok


def _hand_vertices(robot, opening):
    """Vertices (V,3) in the TCP frame of the meshes and boxes on the last joint and the
    fingers, as the outside search places them (Pinocchio, no code of the package's)."""
    return _outside._hand(robot, opening)[1]


def test_a_free_angle_certificate_is_confirmed_by_an_independent_search(panda, tmp_path):
    """Random task 4 of seed 31 (a Spam box pivoted three times) is certified at segment 0.
    The search here: every cell of positive metric no wider than the opening, both closing
    signs, 24 approach angles drawn at random per cell and sign, the object at 0, 25, 50, 75
    and 100 % of the segment; a grasp survives a sample when its hand's vertices are 3 mm
    above the table top and IK from home and 7 random seeds reaches it. None survives all."""
    from regrasp_exec.executive import RunOptions
    from regrasp_exec.executive.grasp_stages import grasp_stages
    from regrasp_exec.metric.regions import positive_cells
    from regrasp_exec.motion.certificates import certify_run
    from regrasp_exec.plan.parse import load_plan
    from regrasp_exec.plan.screws import screw_displace
    from regrasp_exec.suite.tasks import make_tasks, save_tasks

    task = make_tasks(5, 31)[4]
    assert task.name.startswith("t0004-spam-box"), task.name
    (p,) = save_tasks([task], tmp_path, 31)
    st = grasp_stages(load_plan(p), RunOptions(), {})
    out = certify_run(st, None)
    assert out.text is not None and out.text.startswith("no grasp can follow segment 0"), out
    c = st.candidates
    cells = np.flatnonzero(positive_cells(st.metric.eta, c.supported)[0]
                           & np.asarray(c.supported) & (np.asarray(c.width) <= 0.08))
    rng = np.random.default_rng(11)
    contacts = np.asarray(c.contacts_body)[cells]
    axis = np.asarray(c.axis)[cells]
    grasps, widths = [], []
    for m in range(len(cells)):
        y0 = contacts[m, 0] - contacts[m, 1]
        y0 /= np.linalg.norm(y0)
        others = [k for k in range(3) if k != axis[m]]
        for sign in (1.0, -1.0):
            for th in rng.uniform(0, 2 * np.pi, 24):
                z = np.zeros(3)
                z[others[0]], z[others[1]] = np.cos(th), np.sin(th)
                M = np.eye(4)
                M[:3, 0], M[:3, 1], M[:3, 2] = np.cross(sign * y0, z), sign * y0, z
                M[:3, 3] = contacts[m].mean(axis=0)
                grasps.append(M)
                widths.append(float(c.width[cells[m]]))
    grasps, widths = np.array(grasps), np.array(widths)
    alive = np.ones(len(grasps), dtype=bool)
    chain = _chain(panda)
    lo, hi = np.asarray(panda.q_min), np.asarray(panda.q_max)
    seeds = np.vstack([panda.spec.q_home, lo + 0.05 + rng.random((7, 7)) * (hi - lo - 0.1)])
    hands = {w: _hand_vertices(panda, w) for w in np.unique(widths)}
    seg = st.segments[0]
    top = st.obj.table_height
    for f in (0.0, 0.25, 0.5, 0.75, 1.0):
        oM = screw_displace(seg.screw, seg.start_pose, f) @ grasps
        for w, v in hands.items():
            sel = alive & (widths == w)
            z = np.einsum("gj,vj->gv", oM[sel, 2, :3], v) + oM[sel, 2, 3][:, None]
            alive[sel] = z.min(axis=1) >= top + 0.003
        a = np.flatnonzero(alive)
        if len(a):
            alive[a] = _ik(chain, oM[a], seeds, lo, hi)
        if not alive.any():
            break
    assert not alive.any(), f"{int(alive.sum())} grasps follow the certified segment"
