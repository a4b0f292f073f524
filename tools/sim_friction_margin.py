"""Physics against the metric: at which gripper friction does each executed grasp slip?

For each plan, the motion is planned once with the plan's friction. The grasps it
executes are then kept, and the gripper friction is lowered step by step:

- physics: the trajectory simulated in MuJoCo with that friction
  (:func:`regrasp_exec.physics.simulate.simulate`, ``gripper_friction``): pass, or the cause;
- metric: the raw ``eta`` of each executed grasp on each of its segments, solved again
  with that friction (:func:`regrasp_exec.metric.grasp_metric.solve_eta`). ``eta < 0`` means the
  fingers cannot even hold the object against gravity and the table while it moves
  quasi-statically: the metric predicts a slip.

It prints, per plan, the smallest friction where physics passes and the smallest
where every ``eta`` stays positive; the two agree when the metric's soft-finger model
predicts what the physics does.

Usage: ``.venv/bin/python tools/sim_friction_margin.py [PLAN ...] [--mu 0.4,0.3,...]``
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

MUS = "0.4,0.3,0.2,0.15,0.1,0.07,0.05,0.03,0.02"


def _eta(stages, group_segments, cand: int, mu: float) -> list[float]:
    """Raw eta of candidate ``cand`` on each segment at gripper friction ``mu``."""
    from regrasp_exec.metric.grasp_metric import MetricParams, solve_eta

    plan, cands = stages.plan, stages.candidates
    g = plan.robot.gripper
    params = MetricParams(mass=plan.object.mass, mu=mu, e_r=g.e_r, sigma=g.sigma, f_max=g.f_max,
                          mu_env=plan.environment.friction.table)
    out = []
    for s in group_segments:
        seg = stages.segments[s]
        M = np.asarray(seg.start_pose, float)
        c = cands.contacts_body[cand] @ M[:3, :3].T + M[:3, 3]
        n = cands.normals_body[cand] @ M[:3, :3].T
        out.append(float(solve_eta(c[None], n[None], seg.screw, M[:3, 3], seg.env_points,
                                   seg.env_sliding, params)[0]))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("plans", nargs="*", type=Path)
    ap.add_argument("--mu", default=MUS, help="gripper frictions to try, comma-separated")
    args = ap.parse_args(argv)
    plans = args.plans or [REPO / "plans" / f"{o}_{s}.yaml" for o in
                           ("cheezit", "domino", "ritz", "pringles")
                           for s in ("pivot3", "slide_pivot_slide", "slide_pivot_pickup")]
    mus = [float(x) for x in args.mu.split(",")]

    from regrasp_exec.executive import RunOptions, run_plan
    from regrasp_exec.physics.simulate import SimParams, simulate

    print("| plan | grasps (segments: eta at the plan's mu) | physics passes down to mu | "
          "eta > 0 down to mu | first physics failure |")
    print("|---|---|---|---|---|")
    for path in plans:
        result = run_plan(path, RunOptions())
        if result.trajectory is None:
            print(f"| {path.stem} | no feasible motion | | | |")
            continue
        used = result.report["motion"]["grasps_executed"]
        physics, metric, first = {}, {}, ""
        for mu in mus:
            sim = simulate(result.report, result.trajectory, plan=result.plan,
                           params=SimParams(gripper_friction=mu))
            physics[mu] = sim.ok
            if not sim.ok and not first:
                first = f"mu {mu:g}: {sim.cause}: {sim.detail}"
            metric[mu] = min(min(_eta(result.stages, g["segments"], g["cand_index"], mu))
                             for g in used)
        mu0 = result.plan.environment.friction.gripper
        grasps = "; ".join(f"{g['segments']}: " + ", ".join(
            f"{e:.1f}" for e in _eta(result.stages, g["segments"], g["cand_index"], mu0))
            for g in used)

        def lowest(ok: dict) -> str:
            passing = [m for m in mus if ok[m]]
            low = None
            for m in mus:  # the friction goes down: the last one of the first passing run
                if not ok[m]:
                    break
                low = m
            return f"{low:g}" if low is not None else "none" + (
                f" (passes at {passing})" if passing else "")

        print(f"| {path.stem} | {grasps} | {lowest(physics)} | "
              f"{lowest({m: metric[m] > 0 for m in mus})} | {first} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
