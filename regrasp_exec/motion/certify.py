"""Certified infeasibility: is the task itself impossible for this robot, to a stated resolution?

When the motion planner gives up, that may be the planner's fault (a branch, a
singularity, a limit it could have gone around) or the task's. This module answers
the second question with a *relaxation*: a set of conditions that every grasp the
executive could use must satisfy, each of which only makes a grasp easier to find.
If even the relaxation has no solution, the task is infeasible, and the
:class:`Certificate` says where and to what resolution it was checked.

The relaxation, for a segment ``i`` and a sample ``f`` of it (the object at
``oMobj(f) = screw_displace(seg.screw, seg.start_pose, f)``):

* the grasp serving segment ``i`` puts its contacts on a cell of ``regions[i]`` and
  holds it during the whole segment (the grasp metric's definition of a region);
* the TCP is at the midpoint of the two contacts with ``y_tcp`` along the contact line,
  either sign (the TCP convention of :mod:`grasp_poses`); the rotation about ``y_tcp``
  (which turns the approach about the closing line) is free; no collision, table or
  finger-depth-per-approach constraint is asked. So each cell and sign is a 5-D target
  (3 position, 2 axis);
* the seven joints stay within ``[q_min, q_max]``;
* the cell is not wider than the gripper opens, and at *some* approach angle about the
  contact line, with some closing sign, no vertex of the hand's, fingers' or last link's
  collision meshes is inside the object's bounding box (:func:`free_angle.palm_admissible`,
  pose independent: the circle in bins, each ruled out only as a whole). A cell that
  fails this collides with the object at every approach, whatever the arm does. (Not
  the bounding-box finger-depth rule of :mod:`..grasps.approach_geometry`: that is the
  planner's preference, not a necessary condition; a grasp deeper than it can clear the
  box, issue 26.)

A sample is *certified* when no cell passes: every cell is either farther from the
shoulder than a true bound of the arm's reach (:func:`arm_chain`, the triangle
inequality over the joint offsets) or, from ``restarts`` deterministic random
configurations per cell and sign (plus the home configuration), damped least squares
with the joint limits never converges to 1 mm / 0.01 rad (:func:`solve_axis`). One
converged cell ends the sample (it certifies nothing); so does a restart that ends
within 5 mm / 0.05 rad without converging (near the workspace boundary convergence
is slow: such a sample is left undecided rather than certified). A *segment* is
certified when every sample has a reachable cell but no cell with one closing sign is
reachable at all of them: the grasp that holds the object through a segment keeps its
cell and sign (the rotation about the line is still left free per sample). Also
certified, without any kinematics: a segment whose region is empty, and one none of whose
cells can be held at any approach (too wide, or the hand in the box at every angle).

The forward kinematics and the 5-D solver are :mod:`.axis_ik`'s (re-exported here):
a batched numpy product over the arm's revolute chain taken from the Pinocchio model,
so that thousands of restarts cost a few milliseconds per iteration. Deterministic.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from ..kinematics.axis_ik import (
    AXIS_TOL,
    CHUNK,
    ITERATIONS,
    NEAR_AXIS,
    NEAR_POS,
    POS_TOL,
    PROBE_ITERATIONS,
    ArmChain,
    AxisSolution,
    _random_starts,
    arm_chain,
    chain_fk,
    solve_axis,
    solve_axis_batch,
)
from ..plan.screws import screw_displace

logger = logging.getLogger(__name__)

#: Bins of the approach angle of the holdable-cell bound (deg).
HOLD_STEP_DEG = 2.5

__all__ = [
    "AXIS_TOL",
    "POS_TOL",
    "ArmChain",
    "AxisSolution",
    "Certificate",
    "arm_chain",
    "certify_task",
    "holdable_anywhere",
    "chain_fk",
    "solve_axis",
    "solve_axis_batch",
]

@dataclass(frozen=True)
class Certificate:
    """Evidence that the task is infeasible for the robot.

    Attributes:
        segment: 0-based segment index where it is infeasible.
        fraction: Fraction of that segment (0 at its start, 1 at its end).
        kind: ``unreachable`` (no cell reachable at that sample), ``unreachable_throughout``
            (no cell and sign reachable at every sample of the segment; ``fraction`` is the
            sample where the last one was lost), ``no_region`` (the metric finds no grasp),
            ``fingers`` (no cell of the region within the fingers' depth).
        cells: Cells of the region that were checked.
        restarts: Random restarts per cell and sign (0 when no kinematics was needed).
        text: The certificate in words (what was checked, to which resolution).
    """

    segment: int
    fraction: float
    kind: str
    cells: int
    restarts: int
    text: str


def _percent(f: float) -> str:
    return f"{100.0 * f:.0f}%" if abs(100.0 * f - round(100.0 * f)) < 1e-6 else f"{100.0 * f:.1f}%"


@dataclass(frozen=True, eq=False)
class _Hit:
    """A reachable cell of a sample: the cell, the sign of its closing line, a configuration."""

    cell: int
    sign: float
    q: np.ndarray


class _Checker:
    """The samples of one task; remembers what it found (warm starts, candidates to track)."""

    def __init__(self, robot, segments, candidates, regions, extents, max_opening,
                 restarts, seed, cells_name="grasping region", holdable=None):
        self.cells_name = cells_name
        self.chain = arm_chain(robot)
        self.segments = tuple(segments)
        self.regions = np.atleast_2d(np.asarray(regions, dtype=bool))
        supported = np.asarray(candidates.supported, dtype=bool)
        self.region = self.regions & supported
        self.fingers = (holdable_anywhere(robot, candidates, np.flatnonzero(self.region.any(axis=0)),
                                          extents, max_opening)
                        if holdable is None else np.asarray(holdable, dtype=bool))
        self.cells = self.region & self.fingers
        c = np.asarray(candidates.contacts_body, dtype=float)
        self.mid = 0.5 * (c[:, 0] + c[:, 1])
        u = c[:, 0] - c[:, 1]
        self.line = u / np.linalg.norm(u, axis=1, keepdims=True)
        self.max_opening = max_opening
        self.restarts = int(restarts)
        self.random = _random_starts(self.chain, self.restarts, seed)
        self.warm: np.ndarray | None = None
        self.hits: dict[int, list[_Hit]] = {}

    def trivial(self, i: int) -> Certificate | None:
        """A region that is empty, or whose cells the fingers cannot reach."""
        seg = self.segments[i]
        n_region = int(self.region[i].sum())
        if n_region == 0:
            return Certificate(i, 0.0, "no_region", 0, 0, (
                f"segment {i} ({seg.kind}): empty {self.cells_name} (no supported candidate "
                "qualifies), so no grasp holds the object through this motion"))
        if not self.cells[i].any():
            return Certificate(i, 0.0, "fingers", n_region, 0, (
                f"segment {i} ({seg.kind}): none of the {n_region} cells of its {self.cells_name} "
                f"can be held: each is wider than the gripper's opening "
                f"({self.max_opening * 1e3:.0f} mm) or, at every approach angle about its "
                f"contact line in both closing directions ({HOLD_STEP_DEG:g} deg bins, each ruled "
                "out as a whole), puts a vertex of the hand, finger or last-link collision "
                "meshes inside the object's bounding box"))
        return None

    def _world(self, i: int, f: float, cells: np.ndarray):
        """TCP points (C,3), closing lines (C,3) and whether each is within the reach bound."""
        seg = self.segments[i]
        oMobj = screw_displace(seg.screw, seg.start_pose, float(f))
        P = self.mid[cells] @ oMobj[:3, :3].T + oMobj[:3, 3]
        U = self.line[cells] @ oMobj[:3, :3].T
        return P, U, np.linalg.norm(P - self.chain.shoulder, axis=1) <= self.chain.reach

    def targets(self, i: int, f: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """World TCP points (C,3), closing lines (C,3) and ids (C,) of the cells of segment ``i``
        at fraction ``f`` within the reach bound (nearest to the shoulder first), and how many
        cells the bound dismissed."""
        idx = np.flatnonzero(self.cells[i])
        P, U, inside = self._world(i, f, idx)
        order = np.argsort(np.linalg.norm(P[inside] - self.chain.shoulder, axis=1), kind="stable")
        return P[inside][order], U[inside][order], idx[inside][order], len(idx) - int(inside.sum())

    def _text_how(self, n_far: int, with_ik: bool, per: str = "cell and sign") -> str:
        far = (f"{n_far} of them farther from the shoulder than the arm's reach "
               f"{self.chain.reach:.3f} m" if n_far else "")
        ik = (f"{self.restarts} restarts per {per} and the home configuration, 5-D IK "
              f"to {POS_TOL * 1e3:.0f} mm / {AXIS_TOL:g} rad" if with_ik else "")
        return "; ".join(x for x in (far, ik) if x)

    def _which(self, i: int) -> str:
        n, n_region = int(self.cells[i].sum()), int(self.region[i].sum())
        if n == n_region:
            return f"the {n} contact lines of the segment's {self.cells_name}"
        return (f"the {n} contact lines of the segment's {self.cells_name} that the hand can "
                f"hold at some approach (of {n_region})")

    def sample(self, i: int, f: float) -> Certificate | None:
        """Certificate for segment ``i`` at fraction ``f``, or None when some cell is reachable."""
        P, U, cells, n_far = self.targets(i, f)
        if len(P) and self._search(i, P, U, cells):
            return None
        text = (f"at {_percent(f)} of segment {i} ({self.segments[i].kind}) no TCP pose with its "
                f"closing axis along any of {self._which(i)}, at any rotation about that line, is "
                f"reachable within the joint limits ({self._text_how(n_far, bool(len(P)))})")
        return Certificate(i, float(f), "unreachable", int(self.cells[i].sum()),
                           self.restarts if len(P) else 0, text)

    def _search(self, i, P, U, cells) -> bool:
        """Some cell (both signs) reachable, or a near miss; a reached cell is remembered."""
        probe = np.vstack(([self.warm] if self.warm is not None else []) + [self.chain.q_home])
        for starts, iterations in ((probe, PROBE_ITERATIONS), (self.random, ITERATIONS)):
            K = len(starts)
            step = max(1, CHUNK // (2 * K))
            for a in range(0, len(P), step):
                n = len(P[a:a + step])
                p = np.repeat(P[a:a + step], 2 * K, axis=0)
                sign = np.tile(np.repeat([1.0, -1.0], K), n)
                u = np.repeat(U[a:a + step], 2 * K, axis=0) * sign[:, None]
                q, pos, ang, conv = solve_axis_batch(self.chain, p, u, np.tile(starts, (2 * n, 1)),
                                                     iterations, stop_at_first=True)
                if conv.any():
                    k = int(np.argmax(conv))
                    self.warm = q[k].copy()
                    hit = _Hit(int(cells[a + k // (2 * K)]), float(sign[k]), q[k].copy())
                    self.hits.setdefault(i, []).append(hit)
                    return True
                near = (pos < NEAR_POS) & (ang < NEAR_AXIS)
                if near.any():
                    k = int(np.argmax(near))
                    logger.debug("near miss (%.2f mm, %.4f rad): not certified",
                                 pos[k] * 1e3, ang[k])
                    return True
        return False

    def _reached(self, P, U, signs, warm) -> tuple[np.ndarray, np.ndarray]:
        """Per target (C,) whether it is reached (or nearly: conservative), and a configuration.

        Each target starts from its own warm start (nan rows: none), home and the random starts."""
        C = len(P)
        starts = np.vstack([self.chain.q_home[None, :], self.random])
        K = len(starts) + 1
        ok = np.zeros(C, dtype=bool)
        q_ok = np.array(warm, dtype=float)
        step = max(1, CHUNK // K)
        for a in range(0, C, step):
            b = min(C, a + step)
            w = np.where(np.isnan(warm[a:b]), self.chain.q_home, warm[a:b])
            q0 = np.concatenate([w[:, None, :], np.broadcast_to(starts, (b - a,) + starts.shape)],
                                axis=1).reshape(-1, 7)
            u = np.repeat(U[a:b] * signs[a:b, None], K, axis=0)
            q, pos, ang, conv = solve_axis_batch(
                self.chain, np.repeat(P[a:b], K, axis=0), u, q0, ITERATIONS, stop_at_first=False,
                groups=np.repeat(np.arange(b - a), K))
            conv, near = conv.reshape(-1, K), ((pos < NEAR_POS) & (ang < NEAR_AXIS)).reshape(-1, K)
            ok[a:b] = conv.any(axis=1) | near.any(axis=1)
            got = conv.any(axis=1)
            q_ok[a:b][got] = q.reshape(-1, K, 7)[got, np.argmax(conv[got], axis=1)]
        return ok, q_ok

    def throughout(self, i: int, fractions) -> Certificate | None:
        """Certificate that no single cell (and closing sign) of segment ``i``'s region is reachable
        at every sample of the segment: the grasp holding the object through the segment keeps
        one cell and one closing sign (only the rotation about the line is left free per sample).

        First the cells found reachable at the samples are followed through the segment (cheap
        when one of them holds); else every cell and sign is checked at every sample."""
        for hit in self.hits.get(i, [])[:len(fractions)]:
            cell, sign, q = np.array([hit.cell]), np.array([hit.sign]), hit.q[None, :]
            for f in fractions:
                P, U, inside = self._world(i, f, cell)
                if not inside[0]:
                    break
                ok, q = self._reached(P, U, sign, q)
                if not ok[0]:
                    break
            else:
                return None
        idx = np.flatnonzero(self.cells[i])
        cells, signs = np.repeat(idx, 2), np.tile([1.0, -1.0], len(idx))
        alive = np.ones(len(cells), dtype=bool)
        warm = np.full((len(cells), 7), np.nan)
        for f in fractions:
            P, U, inside = self._world(i, f, cells)
            alive &= inside
            sel = np.flatnonzero(alive)
            ok, q = self._reached(P[sel], U[sel], signs[sel], warm[sel])
            alive[sel], warm[sel] = ok, q
            if not alive.any():
                listed = ", ".join(_percent(x) for x in fractions)
                text = (f"no cell of segment {i}'s ({self.segments[i].kind}) {self.cells_name} can "
                        f"be held through the segment: each of {self._which(i)}, in both closing "
                        f"directions, is out of reach within the joint limits, at any rotation "
                        f"about the line, at one of {listed} of the segment "
                        f"({self._text_how(0, True, 'cell, sign and sample')})")
                return Certificate(i, float(f), "unreachable_throughout", len(idx), self.restarts,
                                   text)
        return None


def holdable_anywhere(robot, candidates, cells, extents, max_opening: float) -> np.ndarray:
    """(N,) bool over all candidates: True for the ``cells`` no wider than ``max_opening``
    that some approach angle and closing sign keeps the hand's collision-mesh vertices out of
    the object's box at (:func:`free_angle.palm_admissible`, bins of :data:`HOLD_STEP_DEG`):
    pose independent, a necessary condition for holding the cell at all."""
    from ..grasps.free_angle import palm_admissible

    out = np.zeros(len(candidates.axis), dtype=bool)
    cells = np.asarray(cells, dtype=int)
    cells = cells[np.asarray(candidates.width, dtype=float)[cells] <= max_opening + 1e-12]
    if len(cells):
        out[cells] = palm_admissible(candidates, cells, extents, robot,
                                     HOLD_STEP_DEG).any(axis=(1, 2))
    return out


def certify_task(robot, segments, candidates, regions, *, extents, max_opening: float,
                 samples_per_segment: int = 5, restarts: int = 16,
                 hint: tuple[int, float] | None = None, seed: int = 0,
                 cells_name: str = "grasping region",
                 holdable: np.ndarray | None = None) -> Certificate | None:
    """An exhaustive check, to a stated resolution, that the task is infeasible for the robot.

    Every segment is checked (a failed carry of a group does not say which of its segments
    is impossible): first without kinematics (an empty region, cells beyond the fingers),
    then at the ``hint`` and at ``samples_per_segment`` evenly spaced fractions of each
    segment whether some cell of its region is reachable, then whether some cell (with one
    closing sign) is reachable at all the samples of its segment (see the module docstring).

    Args:
        robot: The :class:`robots.Robot` (its base placed in the world).
        segments: The plan's :class:`screws.Segment` s.
        candidates: The :class:`grasp_metric.Candidates` (body frame).
        regions: (S,N) bool grasping regions (:func:`regions.grasping_regions`).
        extents: (3,) the object's bounding-box extents (m).
        max_opening: Largest gripper opening (m).
        samples_per_segment: Fractions ``linspace(0, 1, n)`` checked per segment.
        restarts: Seeded random restarts per cell and sign (the home configuration and the
            last solution found are tried first).
        hint: ``(segment, fraction)`` where the planner failed, checked first.
        seed: Seed of the random restarts.
        cells_name: What ``regions`` holds, for the certificate's text.
        holdable: (N,) bool, the cells that can be held at some approach
            (:func:`holdable_anywhere`, the default); a caller that has it passes it.

    Returns:
        The first :class:`Certificate` found, or None when some cell of every segment is
        reachable at all its samples (the task may still be infeasible for reasons the
        relaxation leaves out).

    Raises:
        ValueError: A ``hint`` outside the segments or outside [0, 1].
    """
    t0 = time.perf_counter()
    chk = _Checker(robot, segments, candidates, regions, extents, max_opening,
                   restarts, seed, cells_name, holdable)
    S = len(chk.segments)
    fractions = [float(f) for f in np.linspace(0.0, 1.0, max(2, int(samples_per_segment)))]
    todo = [(i, f) for i in range(S) for f in fractions]
    if hint is not None:
        if not (0 <= int(hint[0]) < S and 0.0 <= float(hint[1]) <= 1.0):
            raise ValueError(f"hint {hint}: a segment in 0..{S - 1} and a fraction in [0, 1]")
        todo.insert(0, (int(hint[0]), float(hint[1])))
    checks = ([lambda i=i: chk.trivial(i) for i in range(S)]
              + [lambda i=i, f=f: chk.sample(i, f) for i, f in todo]
              + [lambda i=i: chk.throughout(i, fractions) for i in range(S)])
    for check in checks:
        cert = check()
        if cert is not None:
            logger.debug("certified in %.3f s: %s", time.perf_counter() - t0, cert.text)
            return cert
    logger.debug("no certificate (%d samples, %.3f s)", len(todo), time.perf_counter() - t0)
    return None
