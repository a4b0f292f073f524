"""Where a run's CPU goes: the grasp tries by outcome and by stage, and how tight a cheap
lower bound of a compared try's robot time is.

Runs each plan in this process with ``RunOptions(workers=1)`` (no forked tries: every try
is computed and timed here) and prints, over all plans:

- the run's CPU and the share of the grasp tries (``attempt._Attempts._try_grasp``), the
  tries counted and timed by outcome (feasible, or the phase and cause of the failure);
- the CPU of the stages of a try, each timed inclusively wherever it is called (a
  collision check made by the transit's timing counts in both rows, so the rows overlap):
  the carry's layer graph (``motion.carry.plan_carry``), the self-motion smoothing, the
  transit's planning, the collision checks (``collision.check_path``, by the phase
  checked), the transit's and the carry's timing, the hand checks;
- for the comparison of a group's feasible grasps (``tries._Tries._compare_grasps``): how
  many tries it made beyond the first feasible one, and a lower bound of each compared
  try's robot time: the exact durations of its close, carry and own retreat plus, for the
  way there (the previous retreat, the transit and the approach, one motion from rest to
  rest), the time the joint farthest from its end needs at its velocity and acceleration
  limits (:func:`rest_to_rest_bound`). A try whose bound is at least the best robot time
  found before it in its group could have been left after its carry (branch and bound,
  issue 30): the tool counts those and the CPU of their transit timing.

Usage::

    python tools/profile_tries.py plans/cheezit_pivot3.yaml [more plans ...]

CPU times are the process's (``time.process_time``): on a shared machine they grow with
the load much less than wall times.
"""

from __future__ import annotations

import argparse
import collections
import math
import sys
import time
from pathlib import Path

import numpy as np

#: (module, object, attribute, stage label): the stages timed, outermost first
STAGES = [
    ("regrasp_exec.motion.carry", None, "plan_carry", "carry layers (plan_carry)"),
    ("regrasp_exec.motion.smoothing", None, "smooth_self_motion", "self-motion smoothing"),
    ("regrasp_exec.timing.transit_timing", None, "retimed_transit", "transit timing"),
    ("regrasp_exec.timing.phase_timing", None, "retimed_path", "carry timing"),
    ("regrasp_exec.executive.attempt", "_Attempts", "_transit", "transit planning"),
    ("regrasp_exec.executive.attempt", "_Attempts", "_faster", "shorter transit"),
    ("regrasp_exec.grasps.hand_check", None, "hand_path_hit", "hand checks"),
    ("regrasp_exec.collision.check", None, "check_path", "collision checks"),
]


def rest_to_rest_bound(dq: np.ndarray, v_max: np.ndarray, a_max: np.ndarray) -> float:
    """The least time (s) in which every joint moves by ``dq`` (rad), from rest to rest,
    within its velocity and acceleration limits (the joint that needs longest decides):
    ``|d| / v + v / a`` when the joint reaches its top speed (``|d| >= v^2 / a``), else
    ``2 sqrt(|d| / a)``. Any motion between the two configurations takes at least this."""
    d = np.abs(np.asarray(dq, dtype=float))
    v, a = np.asarray(v_max, dtype=float), np.asarray(a_max, dtype=float)
    t = np.where(d >= v * v / a, d / v + v / a, 2.0 * np.sqrt(d / a))
    return float(t.max()) if t.size else 0.0


class StageClock:
    """CPU per stage label of the functions wrapped by :meth:`timed`, inclusive of what they
    call; a call of a label inside a call of the same label counts once."""

    def __init__(self):
        self.cpu: dict[str, float] = collections.defaultdict(float)
        self.calls: dict[str, int] = collections.defaultdict(int)
        self._open: collections.Counter = collections.Counter()

    def timed(self, label: str, fn):
        def wrapper(*args, **kwargs):
            if self._open[label]:
                return fn(*args, **kwargs)
            self._open[label] += 1
            t0 = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.cpu[label] += time.process_time() - t0
                self.calls[label] += 1
                self._open[label] -= 1
        return wrapper


def _collision_label(args, kwargs) -> str:
    return f"collision checks ({kwargs.get('phase') or 'no phase'})"


def install(clock: StageClock) -> dict:
    """Wrap the stages (``STAGES``) and the tries; returns the try and comparison records."""
    import importlib

    from regrasp_exec.exceptions import MotionFailure

    rec = {"tries": collections.defaultdict(lambda: [0, 0.0]), "groups": [], "after": {}}
    for mod_name, cls, attr, label in STAGES:
        mod = importlib.import_module(mod_name)
        owner = getattr(mod, cls) if cls else mod
        fn = getattr(owner, attr)
        if attr == "check_path":
            def by_phase(*a, _fn=fn, **k):
                return clock.timed(_collision_label(a, k), _fn)(*a, **k)
            wrapped = by_phase
        else:
            wrapped = clock.timed(label, fn)
        setattr(owner, attr, wrapped)
        # the modules that imported the function by name call their own reference
        for other in list(sys.modules.values()):
            name = getattr(other, "__name__", "")
            if (cls is None and name.startswith("regrasp_exec")
                    and getattr(other, attr, None) is fn):
                setattr(other, attr, wrapped)

    attempt = importlib.import_module("regrasp_exec.executive.attempt")
    tries = importlib.import_module("regrasp_exec.executive.tries")
    try_grasp = attempt._Attempts._try_grasp
    transit_cpu = {"t": 0.0}
    # (_try_grasp imports it from timing.transit_timing when called: this wrapper)
    tt = importlib.import_module("regrasp_exec.timing.transit_timing")
    timed_transit = tt.retimed_transit

    def transit_clocked(*a, **k):
        t0 = time.process_time()
        try:
            return timed_transit(*a, **k)
        finally:
            transit_cpu["t"] += time.process_time() - t0
    tt.retimed_transit = transit_clocked

    def try_clocked(self, *a, **k):
        transit_cpu["t"] = 0.0
        t0 = time.process_time()
        out = try_grasp(self, *a, **k)
        dt = time.process_time() - t0
        key = "feasible" if not isinstance(out, MotionFailure) else f"{out.phase}/{out.cause}"
        rec["tries"][key][0] += 1
        rec["tries"][key][1] += dt
        if key == "feasible":
            rec["after"][id(out)] = (transit_cpu["t"], out)
        return out
    attempt._Attempts._try_grasp = try_clocked

    compare = tries._Tries._compare_grasps

    def compare_clocked(self, *a, **k):
        found, failures = compare(self, *a, **k)
        r = self.robot
        rows = []
        for robot_s, _, _, out in found:
            way = [p for p in out[0] if p.name in ("open", "retreat", "transit", "approach")]
            moving = [p for p in way if p.name != "open" and len(p.q)]
            rest = robot_s - sum(p.duration for p in way)
            lb = rest + (rest_to_rest_bound(moving[-1].q[-1] - moving[0].q[0], r.v_max,
                                            r.a_max) if moving else 0.0)
            rows.append((robot_s, lb, rec["after"].get(id(out), (0.0, None))[0]))
        rec["groups"].append(rows)
        return found, failures
    tries._Tries._compare_grasps = compare_clocked
    return rec


def prunable(groups: list[list[tuple[float, float, float]]]) -> tuple[int, float]:
    """Tries whose bound is at least the best robot time before them in their group (in
    the order tried), and the CPU of their transit timing: ``(count, seconds)``."""
    n, cpu = 0, 0.0
    for rows in groups:
        best = math.inf
        for robot_s, lb, after in rows:
            if lb >= best:  # left: its robot time is not known
                n, cpu = n + 1, cpu + after
            else:
                best = min(best, robot_s)
    return n, cpu


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("plans", nargs="+", type=Path)
    args = ap.parse_args(argv)
    clock = StageClock()
    rec = install(clock)
    from regrasp_exec.executive import RunOptions, run_plan

    total = 0.0
    for plan in args.plans:
        t0 = time.process_time()
        run_plan(plan, RunOptions(workers=1))
        total += time.process_time() - t0
    n_try = sum(v[0] for v in rec["tries"].values())
    cpu_try = sum(v[1] for v in rec["tries"].values())
    print(f"{len(args.plans)} plan(s): {total:.2f} s CPU, of which {n_try} grasp tries "
          f"{cpu_try:.2f} s ({100 * cpu_try / max(total, 1e-9):.0f} %)")
    for key, (n, cpu) in sorted(rec["tries"].items(), key=lambda kv: -kv[1][1]):
        print(f"  {key:32s} {n:5d} tries {cpu:8.2f} s  {cpu / n:.3f} s/try")
    print("stages (CPU, inclusive, share of the tries'):")
    for label, cpu in sorted(clock.cpu.items(), key=lambda kv: -kv[1]):
        print(f"  {label:40s} {clock.calls[label]:6d} calls {cpu:8.2f} s "
              f"{100 * cpu / max(cpu_try, 1e-9):5.1f} %")
    groups = [g for g in rec["groups"] if g]
    if groups:
        n_feas = sum(len(g) for g in groups)
        ratio = [lb / t for g in groups for t, lb, _ in g if t > 0]
        n, cpu = prunable(groups)
        print(f"comparisons: {len(groups)} groups, {n_feas} feasible tries "
              f"({n_feas - len(groups)} beyond the first of each group)")
        print(f"  lower bound / robot time: median {np.median(ratio):.3f}, min "
              f"{min(ratio):.3f}, max {max(ratio):.3f}")
        print(f"  prunable after the carry (bound >= best before): {n} tries, their "
              f"transit timing {cpu:.2f} s CPU")
        many = [g for g in groups if len(g) > 1]
        same = sum(int(np.argmin([lb for _, lb, _ in g])) == int(np.argmin([t for t, _, _ in g]))
                   for g in many)
        print(f"  the try with the least bound is the fastest in {same} of {len(many)} "
              f"groups with two or more")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
