"""Which part of a relaxed motion makes the object slip in MuJoCo: its joints or its timing.

``regrasp run --relax`` moves a grasp's joint path along the arm's self-motion (relax.py):
the TCP follows the same path, but the joints differ and so does the time law. For one
trial of a sweep (``--plans``/``--poses``/``--seed`` as ``regrasp sweep``), this plans the
motion as tracked and relaxed, checks that both use the same grasps, and then simulates
four motions (simulate.py): each run's own, and two splices where one carry (``--carry``,
0 = the first) follows the joints of one run at the timing of the other. The timing is
carried over along the TCP path: each sample of the timing run's carry is matched, by the
fraction of the TCP arc length (translation plus 0.1 m per rad), to the same point of the
joint run's carry, whose joints are interpolated there. Everything before and after the
carry is the joint run's, so the splice starts and ends where that run does.

    .venv/bin/python tools/physics_splice.py plans/domino_slide_pivot_pickup.yaml --pose 2

prints, per motion, the largest slip of the object in the hand and the check's verdict.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from regrasp_exec.executive import run_plan  # noqa: E402
from regrasp_exec.kinematics.robots import load_robot  # noqa: E402
from regrasp_exec.physics.simulate import simulate  # noqa: E402
from regrasp_exec.plan.parse import load_plan  # noqa: E402
from regrasp_exec.suite.sweep import SweepOptions, _moved_plan, make_trials  # noqa: E402
from regrasp_exec.timing.phases import fk_tcp  # noqa: E402

ROT_WEIGHT_M = 0.1
"""Metres of TCP arc per radian of TCP rotation, for matching two carries' samples."""


def carry_samples(result, n: int) -> np.ndarray:
    """Trajectory sample indices of the ``n``-th carry phase of a run."""
    phases = result.report["motion"]["phases"]
    carries = [i for i, p in enumerate(phases) if p["name"] == "carry"]
    if n >= len(carries):
        raise SystemExit(f"--carry {n}: the motion has {len(carries)} carries")
    return np.flatnonzero(np.asarray(result.trajectory["phase"]) == carries[n])


def arc_fraction(oMtcp: np.ndarray) -> np.ndarray:
    """Fraction (0..1) of the TCP path's arc length at each pose (T,4,4)."""
    dp = np.linalg.norm(np.diff(oMtcp[:, :3, 3], axis=0), axis=1)
    R = np.einsum("kji,kjl->kil", oMtcp[:-1, :3, :3], oMtcp[1:, :3, :3])
    da = np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))
    s = np.concatenate([[0.0], np.cumsum(dp + ROT_WEIGHT_M * da)])
    return s / max(s[-1], 1e-12)


def splice(robot, joints, timing, n: int) -> dict:
    """The trajectory of run ``joints`` with its ``n``-th carry re-timed like ``timing``'s."""
    xj, xt = carry_samples(joints, n), carry_samples(timing, n)
    Tj, Tt = joints.trajectory, timing.trajectory
    qj = np.asarray(Tj["q"], float)[xj]
    sj = arc_fraction(fk_tcp(robot, qj))
    st = arc_fraction(fk_tcp(robot, np.asarray(Tt["q"], float)[xt]))
    q = np.stack([np.interp(st, sj, qj[:, i]) for i in range(qj.shape[1])], axis=1)
    middle = {"q": q, "object_pose": np.asarray(Tt["object_pose"], float)[xt]}
    out = {}
    for key in ("q", "gripper", "phase", "object_pose"):
        a = np.asarray(Tj[key])
        mid = middle.get(key)
        if mid is None:  # the opening and the phase index of the joint run's carry
            mid = np.repeat(a[xj[:1]], len(xt), axis=0)
        out[key] = np.concatenate([a[: xj[0]], mid, a[xj[-1] + 1:]])
    dt = float(Tj["t"][1] - Tj["t"][0])
    out["t"] = np.arange(len(out["q"])) * dt
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("plan", type=Path)
    ap.add_argument("--pose", type=int, default=0, help="pose index of the sweep trial")
    ap.add_argument("--poses", type=int, default=4, help="poses per plan of the sweep")
    ap.add_argument("--seed", type=int, default=0, help="the sweep's seed")
    ap.add_argument("--carry", type=int, default=0, help="which carry to splice (0 = first)")
    args = ap.parse_args(argv)
    trial = make_trials([args.plan], args.poses, args.seed)[args.pose]
    runs = {}
    with tempfile.TemporaryDirectory() as work:
        plan = _moved_plan(load_plan(trial.plan), trial, Path(work))
        for relax in (False, True):
            opts = dataclasses.replace(SweepOptions(relax=relax).run_options(), workers=1)
            res = run_plan(plan, opts)
            if res.trajectory is None:
                raise SystemExit(f"{trial.id}: no motion {'relaxed' if relax else 'tracked'}")
            runs["relaxed" if relax else "tracked"] = res
    grasps = {k: [g["cand_index"] for g in r.report["motion"]["grasps_executed"]]
              for k, r in runs.items()}
    if grasps["tracked"] != grasps["relaxed"]:
        raise SystemExit(f"{trial.id}: the runs use different grasps {grasps}: nothing to splice")
    robot = load_robot(plan.robot, plan.robot_base.matrix())
    print(f"{trial.id}: grasps {grasps['tracked']}, carry {args.carry} spliced")
    print(f"{'joints':>8} {'timing':>8} {'carry s':>8} {'max slip mm':>12}  verdict")
    for jk in ("tracked", "relaxed"):
        for tk in ("tracked", "relaxed"):
            J, T = runs[jk], runs[tk]
            traj = J.trajectory if jk == tk else splice(robot, J, T, args.carry)
            sim = simulate(J.report, traj, plan=plan)
            dur = len(carry_samples(T, args.carry)) * 0.001
            print(f"{jk:>8} {tk:>8} {dur:8.3f} {sim.max_slip_m * 1e3:12.1f}  "
                  f"{'pass' if sim.ok else sim.cause}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
