"""Compare ``regrasp_exec.kinematics.ik_path.track_path`` with pin-pink on representative carry paths.

The object is the CheezIt-like box of the plans (0.158 x 0.06 x 0.21 m, centre at
(0.55, 0, 0.105), resting on the table at z = 0). It is held across its thin side
(finger closing along the box's y) from the top or from the robot's side, with
the hand in both orientations about the approach axis, and moved along the
carry screws of DESIGN.md: a 90 degree pivot about each bottom edge, a 0.1 m
slide, a 0.1 m pickup, and a 100 degree pour about a horizontal axis. The TCP
follows the object rigidly; its path is ScLERP-sampled at <= 1 cm / 0.02 rad.

Both methods start from the same ``solve_pose`` configuration of the first pose
and do at most the same number of corrections per sample. pink solves one QP per
correction: a FrameTask on the TCP, a weak PostureTask toward mid-range (its way of
using the redundancy), and its ConfigurationLimit as inequality constraints.

Rows ``ik.py`` and ``pink`` start from the same configuration (the largest-margin
``solve_pose`` solution of the first pose); ``ik.py*`` is ``ik_path.plan_path`` (every
distinct start solution, tracked forward and backward from the last pose),
``ik.py+`` / ``pink+`` each tracker from every distinct forward start solution, the
best kept (``--pink-multistart``; slow).

Usage: ``.venv/bin/python tools/compare_ik.py [--solver NAME] [--quick] [--pink-multistart]``
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from regrasp_exec.kinematics import ik, ik_path  # noqa: E402
from regrasp_exec.kinematics.robots import Robot, load_robot  # noqa: E402
from regrasp_exec.plan.parse import load_robot_spec  # noqa: E402

EXTENTS = np.array([0.158, 0.06, 0.21])
CENTRE = np.array([0.55, 0.0, 0.105])
DEPTH = 0.02  # m, TCP below the approach face
LIMIT_SLACK = 1e-4  # rad: pink's QP may end a hair outside a limit; not counted against it


def _pose(R: np.ndarray, p) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = p
    return M


def grasps() -> dict[str, np.ndarray]:
    """objMtcp of the four grasps (TCP z = approach, y = closing direction)."""
    ex, ey, ez = np.eye(3)
    out = {}
    top = np.array([0.0, 0.0, EXTENTS[2] / 2 - DEPTH])
    side = np.array([-EXTENTS[0] / 2 + DEPTH, 0.0, 0.05])
    for name, z, p in (("top", -ez, top), ("side", ex, side)):
        for flip, y in (("", ey), ("_flip", -ey)):
            x = np.cross(y, z)
            out[name + flip] = _pose(np.column_stack([x, y, z]), p)
    return out


def _screw_motion(axis, point, angle: float) -> np.ndarray:
    """World twist * angle of a rotation about ``axis`` through ``point``."""
    u = np.asarray(axis, float)
    u = u / np.linalg.norm(u)
    return np.concatenate([np.cross(np.asarray(point, float), u), u]) * angle


def motions() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Name -> (oMobj at the start, world displacement twist xi*theta)."""
    rest = _pose(np.eye(3), CENTRE)
    out = {}
    ez = np.array([0.0, 0.0, 1.0])
    for name, n in (("+x", [1, 0, 0]), ("-x", [-1, 0, 0]), ("+y", [0, 1, 0]), ("-y", [0, -1, 0])):
        n = np.array(n, float)
        u = np.cross(ez, n)
        point = CENTRE + n * (EXTENTS @ np.abs(n)) / 2
        point[2] = 0.0
        out[f"pivot{name}"] = (rest, _screw_motion(u, point, np.pi / 2))
    out["slide+y"] = (rest, np.array([0.0, 0.1, 0.0, 0.0, 0.0, 0.0]))
    out["pickup"] = (rest, np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0]))
    lifted = _pose(np.eye(3), CENTRE + [0.0, 0.0, 0.1])
    top = CENTRE + [0.0, 0.0, 0.1 + EXTENTS[2] / 2]
    out["pour_x"] = (lifted, _screw_motion([1, 0, 0], top, np.deg2rad(100)))
    out["pour_y"] = (lifted, _screw_motion([0, 1, 0], top, np.deg2rad(100)))
    return out


def tcp_path(oMobj: np.ndarray, xi: np.ndarray, objMtcp: np.ndarray,
             max_step_m: float = 0.01, max_step_rad: float = 0.02) -> np.ndarray:
    """TCP poses (T,4,4) of a rigidly held object moving along ``exp(xi*tau) oMobj``."""
    oMa = oMobj @ objMtcp
    oMb = pin.exp6(pin.Motion(xi)).homogeneous @ oMa
    body = pin.log6(pin.SE3(oMa).actInv(pin.SE3(oMb))).vector
    # Sample count from the TCP's own displacement (linear and angular).
    lin = np.linalg.norm(oMb[:3, 3] - oMa[:3, 3])
    n = int(np.ceil(max(lin / max_step_m, np.linalg.norm(body[3:]) / max_step_rad,
                        np.linalg.norm(body[:3]) / max_step_m, 1)))
    A = pin.SE3(oMa)
    return np.array([(A * pin.exp6(pin.Motion(body * (k / n)))).homogeneous for k in range(n + 1)])


class PinkTracker:
    """Track a TCP path with pink (QP differential IK, joint limits as constraints)."""

    def __init__(self, robot: Robot, opening: float, solver: str, settings: ik.IKSettings):
        import pink
        from pink.limits import ConfigurationLimit
        from pink.tasks import FrameTask, PostureTask

        self.pink = pink
        full = robot.model
        lock = [full.getJointId(n) for n in robot.spec.finger_joints]
        self.model = pin.buildReducedModel(full, lock, robot.full_q(robot.q_min * 0, opening))
        self.data = self.model.createData()
        self.frame = robot.spec.tcp_frame
        self.task = FrameTask(self.frame, position_cost=1.0, orientation_cost=1.0, lm_damping=1e-4)
        self.posture = PostureTask(cost=1e-3)
        self.posture.set_target(0.5 * (robot.q_min + robot.q_max))
        self.limits = [ConfigurationLimit(self.model, config_limit_gain=0.5)]
        self.solver = solver
        self.s = settings
        self.robot = robot

    def track(self, q0: np.ndarray, path: np.ndarray) -> dict:
        t0 = time.perf_counter()
        conf = self.pink.Configuration(self.model, self.data, np.asarray(q0, float).copy())
        qs, pe, re = [], [], []
        ok = True
        for M in path:
            target = pin.SE3(M[:3, :3].copy(), M[:3, 3].copy())
            self.task.set_target(target)
            q_prev = conf.q.copy()
            for _ in range(self.s.track_iters):
                err = pin.log6(conf.get_transform_frame_to_world(self.frame).actInv(target)).vector
                if np.linalg.norm(err[:3]) <= self.s.inner_pos_tol and \
                        np.linalg.norm(err[3:]) <= self.s.inner_rot_tol:
                    break
                v = self.pink.solve_ik(conf, [self.task, self.posture], 1.0, solver=self.solver,
                                       damping=1e-6, limits=self.limits, safety_break=False)
                conf.integrate_inplace(v, 1.0)
            cMt = conf.get_transform_frame_to_world(self.frame).actInv(target)
            p, r = np.linalg.norm(cMt.translation), np.linalg.norm(pin.log3(cMt.rotation))
            q = conf.q.copy()
            if p > self.s.pos_tol or r > self.s.rot_tol or np.any(q < self.robot.q_min - LIMIT_SLACK) \
                    or np.any(q > self.robot.q_max + LIMIT_SLACK) or np.abs(q - q_prev).max() > self.s.max_jump:
                ok = False
            qs.append(q)
            pe.append(p)
            re.append(r)
            if not ok:
                break
        qs = np.array(qs)
        return {"ok": ok, "pos": max(pe), "rot": max(re),
                "margin": float(np.min(ik.joint_margins(self.robot, qs))),
                "time": time.perf_counter() - t0, "samples": len(qs), "fail": "" if ok else
                f"sample {len(qs) - 1}: {pe[-1] * 1e3:.2f} mm / {re[-1]:.4f} rad"}


def _ik_row(res: ik.PathTracking) -> dict:
    return {"ok": res.ok, "pos": res.max_pos_error, "rot": res.max_rot_error,
            "margin": res.min_joint_margin, "time": res.time_s, "samples": len(res.q),
            "fail": "" if res.ok else str(res.failure)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--solver", default="osqp", help="qpsolvers backend for pink")
    ap.add_argument("--quick", action="store_true", help="top grasp only")
    ap.add_argument("--no-multistart", action="store_true",
                    help="skip ik_path.plan_path (ik.py*: every start solution, both ends)")
    ap.add_argument("--pink-multistart", action="store_true",
                    help="both trackers from every forward start solution (ik.py+, pink+; slow)")
    args = ap.parse_args(argv)
    import qpsolvers

    if args.solver not in qpsolvers.available_solvers:
        print(f"solver {args.solver!r} not in {qpsolvers.available_solvers}")
        return 2
    robot = load_robot(load_robot_spec(REPO / "robots" / "panda.yaml"))
    settings = ik.DEFAULT_SETTINGS
    pink_tracker = PinkTracker(robot, 0.06, args.solver, settings)
    q_home = np.array(robot.spec.q_home)
    rows = []
    gs = grasps()
    if args.quick:
        gs = {"top": gs["top"]}
    header = (f"{'path':<22} {'method':<7} {'ok':<4} {'samples':>7} {'pos mm':>7} {'rot mrad':>8} "
              f"{'margin':>7} {'time ms':>8}  failure")
    print(header)
    print("-" * len(header))
    totals = {m: [0, 0, 0.0, []] for m in ("ik.py", "pink", "ik.py+", "pink+", "ik.py*")}
    for gname, objMtcp in gs.items():
        for mname, (oMobj, xi) in motions().items():
            path = tcp_path(oMobj, xi, objMtcp)
            start = ik.solve_pose(robot, path[0], q_home, opening=0.06)
            name = f"{gname}/{mname}"
            if not start.ok:
                print(f"{name:<22} start pose: {start.failure}")
                continue
            mine = _ik_row(ik_path.track_path(robot, start.q, path, phase="carry", opening=0.06))
            theirs = pink_tracker.track(start.q, path)
            methods = [("ik.py", mine), ("pink", theirs)]
            if not args.no_multistart:
                plan = ik_path.plan_path(robot, path, q_home, phase="carry", opening=0.06)
                methods.append(("ik.py*", _ik_row(plan)))
            if args.pink_multistart:
                starts = [s_ for s_ in ik.solve_pose_all(robot, path[0], q_home, opening=0.06)[:8]
                          if s_.ok]
                for method in ("ik.py+", "pink+"):
                    runs = [_ik_row(ik_path.track_path(robot, s_.q, path, phase="carry", opening=0.06))
                            if method == "ik.py+" else pink_tracker.track(s_.q, path)
                            for s_ in starts]
                    good = [r_ for r_ in runs if r_["ok"]]
                    pick = max(good, key=lambda r_: r_["margin"]) if good else \
                        max(runs, key=lambda r_: r_["samples"])
                    methods.append((method, dict(pick, time=sum(r_["time"] for r_ in runs))))
            for method, r in methods:
                tot = totals[method]
                tot[0] += int(r["ok"])
                tot[1] += 1
                tot[2] += r["time"]
                if r["ok"]:
                    tot[3].append(r["margin"])
                print(f"{name:<22} {method:<7} {('yes' if r['ok'] else 'NO'):<4} "
                      f"{r['samples']:>3}/{len(path):<3} {r['pos'] * 1e3:>7.3f} {r['rot'] * 1e3:>8.3f} "
                      f"{r['margin']:>7.3f} {r['time'] * 1e3:>8.1f}  {r['fail']}")
            rows.append((name, mine, theirs))
    print()
    for method, (n_ok, n, t, margins) in totals.items():
        if n == 0:
            continue
        mean_margin = float(np.mean(margins)) if margins else float("nan")
        print(f"{method:<7} succeeded {n_ok}/{n}, mean min margin of successes {mean_margin:.3f} rad, "
              f"total time {t:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
