"""Try to refute the free-angle certificates of a sweep with a search that shares no code with them.

For every trial of ``OUT/trials.jsonl`` (``regrasp sweep --random-tasks N --seed S --out OUT``)
certified with "no grasp can follow segment i", this search looks for a grasp that follows
segment i pointwise, with its own model of everything the certificate bounds:

* the grasps: every contact pair of positive metric of segment i (the project's metric, the
  certificate's claim is about those) no wider than the opening, both closing signs, the
  approach about the closing line every ``--step`` degrees (2.5 by default) plus a random
  offset per pair;
* the palm outside the object: coal's distance between the object's box and each collision
  mesh on the last joint (placed here with Pinocchio, the fingers not counted: they touch);
* the table: every vertex of the hand's, fingers' and last link's meshes (placed here)
  3 mm above the table's top wherever it is over the table's footprint;
* the plan's obstacles (boxes and cylinders): coal shapes made here from the plan's keys, each
  collision mesh of the hand and fingers at least the clearance margin from each at every
  sample;
* the arm: its own forward kinematics (the joint placements read from the Pinocchio model,
  composed here) and its own 6-D damped least squares from home and ``--seeds`` random
  configurations, warm-started along the segment, within the joint limits, at every 10 %
  of the segment, the grasp's angle fixed.

A grasp that passes at every sample refutes the certificate. Prints one line per certificate
and the total. Usage: ``.venv/bin/python tools/refute_certificates.py OUT [--limit N]``
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path

import numpy as np


def _chain(robot):
    model = robot.model
    jids = [model.getJointId(n) for n in robot.arm_joint_names]
    placements = np.array([model.jointPlacements[j].homogeneous for j in jids])
    kinds = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}
    axes = np.array([kinds[model.joints[j].shortname()] for j in jids])
    return placements, axes, model.frames[robot.tcp_frame_id].placement.homogeneous


def _rot(axis: int, q: np.ndarray) -> np.ndarray:
    c, s = np.cos(q), np.sin(q)
    R = np.zeros(q.shape + (3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3
    R[..., axis, axis] = 1.0
    R[..., i, i], R[..., i, j], R[..., j, i], R[..., j, j] = c, -s, s, c
    return R


def _fk(chain, q):
    placements, axes, tcp = chain
    B = len(q)
    T = np.broadcast_to(np.eye(4), (B, 4, 4)).copy()
    ax, org = np.zeros((B, 7, 3)), np.zeros((B, 7, 3))
    for k in range(7):
        T = T @ placements[k]
        ax[:, k], org[:, k] = T[:, :3, axes[k]], T[:, :3, 3]
        J = np.broadcast_to(np.eye(4), (B, 4, 4)).copy()
        J[:, :3, :3] = _rot(int(axes[k]), q[:, k])
        T = T @ J
    return T @ tcp, ax, org


def _rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (B,3) of rotation matrices (B,3,3)."""
    cos = np.clip((np.einsum("bii->b", R) - 1.0) / 2.0, -1.0, 1.0)
    th = np.arccos(cos)
    v = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], 1)
    s = np.linalg.norm(v, axis=1)
    out = v * np.where(s > 1e-9, th / np.maximum(s, 1e-12), 0.5)[:, None]
    far = cos < -0.99
    if far.any():  # near a half turn: the axis from the symmetric part
        for b in np.flatnonzero(far):
            w, V = np.linalg.eigh(0.5 * (R[b] + R[b].T))
            a = V[:, np.argmax(w)]
            out[b] = a * th[b] * (1.0 if a @ v[b] >= 0 else -1.0)
    return out


def _ik(chain, targets, starts, lo, hi, iterations: int = 100):
    """(P,) reached to 1 mm / 0.01 rad and (P,7) configurations; ``starts`` (P,S,7)."""
    P, S = starts.shape[:2]
    tg = np.repeat(targets, S, axis=0)
    q = np.clip(starts.reshape(-1, 7), lo, hi)
    owner = np.repeat(np.arange(P), S)
    ok = np.zeros(P, dtype=bool)
    q_ok = np.full((P, 7), np.nan)
    best = np.full(len(q), np.inf)
    since = np.zeros(len(q), dtype=int)
    for _ in range(iterations):
        if not len(q):
            break
        T, ax, org = _fk(chain, q)
        e_p = tg[:, :3, 3] - T[:, :3, 3]
        e_r = _rotvec(tg[:, :3, :3] @ T[:, :3, :3].transpose(0, 2, 1))
        n_p, n_r = np.linalg.norm(e_p, axis=1), np.linalg.norm(e_r, axis=1)
        done = (n_p < 1e-3) & (n_r < 0.01)
        first = done & ~ok[owner]
        ok[owner[first]] = True
        q_ok[owner[first]] = q[first]
        cost = n_p + 0.1 * n_r
        better = cost < 0.99 * best
        best, since = np.where(better, cost, best), np.where(better, 0, since + 1)
        keep = ~ok[owner] & (since < 30)
        q, tg, owner, T, ax, org = q[keep], tg[keep], owner[keep], T[keep], ax[keep], org[keep]
        e_p, e_r, best, since = e_p[keep], e_r[keep], best[keep], since[keep]
        if not len(q):
            break
        Jv = np.cross(ax, T[:, None, :3, 3] - org).transpose(0, 2, 1)
        J = np.concatenate([Jv, ax.transpose(0, 2, 1)], axis=1)
        e = np.concatenate([e_p, e_r], axis=1)
        A = J @ J.transpose(0, 2, 1) + (1e-4 + 0.01 * np.einsum("bi,bi->b", e, e))[:, None, None] * np.eye(6)
        dq = np.einsum("bji,bj->bi", J, np.linalg.solve(A, e[:, :, None])[:, :, 0])
        dq *= np.minimum(1.0, 0.4 / np.maximum(np.abs(dq).max(axis=1, keepdims=True), 1e-12))
        q = np.clip(q + dq, lo, hi)
    return ok, q_ok


def _hand(robot, opening: float):
    """Collision geometries on the last joint and the fingers, placed here (TCP frame):
    [(coal geometry, tcpMg, on_last_joint)] and the vertices of all of them (V,3)."""
    import coal
    import pinocchio as pin

    model, cm = robot.model, robot.collision_model
    data, gdata = model.createData(), pin.GeometryData(cm)
    q = pin.neutral(model)
    q[:7] = robot.spec.q_home
    for name in robot.spec.finger_joints:
        q[model.joints[model.getJointId(name)].idx_q] = opening / 2
    pin.forwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, cm, gdata)
    last = model.frames[robot.tcp_frame_id].parentJoint
    tcpMo = pin.updateFramePlacement(model, data, robot.tcp_frame_id).inverse()
    corners = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], float)
    geoms, pts = [], []
    for k, go in enumerate(cm.geometryObjects):
        j = go.parentJoint
        if not (j == last or (j > 0 and model.parents[j] == last)):
            continue
        M = (tcpMo * gdata.oMg[k]).homogeneous
        g = go.geometry
        v = (np.asarray(g.vertices()) if isinstance(g, coal.BVHModelBase)
             else corners * np.asarray(g.halfSide))
        pts.append(v @ M[:3, :3].T + M[:3, 3])
        geoms.append((g, M, j == last))
    return geoms, np.concatenate(pts)


def refute(plan_path: Path, segment: int, step_deg: float, n_seeds: int, seed: int) -> dict:
    import coal

    from regrasp_exec.collision.collision_scene import build_scene
    from regrasp_exec.executive import RunOptions
    from regrasp_exec.executive.grasp_stages import grasp_stages
    from regrasp_exec.kinematics.robots import load_robot
    from regrasp_exec.metric.regions import positive_cells
    from regrasp_exec.plan.parse import load_plan
    from regrasp_exec.plan.screws import box_vertices, screw_displace

    t0 = time.perf_counter()
    st = grasp_stages(load_plan(plan_path), RunOptions(), {})
    plan = st.plan
    robot = load_robot(plan.robot, plan.robot_base.matrix())
    scene = build_scene(robot, st.obj.table_height, box_vertices(np.eye(4), st.obj.box.extents))
    tg = scene.geom_model.geometryObjects[scene.table_id]
    t_c = np.asarray(tg.placement.translation)
    t_h = np.abs(np.asarray(tg.placement.rotation)) @ np.asarray(tg.geometry.halfSide)
    top = t_c[2] + t_h[2]
    margin = plan.robot.clearance_margin
    c = st.candidates
    ext = np.asarray(st.obj.box.extents, dtype=float)
    cells = np.flatnonzero(positive_cells(st.metric.eta, c.supported)[segment]
                           & (np.asarray(c.width) <= plan.robot.gripper.max_opening + 1e-12))
    rng = np.random.default_rng(seed)
    contacts = np.asarray(c.contacts_body, dtype=float)[cells]
    axis = np.asarray(c.axis)[cells]
    grasps, widths = [], []
    hands: dict = {}
    K = int(round(360.0 / step_deg))
    for m in range(len(cells)):
        w = round(float(c.width[cells[m]]), 4)
        hands.setdefault(w, _hand(robot, w))
        y0 = (contacts[m, 0] - contacts[m, 1]) / np.linalg.norm(contacts[m, 0] - contacts[m, 1])
        b, cc = [k for k in range(3) if k != axis[m]]
        for sign in (1.0, -1.0):
            for th in (np.arange(K) + rng.uniform()) * (2 * np.pi / K):
                z = np.zeros(3)
                z[b], z[cc] = np.cos(th), np.sin(th)
                M = np.eye(4)
                M[:3, 0], M[:3, 1], M[:3, 2] = np.cross(sign * y0, z), sign * y0, z
                M[:3, 3] = contacts[m].mean(axis=0)
                grasps.append(M)
                widths.append(w)
    grasps, widths = np.array(grasps).reshape(-1, 4, 4), np.array(widths)
    seg = st.segments[segment]
    oMobj = [screw_displace(seg.screw, seg.start_pose, float(f)) for f in np.linspace(0, 1, 11)]
    # 1. the table at every sample (what needs no arm configuration)
    alive = np.ones(len(grasps), dtype=bool)
    for oMo in oMobj:
        oM = oMo @ grasps
        for w, (_, v) in hands.items():
            for s0 in range(0, len(grasps), 2000):
                sel = np.flatnonzero(alive[s0:s0 + 2000] & (widths[s0:s0 + 2000] == w)) + s0
                if not len(sel):
                    continue
                P = np.einsum("gij,vj->gvi", oM[sel, :3, :3], v) + oM[sel, None, :3, 3]
                over = np.all(np.abs(P[..., :2] - t_c[:2]) <= t_h[:2], axis=2)
                low = (P[..., 2] < top + margin) & (P[..., 2] > t_c[2] - t_h[2])
                alive[sel] = ~(over & low).any(axis=1)
    n_table = int(alive.sum())
    # 2. the palm (the meshes on the last joint) apart from the object's box (coal)
    box = coal.Box(*ext)
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    for k in np.flatnonzero(alive):
        for g, tMg, on_last in hands[widths[k]][0]:
            if not on_last:
                continue
            G = grasps[k] @ tMg
            res.clear()
            if coal.distance(g, coal.Transform3s(G[:3, :3].copy(), G[:3, 3].copy()), box,
                             coal.Transform3s(), req, res) <= 0.0:
                alive[k] = False
                break
    n_palm = int(alive.sum())
    # 3. the plan's obstacles (coal shapes made here from the plan's own keys): every mesh
    # of the hand and fingers at least the clearance margin from each at every sample
    shapes = _plan_obstacles(plan)
    for k in np.flatnonzero(alive) if shapes else ():
        for oMo in oMobj:
            G = oMo @ grasps[k]
            near = [(sh, tf) for sh, tf, c, r in shapes
                    if np.linalg.norm(G[:3, 3] - c) <= r + 0.25 + margin]
            for g, tMg, _ in hands[widths[k]][0] if near else ():
                H = G @ tMg
                tfh = coal.Transform3s(H[:3, :3].copy(), H[:3, 3].copy())
                for sh, tf in near:
                    res.clear()
                    if coal.distance(g, tfh, sh, tf, req, res) < margin:
                        alive[k] = False
                        break
                if not alive[k]:
                    break
            if not alive[k]:
                break
    n_obst = int(alive.sum())
    # 4. the arm at every sample, the angle fixed, warm-started along the segment
    chain = _chain(robot)
    lo, hi = np.asarray(robot.q_min, float), np.asarray(robot.q_max, float)
    rand = lo + 0.02 * (hi - lo) + rng.random((n_seeds, 7)) * 0.96 * (hi - lo)
    warm = np.full((len(grasps), 7), np.nan)
    for oMo in oMobj:
        a = np.flatnonzero(alive)
        if not len(a):
            break
        oM = oMo @ grasps[a]
        w0 = np.where(np.isnan(warm[a]), robot.spec.q_home, warm[a])
        starts = np.concatenate([w0[:, None], np.broadcast_to(robot.spec.q_home, (len(a), 1, 7)),
                                 np.broadcast_to(rand, (len(a),) + rand.shape)], axis=1)
        ok = np.zeros(len(a), dtype=bool)
        for s0 in range(0, len(a), 400):
            part = slice(s0, s0 + 400)
            ok[part], q = _ik(chain, oM[part], starts[part], lo, hi)
            warm[a[part][ok[part]]] = q[ok[part]]
        alive[a] = ok
    return {"pairs": len(cells), "grasps": len(grasps), "clear_of_table": n_table,
            "palm_clear": n_palm, "obstacle_clear": n_obst, "obstacles": len(shapes),
            "survivors": int(alive.sum()), "seconds": round(time.perf_counter() - t0, 1)}


def _plan_obstacles(plan) -> list:
    """``(coal shape, its placement, centre, bounding radius)`` of each box and cylinder of
    the plan's ``environment.obstacles``, made here from their keys (a mesh is left out: a
    grasp near one may then count as a refutation, never the other way round)."""
    import coal

    out = []
    for ob in getattr(plan.environment, "obstacles", ()) or ():
        M = ob.pose.matrix()
        if ob.kind == "box":
            sh, r = coal.Box(*ob.size), 0.5 * float(np.linalg.norm(ob.size))
        elif ob.kind == "cylinder":
            sh, r = coal.Cylinder(*ob.size), float(np.hypot(ob.size[0], ob.size[1] / 2))
        else:
            continue
        out.append((sh, coal.Transform3s(M[:3, :3].copy(), M[:3, 3].copy()), M[:3, 3], r))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep", type=Path, nargs="?",
                    help="output folder of a regrasp sweep --random-tasks")
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument("--plan", type=Path, help="search this plan's --segment instead (a check "
                    "of the search: a segment a grasp is known to follow)")
    ap.add_argument("--segment", type=int, default=0)
    ap.add_argument("--step", type=float, default=2.5, help="approach step (deg)")
    ap.add_argument("--seeds", type=int, default=12, help="random IK seeds per grasp and sample")
    a = ap.parse_args(argv)
    if a.plan is not None:
        r = refute(a.plan, a.segment, a.step, a.seeds, 5)
        print(f"{a.plan.name}: segment {a.segment}: {r}")
        return 0
    trials = [json.loads(line) for line in (a.sweep / "trials.jsonl").read_text().splitlines()
              if line.strip()]
    certified = [t for t in trials if t.get("certified") is True][: a.limit]
    refuted = checked = 0
    for t in certified:
        plan = Path(t["plan"])
        if not plan.exists():
            plan = a.sweep / "tasks" / plan.name
        m = re.match(r"no grasp can follow segment (\d+)", t.get("certificate") or "")
        if m is None:
            print(f"{plan.name[:55]:55s} not a free-angle certificate: "
                  f"{(t.get('certificate') or '')[:80]}", flush=True)
            continue
        r = refute(plan, int(m.group(1)), a.step, a.seeds, 5)
        checked += 1
        refuted += r["survivors"] > 0
        print(f"{plan.name[:55]:55s} segment {m.group(1)}: {r['pairs']} pairs, {r['grasps']} "
              f"grasps, {r['clear_of_table']} clear of the table at every sample, "
              f"{r['palm_clear']} with the palm clear too, {r['obstacle_clear']} also the "
              f"clearance margin from the {r['obstacles']} obstacles, {r['survivors']} of "
              f"them reached at every sample: they follow the segment "
              f"({'REFUTED' if r['survivors'] else 'holds'}; {r['seconds']} s)", flush=True)
    print(f"{checked} free-angle certificates searched, {refuted} refuted")
    return 0


if __name__ == "__main__":
    sys.exit(main())
