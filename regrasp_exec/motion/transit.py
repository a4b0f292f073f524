"""Transit: a collision-free joint-space move of the arm between two configurations.

A transit carries nothing (the object rests where it is), so the robot is free to
take any path. Tried cheapest first, the first collision-free one wins:

1. ``straight``: the straight joint-space line;
2. ``via_home``: through the robot's home configuration;
3. ``hover``: through a configuration with the hand ``TRANSIT_LIFT_M`` above the
   goal's (and at least ``TRANSIT_CLEAR_M`` above the top of the object);
4. ``lift_hover``: lift the hand the same way first, then the hover;
5. ``rrtconnect``: OMPL's RRT-Connect in the 7-D joint space within the joint
   limits, its path shortened, then checked again densely.

Every candidate is accepted only when the caller's ``check`` (the dense collision
check of :func:`collision.check_path`: 1 cm / 0.02 rad of TCP motion between
checked configurations) passes on the whole piecewise-linear path.

Determinism. OMPL draws the seed of each random generator it creates from one
process-wide generator; :func:`ompl.util.RNG.setSeed` re-seeds that generator (it
logs an error when generators already exist, which is silenced here: the
generators created afterwards still get seeds that depend only on the given
seed). It is called right before the planner and its sampler are created, so a
plan depends on ``seed`` and the attempt, not on what ran before in the process.
The planner stops after a number of state-validity checks, not after a time;
the path is shortened by this module's own shortcutting with a fixed number of
attempts drawn from a numpy generator with the same seed (OMPL's
``simplifySolution`` is time-bounded). Nothing depends on the wall clock.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..exceptions import MotionFailure
from ..kinematics.robots import Robot

logger = logging.getLogger(__name__)

__all__ = [
    "METHODS",
    "RRTSettings",
    "TRANSIT_CLEAR_M",
    "TRANSIT_LIFT_M",
    "TransitResult",
    "faster_transit",
    "plan_transit",
    "rrt_connect",
    "time_bound",
    "via_paths",
]

TRANSIT_LIFT_M = 0.15
"""Height the hand is lifted by at the via points of a transit that must go around (m)."""
TRANSIT_CLEAR_M = 0.10
"""... and at least this far above the top of the object (m)."""
METHODS = ("straight", "via_home", "hover", "lift_hover", "rrtconnect")


@dataclass(frozen=True)
class RRTSettings:
    """Budget and resolution of the RRT-Connect fallback.

    Attributes:
        max_checks: State-validity checks per attempt before the planner gives up
            (the termination condition; deterministic, unlike a time).
        resolution: Joint-space distance between configurations checked along a
            motion, as a fraction of the joint box's diagonal (OMPL's state validity
            checking resolution); also the step of the shortcut checks.
        range_fraction: Longest tree extension, as a fraction of the diagonal.
        attempts: Plans tried (next seed, halved resolution) when the dense check
            rejects both the shortened and the raw path of an attempt.
        shortcuts: Random shortcut attempts after the greedy vertex reduction.
        compare_checks: Validity checks of the RRT-Connect plan that
            :func:`faster_transit` compares with a via-point path.
    """

    max_checks: int = 20000
    resolution: float = 0.002
    range_fraction: float = 0.1
    attempts: int = 3
    shortcuts: int = 40
    compare_checks: int = 3000


DEFAULT_RRT = RRTSettings()


@dataclass(frozen=True, eq=False)
class TransitResult:
    """A planned transit.

    Attributes:
        q: (K,7) joint waypoints, start and goal included; the path is the
            piecewise-linear joint-space interpolation through them.
        ok: The whole path passed the dense collision check.
        report: The ``collision.CollisionReport`` of ``q`` (dense ``check``); when not
            ok, the one of the straight line (or of the colliding end configuration).
        method: Which try gave ``q``: one of :data:`METHODS`.
        planning_time_s: Wall time of the whole call (s); informative only.
        failure: ``MotionFailure`` when not ok: cause ``collision`` (naming the pair)
            when the start or goal configuration itself collides, ``planner`` when
            RRT-Connect found nothing within its budget or ompl is not installed.
        attempts: One line per try, ``"method: outcome"``, in order.
        validity_checks: Single-configuration checks the RRT-Connect attempts made.
    """

    q: np.ndarray
    ok: bool
    report: object
    method: str
    planning_time_s: float
    failure: MotionFailure | None
    attempts: tuple[str, ...] = ()
    validity_checks: int = 0


@functools.lru_cache(maxsize=1)
def _seeds_only():
    """IK settings without random restarts (a via point stays near its configuration)."""
    from ..kinematics.ik import IKSettings

    return IKSettings(n_random_seeds=0)


def via_paths(robot: Robot, q_start: np.ndarray, q_goal: np.ndarray, q_home: np.ndarray,
              top_z: float, opening: float, phase: str = "transit",
              segments: tuple[int, ...] = ()):
    """The via-point candidates after the straight line, as ``(method, make)`` pairs.

    ``make()`` returns the waypoints (list of (7,)) or None when a via point has no
    inverse-kinematics solution near its configuration. The hover configurations
    are computed on first use and shared between the candidates.
    """
    from ..kinematics.ik import solve_pose

    def lifted(q):
        M = robot.tcp_pose(q)
        M[2, 3] = max(M[2, 3] + TRANSIT_LIFT_M, top_z + TRANSIT_CLEAR_M)
        sol = solve_pose(robot, M, np.array([q]), opening=opening, phase=phase,
                         segments=segments, settings=_seeds_only())
        return sol.q if sol.ok else None

    hover: dict = {}

    def goal_hover():
        if "q" not in hover:
            hover["q"] = lifted(q_goal)
        return hover["q"]

    def via_hover():
        h = goal_hover()
        return None if h is None else [q_start, h, q_goal]

    def via_lift_and_hover():
        h = goal_hover()
        if h is None:
            return None
        up = lifted(q_start)
        return None if up is None else [q_start, up, h, q_goal]

    out = []
    if not np.allclose(q_start, q_home):
        out.append(("via_home", lambda: [q_start, q_home, q_goal]))
    out += [("hover", via_hover), ("lift_hover", via_lift_and_hover)]
    return out


def _describe(rep) -> str:
    return "free" if rep.ok else (rep.failure.detail if rep.failure is not None else "collides")


def plan_transit(
    robot: Robot,
    check: Callable[[np.ndarray], object],
    q_start: np.ndarray,
    q_goal: np.ndarray,
    *,
    q_home: np.ndarray,
    top_z: float,
    opening: float,
    seed: int = 0,
    settings: RRTSettings = DEFAULT_RRT,
    check_config: Callable[[np.ndarray], bool] | None = None,
    phase: str = "transit",
    segments: tuple[int, ...] = (),
) -> TransitResult:
    """A collision-free joint-space path from ``q_start`` to ``q_goal``.

    Args:
        robot: The robot (joint limits, forward kinematics for the via points).
        check: ``check(qs (K,7)) -> CollisionReport``: the dense check of the
            piecewise-linear path through ``qs`` (the caller closes over the scene,
            the finger opening, the object's pose and the allowed pairs).
        q_start, q_goal: (7,) configurations (rad).
        q_home: (7,) home configuration (a via point).
        top_z: Height of the top of the object in the world (m), for the hover points.
        opening: Finger opening (m), for the via points' inverse kinematics.
        seed: Seed of the RRT-Connect fallback.
        settings: Budget and resolution of the fallback.
        check_config: ``check_config(q (7,)) -> bool``, the same rules as ``check`` on
            one configuration, faster (e.g. :func:`collision.config_checker`);
            default ``check(q[None]).ok``.
        phase, segments: Attributed to the failure.

    Returns:
        The transit; ``ok`` False with a ``failure`` (never raises for a blocked path,
        nor when ompl is not installed).
    """
    t0 = time.perf_counter()
    q_start = np.asarray(q_start, dtype=float)
    q_goal = np.asarray(q_goal, dtype=float)
    attempts: list[str] = []

    def done(q, ok, report, method, failure, checks=0):
        dt = time.perf_counter() - t0
        logger.debug("transit %s: %s in %.3f s (%s)", phase, method if ok else "failed", dt,
                     "; ".join(attempts))
        return TransitResult(np.asarray(q, dtype=float), ok, report, method, dt, failure,
                             tuple(attempts), checks)

    line = np.array([q_start, q_goal])
    first = check(line)
    attempts.append(f"straight: {_describe(first)}")
    if first.ok:
        return done(line, True, first, "straight", None)

    for name, q_end in (("start", q_start), ("goal", q_goal)):
        rep = check(q_end[None])
        if not rep.ok:
            detail = rep.failure.detail if rep.failure is not None else "collides"
            attempts.append(f"{name} configuration: {detail}")
            f = MotionFailure(phase, "collision", segments,
                              detail=f"the {name} configuration itself collides: {detail}")
            return done(line, False, rep, "straight", f)

    for method, make in via_paths(robot, q_start, q_goal, np.asarray(q_home, dtype=float),
                                  top_z, opening, phase, segments):
        qs = make()
        if qs is None:
            attempts.append(f"{method}: no IK solution for the via point")
            continue
        rep = check(np.array(qs))
        attempts.append(f"{method}: {_describe(rep)}")
        if rep.ok:
            return done(qs, True, rep, method, None)

    if check_config is None:
        def check_config(q):
            return check(np.asarray(q)[None]).ok

    lo = np.minimum(robot.q_min, np.minimum(q_start, q_goal))
    hi = np.maximum(robot.q_max, np.maximum(q_start, q_goal))
    total_checks = 0
    res = settings.resolution
    for attempt in range(settings.attempts):
        try:
            raw, n_checks = rrt_connect(check_config, q_start, q_goal, lo, hi,
                                        seed=_ompl_seed(seed, attempt), resolution=res,
                                        range_fraction=settings.range_fraction,
                                        max_checks=settings.max_checks)
        except ImportError as e:
            attempts.append(f"rrtconnect: ompl is not installed ({e})")
            f = MotionFailure(phase, "planner", segments,
                              detail=f"straight line and via points collide ({_describe(first)}), "
                                     f"and ompl is not installed for the RRT-Connect fallback "
                                     f"(pip install ompl): {e}")
            return done(line, False, first, "straight", f, total_checks)
        total_checks += n_checks
        if raw is None:
            attempts.append(f"rrtconnect (seed {seed}, attempt {attempt}): no path within "
                            f"{settings.max_checks} validity checks")
            break  # more of the same budget would not see more of the space
        step = res * float(np.linalg.norm(hi - lo))
        rng = np.random.default_rng([seed, attempt])
        short = shortcut(raw, check_config, step, rng, settings.shortcuts)
        for label, qs in (("shortened", short), ("raw", raw)):
            rep = check(qs)
            attempts.append(f"rrtconnect (attempt {attempt}, {label}, {len(qs)} waypoints): "
                            f"{_describe(rep)}")
            if rep.ok:
                return done(qs, True, rep, "rrtconnect", None, total_checks)
        res /= 2.0

    f = MotionFailure(phase, "planner", segments,
                      detail=f"straight line and via points collide ({_describe(first)}); "
                             f"RRT-Connect found no collision-free path (seed {seed}, "
                             f"{total_checks} validity checks)")
    return done(line, False, first, "straight", f, total_checks)


def time_bound(robot: Robot, qs) -> float:
    """Seconds of the polyline ``qs`` with every joint at its speed limit (a lower bound
    of the timed path, to compare transits)."""
    d = np.abs(np.diff(np.asarray(qs, dtype=float), axis=0))
    return float(np.sum(np.max(d / np.asarray(robot.v_max), axis=1)))


def faster_transit(robot: Robot, found: TransitResult, check, check_config, *, seed: int = 0,
                   settings: RRTSettings = DEFAULT_RRT) -> TransitResult:
    """``found`` (a free via-point path), or a shortened RRT-Connect path between the same
    ends that is faster by :func:`time_bound` and free by the same dense ``check``.

    The via points (home, the hover above the goal) are safe but roundabout; a tree
    search with shortcuts often finds a way that is not. Only worth its validity checks
    once the rest of a grasp's motion is known to work.
    """
    if not found.ok or found.method in ("straight", "rrtconnect"):
        return found
    t0 = time.perf_counter()
    q_start, q_goal = found.q[0], found.q[-1]
    lo = np.minimum(robot.q_min, np.minimum(q_start, q_goal))
    hi = np.maximum(robot.q_max, np.maximum(q_start, q_goal))
    try:
        raw, n_checks = rrt_connect(check_config, q_start, q_goal, lo, hi,
                                    seed=_ompl_seed(seed, 0), resolution=settings.resolution,
                                    range_fraction=settings.range_fraction,
                                    max_checks=settings.compare_checks)
    except ImportError:
        return found
    if raw is None:
        return found
    step = settings.resolution * float(np.linalg.norm(hi - lo))
    short = shortcut(raw, check_config, step, np.random.default_rng([seed, 0]), settings.shortcuts)
    note = f"rrtconnect compared ({len(short)} waypoints, {time_bound(robot, short):.3f} s " \
           f"vs {found.method} {time_bound(robot, found.q):.3f} s at the speed limits)"
    if time_bound(robot, short) >= time_bound(robot, found.q):
        return dataclasses.replace(found, attempts=found.attempts + (note + ": slower",))
    rep = check(short)
    if not rep.ok:
        return dataclasses.replace(found, attempts=found.attempts + (note + ": collides",))
    return TransitResult(short, True, rep, "rrtconnect",
                         found.planning_time_s + time.perf_counter() - t0, None,
                         found.attempts + (note + ": faster",), found.validity_checks + n_checks)


def _ompl_seed(seed: int, attempt: int) -> int:
    """OMPL's seeds must be positive 32-bit integers."""
    return 1 + (int(seed) * 7919 + attempt) % 2_000_000_000


@contextlib.contextmanager
def _ompl_quiet(ou):
    """OMPL logs to stdout (and complains about re-seeding): silenced while planning."""
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        yield
    finally:
        ou.setLogLevel(level)


def rrt_connect(
    valid: Callable[[np.ndarray], bool],
    q_start: np.ndarray,
    q_goal: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    *,
    seed: int,
    resolution: float = DEFAULT_RRT.resolution,
    range_fraction: float = DEFAULT_RRT.range_fraction,
    max_checks: int = DEFAULT_RRT.max_checks,
) -> tuple[np.ndarray | None, int]:
    """OMPL RRT-Connect in the joint box ``[lo, hi]``, deterministic for a given seed.

    Args:
        valid: ``valid(q (n,)) -> bool`` for one configuration.
        q_start, q_goal: (n,) end configurations (valid).
        lo, hi: (n,) joint bounds.
        seed: Positive seed of OMPL's random generators (re-seeded here).
        resolution: Motion checking step, fraction of the box's diagonal.
        range_fraction: Longest tree extension, fraction of the box's diagonal.
        max_checks: Validity checks before giving up.

    Returns:
        ``(waypoints (K,n) or None, validity checks made)``; the waypoints are the
        planner's raw path (start and goal included), None without an exact solution.

    Raises:
        ImportError: When ompl is not installed.
    """
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    n = len(q_start)
    count = [0]
    error: list[BaseException] = []

    def is_valid(state) -> bool:
        count[0] += 1
        try:
            return bool(valid(np.array([state[i] for i in range(n)])))
        except Exception as e:  # an exception must not cross OMPL's C++ frames
            error.append(e)
            return False

    def stop() -> bool:
        return count[0] >= max_checks or bool(error)

    with _ompl_quiet(ou):
        ou.RNG.setSeed(int(seed))  # before any generator of this plan exists
        space = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        for i in range(n):
            bounds.setLow(i, float(lo[i]))
            bounds.setHigh(i, float(hi[i]))
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        ss.setStateValidityChecker(is_valid)
        si = ss.getSpaceInformation()
        si.setStateValidityCheckingResolution(float(resolution))
        start, goal = space.allocState(), space.allocState()
        for i in range(n):
            start[i] = float(q_start[i])
            goal[i] = float(q_goal[i])
        ss.setStartAndGoalStates(start, goal)  # copied; the wrappers free their states
        planner = og.RRTConnect(si)
        planner.setRange(float(range_fraction * np.linalg.norm(np.asarray(hi) - np.asarray(lo))))
        ss.setPlanner(planner)
        ss.solve(ob.PlannerTerminationCondition(stop))
        if error:
            raise error[0]
        if not ss.haveExactSolutionPath():
            return None, count[0]
        path = ss.getSolutionPath()
        qs = np.array([[path.getState(k)[i] for i in range(n)]
                       for k in range(path.getStateCount())])
    # exact ends (the planner copies them; make sure no rounding crept in)
    qs[0], qs[-1] = q_start, q_goal
    return qs, count[0]


def _segment_free(valid, qa: np.ndarray, qb: np.ndarray, step: float) -> bool:
    """Every configuration at ``step`` (joint-space distance) along qa -> qb is valid, qb too."""
    k = max(1, int(np.ceil(np.linalg.norm(qb - qa) / step)))
    return all(valid(qa + (j / k) * (qb - qa)) for j in range(1, k + 1))


def _reduce(qs: np.ndarray, valid, step: float) -> np.ndarray:
    """Greedy vertex reduction: from each kept waypoint, jump to the farthest one in sight."""
    out = [0]
    i = 0
    last = len(qs) - 1
    while i < last:
        j = last
        while j > i + 1 and not _segment_free(valid, qs[i], qs[j], step):
            j -= 1
        out.append(j)
        i = j
    return qs[out]


def _point_at(qs: np.ndarray, cum: np.ndarray, s: float, k: int) -> np.ndarray:
    """The point at path length ``s`` on segment ``k`` (``cum``: path length at each waypoint)."""
    L = cum[k + 1] - cum[k]
    f = (s - cum[k]) / L if L > 0 else 0.0
    return qs[k] + f * (qs[k + 1] - qs[k])


def shortcut(qs: np.ndarray, valid, step: float, rng: np.random.Generator,
             tries: int) -> np.ndarray:
    """Shorten a valid piecewise-linear path (deterministic for a given generator state).

    Greedy vertex reduction, then ``tries`` random partial shortcuts (two points at
    random path lengths joined directly when the straight segment is valid and
    shorter), then the greedy reduction again. Motions are checked with ``valid``
    every ``step`` of joint-space distance, like the planner's own checks.
    """
    qs = _reduce(np.asarray(qs, dtype=float), valid, step)
    for _ in range(tries):
        if len(qs) < 2:
            break
        seg_len = np.linalg.norm(np.diff(qs, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg_len)])
        total = cum[-1]
        if total <= 0.0:
            break
        a, b = np.sort(rng.random(2) * total)
        ia = min(int(np.searchsorted(cum, a, side="right")) - 1, len(qs) - 2)
        ib = min(int(np.searchsorted(cum, b, side="right")) - 1, len(qs) - 2)
        if ia == ib:
            continue
        pa, pb = _point_at(qs, cum, a, ia), _point_at(qs, cum, b, ib)
        if np.linalg.norm(pb - pa) >= (b - a) - 1e-9:  # no shorter than the path between
            continue
        if _segment_free(valid, pa, pb, step):
            qs = np.vstack([qs[: ia + 1], pa, pb, qs[ib + 1:]])
    return _reduce(qs, valid, step)
