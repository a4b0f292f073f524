"""The grasp's approach angle held fixed through a segment: the angle in windows.

:func:`free_angle.follow_free_angle` lets the angle about the closing line change from
sample to sample (a relaxation); a grasp is rigid, so its angle is one for the whole
segment. :func:`follow_windows` takes the targets (contact pair and closing sign) a free
follow left and holds each one's angle to one *window* at a time, through every sample:

1. each bin the follow's bounds left (``follow.step_deg`` wide) is a window;
2. each window that passes every sample is cut into windows of ``fine_deg``, whose
   bounds are computed again at that width (a sub-bin's bound is only tighter), and
   followed again.

A window is *ruled out* only by a bound that covers every angle of it
(:mod:`.window_bounds`: the palm's hull deeper in the object's box, or a hand vertex lower
in the table or nearer an obstacle than the clearance margin, than the window's half width
can undo; the last joint's origin (or the circle of the joint before it) beyond the arm's
reach from the shoulder at every angle of it), before any inverse kinematics. The others
are followed: a window *passes* a sample when a solve (from the window's solution
at the previous sample, the free follow's solution there, home and ``restarts`` seeded
random configurations) converges (1 mm / 0.01 rad, the angle in the window) or ends within
the near-miss margin (:data:`NEAR_POS` / :data:`NEAR_ROT` of the window; every near miss
is polished :data:`POLISH` more iterations). A window that fails some sample is
*undecided*, never ruled out by that: the inverse kinematics not converging from the starts
tried is no proof that no configuration exists (issue 26: the CheezIt x, x, y example was
certified so). What can rule it out is a proof: at some sample, no configuration within
the elbow's and the wrist's joint limits holds the grasp at any angle of the window
(:func:`window_bounds.limits_out_of_window`; the window cut into thirds where needed). The
proof runs before the inverse kinematics (:func:`window_bounds.limits_before_solving`, within
:data:`FIRST_BUDGET` boxes: a window out of reach costs the solver every restart at the
sample it fails, and on seed 1's t0165 the proof ruled out every window the solver would have
failed), and, for the windows it has not settled, at the sample the solver failed. So
the windows prove a target impossible only when the bounds and that proof rule out every
window of it; they mainly find grasps at one fixed angle (:func:`window_grasps`, leads for
the planner).

Units: m, rad. Deterministic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics.ik_step import DEFAULT_SETTINGS
from ..plan.screws import screw_displace
from .angle_bins import bin_angles
from .free_angle import (
    FreeFollow,
    Leads,
    _palm_clear,
    follow_free_angle,
    grasp_pose,
    palm_admissible,
)
from .hand_check import hand_points
from .reach import CERT_FRACTIONS, follow_grasps, hand_clears_table
from .window_bounds import (
    limits_before_solving,
    limits_out_of_window,
    obstacle_in_window,
    palm_in_box,
    reach_out_of_window,
    table_in_window,
)

__all__ = ["FINE_DEG", "GROUPS", "NEAR_POS", "NEAR_ROT", "POLISH", "WindowFollow", "WindowLevel",
           "fixed_angle_grasps", "follow_windows", "window_grasps"]

#: Widths of the finer windows (deg), each dividing the one before an odd number of times.
FINE_DEG = (0.5, 0.1)
#: The widest windows, then the next: how many of the follow's bins each holds (odd, each
#: dividing the one before).
GROUPS = (3,)
#: Near-miss margins of the windowed solves: 0.01 rad, and the position margin scaled from
#: the free follow's 5 mm / 0.05 rad in proportion (1 mm, the convergence tolerance).
NEAR_ROT = 0.01
NEAR_POS = 1e-3
#: The samples (of each segment) a window's grasp must follow before it is a lead: the
#: windows are checked at :data:`reach.CERT_FRACTIONS` (every 10 %), the planner's carry at
#: every 1 %, and a thin window can lose the arm between the check's samples.
LEAD_FRACTIONS = tuple(np.linspace(0.0, 1.0, 51))
#: The most windows followed in all (the cost: about 30 solves each).
BUDGET = 2500
#: More iterations for a near miss, from where it ended (stops earlier when it stalls).
POLISH = 400
#: The least width (deg) a window failed by the inverse kinematics is cut to for the joint
#: limits' proof (:func:`window_bounds.limits_out_of_window`).
LIMIT_LEAST_DEG = 0.1
#: The most boxes the joint limits' proof evaluates in one :func:`follow_windows` (about 3 s
#: of CPU); the windows it has not proven then stay undecided.
LIMIT_BUDGET = 3_000_000
#: The most boxes the joint limits' proof evaluates before the inverse kinematics in one
#: :func:`follow_windows` (:func:`_limits_first`), :data:`FIRST_CHUNK` windows first, then
#: twice as many at a time.
FIRST_BUDGET = 3_000_000
FIRST_CHUNK = 8
#: It goes on to the next chunk only while it has ruled out at least this fraction of the
#: windows it tried (on seed 1's t0165 all of them, on t0045, whose windows the solver
#: mostly passes, none).
FIRST_YIELD = 0.5


@dataclass(frozen=True, eq=False)
class WindowLevel:
    """One width of windows (:func:`follow_windows`).

    Attributes:
        step_deg: The windows' width; windows: how many the bounds left (followed, but for
        those the joint limits' proof ruled out before any inverse kinematics);
        ruled_by_bounds: how many the bounds at the centre ruled out before any IK;
        angles: (W,F) the angle of each window's solution at each sample (its own closing
        sign; nan where none, or not followed), or None; rows: (W,) each window's target (a
        row of the free follow); bins: (W,) its bin at ``step_deg``; passed: (W,) bool,
        converged or within the near-miss margin at every sample; exact: (W,) converged at
        every sample. The windows that did not pass (``~passed``) are undecided (the inverse
        kinematics did not converge at some sample, which rules nothing out) unless
        ``limits_out``: (W,) bool, at some sample no configuration within the elbow's and the
        wrist's joint limits holds the grasp at any angle of the window
        (:func:`window_bounds.limits_out_of_window`: a proof), tried before the inverse
        kinematics (those windows are not followed) and after it failed.
        limit_boxes: that proof's cost (boxes evaluated); ruled_before_solving: how many of
        the windows it ruled out before the inverse kinematics.
    """

    step_deg: float
    windows: int
    ruled_by_bounds: int
    angles: np.ndarray | None
    rows: np.ndarray
    bins: np.ndarray
    passed: np.ndarray
    exact: np.ndarray
    masks: np.ndarray | None = None
    mask_step: float = 0.0
    limits_out: np.ndarray | None = None
    limit_boxes: int = 0
    ruled_before_solving: int = 0

    @property
    def ruled_by_limits(self) -> int:
        """Windows followed that failed a sample the joint limits rule out (a proof)."""
        return 0 if self.limits_out is None else int(np.asarray(self.limits_out).sum())

    @property
    def undecided(self) -> int:
        """Windows followed that failed some sample by the inverse kinematics alone (the
        joint limits' proof did not rule that sample out)."""
        return int((~np.asarray(self.passed, dtype=bool)).sum()) - self.ruled_by_limits


@dataclass(frozen=True, eq=False)
class WindowFollow:
    """Windows of the targets of a free follow (:func:`follow_windows`).

    Attributes:
        left: (T,) bool over the free follow's targets: some window of the finest level
            passes every sample (converged or within the near-miss margin), or the budget
            stopped the refinement of a window that passed.
        exact: (T,) bool: some window of the finest level converged at every sample.
        levels: The :class:`WindowLevel` s, coarse to fine.
        near: the margins (m, rad); restarts; solves: starting configurations solved.
        stopped: The width not followed for the budget (what was left is undecided), or
            None.
        undecided: (T,) bool: some window of the target failed a sample by the inverse
            kinematics alone (not ruled out by a bound). A target is ruled out (no grasp of
            it at one fixed angle follows the segment) only when it is neither ``left`` nor
            ``undecided``: every window of it ruled out by the bounds (:attr:`ruled_out`).
        searched: (T,) bool: the targets held to windows (those the free follow left).
    """

    left: np.ndarray
    exact: np.ndarray
    levels: tuple
    near: tuple[float, float]
    restarts: int
    solves: int
    stopped: float | None = None
    undecided: np.ndarray | None = None
    searched: np.ndarray | None = None

    @property
    def ruled_out(self) -> np.ndarray:
        """(T,) bool: the targets searched every window of which a bound ruled out."""
        left = np.asarray(self.left, dtype=bool)
        und = np.zeros_like(left) if self.undecided is None else np.asarray(self.undecided, bool)
        searched = np.ones_like(left) if self.searched is None else np.asarray(self.searched, bool)
        return searched & ~left & ~und

    @property
    def proven(self) -> bool:
        """Whether the windows rule out every target searched (by the bounds alone): no
        window passed, none was left undecided by the inverse kinematics or the budget."""
        und = (np.zeros_like(self.left) if self.undecided is None
               else np.asarray(self.undecided, dtype=bool))
        return not bool((np.asarray(self.left, dtype=bool) | und).any())

    @property
    def undecided_windows(self) -> int:
        return sum(lv.undecided for lv in self.levels)

    @property
    def limits_windows(self) -> int:
        """Windows that failed a sample the joint limits' proof rules out."""
        return sum(lv.ruled_by_limits for lv in self.levels)

    @property
    def finest(self) -> WindowLevel | None:
        return self.levels[-1] if self.levels else None

    def text(self) -> str:
        """What was searched and what it decided, in words (a certificate's, or the reason
        none was said)."""
        widths = " then ".join(f"{lv.step_deg:g} deg ({lv.ruled_by_bounds} ruled out by the "
                               f"bounds, {lv.windows} followed: {int(lv.passed.sum())} passed "
                               f"every sample, {lv.undecided} undecided)"
                               for lv in self.levels)
        return (f"the angle held fixed through the segment, in windows of the bins left, "
                f"each window that passed every sample cut finer ({widths}); a window is ruled "
                f"out only by a bound that covers every angle of it (the palm's hull deeper in "
                f"the object's box, or a hand vertex lower in the table or nearer an "
                f"obstacle than the clearance margin, than the window's half width can undo, "
                f"or the last joint's origin, or the whole circle where the joint before it "
                f"must be, beyond the arm's reach at every angle of it); a "
                f"window passes a sample when a solve from its previous "
                f"solution, the wider window's, the same pair's nearest window's there, home "
                f"or {self.restarts} seeded random restarts converges with the angle in it, or "
                f"ends within {self.near[0] * 1e3:g} mm / {self.near[1]:g} rad of it (a near "
                f"miss, polished {POLISH} more iterations); a window is also ruled out when no "
                f"configuration within the elbow's and the wrist's joint limits holds its "
                f"grasp at some sample at any angle of it, the window cut into thirds down "
                f"to {LIMIT_LEAST_DEG:g} deg where needed (the shoulder seen from the last "
                f"joint, the three wrist joints searched as intervals, within the planner's "
                f"0.5 mm / 0.005 rad; tried before the inverse kinematics, and at the sample "
                f"it failed); a window that fails a sample and is not ruled out so is "
                f"undecided"
                + (f"; {self.stopped:g} deg windows not followed: more than {BUDGET} windows "
                   f"in all" if self.stopped is not None else ""))


def _windowed(robot, poses, candidates, cells, masks, extents, table, margin, step_deg,
              restarts, seed, obstacles, hints, targets):
    """The follow of one row per window: ``cells`` (W,) repeated, ``masks`` (W,2,K) the
    window's bin on its sign (the other sign none)."""
    return follow_free_angle(robot, poses, candidates, cells, extents, table, margin,
                             step_deg=step_deg, restarts=restarts, seed=seed, palm=masks,
                             polish_near=True, obstacles=obstacles,
                             near=(NEAR_POS, NEAR_ROT), polish=POLISH, hints=hints,
                             bounds=False, staged=True, siblings=np.repeat(targets, 2))


def _ruled_out(robot, candidates, cells, signs, angles, half, extents, poses, table, margin,
               obstacles=()):
    """(W,) bool: the palm in the object's box, the hand in the table or nearer than
    ``margin`` to an obstacle at some pose, or the last joint's origin out of the arm's
    reach at some pose, at every angle of each window (:mod:`.window_bounds`)."""
    cells, signs, angles = (np.asarray(cells), np.asarray(signs), np.asarray(angles))
    out = reach_out_of_window(robot, candidates, cells, signs, angles, half, poses)
    k = np.flatnonzero(~out)
    out[k] = palm_in_box(robot, candidates, cells[k], signs[k], angles[k], half, extents)
    k = np.flatnonzero(~out)
    out[k] = table_in_window(robot, candidates, cells[k], signs[k], angles[k], half, poses,
                             table, margin)
    if len(obstacles):
        k = np.flatnonzero(~out)
        out[k] = obstacle_in_window(robot, candidates, cells[k], signs[k], angles[k], half,
                                    poses, obstacles, margin)
    return out


def _limits_out(robot, candidates, cells, signs, step_deg, bins, poses, angles, failed,
                budget: int) -> tuple[np.ndarray, int]:
    """(W,) bool over the windows followed at ``step_deg``: those ``failed`` out of the joint
    limits' reach at some sample (:func:`window_bounds.limits_out_of_window`, first at the
    sample they failed, the first without a solution in ``angles`` (W,F), cut down to
    :data:`LIMIT_LEAST_DEG`, at most ``budget`` boxes, within the planner's inverse
    kinematics tolerance); and the proof's boxes."""
    out = np.zeros(len(cells), dtype=bool)
    w = np.flatnonzero(failed)
    if not len(w) or budget <= 0:
        return out, 0
    gone = np.isnan(np.asarray(angles, dtype=float)[w])
    has = gone.any(axis=1)
    w, first = w[has], np.argmax(gone[has], axis=1)
    res, boxes = limits_out_of_window(
        robot, candidates, np.asarray(cells)[w], np.asarray(signs)[w],
        np.radians(step_deg) * np.asarray(bins)[w], np.radians(step_deg) / 2,
        poses, first, np.radians(LIMIT_LEAST_DEG) / 2, budget,
        (DEFAULT_SETTINGS.pos_tol, DEFAULT_SETTINGS.rot_tol))
    out[w] = res
    return out, boxes


def _limits_first(robot, candidates, cells, signs, step_deg, bins, poses,
                  budget: int) -> tuple[np.ndarray, np.ndarray, int]:
    """``(out, tried, boxes)`` over the windows followed at ``step_deg``, before any inverse
    kinematics (:func:`window_bounds.limits_before_solving`: :data:`FIRST_CHUNK` windows, then
    twice as many at a time, while they rule out :data:`FIRST_YIELD` of them, at most
    ``budget`` boxes, cut down to :data:`LIMIT_LEAST_DEG`, within the planner's inverse
    kinematics tolerance): ``out`` those out of the joint limits' reach at some sample,
    ``tried`` those it settled (the proof after a failed inverse kinematics would not rule
    out the others it tried either)."""
    return limits_before_solving(
        robot, candidates, cells, signs, np.radians(step_deg) * np.asarray(bins),
        np.radians(step_deg) / 2, poses, np.radians(LIMIT_LEAST_DEG) / 2, budget, FIRST_CHUNK,
        (DEFAULT_SETTINGS.pos_tol, DEFAULT_SETTINGS.rot_tol), FIRST_YIELD)


def _split(bins: np.ndarray, ratio: int, K: int) -> np.ndarray:
    """(W,ratio) the bins at ``ratio`` times finer that tile each bin (``ratio`` odd): bin
    ``k`` of width ``s`` is ``[k s - s/2, k s + s/2]``, its sub-bins ``k ratio + o``."""
    offs = np.arange(ratio) - (ratio - 1) // 2
    return (np.asarray(bins)[:, None] * ratio + offs[None, :]) % (K * ratio)


def follow_windows(robot, poses, candidates, follow: FreeFollow, extents, table, margin: float,
                   restarts: int, seed: int = 0, fine_deg=FINE_DEG, groups=GROUPS,
                   obstacles: tuple = (), budget: int | None = None) -> WindowFollow:
    """Each target ``follow.alive`` left, its angle held to one window at a time through the
    object poses ``poses`` (the follow's; module docstring): first windows of ``groups[0]``
    of the follow's bins (those of them it left), each window that passed cut into windows
    of ``groups[1]`` bins, ..., then into single bins, then into ``fine_deg`` (one width or
    several). Each width divides the one before an odd number of times (the finer windows
    tile each window). ``follow`` must carry its bins (``follow.bins``). ``budget``: the most
    windows followed in all (default :data:`BUDGET`); a width that would go beyond it is not
    followed, and what the widths before it left stays undecided (``WindowFollow.stopped``:
    that width)."""
    budget = BUDGET if budget is None else int(budget)
    step0 = float(follow.step_deg)
    widths = ([g * step0 for g in groups] + [step0]
              + [float(w) for w in np.atleast_1d(fine_deg)])
    ratios = []
    for a, b in zip(widths, widths[1:]):
        r = a / b
        if abs(r - round(r)) > 1e-9 or round(r) % 2 != 1:
            raise ValueError(f"window width {b!r} must divide {a!r} an odd number of times "
                             "(the finer windows then tile each window)")
        ratios.append(int(round(r)))
    K0 = len(bin_angles(step0))
    m0 = int(round(widths[0] / step0))
    if K0 % m0:
        raise ValueError(f"windows of {m0} bins of {step0!r} deg do not tile the circle")
    T = len(follow.cells)
    signs = np.asarray(follow.signs, dtype=float)
    side = np.where(signs > 0, 0, 1)
    left_bins = np.asarray(follow.bins, dtype=bool) & np.asarray(follow.alive)[:, None]
    # bin k of the follow is in window round(k / m0) of the widest (the tiling of _split)
    r_, k_ = np.nonzero(left_bins)
    pairs = np.unique(np.stack([r_, ((k_ + m0 // 2) // m0) % (K0 // m0)], 1),
                      axis=0).reshape(-1, 2)
    rows, bins = pairs[:, 0], pairs[:, 1]
    hints = np.asarray(follow.q)[rows]  # (W,F,7): each window's starts per sample
    rows0 = np.asarray(rows, dtype=int)
    left = np.zeros(T, dtype=bool)
    exact = np.zeros(T, dtype=bool)
    undecided = np.zeros(T, dtype=bool)  # a window failed by the inverse kinematics alone
    levels, solves, spent, stopped = [], 0, 0, None
    limit_boxes = 0  # the joint limits' proof's cost so far (LIMIT_BUDGET)
    first_boxes = 0  # and before the inverse kinematics (FIRST_BUDGET)
    K = K0 // m0
    first_fine = widths[0] >= step0 - 1e-9
    last = None  # (rows, passed, exact) of the last width followed
    for lv, step in enumerate(widths):
        if lv:
            r = ratios[lv - 1]
            sub = _split(bins, r, K)
            rows, hints = np.repeat(rows, r), np.repeat(hints, r, axis=0)
            bins, K = sub.reshape(-1), K * r
        m = int(round(step / step0)) if step >= step0 - 1e-9 else 0
        if m:  # the follow's bins in the window (only those it left)
            fb = _split(bins, m, K)  # (W,m) at the follow's width
            has = left_bins[rows[:, None], fb]
            keep = has.any(axis=1)
            rows, bins, hints, fb, has = rows[keep], bins[keep], hints[keep], fb[keep], has[keep]
        if not len(rows):
            levels.append(WindowLevel(step, 0, 0, None, rows, bins, np.zeros(0, bool),
                                      np.zeros(0, bool)))
            break
        cells = np.asarray(follow.cells)[rows]
        ok = ~_ruled_out(robot, candidates, cells, signs[rows], np.radians(step) * bins,
                         np.radians(step) / 2, extents, poses, table, margin, obstacles)
        if not m and first_fine:  # the vertex bound (the fingers too) at the first finer width
            first_fine = False
            uc, inv = np.unique(cells, return_inverse=True)
            palm = palm_admissible(candidates, uc, extents, robot, step)
            ok &= palm[inv, side[rows], bins]
        n_bounds = int((~ok).sum())
        rows, bins, hints, cells = rows[ok], bins[ok], hints[ok], cells[ok]
        W = len(rows)
        if spent + W > budget:  # undecided: what the last width followed left
            stopped = step
            if last is None:
                left[:] = np.asarray(follow.alive, dtype=bool)
            else:
                left[last[0][last[1]]] = True
                exact[last[0][last[2]]] = True
            break
        spent += W
        if not W:
            levels.append(WindowLevel(step, 0, n_bounds, None, rows, bins, np.zeros(0, bool),
                                      np.zeros(0, bool)))
            break
        if m:  # at the follow's width
            fb, has = fb[ok], has[ok]
            masks = np.zeros((W, 2, K0), dtype=bool)
            for o in range(m):
                masks[np.arange(W), side[rows], fb[:, o]] |= has[:, o]
            mstep = step0
        else:
            masks = np.zeros((W, 2, K), dtype=bool)
            masks[np.arange(W), side[rows], bins] = True
            mstep = step
        # the windows out of the joint limits' reach at some sample, proven before any
        # inverse kinematics (a window the solver would fail at every restart costs most)
        first_out, tried, b_first = _limits_first(robot, candidates, cells, signs[rows], step,
                                                  bins, poses, FIRST_BUDGET - first_boxes)
        first_boxes += b_first
        go = np.flatnonzero(~first_out)
        F = len(poses)
        passed, ex = np.zeros(W, dtype=bool), np.zeros(W, dtype=bool)
        angles = np.full((W, F), np.nan)
        q = np.full((W, F, 7), np.nan)
        limits, boxes = first_out.copy(), b_first
        if len(go):
            ff = _windowed(robot, poses, candidates, cells[go], masks[go], extents, table,
                           margin, mstep, restarts, seed, obstacles,
                           np.repeat(hints[go], 2, axis=0), rows[go])
            solves += ff.solves
            # the follow's rows are (window, sign): the window's own sign is the one that
            # counts
            own = 2 * np.arange(len(go)) + side[rows[go]]
            passed[go], ex[go] = ff.alive[own], ff.exact[own]
            angles[go], q[go] = ff.angles[own], ff.q[own]
            # a window the inverse kinematics failed at a sample: is that sample out of the
            # joint limits' reach at every angle of the window (a proof, not a search)?
            failed = ~passed[go] & ~tried[go]
            after, b_after = _limits_out(robot, candidates, cells[go], signs[rows[go]], step,
                                         bins[go], poses, angles[go], failed,
                                         LIMIT_BUDGET - limit_boxes)
            limit_boxes += b_after
            limits[go] |= after
            boxes += b_after
        levels.append(WindowLevel(step, W, n_bounds, angles, rows, bins, passed, ex, masks,
                                  mstep, limits, boxes, int(first_out.sum())))
        undecided[rows[~passed & ~limits]] = True
        last = (rows, passed, ex)
        if lv == len(widths) - 1:
            left[rows[passed]] = True
            exact[rows[ex]] = True
        hints = np.where(np.isnan(q), hints, q)
        rows, bins, hints = rows[passed], bins[passed], hints[passed]
    searched = np.zeros(T, dtype=bool)
    searched[np.unique(rows0)] = True
    return WindowFollow(left, exact, tuple(levels), (NEAR_POS, NEAR_ROT), restarts, solves,
                        stopped, undecided, searched)


def window_grasps(robot, segments, group, candidates, follow: FreeFollow, win: WindowFollow,
                  extents, table, margin: float, want: int = 8,
                  fractions=CERT_FRACTIONS) -> Leads:
    """Up to ``want`` grasps at one fixed angle from the windows of the finest width that
    passed every sample (:func:`fixed_angle_grasps`): those that converged at every sample
    first, at the angle their solutions took; then those that passed with near misses, at
    that angle and at the window's centre (a near miss can sit by a sliver of angles that
    works: seed 1's t0009)."""
    lv = win.finest
    if lv is None or lv.angles is None or not lv.passed.any():
        return _no_leads()
    ex, near = np.flatnonzero(lv.exact), np.flatnonzero(lv.passed & ~lv.exact)
    F = lv.angles.shape[1]
    centre = np.full((len(near), F), np.nan)
    centre[:, 0] = np.radians(lv.step_deg) * lv.bins[near]
    k = np.concatenate([ex, near, near])
    angles = np.concatenate([lv.angles[ex], lv.angles[near], centre])
    t = lv.rows[k]
    return fixed_angle_grasps(robot, segments, group, candidates, np.asarray(follow.cells)[t],
                              np.asarray(follow.signs)[t], angles, extents, table, margin,
                              want, fractions)


def _no_leads(searched: int = 0) -> Leads:
    return Leads(np.zeros((0, 4, 4)), np.zeros(0, int), np.zeros(0), np.zeros((0, 0, 7)),
                 searched, 0)


def fixed_angle_grasps(robot, segments, group, candidates, cells, signs, angles, extents,
                       table, margin: float, want: int = 8, fractions=CERT_FRACTIONS) -> Leads:
    """Up to ``want`` grasps at one fixed angle, one per contact pair ``cells[w]`` and sign
    ``signs[w]`` (the first of each): the angle its window's solutions took (``angles``
    (W,F), their circular mean), kept when the palm's meshes are apart from the object's
    box, the hand ``margin`` above the table at every pose and the arm reaches the TCP
    within the joint limits at every sample of the segments ``group``
    (:func:`reach.follow_grasps`, its own solver), at those samples and at
    :data:`LEAD_FRACTIONS`: witnesses that the segment can be followed, leads for the
    planner."""
    poses = np.array([screw_displace(segments[s].screw, segments[s].start_pose, float(f))
                      for s in group for f in fractions])
    top = float(table.center[2] + table.half[2])
    tried, Ms, cs, angs, keys = set(), [], [], [], []
    for c, s, a in zip(np.asarray(cells, dtype=int), np.asarray(signs, dtype=float), angles):
        a = np.asarray(a, dtype=float)
        a = a[np.isfinite(a)]
        if not len(a):
            continue
        theta = float(np.angle(np.mean(np.exp(1j * a))) % (2 * np.pi))
        key = (int(c), float(s))
        if (key, round(theta, 5)) in tried:
            continue
        tried.add((key, round(theta, 5)))
        M = grasp_pose(candidates, int(c), float(s), theta)
        w = float(candidates.width[int(c)])
        if not (_palm_clear(robot, M, extents, w)
                and hand_clears_table(hand_points(robot, w), poses @ M, top, margin).all()):
            continue
        Ms.append(M), cs.append(int(c)), angs.append(theta), keys.append(key)
    if not Ms:
        return _no_leads(len(tried))
    along: list = []
    ok = follow_grasps(robot, segments, group, np.array(Ms), fractions, solutions=along)
    along = np.stack(along, axis=1) if along else np.zeros((len(Ms), 0, 7))
    k = np.flatnonzero(ok)
    if len(k):  # the planner's carry samples every 1 %: a lead must hold between these too
        k = k[follow_grasps(robot, segments, group, np.array(Ms)[k], LEAD_FRACTIONS)]
    first: dict = {}  # one grasp per contact pair and sign: the first that holds
    for j in k:
        first.setdefault(keys[j], int(j))
    k = np.array(sorted(first.values()), dtype=int)[:want]
    return Leads(np.array(Ms)[k].reshape(-1, 4, 4), np.array(cs, dtype=int)[k],
                 np.array(angs)[k], along[k], len(Ms), 0)
