"""Benchmark of the grasp metric solvers on real plans (the metric speed issue).

For every segment of each plan, on the same candidates (the plan's supported
candidate pairs in the world frame at the segment's start pose), in one run:

* ``cvxpy-paper``: the paper's approach, one CVXPY problem built and solved with
  Clarabel per candidate (written here from DESIGN.md section 4);
* ``cvxpy-dpp``: ``grasp_metric.solve_eta(..., solver="cvxpy")`` (the same SOCP as
  one parametric CVXPY problem compiled once, Clarabel per candidate);
* ``ipopt``: ``grasp_metric.solve_eta(..., solver="ipopt")`` (CasADi + IPOPT);
* ``fast``: the default path as ``regrasp run`` takes it
  (``grasp_metric.evaluate_segments`` -> ``metric_fast.solve_batches``: all
  segments in one call, those of the same SOCP structure in one batch), on all
  candidates; per segment its share of that call, and (``alone``) the segment
  solved by itself (``solve_eta(..., solver="fast")``).

The per-candidate solvers run on a seeded random subset (``--subset`` per
segment) and their time is extrapolated per candidate; eta agreement (largest
difference relative to the segment's eta range on the subset, from the
``cvxpy-paper`` reference) and region agreement (``eta_n >= thresholds.eta``
after min-max normalization over the subset's feasible candidates, via
``regions.grasping_regions``) are checked on that subset. Then the fast path's
time at several grid sizes. Times are wall-clock (``time.perf_counter``); the
fast path is timed as the best of ``--repeat`` runs.

Usage: ``.venv/bin/python tools/bench_metric.py [PLAN.yaml ...] [--subset 150]``
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from regrasp_exec.exceptions import MetricError  # noqa: E402
from regrasp_exec.metric.grasp_metric import (  # noqa: E402
    GRAVITY,
    MetricParams,
    contact_frames,
    evaluate_segments,
    make_candidates,
    solve_eta,
)
from regrasp_exec.metric.regions import grasping_regions  # noqa: E402
from regrasp_exec.perception.point_cloud import build_object  # noqa: E402
from regrasp_exec.plan.parse import load_plan  # noqa: E402
from regrasp_exec.plan.screws import plan_segments  # noqa: E402

DEFAULT_PLANS = ("plans/cheezit_pivot3.yaml", "plans/cheezit_slide_pivot_pickup.yaml")


def segment_problems(plan, grid: float):
    """(list of (segment, contacts (N,2,3), normals (N,2,3), com) per segment, supported
    candidates only; the default path on them as ``regrasp run`` takes it, a callable
    ``params -> (eta (S, N), per-segment time s)``)."""
    obj = build_object(plan.object, plan.environment.table_height)
    segments = plan_segments(
        plan.motions, obj.box.oMb, obj.box.extents, obj.table_height, file=str(plan.path)
    )
    cands = make_candidates(
        obj.box.extents,
        obj.points_body,
        plan.robot.gripper.max_opening,
        grid,
        file=str(plan.path),
        key_path="object",
    )
    idx = np.flatnonzero(cands.supported)
    out = []
    for seg in segments:
        oMb = np.asarray(seg.start_pose, dtype=float)
        R, p = oMb[:3, :3], oMb[:3, 3]
        out.append(
            (seg, cands.contacts_body[idx] @ R.T + p, cands.normals_body[idx] @ R.T, p.copy())
        )

    def default(params):
        res = evaluate_segments(cands, obj, segments, params)
        return res.eta[:, idx], res.per_segment_time_s

    return out, default


def cvxpy_paper(contacts, normals, screw, com, env_points, env_sliding, params) -> np.ndarray:
    """The paper's way: a fresh CVXPY problem per candidate, solved with Clarabel."""
    import cvxpy as cp

    u = np.asarray(screw.axis, float) / np.linalg.norm(screw.axis)
    ref = com if screw.is_translation else np.asarray(screw.point, float)
    v = np.r_[u, np.zeros(3)] if screw.is_translation else np.r_[np.zeros(3), u]
    sliding = np.linalg.norm(env_sliding) > 1e-9
    fg = params.mass * GRAVITY
    w_g = np.r_[fg, np.cross(com - ref, fg)]
    eta = np.empty(len(contacts))
    for i, (cs, frames) in enumerate(zip(contacts, contact_frames(normals))):
        t = cp.Variable()
        total = w_g
        cons = []
        for c, R in zip(cs, frames):
            f = cp.Variable(4)
            Gk = np.zeros((6, 4))
            Gk[:3, :3] = R
            Gk[3:, :3] = np.cross(c - ref, R.T).T
            Gk[3:, 3] = R[:, 2]
            total = total + Gk @ f
            cons += [
                cp.SOC(params.mu * f[2], cp.hstack([f[0], f[1], f[3] / params.e_r])),
                cp.abs(f[3]) <= params.sigma * f[2],
                f[2] >= 0,
                f[2] <= params.f_max,
            ]
        for e in env_points:
            r = e - ref
            if sliding:
                fn = cp.Variable(nonneg=True)
                d = np.array([0.0, 0.0, 1.0]) - params.mu_env * env_sliding / np.linalg.norm(
                    env_sliding
                )
                total = total + fn * np.r_[d, np.cross(r, d)]
            else:
                g = cp.Variable(3)
                total = total + np.vstack([np.eye(3), np.cross(r, np.eye(3)).T]) @ g
                cons += [cp.SOC(params.mu_env * g[2], g[:2])]
        cons.append(total == t * v)
        prob = cp.Problem(cp.Maximize(t), cons)
        prob.solve(solver=cp.CLARABEL)
        if prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            eta[i] = float(prob.value)
        elif prob.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            eta[i] = -np.inf
        elif prob.status in (cp.UNBOUNDED, cp.UNBOUNDED_INACCURATE):
            eta[i] = np.inf
        else:
            raise MetricError(f"Clarabel: {prob.status} on candidate {i}")
    return eta


def timed(fn, *args, repeat: int = 1, **kwargs):
    """(output of the fastest of ``repeat`` calls of fn(*args, **kwargs), its wall time in s)."""
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = fn(*args, **kwargs)
        t = time.perf_counter() - t0
        if t < best:
            best, out = t, res
    return out, best


def agreement(eta: np.ndarray, ref: np.ndarray, threshold: float) -> tuple[float, float, bool]:
    """(largest |eta - ref| / ref range over finite ref, share of equal region membership,
    same infeasible set)."""
    fin = np.isfinite(ref)
    same_inf = bool(np.array_equal(np.isfinite(eta), fin))
    if not fin.any():
        return 0.0, 1.0, same_inf
    span = float(ref[fin].max() - ref[fin].min())
    diff = float(np.max(np.abs(eta[fin] - ref[fin]))) if np.all(np.isfinite(eta[fin])) else np.inf
    rel = diff / span if span > 0 else (0.0 if diff == 0 else np.inf)
    ok = np.ones(len(ref), dtype=bool)
    _, reg = grasping_regions(np.stack([eta, ref]), ok, threshold)
    return rel, float(np.mean(reg[0] == reg[1])), same_inf


def bench_plan(path: Path, subset: int, seed: int, repeat: int, ipopt: bool) -> dict:
    plan = load_plan(path)
    params = MetricParams.from_plan(plan)
    th = plan.thresholds.eta
    rng = np.random.default_rng(seed)
    print(
        f"\n== {plan.name} ({path.relative_to(REPO) if path.is_relative_to(REPO) else path}), "
        f"grid {plan.grid} m, mass {params.mass} kg =="
    )
    head = (
        f"{'seg':>3} {'kind':<7} {'cands':>5} {'sub':>4} | {'paper ms/c':>10} {'dpp ms/c':>9} "
        f"{'ipopt ms/c':>10} {'alone ms':>8} {'fast ms':>8} {'fast us/c':>9} | {'x paper':>7} "
        f"{'x dpp':>6} "
        f"| {'d/range':>8} {'region':>6} {'inf=':>4} | {'ipopt d/r':>9} {'ipopt rg':>8}"
    )
    print(head)
    tot = dict(n=0, paper=0.0, dpp=0.0, ipopt=0.0, fast=0.0)
    worst = dict(rel=0.0, region=1.0, inf=True)
    probs, default = segment_problems(plan, plan.grid)
    (eta_plan, seg_times), t_plan = timed(default, params, repeat=repeat)
    for (seg, contacts, normals, com), eta_seg, t_seg in zip(probs, eta_plan, seg_times):
        n = len(contacts)
        sub = np.sort(rng.choice(n, size=min(subset, n), replace=False))
        args = (seg.screw, com, seg.env_points, seg.env_sliding, params)
        cvxpy_paper(contacts[:1], normals[:1], *args)  # import cvxpy and Clarabel outside the timing
        ref, t_paper = timed(cvxpy_paper, contacts[sub], normals[sub], *args)
        solve_eta(contacts[:1], normals[:1], *args, solver="cvxpy")  # compile the DPP problem once
        dpp, t_dpp = timed(solve_eta, contacts[sub], normals[sub], *args, solver="cvxpy")
        if ipopt:
            solve_eta(contacts[:1], normals[:1], *args, solver="ipopt")  # build the NLP once
            try:
                ip, t_ip = timed(solve_eta, contacts[sub], normals[sub], *args, solver="ipopt")
            except MetricError as e:
                ip, t_ip = None, np.nan
                print(f"    ipopt failed: {e}")
        else:
            ip, t_ip = None, np.nan
        _, t_alone = timed(solve_eta, contacts, normals, *args, solver="fast", repeat=repeat)
        fast, t_fast = eta_seg, t_seg
        m = len(sub)
        per = dict(paper=t_paper / m, dpp=t_dpp / m, ipopt=t_ip / m, fast=t_fast / n)
        rel, reg, same_inf = agreement(fast[sub], ref, th)
        rel_i, reg_i, _ = agreement(ip, ref, th) if ip is not None else (np.nan, np.nan, True)
        print(
            f"{seg.index:>3} {seg.kind:<7} {n:>5} {m:>4} | {1e3 * per['paper']:>10.2f} "
            f"{1e3 * per['dpp']:>9.2f} {1e3 * per['ipopt']:>10.2f} {1e3 * t_alone:>8.1f} "
            f"{1e3 * t_fast:>8.1f} "
            f"{1e6 * per['fast']:>9.1f} | {per['paper'] / per['fast']:>7.0f} "
            f"{per['dpp'] / per['fast']:>6.0f} | {rel:>8.1e} {100 * reg:>5.1f}% "
            f"{'yes' if same_inf else 'NO':>4} | {rel_i:>9.1e} {100 * reg_i:>7.1f}%"
        )
        tot["n"] += n
        for k in ("paper", "dpp", "ipopt"):
            tot[k] += per[k] * n
        worst["rel"] = max(worst["rel"], rel)
        worst["region"] = min(worst["region"], reg)
        worst["inf"] &= same_inf
    tot["fast"] = t_plan
    print(
        f"plan: {tot['n']} candidates; cvxpy-paper {tot['paper']:.1f} s, cvxpy-dpp {tot['dpp']:.1f} s, "
        f"ipopt {tot['ipopt']:.1f} s (extrapolated per candidate), fast {1e3 * tot['fast']:.0f} ms "
        f"-> x{tot['paper'] / tot['fast']:.0f} vs paper, x{tot['dpp'] / tot['fast']:.0f} vs dpp, "
        f"x{tot['ipopt'] / tot['fast']:.0f} vs ipopt; worst d/range {worst['rel']:.1e}, "
        f"worst region agreement {100 * worst['region']:.1f}%, same infeasible sets: {worst['inf']}"
    )
    return plan


def grid_scaling(plan, grids, repeat: int) -> None:
    params = MetricParams.from_plan(plan)
    print(f"\nfast path vs grid, {plan.name} (all segments, best of {repeat}):")
    print(f"{'grid m':>7} {'cands':>6} {'time ms':>8} {'us/cand':>8}")
    for grid in grids:
        probs, default = segment_problems(plan, grid)
        _, total = timed(default, params, repeat=repeat)
        n = sum(len(contacts) for _, contacts, _, _ in probs)
        print(f"{grid:>7.3f} {n:>6} {1e3 * total:>8.1f} {1e6 * total / max(n, 1):>8.1f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("plans", nargs="*", default=list(DEFAULT_PLANS))
    ap.add_argument(
        "--subset", type=int, default=150, help="candidates per segment for the slow solvers"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--repeat", type=int, default=3, help="runs of the fast path (best is reported)"
    )
    ap.add_argument("--grids", type=float, nargs="*", default=[0.02, 0.01, 0.005])
    ap.add_argument("--no-ipopt", action="store_true")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    print(
        "columns: ms/c = wall time per candidate (per-candidate solvers on the subset 'sub', "
        "extrapolated); x paper / x dpp = per-candidate time ratio to the fast path; d/range = "
        "largest |eta_fast - eta_paper| / (max - min of eta_paper) on the subset; region = share of "
        "the subset whose membership eta_n >= thresholds.eta agrees; inf= : same infeasible set"
    )
    plans = []
    for p in args.plans:
        path = (REPO / p) if not Path(p).is_absolute() else Path(p)
        plans.append(bench_plan(path, args.subset, args.seed, args.repeat, not args.no_ipopt))
    for plan in plans:
        grid_scaling(plan, args.grids, args.repeat)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
