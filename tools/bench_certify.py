"""Benchmark of certified failures (regrasp_exec.motion.certify): speed, and how far a certificate holds.

Three parts, all on the grasp stages the executive computes (``run_plan(..., motion=False)``):

* ``feasible``: every shipped plan (all feasible): the full check (``samples_per_segment``
  5, every segment) must find nothing; time per plan.
* ``infeasible``: cheezit_pivot3 moved out of reach (x = 1.2 m: reach sphere; x = 0.85 m:
  the closing line toward the robot; tipped away about its far edge at x = 0.78 m; slid
  0.6 m along y at x = 0.8 m, no cell reachable throughout): time of the check that
  certifies it.
* ``suite``: the random task suite (``tasks.random_tasks``), optionally moved ``--shift`` m
  away from the robot (borderline reach, where a local search is most likely to miss a
  solution): how many tasks are certified, and each certified sample checked again with
  ``--heavy`` restarts per cell and sign from other seeds, every cell and sign without
  stopping early: a converged configuration refutes the certificate (counted: it must be
  0); near misses (within 5 mm / 0.05 rad, which would have left the sample undecided)
  are counted apart.

Also ``ik``: the 5-D IK on random reachable targets (forward kinematics of uniform random
configurations): the fraction of single restarts that converge, and targets missed by
``restarts`` + home (must be 0).

Times are wall-clock (``time.perf_counter``), the second of two identical calls (the first
pays for imports and caches).

Usage: ``.venv/bin/python tools/bench_certify.py [feasible] [infeasible] [suite] [ik]
[--tasks 200] [--seed 0] [--heavy 256]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def _stages(plan):
    from regrasp_exec.executive import RunOptions, run_plan
    from regrasp_exec.kinematics.robots import load_robot

    st = run_plan(plan, RunOptions(motion=False)).stages
    return st, load_robot(st.plan.robot, st.plan.robot_base.matrix())


def _certify(st, robot, **kw):
    from regrasp_exec.motion.certify import certify_task

    g = st.plan.robot.gripper
    return certify_task(robot, st.segments, st.candidates, st.regions,
                        extents=st.obj.box.extents, max_opening=g.max_opening, **kw)


def _timed(st, robot, **kw):
    _certify(st, robot, **kw)
    t0 = time.perf_counter()
    cert = _certify(st, robot, **kw)
    return cert, time.perf_counter() - t0


def feasible() -> None:
    times = []
    for path in sorted((REPO / "plans").glob("*.yaml")):
        st, robot = _stages(path)
        cert, dt = _timed(st, robot)
        times.append(dt)
        verdict = "CERTIFIED: " + cert.text if cert else "none"
        print(f"  {path.stem:40s} {dt * 1e3:7.1f} ms  {verdict}")
    print(f"feasible: {len(times)} plans, median {statistics.median(times) * 1e3:.1f} ms, "
          f"max {max(times) * 1e3:.1f} ms")


def _variant(**changes):
    from regrasp_exec.plan.parse import parse_plan

    base = REPO / "plans" / "cheezit_pivot3.yaml"
    data = yaml.safe_load(base.read_text())
    for key, value in changes.items():
        if key == "x":
            data["object"]["pose"]["xyz"][0] = value
        elif key == "pose":
            data["object"]["pose"] = value
        else:
            data[key] = value
    return parse_plan(data, base)


def infeasible() -> None:
    cases = {
        "x = 1.2 m": _variant(x=1.2),
        "x = 0.85 m": _variant(x=0.85),
        "x = 0.85 m, grid 3 cm": _variant(x=0.85, grid=0.03),
        "tipped away at x = 0.78 m": _variant(
            pose={"xyz": [0.78, 0.0, 0.105], "rpy_deg": [0, 0, 90]},
            motions=[{"pivot": {"edge": "+x", "angle_deg": 90}}]),
        "0.6 m slide along the edge": _variant(
            pose={"xyz": [0.8, -0.3, 0.105], "rpy_deg": [0, 0, 90]},
            motions=[{"slide": {"direction": [0, 1, 0], "distance": 0.6}}], grid=0.03),
    }
    for name, plan in cases.items():
        st, robot = _stages(plan)
        cert, dt = _timed(st, robot)
        print(f"  {name:28s} {dt * 1e3:7.1f} ms  {cert.text if cert else 'NOT certified'}")


def _shifted(d: dict, shift: float) -> dict:
    """The task moved ``shift`` m away from the robot's base (horizontally, radially): the
    object's pose, the points of its screws and its scan camera alike."""
    if not shift:
        return d
    xyz = d["object"].get("pose", {}).get("xyz")
    if xyz is None:  # a real scan keeps its pose
        return d
    r = np.hypot(xyz[0], xyz[1])
    delta = np.array([xyz[0], xyz[1], 0.0]) / r * shift
    move = lambda v: [float(a) for a in np.asarray(v, dtype=float) + delta]  # noqa: E731
    d["object"]["pose"]["xyz"] = move(xyz)
    if "scan" in d["object"] and "camera" in d["object"]["scan"]:
        d["object"]["scan"]["camera"] = move(d["object"]["scan"]["camera"])
    for m in d["motions"]:
        for body in m.values():
            if isinstance(body, dict) and "point" in body:
                body["point"] = move(body["point"])
    d["name"] = f"{d['name']}-out{shift:g}"
    return d


def _recheck(chk, i: int, f: float, restarts: int, seed: int):
    """Every cell and sign of a certified sample from ``restarts`` other random starts, no early
    stop: (converged, near misses, (best position error, its axis error))."""
    from regrasp_exec.kinematics.axis_ik import (
        AXIS_WEIGHT,
        NEAR_AXIS,
        NEAR_POS,
        _random_starts,
        solve_axis_batch,
    )

    P, U, _, _ = chk.targets(i, f)
    starts = _random_starts(chk.chain, restarts, seed)
    found = near = 0
    best = (np.inf, np.inf)
    for c in range(len(P)):
        for s in (1.0, -1.0):
            _, pos, ang, conv = solve_axis_batch(
                chk.chain, np.repeat(P[c:c + 1], restarts, 0),
                np.repeat(s * U[c:c + 1], restarts, 0), starts, stop_at_first=False)
            found += int(conv.sum())
            near += int(((pos < NEAR_POS) & (ang < NEAR_AXIS) & ~conv).sum())
            j = int(np.argmin(pos + AXIS_WEIGHT * ang))
            if pos[j] + AXIS_WEIGHT * ang[j] < best[0] + AXIS_WEIGHT * best[1]:
                best = (float(pos[j]), float(ang[j]))
    return found, near, best


def _recheck_throughout(chk, i: int, fractions, restarts: int, seed: int) -> int:
    """Cells and signs of segment ``i`` that ``restarts`` other random starts reach at every
    sample (each refutes an ``unreachable_throughout`` certificate)."""
    from regrasp_exec.kinematics.axis_ik import _random_starts, solve_axis_batch

    starts = _random_starts(chk.chain, restarts, seed)
    held = 0
    for cell in np.flatnonzero(chk.cells[i]):
        for s in (1.0, -1.0):
            for f in fractions:
                P, U, inside = chk._world(i, f, np.array([cell]))
                if not inside[0]:
                    break
                *_, conv = solve_axis_batch(chk.chain, np.repeat(P, restarts, 0),
                                            np.repeat(s * U, restarts, 0), starts)
                if not conv.any():
                    break
            else:
                held += 1
    return held


def suite(n: int, seed: int, heavy: int, shift: float = 0.0) -> None:
    from regrasp_exec.motion.certify import NEAR_AXIS, NEAR_POS, _Checker
    from regrasp_exec.plan.parse import parse_plan
    from regrasp_exec.suite.tasks import random_tasks

    kinds: dict[str, int] = {}
    refuted, close, times, certified_times, failed = 0, 0, [], [], 0
    for k, d in enumerate(random_tasks(n, seed)):
        d = _shifted(d, shift)
        try:
            st, robot = _stages(parse_plan(d, REPO / "plans" / f"{d['name']}.yaml"))
        except Exception as exc:  # noqa: BLE001 - a task the pipeline rejects is counted apart
            failed += 1
            print(f"  task {k}: pipeline error {type(exc).__name__}: {exc}")
            continue
        t0 = time.perf_counter()
        cert = _certify(st, robot)
        dt = time.perf_counter() - t0
        (certified_times if cert else times).append(dt)
        if cert is None:
            continue
        kinds[cert.kind] = kinds.get(cert.kind, 0) + 1
        note = ""
        if cert.kind == "unreachable" and cert.restarts:
            g = st.plan.robot.gripper
            chk = _Checker(robot, st.segments, st.candidates, st.regions, st.obj.box.extents,
                           g.max_opening, heavy, 1000 + k)
            found, near, best = _recheck(chk, cert.segment, cert.fraction, heavy, 1000 + k)
            refuted += found > 0
            close += found == 0 and near > 0
            note = (f" [{'REFUTED' if found else 'holds'}: {heavy} restarts per cell and sign: "
                    f"{found} converged, {near} within {NEAR_POS * 1e3:.0f} mm / {NEAR_AXIS} rad; "
                    f"best {best[0] * 1e3:.2f} mm / {best[1]:.3f} rad]")
        if cert.kind == "unreachable_throughout":
            g = st.plan.robot.gripper
            chk = _Checker(robot, st.segments, st.candidates, st.regions, st.obj.box.extents,
                           g.max_opening, heavy, 1000 + k)
            held = _recheck_throughout(chk, cert.segment, np.linspace(0, 1, 5), heavy, 1000 + k)
            refuted += held > 0
            note = (f" [{'REFUTED' if held else 'holds'}: {heavy} restarts per cell, sign and "
                    f"sample: {held} cells and signs reached at every sample]")
        print(f"  task {k} ({d['name']}): {dt * 1e3:.0f} ms {cert.text}{note}")
    total = sum(kinds.values())
    print(f"suite seed {seed} (moved {shift:g} m out): {n} tasks, {failed} pipeline errors, "
          f"{total} certified {kinds}, "
          f"re-checked with {heavy} restarts per cell and sign: {refuted} refuted (a converged "
          f"configuration), {close} with a near miss only")
    if times:
        print(f"  not certified: median {statistics.median(times) * 1e3:.0f} ms, "
              f"max {max(times) * 1e3:.0f} ms")
    if certified_times:
        print(f"  certified: median {statistics.median(certified_times) * 1e3:.0f} ms, "
              f"max {max(certified_times) * 1e3:.0f} ms")


def ik(restarts: int = 16, n: int = 500) -> None:
    from regrasp_exec.kinematics.axis_ik import _starts, arm_chain, chain_fk, solve_axis_batch
    from regrasp_exec.kinematics.robots import load_robot
    from regrasp_exec.plan.parse import load_robot_spec

    chain = arm_chain(load_robot(load_robot_spec(REPO / "robots" / "panda.yaml")))
    rng = np.random.default_rng(3)
    Q = chain.q_min + rng.random((n, 7)) * (chain.q_max - chain.q_min)
    R, p, _, _ = chain_fk(chain, Q)
    starts = _starts(chain, restarts, 0)
    K = len(starts)
    t0 = time.perf_counter()
    _, _, _, conv = solve_axis_batch(chain, np.repeat(p, K, 0), np.repeat(R[:, :, 1], K, 0),
                                     np.tile(starts, (n, 1)), stop_at_first=False)
    dt = time.perf_counter() - t0
    rate = conv.reshape(n, K).mean(axis=1)
    print(f"ik: {n} random reachable targets x {K} starts in {dt:.2f} s "
          f"({dt / (n * K) * 1e6:.1f} us per start); single-start success mean {rate.mean():.2f}, "
          f"worst target {rate.min():.2f}; targets missed by all {K}: {int((rate == 0).sum())}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("parts", nargs="*", default=["feasible", "infeasible", "ik"],
                    choices=["feasible", "infeasible", "suite", "ik"])
    ap.add_argument("--tasks", type=int, default=200, help="tasks of the random suite")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random suite")
    ap.add_argument("--shift", type=float, default=0.0,
                    help="move every suite task this far away from the robot (m): borderline reach")
    ap.add_argument("--heavy", type=int, default=256,
                    help="restarts per cell and sign of the re-check of a certified sample")
    args = ap.parse_args(argv)
    for part in args.parts:
        if part == "feasible":
            feasible()
        elif part == "infeasible":
            infeasible()
        elif part == "suite":
            suite(args.tasks, args.seed, args.heavy, args.shift)
        else:
            ik()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
