"""The carry as a global problem: a layered graph of IK solutions, then exact tracking.

A grasp group's tool path (approach + carry + retreat, one TCP pose every 1 cm /
0.02 rad) is constrained in all 6 dimensions, the Panda has 7 joints, and which
inverse-kinematics branch the path runs on decides whether it meets a joint limit
or a singularity halfway. A local tracker started on one branch cannot see that
coming. So, after the semi-constrained Cartesian planning of ROS-Industrial's
Descartes:

1. **Layers.** Every ``layer_every``-th sample of the path (and its two ends) is a
   layer. Each layer holds several IK solutions within the joint limits: from fresh
   multi-start solves (the given seeds plus deterministic random ones) at the ends
   and at every ``fresh_every``-th layer, and by continuation from the neighbouring
   layers' solutions, forward and backward (which follows each branch along the
   path). Near-duplicates are merged.
2. **Branch.** The shortest path through the layers (dynamic programming) whose
   consecutive configurations differ by at most ``max_layer_jump`` on every joint;
   the cost is the joint-space length plus penalties for small joint margins and a
   small Jacobian singular value.
3. **Tracking.** Between two chosen nodes every dense sample is solved from the
   previous one with damped least squares, the null space pulling toward the
   straight joint-space line between the nodes, so the motion stays on the chosen
   branch. A tracking failure removes that edge and the branch is chosen again.

When no branch is tracked although every layer has solutions, the layers are built
once more, twice as dense (nodes between the old ones).

**Self-motion escape.** A layer solution that the validity check rejects (the arm into an
obstacle, the table or itself) often has a collision-free neighbour on its self-motion (a
TCP pose fixes 6 of the 7 joints: :mod:`..kinematics.self_motion`). Where a layer is left
empty with rejections, its rejected solutions are walked along their self-motion and the
first accepted configurations become its nodes (the backward continuation then carries
them to the layers before). Only there: a path whose layers all keep a solution is
planned as without it.

A failure names the sample where the layers disconnect (or the first layer with no
IK solution at all, with the cause of the best attempt). The layers are built forward, so
a build that stops at a layer left empty has looked at the path only up to it: every
path that begins with the same samples stops there too (``PathTracking.decided_by``; the
executive then does not try the other ways out of a grasp, whose paths differ only after
the carry).

Everything is deterministic: seeded restarts, fixed iteration counts, no wall clock.
"""

from __future__ import annotations

import functools
import logging
import time
from dataclasses import dataclass, replace

import numpy as np

from ..exceptions import MotionFailure
from ..kinematics.axis_ik import arm_chain
from ..kinematics.ik import PathTracking, _random_seeds
from ..kinematics.ik_batch import BatchKinematics, solve_batch
from ..kinematics.ik_step import (
    DEFAULT_SETTINGS,
    ArmKinematics,
    IKSettings,
    as_se3,
    classify_failure,
    joint_margins,
    reach_bound,
    smallest_singular_value,
)
from ..kinematics.robots import Robot
from ..kinematics.self_motion import DEFAULT_ESCAPE, EscapeSettings, self_motion_escape

_MIN, _MAX = np.minimum.reduce, np.maximum.reduce  # ndarray.min() / max() without the wrappers

logger = logging.getLogger(__name__)

__all__ = ["CarrySettings", "plan_carry"]


@dataclass(frozen=True)
class CarrySettings:
    """Constants of the layered carry planner.

    Attributes:
        layer_every: Dense path samples between two layers (samples are <= 1 cm / 0.02 rad).
        fresh_every: Every this many layers, fresh multi-start solves add new branches.
        fresh_seeds: Random seeds of a fresh solve at an inner layer.
        end_seeds: Random seeds of a fresh solve at the path's two ends.
        strong_seeds: Random seeds of the last fresh solve at a layer left empty.
        max_nodes: Most IK solutions kept per layer (largest joint margin first).
        distinct: Solutions closer than this on every joint are one node (rad).
        max_layer_jump: Largest change of any joint between neighbouring layers (rad).
        margin_good: Joint margin (rad) above which a node has no margin penalty.
        sigma_good: Smallest singular value of the Jacobian above which a node has no
            singularity penalty.
        w_margin, w_sigma: Weights of those penalties (rad of path length per unit).
        w_start: Weight of the joint distance from the first seed (the arm's current
            configuration) to the branch's first node: the transit there is part of the
            motion too.
        continuation_iters: Damped least-squares steps of one continuation solve.
        pull_gain: Null-space pull toward the chosen branch during tracking (fraction of
            the offset per correction).
        retries: Times an edge whose dense tracking failed is removed and the branch
            chosen again.
        node_tolerance: Largest joint difference (rad) between the tracked configuration
            and the chosen node at each layer (more means the tracking left the branch).
        seed: Seed of the random restarts.
        escape: Walk rejected layer solutions along their self-motion (module doc).
        escape_sources: Most rejected solutions (distinct) walked per layer.
        escape_settings: Steps of the walk (:class:`self_motion.EscapeSettings`).
    """

    layer_every: int = 4
    fresh_every: int = 5
    fresh_seeds: int = 2
    end_seeds: int = 6
    strong_seeds: int = 12
    max_nodes: int = 12
    distinct: float = 0.1
    max_layer_jump: float = 0.45
    margin_good: float = 0.25
    sigma_good: float = 0.05
    w_margin: float = 4.0
    w_sigma: float = 2.0
    w_start: float = 1.0
    continuation_iters: int = 25
    pull_gain: float = 0.5
    retries: int = 4
    node_tolerance: float = 0.25
    seed: int = 0
    escape: bool = True
    escape_sources: int = 3
    escape_settings: EscapeSettings = DEFAULT_ESCAPE


DEFAULT_CARRY = CarrySettings()


@dataclass(frozen=True, eq=False)
class _Node:
    q: np.ndarray
    cost: float  # penalty of being at this node (margin, singularity)
    forward: bool = False  # continued from the layer before (its way back is known)


@functools.lru_cache(maxsize=8)
def _chain(robot: Robot):
    """The arm as a numpy chain (:func:`axis_ik.arm_chain`), once per loaded robot."""
    return arm_chain(robot)


def _layer_indices(T: int, every: int) -> np.ndarray:
    idx = list(range(0, T, max(1, every)))
    if idx[-1] != T - 1:
        idx.append(T - 1)
    return np.array(idx, dtype=int)


class _Layers:
    """IK solutions (nodes) at the layer samples of one path."""

    def __init__(self, robot: Robot, path: np.ndarray, opening: float, ik: IKSettings,
                 cs: CarrySettings):
        self.robot, self.cs, self.ik = robot, cs, ik
        self.kin = ArmKinematics(robot, opening, ik)
        # fresh solves: fewer iterations than a single-pose IK (many seeds, most fail)
        fresh = replace(ik, pose_iters=60, polish_iters=5, stall_iters=5)
        # the fresh multi-start solves in numpy batches (ik_batch): every seed of every
        # layer planned for one at once
        self.batch_fresh = BatchKinematics(_chain(robot), fresh)
        self.path = path
        self.idx = _layer_indices(len(path), cs.layer_every)
        self.targets = [as_se3(path[i]) for i in self.idx]
        self.R_t = path[self.idx, :3, :3]
        self.p_t = path[self.idx, :3, 3]
        self.nodes: list[list[_Node]] = [[] for _ in self.idx]
        self.best_fail: list[tuple | None] = [None] * len(self.idx)
        self.point, self.radius = reach_bound(robot)
        self.solves = 0
        self.valid = None
        self.rejected = [0] * len(self.idx)
        # rejected solutions per layer (distinct, at most escape_sources), for the escape
        self.rejected_q: list[list[np.ndarray]] = [[] for _ in self.idx]
        self.escaped = [False] * len(self.idx)
        self.escapes = 0  # walks made
        self.attempts = [0] * len(self.idx)  # failed solves toward each layer
        self._jacobians: dict = {}  # (layer, q bytes) -> J at q, from a continuation
        self.start = robot.q_min * 0.0  # set by build: the first seed
        self._q_min, self._q_max = robot.q_min, robot.q_max

    # -- single solves -------------------------------------------------------
    def _penalty(self, q: np.ndarray, sigma: float) -> float:
        cs = self.cs
        # float(np.min(joint_margins(robot, q))), the same number without numpy's wrappers
        margin = float(_MIN(np.minimum(q - self._q_min, self._q_max - q)))
        pm = max(0.0, cs.margin_good - margin) / cs.margin_good
        ps = max(0.0, cs.sigma_good - sigma) / cs.sigma_good
        return cs.w_margin * pm * pm + cs.w_sigma * ps * ps

    def _sigma(self, q: np.ndarray, lay: int) -> float:
        J = self._jacobians.pop((lay, q.tobytes()), None)
        if J is None:
            _, J, _, _ = self.kin.evaluate(q, self.targets[lay])
        return smallest_singular_value(J)

    def _continue(self, q0: np.ndarray, lay: int) -> np.ndarray | None:
        """Damped least squares from a neighbouring layer's node to layer ``lay``.

        One node at a time with Pinocchio's kinematics: a layer continues about six nodes,
        mostly in two or three steps, and at that size a numpy batch (ik_batch) costs more
        than it saves (measured: 2.7-2.8 s against 2.4-2.5 s of CPU over five random tasks).
        """
        kin, oMt, ik = self.kin, self.targets[lay], self.ik
        evaluate, step, null_gradient, gain = kin.evaluate, kin.step, kin.null_gradient, ik.null_gain
        inner_pos, inner_rot = ik.inner_pos_tol, ik.inner_rot_tol  # kin.within(.., inner=True)
        q = q0.copy()
        err, J, pos, rot = evaluate(q, oMt)
        blocked, sigma = None, 1.0
        for _ in range(self.cs.continuation_iters):
            if pos <= inner_pos and rot <= inner_rot:
                break
            q, blocked, sigma = step(q, err, J, null_gradient(q, gain))
            err, J, pos, rot = evaluate(q, oMt)
        self.solves += 1
        if kin.within(pos, rot):
            # the Jacobian at q, as _sigma would evaluate it again (the same kinematics,
            # configuration and target)
            self._jacobians[(lay, q.tobytes())] = J
            return q
        self._note_fail(lay, q, pos, rot, blocked, sigma)
        return None

    def _fresh(self, jobs: list[tuple[int, np.ndarray]]) -> dict[int, list[np.ndarray]]:
        """Multi-start solves of several layers in one batch: ``jobs`` (layer, seeds (K,7));
        the converged solutions per layer, in the order of its seeds."""
        lays = np.concatenate([np.full(len(sd), lay, dtype=int) for lay, sd in jobs])
        res = solve_batch(self.batch_fresh, np.vstack([sd for _, sd in jobs]), self.R_t[lays],
                          self.p_t[lays])
        out, k = {}, 0
        for lay, sd in jobs:
            out[lay] = self._collect(lay, res, range(k, k + len(sd)))
            k += len(sd)
        return out

    def _collect(self, lay: int, res, rows) -> list[np.ndarray]:
        """The converged ``rows`` of a batch solve toward layer ``lay`` (their Jacobians
        kept for :meth:`_sigma`); the failures noted."""
        out = []
        for b in rows:
            self.solves += 1
            q = res.q[b]
            if res.ok[b]:
                self._jacobians[(lay, q.tobytes())] = res.J[b]
                out.append(q)
            else:
                self._note_fail(lay, q, float(res.pos[b]), float(res.rot[b]),
                                res.blocked[b] if res.saturated[b] else None,
                                float(res.sigma[b]))
        return out

    def _note_fail(self, lay, q, pos, rot, blocked, sigma):
        self.attempts[lay] += 1
        bf = self.best_fail[lay]
        if bf is None or pos + 0.1 * rot < bf[1] + 0.1 * bf[2]:
            self.best_fail[lay] = (q, pos, rot, blocked, sigma)

    def _add(self, lay: int, qs: list[np.ndarray], forward: bool = False) -> int:
        """Add solutions to layer ``lay`` (merged with near-duplicates); returns how many are new."""
        layer = self.nodes[lay]
        new = 0
        if not qs:
            return 0
        # the layer's configurations, those added here after them
        have = np.empty((len(layer) + len(qs), 7))
        m = len(layer)
        if m:
            have[:m] = [n.q for n in layer]
        for q in qs:
            if m and (np.abs(have[:m] - q).max(axis=1) < self.cs.distinct).any():
                continue
            if self.valid is not None and not self.valid(q):
                self.rejected[lay] += 1  # e.g. the arm in collision with itself or the table
                self._keep_rejected(lay, q)
                continue
            layer.append(_Node(q, self._penalty(q, self._sigma(q, lay)), forward))
            have[m] = q
            m += 1
            new += 1
        if len(layer) > self.cs.max_nodes:
            layer.sort(key=lambda n: n.cost)
            del layer[self.cs.max_nodes:]
        return new

    def _keep_rejected(self, lay: int, q: np.ndarray) -> None:
        kept = self.rejected_q[lay]
        if len(kept) < self.cs.escape_sources and not any(
                np.abs(k - q).max() < self.cs.distinct for k in kept):
            kept.append(q.copy())

    # -- self-motion escape ----------------------------------------------------
    def escape(self, lay: int) -> int:
        """Walk layer ``lay``'s rejected solutions along their self-motion
        (:func:`self_motion.self_motion_escape`) and add the accepted configurations found
        (as nodes not continued from the layer before); returns how many are new. Once per
        layer."""
        if not self.cs.escape or self.valid is None or self.escaped[lay]:
            return 0
        self.escaped[lay] = True
        found = []
        for q in self.rejected_q[lay]:
            self.escapes += 1
            found += self_motion_escape(self.kin, self.targets[lay], q, self.valid,
                                        self.cs.escape_settings)
        new = self._add(lay, found) if found else 0
        logger.debug("carry escape at layer %d (sample %d): %d rejected walked, %d new nodes",
                     lay, int(self.idx[lay]), len(self.rejected_q[lay]), new)
        return new

    # -- building ------------------------------------------------------------
    def build(self, seeds: np.ndarray, hints: np.ndarray | None = None) -> int | None:
        """Fill the layers; returns the first layer left without any solution (or None).

        Forward: fresh multi-start solves at the first layer, then continuation of every
        node to the next layer, with fresh solves added every ``fresh_every`` layers and
        wherever continuation leaves a layer empty; a layer still empty gets a strong
        fresh solve (``strong_seeds`` more random seeds), and only a layer empty after that
        ends the build (the path cannot be followed). Backward: continuation from the
        last layer toward the first, which adds the branches that only exist there; a node
        that forward continuation reached from the layer before is not continued back (it
        would mostly land on its parent again).

        Args:
            seeds: (K,7) seeds of the first layer (and the first seed of every fresh solve).
            hints: (H,7) configurations known to reach poses near the path (e.g. the reach
                screen's solutions at the path's key poses), tried in every fresh solve.
        """
        cs = self.cs
        L = len(self.idx)
        self.start = np.asarray(seeds[0], dtype=float)
        hints = np.zeros((0, 7)) if hints is None else np.atleast_2d(hints)
        hints = hints[np.isfinite(hints).all(axis=1)]
        hint_p = np.array([self.robot.tcp_pose(h)[:3, 3] for h in hints]).reshape(-1, 3)

        def near(lay: int, k: int = 2) -> np.ndarray:
            """The ``k`` hints whose TCP is nearest to layer ``lay``'s target."""
            if not len(hints):
                return hints
            d = np.linalg.norm(hint_p - self.targets[lay].translation, axis=1)
            return hints[np.argsort(d, kind="stable")[:k]]

        end_seeds = np.vstack([seeds, near(0), _random_seeds(self.robot, cs.end_seeds, cs.seed)])

        def fresh_seeds(lay: int) -> np.ndarray:
            fresh = _random_seeds(self.robot, cs.fresh_seeds, cs.seed + 1000 + lay)
            return np.vstack([seeds[:1], near(lay), fresh])

        # The fresh solves every ``fresh_every`` layers and at the ends do not depend on the
        # continuation: all of them (up to the first layer out of reach) in one batch, once
        # the first layer has a solution (a path whose first pose has none, or none clear of
        # the arm itself and the table, as many pre-grasps of the ways in that the
        # executive tries, needs none of the others).
        reach = [lay for lay in range(L) if not self._reachable(lay)]
        stop = reach[0] if reach else L
        planned = [lay for lay in range(1, stop) if lay % cs.fresh_every == 0 or lay == L - 1]
        pre = self._fresh([(0, end_seeds)]) if stop > 0 else {}
        for lay in range(L):
            if lay == stop:
                return lay
            if lay == 0:
                self._add(0, pre[0])
            else:
                qs = [self._continue(n.q, lay) for n in self.nodes[lay - 1]]
                self._add(lay, [q for q in qs if q is not None], forward=True)
                if lay in pre:
                    self._add(lay, pre[lay])
                elif not self.nodes[lay]:
                    self._add(lay, self._fresh([(lay, fresh_seeds(lay))])[lay])
            if not self.nodes[lay]:
                strong = _random_seeds(self.robot, cs.strong_seeds, cs.seed + 5000 + lay)
                self._add(lay, self._fresh([(lay, strong)])[lay])
            if not self.nodes[lay] and self.rejected[lay]:
                self.escape(lay)  # every solution found rejected: their self-motions
            if not self.nodes[lay]:
                return lay
            if lay == 0 and planned:
                pre.update(self._fresh([(k, fresh_seeds(k)) for k in planned]))
        for lay in range(L - 2, -1, -1):
            qs = [self._continue(n.q, lay) for n in self.nodes[lay + 1] if not n.forward]
            self._add(lay, [q for q in qs if q is not None])
        return None

    def _reachable(self, lay: int) -> bool:
        return float(np.linalg.norm(self.targets[lay].translation - self.point)) <= self.radius

    # -- choosing a branch ---------------------------------------------------
    def shortest(self, banned: set) -> tuple[list[int] | None, int]:
        """Node index per layer of the cheapest branch, or ``(None, last reachable layer)``."""
        cs = self.cs
        L = len(self.idx)
        cost = [np.array([n.cost + cs.w_start * float(np.linalg.norm(n.q - self.start))
                          for n in self.nodes[0]])]
        back: list[np.ndarray] = [np.zeros(len(self.nodes[0]), dtype=int)]
        last = 0 if len(self.nodes[0]) else -1
        for lay in range(1, L):
            A = np.array([n.q for n in self.nodes[lay - 1]]).reshape(-1, 7)
            B = np.array([n.q for n in self.nodes[lay]]).reshape(-1, 7)
            c_prev = cost[-1]
            if len(A) == 0 or len(B) == 0 or not np.isfinite(c_prev).any():
                cost.append(np.full(len(B), np.inf))
                back.append(np.zeros(len(B), dtype=int))
                continue
            D = np.abs(A[:, None, :] - B[None, :, :])
            ok = D.max(axis=2) <= cs.max_layer_jump
            for a, b in banned:
                if a[0] == lay - 1:
                    ok[a[1], b[1]] = False
            step = np.where(ok, np.linalg.norm(A[:, None, :] - B[None, :, :], axis=2), np.inf)
            tot = c_prev[:, None] + step
            bi = np.argmin(tot, axis=0)
            cb = tot[bi, np.arange(len(B))] + np.array([n.cost for n in self.nodes[lay]])
            cost.append(cb)
            back.append(bi)
            if np.isfinite(cb).any():
                last = lay
        if not len(cost[-1]) or not np.isfinite(cost[-1]).any():
            return None, last
        k = int(np.argmin(cost[-1]))
        chosen = [k]
        for lay in range(L - 1, 0, -1):
            k = int(back[lay][k])
            chosen.append(k)
        return chosen[::-1], L - 1


def _track_between(layers: _Layers, chosen: list[int], ik: IKSettings, cs: CarrySettings):
    """Dense tracking along the chosen branch; returns (q (T,7), pos (T,), rot (T,), bad edge)."""
    kin, path, idx = layers.kin, layers.path, layers.idx
    evaluate, step, within = kin.evaluate, kin.step, kin.within
    inner_pos, inner_rot = ik.inner_pos_tol, ik.inner_rot_tol  # within(.., inner=True)
    lo, hi = kin.lo, kin.hi
    z_cap = ik.max_null_step * 5
    T = len(path)
    q_out = np.empty((T, 7))
    pos_e, rot_e = np.zeros(T), np.zeros(T)
    q = layers.nodes[0][chosen[0]].q.copy()
    err, J, pos, rot = evaluate(q, as_se3(path[0]))
    q_out[0], pos_e[0], rot_e[0] = q, pos, rot
    for lay in range(len(idx) - 1):
        qa, qb = layers.nodes[lay][chosen[lay]].q, layers.nodes[lay + 1][chosen[lay + 1]].q
        i0, i1 = int(idx[lay]), int(idx[lay + 1])
        for i in range(i0 + 1, i1 + 1):
            oMt = as_se3(path[i])
            ref = qa + (i - i0) / (i1 - i0) * (qb - qa)
            q_prev = q
            q = q + (qb - qa) / (i1 - i0)  # predictor along the branch
            q = np.minimum(np.maximum(q, lo), hi)
            err, J, pos, rot = evaluate(q, oMt)
            for _ in range(ik.track_iters):
                if pos <= inner_pos and rot <= inner_rot:
                    break
                z = cs.pull_gain * (ref - q)
                big = _MAX(np.abs(z))
                if big > z_cap:
                    z *= z_cap / big
                q, blocked, sigma = step(q, err, J, z)
                err, J, pos, rot = evaluate(q, oMt)
            if not within(pos, rot) or _MAX(np.abs(q - q_prev)) > ik.max_jump:
                return q_out[:i], pos_e[:i], rot_e[:i], (lay, i)
            q_out[i], pos_e[i], rot_e[i] = q, pos, rot
        if _MAX(np.abs(q - qb)) > cs.node_tolerance:
            # the tracking slid onto another branch: this edge is not followed as chosen
            return q_out[:i1], pos_e[:i1], rot_e[:i1], (lay, i1)
    return q_out, pos_e, rot_e, None


def plan_carry(
    robot: Robot,
    oMtcp_path: np.ndarray,
    seeds: np.ndarray,
    phase: str = "carry",
    segments: tuple[int, ...] = (),
    opening: float = 0.08,
    settings: CarrySettings = DEFAULT_CARRY,
    ik_settings: IKSettings = DEFAULT_SETTINGS,
    hints: np.ndarray | None = None,
    valid=None,
) -> PathTracking:
    """Joint path along a dense TCP path whose start configuration is free.

    Args:
        robot: The robot.
        oMtcp_path: (T,4,4) TCP poses in the world, consecutive ones at most about
            1 cm / 0.02 rad apart.
        seeds: (K,7) configurations tried first at the ends (e.g. current and home).
        phase, segments: For the failure.
        opening: Finger opening (m).
        settings: Layer and branch constants.
        ik_settings: Tolerances of the IK (those of :mod:`ik`).
        hints: (H,7) configurations that reach poses near the path (seeds of every fresh
            solve), e.g. the reach screen's solutions.
        valid: ``valid(q (7,)) -> bool``: layer configurations it rejects are not used
            (e.g. the arm against itself or the table; the path is collision-checked
            densely afterwards anyway).

    Returns:
        A :class:`ik.PathTracking`: ``q`` (T,7) on success; on failure ``failure`` names
        the sample where the layers disconnect and ``failed_index`` that sample.
    """
    t0 = time.perf_counter()
    path = np.asarray(oMtcp_path, dtype=float)
    seeds = np.atleast_2d(np.asarray(seeds, dtype=float))
    out = _plan_layers(robot, path, seeds, phase, segments, opening, settings, ik_settings,
                       hints, valid)
    if not out.ok and out.disconnected and settings.layer_every > 1:
        # Layers a few samples apart may miss a branch that continues between them (a
        # continuation over several samples can land on another branch), and the dense
        # tracking between two chosen nodes may fail where a node between them lets it
        # through: denser layers.
        logger.debug("plan_carry: %s; layers every %d samples", out.failure,
                     settings.layer_every // 2)
        out = _plan_layers(robot, path, seeds, phase, segments, opening,
                           replace(settings, layer_every=settings.layer_every // 2),
                           ik_settings, hints, valid)
        # (the denser build is made because the whole first one disconnected: its failure
        # depends on every sample)
        return replace(out.tracking, time_s=time.perf_counter() - t0, decided_by=None)
    return replace(out.tracking, time_s=time.perf_counter() - t0)


@dataclass(frozen=True)
class _Outcome:
    tracking: PathTracking
    # every layer has solutions, but no branch through them was tracked (none joins
    # them, or the dense tracking failed on every branch chosen)
    disconnected: bool

    @property
    def ok(self) -> bool:
        return self.tracking.ok

    @property
    def failure(self):
        return self.tracking.failure


def _plan_layers(robot, path, seeds, phase, segments, opening, settings, ik_settings, hints,
                 valid) -> _Outcome:
    """One layered build, branch choice and tracking (:func:`plan_carry`)."""
    t0 = time.perf_counter()
    T = len(path)
    layers = _Layers(robot, path, opening, ik_settings, settings)
    layers.valid = valid
    empty = layers.build(seeds, hints)
    banned: set = set()
    failure, failed = None, None
    decided_by = gap = None
    if empty is not None:
        failure, failed = _disconnect_failure(layers, empty, phase, segments, T)
        # The forward build stopped at layer ``empty``: what it did depends on the samples
        # up to it (the layers before, their continuation, the fresh solves at them) and
        # on nothing after it (the fresh solves planned at later layers share its batch
        # but not its rows; numpy's kernels give those rows the same values up to
        # rounding)
        decided_by = int(layers.idx[empty]) + 1
    for _ in range(settings.retries + 1 if failure is None else 0):
        chosen, last = layers.shortest(banned)
        if chosen is None:
            failure, failed = _disconnect_failure(layers, last, phase, segments, T)
            gap = None if banned else failed  # (not a gap left by failed trackings)
            break
        q, pe, re_, bad = _track_between(layers, chosen, ik_settings, settings)
        if bad is None:
            margin = float(np.min(joint_margins(robot, q)))
            logger.debug("plan_carry: %d layers, %d solves, margin %.3f", len(layers.idx),
                         layers.solves, margin)
            return _Outcome(PathTracking(q=q, ok=True, max_pos_error=float(pe.max()),
                                         max_rot_error=float(re_.max()),
                                         min_joint_margin=margin, failure=None,
                                         time_s=time.perf_counter() - t0, pos_errors=pe,
                                         rot_errors=re_, failed_index=None), False)
        lay, i = bad
        banned.add(((lay, chosen[lay]), (lay + 1, chosen[lay + 1])))
        failure = MotionFailure(phase, "tracking", segments, None,
                                f"sample {i} of {T}: dense tracking between layers {lay} and "
                                f"{lay + 1} of the chosen branch failed")
        failed = i
    return _Outcome(PathTracking(q=np.empty((0, 7)), ok=False, max_pos_error=float("nan"),
                                 max_rot_error=float("nan"), min_joint_margin=float("nan"),
                                 failure=failure, time_s=time.perf_counter() - t0,
                                 failed_index=failed, decided_by=decided_by, gap=gap),
                    empty is None)


def _disconnect_failure(layers: _Layers, last: int, phase, segments, T):
    """The failure of a path whose layers do not connect: an empty layer, or a gap."""
    idx = layers.idx
    empty = [lay for lay, nodes in enumerate(layers.nodes[: last + 1]) if not nodes]
    if empty and layers.rejected[empty[0]]:
        lay = empty[0]
        return MotionFailure(phase, "collision", segments, None,
                             f"sample {idx[lay]} of {T}: every inverse-kinematics solution "
                             f"found ({layers.rejected[lay]}) puts the arm into itself, the "
                             "table or an obstacle"), int(idx[lay])
    if empty:
        lay = empty[0]
        bf = layers.best_fail[lay]
        oMt = layers.targets[lay]
        reach = (layers.point, layers.radius)
        if bf is None:
            cause, joint, detail = classify_failure(layers.kin, None, layers.robot.q_min, 1.0, oMt, reach)
        else:
            cause, joint, detail = classify_failure(layers.kin, bf[3], bf[0], bf[4], oMt, reach)
            # how far the best attempt stayed from the pose: a near miss (a fraction of a mm
            # beyond the tolerance, e.g. a pose the 1 mm reach checks pass) reads differently
            # from a pose out of reach by centimetres
            detail += (f"; the best of {layers.attempts[lay]} attempts stops {bf[1] * 1e3:.2f} mm"
                       f" / {bf[2]:.4f} rad from the pose, the tolerance "
                       f"{layers.ik.pos_tol * 1e3:g} mm / {layers.ik.rot_tol:g} rad")
        return MotionFailure(phase, cause, segments, joint,
                             f"sample {idx[lay]} of {T}: no inverse kinematics within the joint "
                             f"limits ({detail})"), int(idx[lay])
    nxt = min(last + 1, len(idx) - 1)
    return MotionFailure(
        phase, "tracking", segments, None,
        f"the inverse-kinematics layers disconnect between sample {idx[max(last, 0)]} and "
        f"{idx[nxt]} of {T}: no branch changes every joint by at most "
        f"{layers.cs.max_layer_jump} rad ({len(layers.nodes[max(last, 0)])} and "
        f"{len(layers.nodes[nxt])} solutions)"), int(idx[nxt])

