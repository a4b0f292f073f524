"""Collision checking of paths with coal through Pinocchio's GeometryModel.

The scene (robot link hulls, table, object) and its pairs are built by
:mod:`.collision_scene`; a check activates the pairs its phase needs: the
robot's own pairs and robot-table always, robot-object except for the hand and
fingers holding the object, object-table where the caller allows the contact
(else within the lift-off tolerance).

A path is checked at every sample and interpolated in joint space
(:func:`densify.densify`) so that consecutive checked configurations are at most
0.01 m / 0.02 rad apart in TCP motion, at most 0.05 rad apart in any joint, and the
object moves at most 0.01 m / 0.02 rad between them.

**Swept bound** (the motion between checked configurations). Along the straight
joint-space line from ``q_a`` to ``q_b`` no point of a body attached after joint ``i``
moves more than ``sum_i R_ig |q_b,i - q_a,i|``, where ``R_ig`` bounds the distance from
joint ``i``'s origin to any point of geometry ``g`` (:mod:`.swept_reach`: the chain's joint
offsets plus the geometry's own radius; a held object counts as part of the hand, the
fingers add their travel). With ``D`` that bound summed over the two bodies of a pair, the pair's distance
anywhere on the line is at least ``(d_a + d_b - D) / 2``. Every pair must keep that above
its requirement (the margin, 0, or minus the lift-off tolerance); an interval where it does
not is bisected (at most ``SWEEP_DEPTH`` times) until it does, or the path fails. A path
that passes is thus free of contact everywhere between its samples, not only at them
(``CollisionReport.coverage == "swept-bound"``; ``swept_slack`` is the smallest guaranteed
excess over the requirement). ``deviation`` says how far (rad per joint) the motion that
is executed may stray from the checked line (a smooth time law's spline): it is added to
every requirement through the same bound, either one bound for the whole path or one per
interval between two input samples (where the time law starts or ends at rest, the
spline hardly strays, and a finger just opened next to the object keeps its clearance).

**Pairs left out.** The same bound says how far a pair's distance can fall between two
configurations: at most the bound summed along the path between them. A pair of a mesh
or octree obstacle (coal traverses a tree for it even far away) that is more than
``SKIP_MARGIN`` above its largest requirement, less that sum from where it was last
computed to the next configuration, is not computed there; its entry is the lower bound the
distances computed before and after it give. Where an interval's bound, the slack or the
smallest distance could depend on such an entry (within ``RESOLVE_EPS``), it is computed,
so the verdict, the configurations bisected, ``min_clearance``, ``closest_pair`` and
``swept_slack`` are those of every pair at every configuration (``skip=False`` computes
them so; ``tests/collision`` compares the two). The other pairs (hulls, boxes, cylinders,
the table) cost about a microsecond each far away, less than leaving them out does.
"""

from __future__ import annotations

import logging
import math
import operator
import time
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from ..exceptions import MotionFailure
from .collision_scene import CollisionScene, build_scene
from .densify import MAX_STEP_JOINT, MAX_STEP_M, MAX_STEP_RAD, densify, rot_angle, tcp_poses
from .swept_reach import held_reach, link_reach

logger = logging.getLogger(__name__)

__all__ = [
    "CollisionReport",
    "CollisionScene",
    "MAX_STEP_JOINT",
    "MAX_STEP_M",
    "MAX_STEP_RAD",
    "build_scene",
    "check_path",
    "config_checker",
    "densify",
]

SWEEP_DEPTH = 10
"""Bisections of an interval the swept bound may take before the path fails there."""
_MIN_DISTANCE = operator.attrgetter("min_distance")
CACHED_ROWS = 20000
"""Configurations whose pair distances a scene keeps per set of pairs (about 0.6 kB each)."""
COVERAGE = "swept-bound"
"""What :func:`check_path` guarantees between samples (see the module doc)."""
_TREES = (coal.BVHModelBase, coal.OcTree)
"""Obstacle geometries whose pairs :func:`check_path` leaves out where the swept bound
keeps them clear."""
SKIP_MARGIN = 0.02
"""A pair whose distance, less the swept bound since it was last computed, exceeds its
largest requirement by more than this (m) is not computed at a configuration."""
RETHINK_EVERY = 4
"""Every this many configurations the pairs computed at each are weighed for leaving out."""
SOME_ONE_BY_ONE = 6
"""Up to this many pairs at a configuration are computed one by one (else in one pass)."""
RESOLVE_EPS = 1e-5
"""Where a decision (an interval's bound below 0, the least bound or distance) is within this
(m) of a figure that a lower bound stood in for, the distance is computed (coal's own
distances move by about 1e-6 m with the solver's warm start)."""


@dataclass(frozen=True, eq=False)
class CollisionReport:
    """Result of :func:`check_path`.

    Attributes:
        ok: No forbidden pair touches anywhere along the path.
        min_clearance: Smallest signed distance over the checked (non-allowed)
            pairs and configurations (m); negative: penetration depth.
        closest_pair: Geometry names of the pair at ``min_clearance``.
        first_collision: Index of the first input sample at or after the first
            colliding configuration (None when ok).
        failure: ``MotionFailure(phase, "collision", segments, detail=...)`` when not ok.
        checked: Number of configurations checked (input samples + interpolated).
        first_collision_at: Fractional sample index of the first collision
            (``k + fraction`` between samples k and k+1), None when ok.
        time_s: Wall time of the check (s).
        coverage: What is guaranteed between checked configurations (``swept-bound``).
        swept_slack: Smallest guaranteed excess over the requirement of any pair anywhere
            on the path (m; the requirement includes ``deviation``); nan when not ok.
        reach: Per joint, the largest ``R_ig`` summed over a pair's two bodies (7,): a
            further deviation ``delta`` (rad per joint) moves a pair by at most
            ``reach @ delta`` (see :meth:`covers`).
        bisections: Configurations added by the swept bound.
        distances: Pair distances computed (the rest of the pairs times the configurations
            checked were taken from an earlier check or kept clear by the swept bound).
    """

    ok: bool
    min_clearance: float
    closest_pair: tuple[str, str]
    first_collision: int | None
    failure: MotionFailure | None
    checked: int = 0
    first_collision_at: float | None = None
    time_s: float = 0.0
    coverage: str = COVERAGE
    swept_slack: float = math.nan
    reach: np.ndarray | None = None
    bisections: int = 0
    distances: int = 0

    def covers(self, deviation) -> bool:
        """Whether a motion within ``deviation`` (rad per joint) of the checked path is still free."""
        if not self.ok or self.reach is None:
            return False
        return bool(self.swept_slack >= float(self.reach @ np.abs(np.asarray(deviation, float))))



def check_path(
    scene: CollisionScene,
    q_path: np.ndarray,
    opening: np.ndarray | float,
    oMobj: np.ndarray,
    held: bool,
    object_table_allowed: bool,
    phase: str = "",
    segments: tuple[int, ...] = (),
    object_table_tolerance: float = 0.002,
    stop_at_first: bool = True,
    margin: float = 0.0,
    deviation: np.ndarray | float = 0.0,
    reuse: bool = True,
    skip: bool = True,
) -> CollisionReport:
    """Check a joint path against self collision, the table and the object.

    Args:
        scene: The scene from :func:`build_scene`.
        q_path: Arm joint path (T,7) or a single configuration (7,), rad.
        opening: Finger opening (m), one value or one per sample (T,).
        oMobj: Object pose in the world, one 4x4 or one per sample (T,4,4).
        held: The object moves with the hand: hand/finger vs object allowed.
        object_table_allowed: Object vs table allowed (pivot, slide, object at rest).
        phase: Phase name for the failure.
        segments: Segment indices for the failure.
        object_table_tolerance: When object vs table is checked, a penetration up
            to this depth (m) is contact, not collision (the object leaves the
            table at the start of a pickup; its hull may dip slightly below).
        stop_at_first: Stop at the first colliding configuration.
        margin: Clearance the table and self pairs must keep (m); the object pairs need > 0.
        deviation: How far (rad, per joint or one number) the executed motion may stray from
            the checked joint-space line; every requirement grows by the swept bound of it.
            A (T-1,7) array gives it per interval between consecutive input samples (a
            configuration at an input sample takes the larger of its two intervals).
        reuse: Take the distances of a configuration from ``scene.distance_rows`` when an
            earlier check computed them (and keep those computed here). coal's distances
            depend on the queries before them by up to about 1e-6 m (the solver's warm
            start), so a planner that must compute the same in a forked child clears the
            rows where the child's work begins (``executive/attempt.py``).
        skip: Leave out the pairs of mesh and octree obstacles where the swept bound keeps
            them clear (the module doc); False: every pair at every configuration (the same
            verdict and figures, the same configurations).

    Returns:
        The report; ``min_clearance`` over the non-allowed pairs (m) at the checked
        configurations, ``swept_slack`` the guaranteed excess between them.
    """
    t0 = time.perf_counter()
    robot = scene.robot
    q_path = np.atleast_2d(np.asarray(q_path, dtype=float))
    T = len(q_path)
    if q_path.shape[1] != len(robot.arm_q_idx):
        raise ValueError(f"q_path: (T,{len(robot.arm_q_idx)}) expected, got {q_path.shape}")
    opening = np.broadcast_to(np.asarray(opening, dtype=float), (T,)).copy()
    oMobj = np.asarray(oMobj, dtype=float)
    oMobj = np.broadcast_to(oMobj, (T, 4, 4)).copy() if oMobj.ndim == 2 else oMobj
    if oMobj.shape != (T, 4, 4):
        raise ValueError(f"oMobj: 4x4 or ({T},4,4) expected, got {oMobj.shape}")

    model, gm = robot.model, scene.geom_model
    data = model.createData()
    gd = pin.GeometryData(gm)
    Qa, ops, objs, ats = densify(robot, q_path, opening, oMobj, held, data)
    N = len(Qa)
    Q = np.tile(pin.neutral(model), (N, 1))
    Q[:, robot.arm_q_idx] = Qa
    Q[:, robot.finger_q_idx] = 0.5 * np.clip(ops, 0.0, robot.spec.gripper.max_opening)[:, None]

    # The object-table pair is computed on its own (it may touch within the
    # tolerance); every other non-allowed pair goes to pin.computeDistances.
    ot = scene.object_table_pair
    ot_active = not object_table_allowed
    active = scene.active_pairs(held, True)
    gd.deactivateAllCollisionPairs()
    for k in active.tolist():
        gd.activateCollisionPair(k)
    oid, tid = scene.object_id, scene.table_id
    results = gd.distanceResults
    table_geom = gm.geometryObjects[tid].geometry
    object_geom = gm.geometryObjects[oid].geometry
    tMt = gm.geometryObjects[tid].placement
    table_tf = coal.Transform3s(tMt.rotation, tMt.translation)
    ot_req, ot_res = coal.DistanceRequest(), coal.DistanceResult()

    # The pairs checked, their requirement (margin, 0 for the object, -tolerance for the
    # object on the table), plus what the deviation may add through the swept bound.
    pairs = active.tolist() + ([ot] if ot_active else [])
    P = len(pairs)
    pair_g = scene.pair_geometries()[pairs]
    first_g, second_g = pair_g[:, 0].copy(), pair_g[:, 1].copy()
    obj_pair = (first_g == oid) | (second_g == oid)
    req = np.where(obj_pair, 0.0, margin)
    if ot_active:
        req[-1] = -object_table_tolerance
    R, finger = link_reach(scene)
    if held:
        R = R.copy()
        R[oid] = held_reach(scene, Q[0], objs[0])
    Rp = R[first_g] + R[second_g]  # (P, 7)
    Fp = finger[first_g] + finger[second_g]
    dev = np.abs(np.asarray(deviation, dtype=float))
    if dev.ndim == 2:
        if dev.shape != (max(T - 1, 0), Rp.shape[1]):
            raise ValueError(f"deviation: ({T - 1},{Rp.shape[1]}) per interval expected, "
                             f"got {dev.shape}")
    else:
        dev = np.broadcast_to(dev, (max(T - 1, 1), Rp.shape[1]))
    grow = dev @ Rp.T if len(dev) else np.zeros((1, P))  # (intervals, P): the bound's growth
    base = req

    def req_between(at: np.ndarray) -> np.ndarray:
        """Requirements (n,P) strictly inside the input intervals of the positions ``at``."""
        return base + grow[np.clip(np.floor(at + 1e-9).astype(int), 0, len(grow) - 1)]

    def req_at(at: np.ndarray) -> np.ndarray:
        """Requirements (n,P) at fractional input-sample positions ``at``; at a sample,
        the larger of its two intervals."""
        k = np.clip(np.floor(at + 1e-9).astype(int), 0, len(grow) - 1)
        on = np.abs(at - np.round(at)) < 1e-9
        left = np.clip(np.round(at).astype(int) - 1, 0, len(grow) - 1)
        return base + np.where(on[:, None], np.maximum(grow[k], grow[left]), grow[k])

    req_pts = req_at(np.asarray(ats, dtype=float))
    reach = Rp.max(axis=0) if P else np.zeros(Rp.shape[1])
    n_act = len(active)
    act_idx = np.asarray(pairs[:n_act], dtype=int)
    act_list = act_idx.tolist()
    result_list = list(results)  # the results' own objects (reading the vector is 5x dearer)
    q0_full = pin.neutral(model)
    max_opening = robot.spec.gripper.max_opening
    rho = scene.object_radius()

    # The distances of a configuration computed before (by this check or an earlier one of
    # the scene with the same pairs) are taken as they are; a row holds nan for a pair not
    # computed there (the swept bound kept it clear, see the module doc).
    known = scene.distance_rows.setdefault((bool(held), ot_active), {}) if reuse else {}

    last_object = [b"", None]  # the object's last pose (its bytes) and its pin.SE3

    def place(qf: np.ndarray, oMo: np.ndarray) -> None:
        pin.updateGeometryPlacements(model, data, gm, gd, qf)
        key = oMo.tobytes()
        if key != last_object[0]:  # (an object at rest: one pin.SE3 for the whole check)
            last_object[0], last_object[1] = key, pin.SE3(oMo)
        gd.oMg[oid] = last_object[1]

    def ot_distance(oMo: np.ndarray) -> float:
        ot_res.clear()
        return coal.distance(object_geom, coal.Transform3s(oMo[:3, :3], oMo[:3, 3]),
                             table_geom, table_tf, ot_req, ot_res)

    n_computed = [0]

    on = np.ones(n_act, dtype=bool)  # the pairs gd has active (every one at first)
    all_on = [True]  # on.all()
    pair_results = [result_list[k] for k in act_list]

    def activate(mask: np.ndarray) -> None:
        """Make gd's active pairs those of ``mask`` (n_act,), toggling only the changes."""
        for p in np.flatnonzero(mask != on).tolist():
            if mask[p]:
                gd.activateCollisionPair(act_list[p])
            else:
                gd.deactivateCollisionPair(act_list[p])
        on[:] = mask
        all_on[0] = bool(on.all())

    def _distances(qf: np.ndarray, oMo: np.ndarray) -> np.ndarray:
        n_computed[0] += P
        if not all_on[0]:
            activate(np.ones(n_act, dtype=bool))
        place(qf, oMo)
        pin.computeDistances(gm, gd)
        out = np.empty(P)
        # the active pairs' results in one pass
        out[:n_act] = np.fromiter(map(_MIN_DISTANCE, pair_results), float, n_act)
        if ot_active:
            out[-1] = ot_distance(oMo)
        return out

    def _some(qf: np.ndarray, oMo: np.ndarray, row: np.ndarray, idx: np.ndarray) -> None:
        """The pairs ``idx`` (indices in ``pairs``) at one configuration, into ``row``: the
        robot's pairs in one pass over gd's active pairs (those, the others left as they
        are), or one by one when they are few (a bounded entry resolved)."""
        n_computed[0] += len(idx)
        place(qf, oMo)
        rp = idx[idx < n_act].tolist()
        if len(rp) > SOME_ONE_BY_ONE:
            mask = np.zeros(n_act, dtype=bool)
            mask[rp] = True
            activate(mask)
            pin.computeDistances(gm, gd)
            for p in rp:
                row[p] = pair_results[p].min_distance
        else:
            for p in rp:
                row[p] = pin.computeDistance(gm, gd, act_list[p]).min_distance
        if ot_active and len(idx) and idx[-1] == P - 1:
            row[-1] = ot_distance(oMo)

    def distances(qf: np.ndarray, oMo: np.ndarray, need: np.ndarray | None = None) -> np.ndarray:
        """The pair distances at one configuration (P,): every pair, or (``need``, a mask)
        at least those; nan where not computed. The row may be the cache's own."""
        key = qf.tobytes() + np.ascontiguousarray(oMo).tobytes()
        row = known.get(key)
        if row is None:
            if need is None or need.all():
                row = _distances(qf, oMo)
            else:
                row = np.full(P, np.nan)
                _some(qf, oMo, row, np.flatnonzero(need))
            if len(known) < CACHED_ROWS:
                known[key] = row
            return row
        miss = np.isnan(row)
        if need is not None:
            miss &= need
        if miss.any():
            _some(qf, oMo, row, np.flatnonzero(miss))
        return row

    def violation(dv: np.ndarray, req: np.ndarray) -> int | None:
        """The pair (index in ``pairs``) that breaks its requirement ``req`` most deeply, or None."""
        bad = (dv < req).nonzero()[0]  # (np.flatnonzero without its wrappers)
        return None if len(bad) == 0 else int(bad[np.argmin(dv[bad])])

    midposes: dict = {}  # the object's mid-poses computed, by the two poses (an object at
    # rest has the same two poses at most of the intervals bisected)

    def midpose(Ma: np.ndarray, Mb: np.ndarray) -> np.ndarray:
        """The object's pose halfway between two poses (4x4; along the screw between them)."""
        key = Ma.tobytes() + Mb.tobytes()
        M = midposes.get(key)
        if M is None:
            M = midposes[key] = (pin.SE3(Ma) * pin.exp6(0.5 * pin.log6(
                pin.SE3(Ma).actInv(pin.SE3(Mb))))).homogeneous
        return M

    def swept(A: np.ndarray, OP: np.ndarray, OB: np.ndarray) -> np.ndarray:
        """The swept bound (n-1,P) of each pair between consecutive configurations."""
        move = np.abs(np.diff(A, axis=0)) @ Rp.T + np.abs(np.diff(OP))[:, None] * Fp
        if not held:
            dp = np.linalg.norm(np.diff(OB[:, :3, 3], axis=0), axis=1)
            dr = rot_angle(OB[:-1, :3, :3], OB[1:, :3, :3])
            move = move + ((dp + rho * dr)[:, None] * obj_pair)
        return move

    # Every computed row, in the order computed (the densified configurations, then the
    # bisections'): MD the distances, MU where a pair was not computed (MD then holds the
    # lower bound the swept bound gives), CQ / CO the configurations.
    move0 = swept(Qa, ops, objs) if P else np.zeros((max(N - 1, 0), 0))
    # Only the pairs of a mesh or an octree obstacle are left out: coal computes those by
    # traversing a tree even far away, every other pair (convex hulls, boxes, cylinders, the
    # table) costs about a microsecond far away, less than the bookkeeping of leaving it out
    # (measured: cheezit_pivot3 with 5 boxes and cylinders). Without such a pair every pair is
    # computed at every configuration.
    costly = [g for g in scene.obstacle_ids
              if isinstance(gm.geometryObjects[g].geometry, _TREES)]
    may_leave = ((np.isin(first_g, costly) | np.isin(second_g, costly)) if costly
                 else np.zeros(P, dtype=bool))
    may_leave[n_act:] = False
    skip = bool(skip and may_leave.any())
    MD = np.empty((N, P))
    MU = np.full((N, P), skip)
    CQ, CO = list(Q), list(objs)
    # A pair at least SKIP_MARGIN clear of its largest requirement by the swept bound from
    # where it was last computed, here and at the next configuration, is not computed
    # (every requirement holds there, and the interval to the next is no decision): with
    # ``cum`` the swept bound summed from the start, a pair computed at ``a`` is due next at
    # the first ``i`` where ``d_a - (cum_(i+1) - cum_a) <= thr`` (``cnext`` is cum_(i+1)).
    thr = base + (grow.max(axis=0) if len(grow) else 0.0) + SKIP_MARGIN
    if skip:
        cum = np.concatenate([np.zeros((1, P)), np.cumsum(move0, axis=0)])
        cnext = cum + np.concatenate([move0, np.zeros((1, P))])
    hit: tuple | None = None  # (fractional sample index, pair, distance, requirement)
    checked = 0
    if skip:
        # The pairs computed at every configuration (A; those that may not leave always)
        # and when each pair left out is due again (until); gd's active pairs are A's.
        A = np.ones(P, dtype=bool)
        until = np.zeros(P, dtype=int)
        next_event = N
        changed = True
    for i in range(N):
        checked += 1
        if not skip:
            MD[i] = dv = distances(Q[i], objs[i])
            if hit is None:
                v = violation(dv, req_pts[i])
                if v is not None:
                    hit = (float(ats[i]), pairs[v], float(dv[v]), float(req_pts[i, v]))
                    if stop_at_first:
                        break
            continue
        back = i >= next_event
        if back:
            A |= until <= i
            changed = True
        if changed:
            A_idx = np.flatnonzero(A)
            A_rp = A_idx[A_idx < n_act]
            activate(A[:n_act])
            sub = [pair_results[p] for p in A_rp.tolist()]
            changed = False
        key = Q[i].tobytes() + np.ascontiguousarray(objs[i]).tobytes()
        row = known.get(key)
        if row is None:
            row = np.full(P, np.nan)
            if len(known) < CACHED_ROWS:
                known[key] = row
        if np.isnan(row[A_idx]).any():
            place(Q[i], objs[i])
            pin.computeDistances(gm, gd)
            vals = np.fromiter(map(_MIN_DISTANCE, sub), float, len(sub))
            miss = np.isnan(row[A_rp])
            row[A_rp[miss]] = vals[miss]
            n_computed[0] += len(A_rp)
            if ot_active and np.isnan(row[-1]):
                row[-1] = ot_distance(objs[i])
                n_computed[0] += 1
        dv = row[A_idx]
        MD[i, A_idx] = dv
        MU[i, A_idx] = False
        if hit is None:
            bad = np.flatnonzero(dv < req_pts[i, A_idx])
            if len(bad):
                v = int(A_idx[bad[np.argmin(dv[bad])]])
                hit = (float(ats[i]), pairs[v], float(row[v]), float(req_pts[i, v]))
                if stop_at_first:
                    break
        if (back or i % RETHINK_EVERY == 0) and i + 1 < N:
            # a pair clear of its requirement by more than the swept bound to the next
            # configuration and SKIP_MARGIN leaves A until the bound may reach it
            c = A_idx[may_leave[A_idx]]
            target = row[c] + cum[i, c] - thr[c]
            nd = i + 1 + (cnext[i + 1:, c] < target).sum(axis=0)
            go = nd > i + 1
            if go.any():
                A[c[go]] = False
                until[c[go]] = nd[go]
                changed = True
            if changed or back:
                next_event = int(until[~A].min()) if not A.all() else N
    MD, MU = MD[:checked], MU[:checked]

    def tighten() -> None:
        """The lower bounds of the densified rows from every computed distance before and
        after them along the path (the swept bound summed between)."""
        if not skip or not MU[:checked].any():
            return
        M, U, c = MD[:checked], MU[:checked], cum[:checked]
        fwd = np.maximum.accumulate(np.where(U, -np.inf, M + c), axis=0) - c
        bwd = np.maximum.accumulate(np.where(U, -np.inf, M - c)[::-1], axis=0)[::-1] + c
        MD[:checked] = np.where(U, np.maximum(fwd, bwd), M)

    tighten()

    def resolve(rows: np.ndarray, cols: np.ndarray) -> None:
        """Compute the entries (rows, cols) of MD that the swept bound stood in for."""
        for r in np.unique(rows).tolist():
            need = np.zeros(P, dtype=bool)
            need[cols[rows == r]] = True
            need &= MU[r]
            if need.any():
                dv = distances(CQ[r], CO[r], need)
                MD[r, need] = dv[need]
                MU[r, need] = False
        tighten()

    def resolve_low(S: np.ndarray, low: np.ndarray, doubt: np.ndarray) -> None:
        """Resolve the bounded endpoints of the (interval, pair) entries ``doubt`` of ``low``."""
        k, p = np.nonzero(doubt)
        rows = np.concatenate([S[k], S[k + 1]])
        cols = np.concatenate([p, p])
        sel = MU[rows, cols]
        resolve(rows[sel], cols[sel])

    slack = math.nan
    added = 0
    if hit is None and P:
        # The swept bound between consecutive configurations; bisect where it is too weak.
        # An interval's bound from a row's lower bound is at most its bound from the
        # distance: where it is near a decision (below RESOLVE_EPS) the distances are
        # computed, so that the intervals bisected, the failure and the slack are those of
        # the distances at every configuration.
        S = np.arange(checked)  # the rows of MD in path order
        A, OP, OB, AT = Qa, ops, objs, ats
        tcpMobj = None
        if held:
            oMt0 = tcp_poses(robot, data, q0_full, Qa[:1])[0]
            tcpMobj = np.linalg.inv(oMt0) @ objs[0]
        for depth in range(SWEEP_DEPTH + 1):
            move = move0 if depth == 0 else swept(A, OP, OB)
            req_int = req_between(AT[:-1])
            while True:
                D = MD[S]
                low = 0.5 * (D[:-1] + D[1:] - move) - req_int
                U = MU[S]
                unk = U[:-1] | U[1:]
                doubt = unk & (low < RESOLVE_EPS)
                if not doubt.any():
                    bad = np.flatnonzero((low < 0).any(axis=1)) if len(low) else np.zeros(0, int)
                    if len(bad) or not len(low) or not unk.any():
                        break
                    # no interval too weak: the slack is the least low, computed
                    m_ex = float(np.where(unk, np.inf, low).min())
                    doubt = unk & (low <= m_ex + RESOLVE_EPS)
                    if not doubt.any():
                        break
                resolve_low(S, low, doubt)
            if len(bad) == 0:
                slack = float(low.min()) if len(low) else float((D - req_at(AT)).min())
                break
            if depth == SWEEP_DEPTH:
                k = int(bad[0])
                v = int(np.argmin(low[k]))
                hit = (float(0.5 * (AT[k] + AT[k + 1])), pairs[v],
                       float(low[k, v] + req_int[k, v]), float(req_int[k, v]))
                break
            qm = 0.5 * (A[bad] + A[bad + 1])
            om = 0.5 * (OP[bad] + OP[bad + 1])
            am = 0.5 * (AT[bad] + AT[bad + 1])
            if held:
                obm = tcp_poses(robot, data, q0_full, qm) @ tcpMobj
            else:
                obm = np.array([midpose(OB[k], OB[k + 1]) for k in bad.tolist()])
            Dm = np.empty((len(bad), P))
            for n in range(len(bad)):
                qf = q0_full.copy()
                qf[robot.arm_q_idx] = qm[n]
                # (np.clip of one number, without its dispatch: the same number)
                qf[robot.finger_q_idx] = 0.5 * min(max(om[n], 0.0), max_opening)
                Dm[n] = distances(qf, obm[n])
                CQ.append(qf)
                CO.append(obm[n])
            new = np.arange(len(MD), len(MD) + len(bad))
            MD = np.concatenate([MD, Dm])
            MU = np.concatenate([MU, np.zeros((len(bad), P), dtype=bool)])
            added += len(bad)
            req_m = req_between(am)
            v_at = [violation(Dm[n], req_m[n]) for n in range(len(bad))]
            viol = [n for n, v in enumerate(v_at) if v is not None]
            if viol:
                n = viol[0]
                hit = (float(am[n]), pairs[v_at[n]], float(Dm[n, v_at[n]]),
                       float(req_m[n, v_at[n]]))
                break
            order = np.argsort(np.concatenate([AT, am]), kind="stable")
            A = np.concatenate([A, qm])[order]
            OP = np.concatenate([OP, om])[order]
            OB = np.concatenate([OB, obm])[order]
            AT = np.concatenate([AT, am])[order]
            S = np.concatenate([S, new])[order]

    # The smallest distance over every computed row, the first where it is in the order
    # computed (as a scan row by row would find it): a bounded entry that may be below it is
    # computed first.
    best = math.inf
    best_pair = -1
    if P and len(MD):
        while True:
            ex = np.where(MU, np.inf, MD)
            doubt = MU & (MD <= float(ex.min()) + RESOLVE_EPS)
            if not doubt.any():
                break
            r, c = np.nonzero(doubt)
            resolve(r, c)
        flat = int(np.argmin(ex))
        best, best_pair = float(ex.flat[flat]), pairs[flat % P]

    closest = scene.pair_names[best_pair] if best_pair >= 0 else ("", "")
    if not math.isfinite(best):
        best = math.inf
    failure = None
    first = None
    first_at = None
    if hit is not None:
        first_at, k, dk, need = hit
        first = int(math.ceil(first_at - 1e-9))
        a, b = scene.pair_names[k]
        where = f"sample {first}" if abs(first_at - first) < 1e-9 else f"between samples {first - 1} and {first}"
        detail = (f"{a} vs {b} at {where}, depth {-dk * 1000:.1f} mm" if dk < 0 else
                  f"{a} vs {b} at {where}, {dk * 1000:.1f} mm apart (required "
                  f"{need * 1000:.1f} mm: safety margin {margin * 1000:.1f} mm"
                  + (", plus the deviation of the executed path" if np.any(dev > 0) else "")
                  + ")")
        failure = MotionFailure(phase, "collision", tuple(segments), detail=detail)
    dt = time.perf_counter() - t0
    logger.debug(
        "check_path %s: %d samples -> %d configurations in %.1f ms, min clearance %.4f m (%s)",
        phase, T, N, dt * 1e3, best, closest,
    )
    return CollisionReport(
        ok=hit is None,
        min_clearance=float(best),
        closest_pair=closest,
        first_collision=first,
        failure=failure,
        checked=checked + added,
        first_collision_at=first_at,
        time_s=dt,
        swept_slack=slack,
        reach=reach,
        bisections=added,
        distances=n_computed[0],
    )


def config_checker(
    scene: CollisionScene,
    opening: float,
    oMobj: np.ndarray,
    held: bool,
    object_table_allowed: bool,
    object_table_tolerance: float = 0.002,
    margin: float = 0.0,
):
    """A fast test of single configurations, with the rules of :func:`check_path`.

    For samplers (the transit's RRT-Connect) that test thousands of isolated
    configurations: the Pinocchio data are made once, the pairs activated once, and
    each call is a boolean coal collision query that stops at the first colliding
    pair (``security_margin`` = ``margin`` on the pairs the margin covers, 0 on the
    object pairs), about 10 times cheaper than ``check_path`` on one configuration.
    A path is still to be checked with :func:`check_path`.

    Args:
        scene, held, object_table_allowed, object_table_tolerance, margin: As
            :func:`check_path`.
        opening: Finger opening (m).
        oMobj: Object pose in the world (4x4), fixed.

    Returns:
        ``valid(q_arm (7,)) -> bool``: True when nothing forbidden touches (or comes
        within the margin) at that configuration. Not thread-safe (shared data).
    """
    robot = scene.robot
    model, gm = robot.model, scene.geom_model
    data = model.createData()
    gd = pin.GeometryData(gm)
    oid = scene.object_id
    gd.deactivateAllCollisionPairs()
    for k in scene.active_pairs(held, True):
        k = int(k)
        gd.activateCollisionPair(k)
        pair = gm.collisionPairs[k]
        req = gd.collisionRequests[k]
        req.security_margin = 0.0 if oid in (pair.first, pair.second) else float(margin)
        req.enable_contact = False
    q = robot.full_q(np.asarray(robot.spec.q_home, dtype=float), opening)
    oMo = pin.SE3(np.asarray(oMobj, dtype=float))
    ot_free = True
    if not object_table_allowed:  # the object does not move: one distance, once
        tid = scene.table_id
        tMt = gm.geometryObjects[tid].placement
        d_ot = coal.distance(
            gm.geometryObjects[oid].geometry, coal.Transform3s(oMo.rotation, oMo.translation),
            gm.geometryObjects[tid].geometry, coal.Transform3s(tMt.rotation, tMt.translation),
            coal.DistanceRequest(), coal.DistanceResult(),
        )
        ot_free = d_ot >= -object_table_tolerance
    arm = robot.arm_q_idx

    def valid(q_arm: np.ndarray) -> bool:
        if not ot_free:
            return False
        q[arm] = q_arm
        pin.updateGeometryPlacements(model, data, gm, gd, q)
        gd.oMg[oid] = oMo
        return not pin.computeCollisions(gm, gd, True)

    return valid
