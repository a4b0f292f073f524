"""Tests of regrasp_exec.report.write: JSON safety, Markdown/HTML content, PNG plots.

Most tests run on a synthetic but self-consistent run (:func:`synthetic_run`): a
6 x 5 x 12 cm box, its 132 candidates on the 1 cm grid, a pivot and a slide,
two grasps, and a 1 kHz Panda trajectory whose carried object follows the TCP
exactly (a small damped least-squares IK tracks the object's screws).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest

from regrasp_exec.report.write import (
    RunArtifacts,
    json_safe,
    plot_group,
    plot_joints,
    plot_segment_metric,
    write_reports,
)

EXTENTS = np.array([0.06, 0.05, 0.12])
GRID = 0.01
PIVOT_AXIS = (1.0, 0.0, 0.0)   # about the bottom edge facing -y


# ------------------------------------------------------------ synthetic run


def _box_surface(extents: np.ndarray, step: float) -> np.ndarray:
    """Points on the box surface on a regular lattice (body frame)."""
    pts = []
    for a in range(3):
        b, c = (k for k in range(3) if k != a)
        ub = np.arange(-extents[b] / 2, extents[b] / 2 + 1e-9, step)
        uc = np.arange(-extents[c] / 2, extents[c] / 2 + 1e-9, step)
        B, C = np.meshgrid(ub, uc, indexing="ij")
        for sgn in (-1.0, 1.0):
            P = np.zeros((B.size, 3))
            P[:, a] = sgn * extents[a] / 2
            P[:, b] = B.ravel()
            P[:, c] = C.ravel()
            pts.append(P)
    return np.concatenate(pts)


def _candidates(extents, points, max_opening=0.08, grid=GRID):
    contacts, axis, cell, shape, supported = [], [], [], {}, []
    for a in range(3):
        if extents[a] > max_opening:
            continue
        b, c = (k for k in range(3) if k != a)
        nb, nc = (math.ceil(round(extents[k] / grid, 9)) for k in (b, c))
        shape[a] = (nb, nc)
        db, dc = extents[b] / nb, extents[c] / nc
        for j in range(nb):
            for k in range(nc):
                p = np.zeros(3)
                p[b] = -extents[b] / 2 + (j + 0.5) * db
                p[c] = -extents[c] / 2 + (k + 0.5) * dc
                p1, p2 = p.copy(), p.copy()
                p1[a], p2[a] = -extents[a] / 2, extents[a] / 2
                contacts.append([p1, p2])
                axis.append(a)
                cell.append([j, k])
                inside = (np.abs(points[:, b] - p[b]) <= db / 2) & (np.abs(points[:, c] - p[c]) <= dc / 2)
                near = np.minimum(np.abs(points[:, a] - p1[a]), np.abs(points[:, a] - p2[a])) <= 0.01
                supported.append(bool(np.any(inside & near)))
    return (np.array(contacts), np.array(axis), np.array(cell), shape, np.array(supported))


def _normalize(eta, supported):
    eta_n = np.full(eta.shape, np.nan)
    for s in range(eta.shape[0]):
        ok = supported & np.isfinite(eta[s])
        lo, hi = eta[s, ok].min(), eta[s, ok].max()
        eta_n[s, ok] = 1.0 if hi == lo else (eta[s, ok] - lo) / (hi - lo)
    return eta_n


def _ik(robot, data, q0, oMgoal, iters=200):
    """Damped least squares on the TCP pose (local frame), joint limits clipped."""
    q = q0.copy()
    goal = pin.SE3(oMgoal)
    for _ in range(iters):
        qf = robot.full_q(q, 0.0)
        pin.forwardKinematics(robot.model, data, qf)
        M = pin.updateFramePlacement(robot.model, data, robot.tcp_frame_id)
        err = pin.log6(M.actInv(goal)).vector
        if np.linalg.norm(err) < 1e-6:
            break
        J = pin.computeFrameJacobian(robot.model, data, qf, robot.tcp_frame_id, pin.LOCAL)
        J = J[:, robot.arm_v_idx]
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(6), err)
        q = np.clip(q + dq, robot.q_min, robot.q_max)
    return q


def _screw_pose(axis, point, angle, M):
    """Rotate pose M by ``angle`` about the world line (axis, point)."""
    R = pin.exp3(np.asarray(axis, float) * angle)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = point - R @ point
    return T @ M


def synthetic_run(robot=None, name="synthetic", pivot_deg=90.0):
    """A (report, RunArtifacts) pair: pivot then slide, two grasps; with motion when ``robot``.

    Without a robot the object starts at (0.5, 0, 0.06) on a table at z = 0 and
    ``trajectory`` is None.
    """
    ext = EXTENTS
    pts = _box_surface(ext, 0.005)
    # A partial scan: a strip of the top corner is missing on every face.
    pts = pts[~((pts[:, 2] > 0.035) & (pts[:, 0] < -0.005))]
    contacts, axis, cell, shape, supported = _candidates(ext, pts)
    mid = contacts.mean(axis=1)
    z = mid[:, 2] / ext[2] + 0.5                       # 0 at the bottom, 1 at the top
    off = np.abs(mid[:, [0, 1]]).sum(axis=1)
    eta = np.vstack([1.0 + 2.0 * z - off, 3.0 - 2.0 * z - off])
    eta[1, (axis == 0) & (cell[:, 0] == 0)] = -np.inf       # some infeasible candidates
    eta[:, ~supported] = np.nan
    eta_n = _normalize(eta, supported)
    regions = np.nan_to_num(eta_n, nan=-1.0) >= 0.75
    groups = ((0,), (1,))
    inter = np.array([regions[0], regions[1]])
    # The grasp of each group: the best candidate of its intersection closing along body y.
    grasp_obj = []
    for g in range(2):
        score = np.where(inter[g] & (axis == 1), eta_n[g], -1.0)
        i = int(np.argmax(score))
        objMtcp = np.eye(4)
        objMtcp[:3, :3] = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])
        objMtcp[:3, 3] = mid[i]
        grasp_obj.append((i, objMtcp))
    kinds = ("pivot", "slide")
    slide = np.array([0.0, 0.1, 0.0])
    trajectory, spec, oMbase = None, None, None
    if robot is None:
        g1 = np.eye(4)
        g1[:3, 3] = [0.5, 0.0, ext[2] / 2]
        table = 0.0
    else:
        data = robot.model.createData()
        q_home = np.array(robot.spec.q_home)
        Mh = robot.tcp_pose(q_home)
        goal = Mh.copy()
        goal[:3, 3] = [0.5, 0.0, 0.16]
        qa = _ik(robot, data, q_home, goal)
        g1 = robot.tcp_pose(qa) @ np.linalg.inv(grasp_obj[0][1])
        table = float(g1[2, 3] - ext[2] / 2)
    # pivot about the bottom edge whose outward normal is n: u = ez x n
    n_edge = np.cross(PIVOT_AXIS, [0.0, 0.0, 1.0])
    edge = g1[:3, 3] + n_edge * ext[0] / 2 - np.array([0.0, 0.0, ext[2] / 2])
    g2 = _screw_pose(PIVOT_AXIS, edge, math.radians(pivot_deg), g1)
    g3 = g2.copy()
    g3[:3, 3] += slide
    poses = planned = np.array([g1, g2, g3])
    grasp_poses = (g1 @ grasp_obj[0][1], g2 @ grasp_obj[1][1])
    widths = (float(ext[1]), float(ext[1]))
    phase_names = []
    if robot is not None:
        dt = 0.001
        qs, grip, ph, obj = [], [], [], []

        def add(name, q_from, q_to, n, opening, held=None, M_obj=None):
            phase_names.append(name)
            k = len(phase_names) - 1
            for s in np.linspace(0.0, 1.0, n):
                q = (1 - s) * q_from + s * q_to
                qs.append(q)
                grip.append(opening(s) if callable(opening) else opening)
                ph.append(k)
                obj.append(robot.tcp_pose(q) @ np.linalg.inv(held) if held is not None else M_obj)

        # group 0: pivot, the object follows the TCP along the screw
        piv = [qa]
        for s in np.linspace(0, 1, 16)[1:]:
            Mo = _screw_pose(PIVOT_AXIS, edge, s * math.radians(pivot_deg), g1)
            piv.append(_ik(robot, data, piv[-1], Mo @ grasp_obj[0][1], iters=60))
        pre = qa.copy()
        pre[3] += 0.3
        add("transit", q_home, pre, 600, 0.08, M_obj=g1)
        add("approach", pre, qa, 400, 0.08, M_obj=g1)
        add("close", qa, qa, 200, lambda s: 0.08 - s * (0.08 - widths[0]), M_obj=g1)
        phase_names.append("carry")
        kc = len(phase_names) - 1
        for k in range(len(piv) - 1):
            for s in np.linspace(0, 1, 80, endpoint=False):
                q = (1 - s) * piv[k] + s * piv[k + 1]
                qs.append(q)
                grip.append(widths[0])
                ph.append(kc)
                obj.append(robot.tcp_pose(q) @ np.linalg.inv(grasp_obj[0][1]))
        qb = piv[-1]
        add("open", qb, qb, 200, lambda s: widths[0] + s * (0.08 - widths[0]), M_obj=obj[-1])
        qc = _ik(robot, data, qb, grasp_poses[1])
        add("transit", qb, qc, 800, 0.08, M_obj=obj[-1])
        add("close", qc, qc, 200, lambda s: 0.08 - s * (0.08 - widths[1]), M_obj=obj[-1])
        goal = grasp_poses[1].copy()
        goal[:3, 3] += slide
        qd = _ik(robot, data, qc, goal)
        add("carry", qc, qd, 700, widths[1], held=grasp_obj[1][1])
        add("open", qd, qd, 200, lambda s: widths[1] + s * (0.08 - widths[1]), M_obj=obj[-1])
        add("retreat", qd, q_home, 700, 0.08, M_obj=obj[-1])
        q = np.array(qs)
        # object poses consistent with what the robot did
        ph_arr = np.array(ph)
        ends = [int(np.flatnonzero(ph_arr == k)[-1]) for k, n in enumerate(phase_names) if n == "carry"]
        poses = np.array([obj[0], obj[ends[0]], obj[ends[1]]])
        grasp_poses = (poses[0] @ grasp_obj[0][1], poses[1] @ grasp_obj[1][1])
        trajectory = {
            "t": np.arange(len(q)) * dt, "q": q, "gripper": np.array(grip),
            "phase": np.array(ph), "object_pose": np.array(obj), "phase_names": phase_names,
            "q_min": robot.q_min, "q_max": robot.q_max, "v_max": robot.v_max,
        }
        spec, oMbase = robot.spec, robot.oMbase
    art = RunArtifacts(
        plan_name=name, points_body=pts, extents=ext, object_poses=poses, table_height=table,
        segment_kinds=kinds, contacts_body=contacts, axis=axis, cell=cell, grid_shape=shape,
        supported=supported, eta=eta, eta_n=eta_n, regions=regions, groups=groups,
        intersections=inter, grasp_poses=grasp_poses, grasp_widths=widths, trajectory=trajectory,
        robot_spec=spec, oMbase=oMbase)
    gam = [[float(inter[g].sum() / regions[s].sum()) for s in groups[g]] for g in range(2)]
    report = {
        "plan": name, "alpha": 2, "regrasps": 1, "table_height": table,
        "partition": [list(g) for g in groups], "gamma": gam,
        "segments": [
            {"kind": "pivot", "screw": {"axis": np.array(PIVOT_AXIS), "point": edge,
                                        "pitch": 0.0, "angle": math.radians(pivot_deg),
                                        "distance": 0.0},
             "start_pose": poses[0], "end_pose": poses[1], "candidates": int(supported.sum()),
             "region_size": int(regions[0].sum())},
            {"kind": "slide", "screw": {"axis": np.array([0.0, 1.0, 0.0]), "point": np.zeros(3),
                                        "pitch": math.inf, "angle": 0.0, "distance": 0.1},
             "start_pose": poses[1], "end_pose": poses[2], "candidates": int(supported.sum()),
             "region_size": int(regions[1].sum())},
        ],
        "grasps": [{"segments": list(groups[g]), "contacts": contacts[grasp_obj[g][0]],
                    "ee_pose": grasp_poses[g], "width": widths[g]} for g in range(2)],
        "timings_s": {"metric": 0.1, "partition": 0.001, "total": 0.2},
    }
    if trajectory is not None:
        n = len(phase_names)
        report["motion"] = {
            "feasible": True, "reason": None, "duration_s": float(trajectory["t"][-1]),
            "phases": [{"name": phase_names[k], "segments": [0] if k < 5 else [1], "ok": True,
                        "min_joint_margin": 0.1 + 0.01 * k, "min_clearance": 0.02,
                        "max_path_error": 0.0004 if phase_names[k] == "carry" else None}
                       for k in range(n)],
        }
        report["timings_s"]["motion"] = 0.5
    report["planned_poses"] = planned
    return report, art


@pytest.fixture(scope="module")
def run_nomotion():
    return synthetic_run()


@pytest.fixture(scope="module")
def run_motion(panda):
    return synthetic_run(panda)


# ------------------------------------------------------------------- tests


def test_json_safe_conversions():
    data = {"a": np.arange(3), "b": np.float32(1.5), "c": (1, np.int64(2)), 3: math.nan,
            "d": [math.inf, -math.inf], "e": np.array([[np.nan, 1.0]]), "f": np.bool_(True)}
    out = json_safe(data)
    assert out == {"a": [0, 1, 2], "b": 1.5, "c": [1, 2], "3": None, "d": ["inf", "-inf"],
                   "e": [[None, 1.0]], "f": True}
    json.dumps(out, allow_nan=False)  # strict JSON


def test_write_reports_files_and_json(tmp_path, run_motion):
    report, art = run_motion
    files = write_reports(tmp_path / "out", report, art)
    for key in ("json", "md", "html", "metric_0", "metric_1", "group_0", "group_1", "joints",
                "joints_velocity"):
        assert files[key].is_file() and files[key].stat().st_size > 0, key
    back = json.loads(files["json"].read_text())
    assert back["alpha"] == 2 and back["partition"] == [[0], [1]]
    assert back["segments"][1]["screw"]["pitch"] == "inf"
    assert len(back["segments"][0]["start_pose"]) == 4
    assert back["motion"]["phases"][0]["name"] == "transit"


def test_markdown_content(tmp_path, run_motion):
    report, art = run_motion
    files = write_reports(tmp_path, report, art)
    md = files["md"].read_text()
    assert "alpha = 2" in md and "FEASIBLE" in md
    assert "| 0 | pivot |" in md and "| 1 | slide |" in md
    assert "angle 90.0 deg" in md and "distance 0.100 m" in md
    assert "| phase |" in md and "carry" in md and "min joint margin (rad)" in md
    assert "## Timings" in md
    for key in ("metric_0", "group_1", "joints"):
        assert f"]({files[key].name})" in md  # relative links to the PNGs


def test_html_is_self_contained(tmp_path, run_motion):
    report, art = run_motion
    files = write_reports(tmp_path, report, art)
    text = files["html"].read_text()
    n_png = sum(1 for k in files if k.startswith(("metric_", "group_", "joints")))
    assert text.count("data:image/png;base64,") == n_png
    assert "src=\"metric_seg0.png\"" not in text and "<table>" in text
    assert "INFEASIBLE" not in text


def test_infeasible_reason_shown(tmp_path, run_nomotion):
    report, art = run_nomotion
    report = dict(report, motion={"feasible": False, "reason": "carry: joint_limit, joint panda_joint4",
                                  "duration_s": None, "phases": []})
    files = write_reports(tmp_path, report, art)
    md = files["md"].read_text()
    assert "INFEASIBLE: carry: joint_limit, joint panda_joint4" in md
    assert "joints" not in files  # no trajectory, no joint plot


def _png(path):
    import matplotlib.image as mpimg

    return mpimg.imread(path)


def test_metric_heatmap_reflects_the_data(tmp_path, run_nomotion):
    _, art = run_nomotion
    p0 = plot_segment_metric(art, 0, tmp_path / "m0.png")
    p1 = plot_segment_metric(art, 1, tmp_path / "m1.png")
    a, b = _png(p0), _png(p1)
    assert a.shape == b.shape and a.shape[0] > 400 and a.shape[1] > 800
    assert a[..., :3].std() > 0.05
    assert np.abs(a - b).mean() > 0.01  # the two segments' metrics differ
    # The region colour (yellow outline) is present
    yellow = (a[..., 0] > 0.85) & (a[..., 1] > 0.65) & (a[..., 2] < 0.25)
    assert yellow.sum() > 100


def test_group_plot_marks_grasp(tmp_path, run_nomotion):
    _, art = run_nomotion
    img = _png(plot_group(art, 0, tmp_path / "g0.png"))
    red = (img[..., 0] > 0.75) & (img[..., 1] < 0.3) & (img[..., 2] < 0.3)
    assert red.sum() > 500  # the intersection, in the first group's colour
    img1 = _png(plot_group(art, 1, tmp_path / "g1.png"))
    green = (img1[..., 1] > 0.5) & (img1[..., 0] < 0.3) & (img1[..., 2] < 0.3)
    assert green.sum() > 500
    axis, (u, v) = art.grasp_cell(0)
    assert axis == 1 and abs(u) <= EXTENTS[0] / 2 and abs(v) <= EXTENTS[2] / 2


def test_joint_plot(tmp_path, run_motion):
    _, art = run_motion
    img = _png(plot_joints(art, tmp_path / "j.png"))
    assert img.shape[0] > 1000 and img[..., :3].std() > 0.05
    with pytest.raises(ValueError):
        plot_joints(run_nomotion_art(), tmp_path / "x.png")


def run_nomotion_art():
    return synthetic_run()[1]


def test_reports_are_deterministic(tmp_path, run_nomotion):
    report, art = run_nomotion
    f1 = write_reports(tmp_path / "a", report, art)
    f2 = write_reports(tmp_path / "b", report, art)
    for key in f1:
        assert f1[key].read_bytes() == f2[key].read_bytes(), key


# ------------------------------------------------------------ real runs

REAL_PLANS = ("cheezit_pivot3", "domino_slide_pivot_slide")


@pytest.fixture(scope="module")
def real_runs(tmp_path_factory, repo):
    from regrasp_exec.executive import RunOptions, run_plan

    out = {}
    for name in REAL_PLANS:
        res = run_plan(repo / "plans" / f"{name}.yaml", RunOptions(motion=False))
        out[name] = (res, write_reports(tmp_path_factory.mktemp(name), res.report, res.artifacts))
    return out


def test_real_runs_write_every_plot(real_runs):
    for name, (res, files) in real_runs.items():
        art = res.artifacts
        assert sum(k.startswith("metric_") for k in files) == art.n_segments, name
        # the group pictures are the groups the robot executes (the graspable partition)
        assert (sum(k.startswith("group_") for k in files) == len(art.groups)
                == res.report["alpha_executed"])
        assert "joints" not in files  # motion=False
        for key, path in files.items():
            if path.suffix == ".png":
                assert 15_000 < path.stat().st_size < 2_000_000, (name, key)
                img = _png(path)
                assert img.shape[0] >= 500 and img.shape[1] >= 800 and img[..., :3].std() > 0.05
        md = files["md"].read_text()
        assert res.report["plan"] in md and f"alpha = {res.report['alpha']}" in md
        assert f"alpha = {res.report['alpha_executed']}, groups" in md
        assert md.count("| pivot |") + md.count("| slide |") == art.n_segments
        json.loads(files["json"].read_text())  # strict JSON


def test_real_runs_differ(real_runs):
    (_, fa), (_, fb) = (real_runs[n] for n in REAL_PLANS)
    for key in ("metric_0", "metric_1", "group_0"):
        a, b = _png(fa[key]), _png(fb[key])
        assert a.shape != b.shape or np.abs(a - b).mean() > 0.005, key
    assert fa["json"].read_text() != fb["json"].read_text()


def test_joint_plots_drawn_in_another_process_are_the_same(tmp_path, run_motion):
    from regrasp_exec.executive.forked import Forked, can_fork

    report, art = run_motion
    here = write_reports(tmp_path / "here", report, art)
    calls = []

    class Failed:  # a process that gave nothing: the plots are drawn here instead
        def result(self):
            return False, None

    def failing(fn):
        calls.append(fn)
        return Failed()

    again = write_reports(tmp_path / "again", report, art, fork=failing)
    assert len(calls) == 1
    runs = [again]
    if can_fork():
        runs.append(write_reports(tmp_path / "forked", report, art, fork=Forked))
    for files in runs:
        assert files.keys() == here.keys()
        for key in ("joints", "joints_velocity", "html"):
            assert files[key].read_bytes() == here[key].read_bytes(), key
