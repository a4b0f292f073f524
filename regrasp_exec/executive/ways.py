"""The ways in and out of a grasp, and the hand checks that decide which grasps can be tried.

A grasp is reached on a straight way in from a pre-grasp pose and left on a way out
(:data:`grasp_screen.EXIT_WAYS`, at the pre-grasp distance or :data:`SHORT_BACK_M`). With
obstacles the hand (the geometry rigid with the TCP) is checked along those ways
(:meth:`_Ways._clear_ways`) and along the carry (:meth:`_Ways._carry_hit`,
:meth:`_Ways._hand_clear_of_obstacles`; the table: :meth:`_Ways._hand_above_table`)
before a grasp is tried; the arm's own solutions at the key poses order the grasps
(:meth:`_Ways._hints_free`). A grasp whose try failed on its way in or out is tried again
on the others (:meth:`_Ways._other_ways`). :class:`_Ways` is a mixin of
:class:`tries._Tries` (it calls :meth:`attempt._Attempts.try_grasp` and the forked tries
of :class:`tries._Tries`).
"""

from __future__ import annotations

import numpy as np

from .forked import cancel_jobs

SHORT_BACK_M = 0.05  # m: the shorter way in or out tried when the full one fails
LOOK_AHEAD = 200  # grasps whose ways in and out are looked at, at most, to find the tries



class ByGrasp:
    """A mapping keyed by the grasp object itself (its identity, as the screen's hints and
    ways belong to that object), holding each grasp it has a value for: no later grasp can
    take the ``id`` of one that has an entry (a dictionary keyed by ``id`` alone would hand
    a new twin the hints and ways of a freed one)."""

    def __init__(self):
        self._d: dict[int, tuple[object, object]] = {}

    def __setitem__(self, grasp, value) -> None:
        self._d[id(grasp)] = (grasp, value)

    def __getitem__(self, grasp):
        return self._d[id(grasp)][1]

    def __contains__(self, grasp) -> bool:
        return id(grasp) in self._d

    def __len__(self) -> int:
        return len(self._d)

    def get(self, grasp, default=None):
        entry = self._d.get(id(grasp))
        return default if entry is None else entry[1]

    def pop(self, grasp, default=None):
        entry = self._d.pop(id(grasp), None)
        return default if entry is None else entry[1]

class _Ways:
    """The ways in and out of the grasps tried, and the hand checks along them."""

    def _with_clear_ways(self, group, grasps: list, release: bool, most: int | None = None,
                         look: int = LOOK_AHEAD) -> list:
        """With obstacles, the grasps of ``grasps`` (in order, at most ``most``, of the first
        ``look`` looked at) that have a way in, and with ``release`` a way out, whose hand
        path the hand check passes (:meth:`_clear_way`), and whose hand clears the obstacles
        along the carry (:meth:`_carry_hit`); each one's ways set to those. A grasp without
        them fails on every way the tries would give it, on every branch. Without obstacles
        the first ``most`` as they are (the screen's ways; :meth:`_other_ways` when one
        fails)."""
        if not self.scene.obstacles:  # the screen's ways and order as they are
            return list(grasps) if most is None else list(grasps[:most])
        out, hit = [], []  # hints clear of the obstacles first, then the others
        for c in grasps[:look]:
            if most is not None and len(out) >= most:
                break
            ways = self._clear_ways(group, c, release)
            if ways is None:
                continue
            self.exits[c], self.backs[c] = ways
            (out if self._hints_free(c) else hit).append(c)
        self.way_checks.append({"group": list(group), "looked_at": min(len(grasps), look),
                                "kept": len(out) + len(hit), "hints_in_collision": len(hit)})
        out += hit
        return out if most is None else out[:most]

    def _along_free(self, q_along, cell: int) -> bool:
        """Whether the solutions ``q_along`` (P,7) of a grasp on contact pair ``cell`` along
        its group keep the arm (fingers at the pair's width) clear of the obstacles, the
        table and itself at every sample (the angle search's leads near obstacles)."""
        free = self._arm_free(float(self.stages.candidates.width[cell]))
        q = np.atleast_2d(q_along)
        return all(free(x) for x in q[np.isfinite(q).all(axis=1)])

    def _hints_free(self, cand) -> bool:
        """Whether the screen's solutions of ``cand`` (its hints, one per key pose) keep the
        arm clear of the obstacles, the table and itself; True without obstacles (then the
        order is the screen's). Near an obstacle the arm's other links decide: a grasp
        whose screen solutions hit one is tried after those whose solutions do not (other
        branches may clear it: an order, not a verdict)."""
        if not self.scene.obstacles:
            return True
        q = self.hints.get(cand)
        if q is None:
            return True
        q = np.atleast_2d(q)
        q = q[np.isfinite(q).all(axis=1)]
        free = self._arm_free(float(cand.width))
        return all(free(x) for x in q)

    def _clear_ways(self, group, cand, release: bool):
        """``((way in, way out), (distance in, distance out))`` of ``cand``: the screen's way
        in and out when the hand check passes them, else the first of the others that it
        passes (:meth:`_clear_way`); None when no way in (or, with ``release``, out) passes."""
        from ..plan.screws import screw_displace
        from .attempt import pregrasp_distance

        full = pregrasp_distance(cand)
        w_in, w_out = self.exits.get(cand, (0, 0))
        d_in, d_out = self.backs.get(cand, (full, full))
        oMobj0 = self.segs[group[0]].start_pose
        hit = (self._carry_hit(group, cand.objMtcp, float(cand.width))
               if self.scene.obstacles else None)
        if hit is not None:
            self.no_way.setdefault(tuple(group), []).append(hit)
            return None
        way_in = self._clear_way(oMobj0, cand, "approach", (w_in, d_in), group)
        if way_in is None:
            return None
        if not release:
            return (way_in[0], w_out), (way_in[1], d_out)
        last = self.segs[group[-1]]
        way_out = self._clear_way(screw_displace(last.screw, last.start_pose, 1.0), cand,
                                  "retreat", (w_out, d_out), group)
        if way_out is None:
            return None
        return (way_in[0], way_out[0]), (way_in[1], way_out[1])

    def _clear_way(self, oMobj, cand, phase: str, first: tuple[int, float], group):
        """``(way, distance)``: the first of ``first`` (the screen's: its end reachable),
        then the ways of :data:`grasp_screen.EXIT_WAYS` after it at the pre-grasp distance,
        every way at :data:`SHORT_BACK_M`, the ways before it, whose straight path to (an
        ``approach``) or from (a ``retreat``) the grasp at ``oMobj @ cand.objMtcp`` keeps the
        hand (the geometry rigid with the TCP, fingers open) clear of the object at rest at
        ``oMobj``, the table and the obstacles (:func:`hand_check.hand_path_hit`, the check
        every try begins with); None when none does."""
        from ..grasps.grasp_screen import EXIT_WAYS
        from ..timing.phases import OPEN_MARGIN_M
        from .attempt import pregrasp_distance

        full = pregrasp_distance(cand)
        short = min(full, SHORT_BACK_M)
        w0, d0 = first
        order = [(w0, d0)] + [(w, full) for w in range(w0 + 1, len(EXIT_WAYS))]
        order += [(w, short) for w in range(len(EXIT_WAYS))]
        order += [(w, full) for w in range(w0)]
        oMtcp = oMobj @ cand.objMtcp
        open_w = min(self.grip.max_opening, float(cand.width) + OPEN_MARGIN_M)
        seen, first_hit = set(), None
        for w, d in order:
            key = (w, round(float(d), 6))
            if key in seen:
                continue
            seen.add(key)
            hit = self._way_hit(oMobj, oMtcp, d, w, phase, open_w, group)
            if hit is None:
                return w, float(d)
            first_hit = first_hit or hit
        # the evidence of a grasp not tried (the first way's collision)
        self.no_way.setdefault(tuple(group), []).append(first_hit)
        return None

    def _with_some_way(self, group, todo: list, release: bool, most: int) -> list:
        """Of ``(grasp, its solutions along the group)``, the first ``most`` that have some
        way in (and out) of :meth:`_other_ways` that the arm reaches (:meth:`_some_way`)
        and one that clears the hand (:meth:`_clear_ways`); the rest are not looked at.
        The first way in and out found is the one tried first, and its solutions and those
        of the check along the group seed the carry's layers (hints: a fresh solve at a
        layer may miss a pose near the edge of the reach or of the joint limits)."""
        from .attempt import pregrasp_distance

        ends = [oMobj for oMobj, needed in ((self.segs[group[0]].start_pose, True),
                                            (self.segs[group[-1]].end_pose, release)) if needed]
        out = []
        for c, q_along in todo:
            if len(out) >= most:
                break
            found = []
            for oMobj in ends:
                way = self._some_way(oMobj @ c.objMtcp, c)
                if way is None:
                    break
                found.append(way)
            if len(found) < len(ends):
                continue
            (w_in, d_in, q_in), (w_out, d_out, q_out) = found[0], found[-1]
            if not release:
                w_out, d_out = 0, pregrasp_distance(c)
            self.exits[c], self.backs[c] = (w_in, w_out), (d_in, d_out)
            if self.scene.obstacles:
                clear = self._clear_ways(group, c, release)
                if clear is None:
                    continue  # no way in or out clears the hand: every try of it fails
                self.exits[c], self.backs[c] = clear
            self.hints[c] = np.vstack([q_in, q_along, q_out])
            out.append(c)
        return out

    def _some_way(self, oMtcp, cand) -> tuple[int, float, np.ndarray] | None:
        """``(way, distance, q)`` of the first way in or out of a grasp at ``oMtcp`` (of
        :data:`grasp_screen.EXIT_WAYS`, at the full distance, then the short one) whose end
        the arm reaches with a solution ``q`` clear of itself and the table; None if none."""
        from ..grasps.grasp_screen import EXIT_WAYS, exit_pose
        from ..grasps.reach import VERIFY_ITERATIONS, VERIFY_SEEDS, reachable_poses, screen_seeds
        from ..timing.phases import OPEN_MARGIN_M
        from .attempt import pregrasp_distance

        full = pregrasp_distance(cand)
        ways = [(w, d) for d in (full, min(full, SHORT_BACK_M)) for w in range(len(EXIT_WAYS))]
        poses = np.array([exit_pose(oMtcp, d, w) for w, d in ways])
        seeds = screen_seeds(self.robot, n_random=VERIFY_SEEDS - 2, seed=2)
        sols = np.full((len(poses), 7), np.nan)
        ok = reachable_poses(self.robot, poses, seeds, VERIFY_ITERATIONS, solutions=sols)
        free = self._arm_free(min(self.grip.max_opening, float(cand.width) + OPEN_MARGIN_M))
        for (w, d), q, reached in zip(ways, sols, ok):
            if reached and free(q):
                return w, float(d), q
        return None

    def _hand_clear(self, group, objMtcp, cell: int, like, release: bool = True) -> bool:
        """Whether the hand (fingers open) clears the object and the table along some way
        in to the grasp ``objMtcp`` at the group's start (of :data:`grasp_screen.EXIT_WAYS`,
        the pre-grasp distance of ``like`` or :data:`SHORT_BACK_M`; :func:`hand_check.hand_path_hit`,
        the check every try begins with); with obstacles, also the carry
        (:meth:`_carry_hit`) and, with ``release``, some way out at the group's end."""
        from ..grasps.grasp_screen import EXIT_WAYS
        from ..plan.screws import screw_displace
        from ..timing.phases import OPEN_MARGIN_M
        from .attempt import pregrasp_distance

        oMobj0 = self.segs[group[0]].start_pose
        width = float(self.stages.candidates.width[cell])
        open_w = min(self.grip.max_opening, width + OPEN_MARGIN_M)
        full = pregrasp_distance(like)
        ends = [(oMobj0, "approach")]
        if self.scene.obstacles:
            # near obstacles, also the carry and some way out (the end's object pose)
            if self._carry_hit(group, objMtcp, width) is not None:
                return False
            if release:
                last = self.segs[group[-1]]
                ends.append((screw_displace(last.screw, last.start_pose, 1.0), "retreat"))
        for oMobj, phase in ends:
            oMg = oMobj @ objMtcp
            if not any(self._way_hit(oMobj, oMg, d, w, phase, open_w, group) is None
                       for d in (full, min(full, SHORT_BACK_M))
                       for w in range(len(EXIT_WAYS))):
                return False
        return True

    def _carry_hit(self, group, objMtcp, width: float):
        """The hand's collision (a :class:`MotionFailure`) at the first sample of the group's
        carry (:data:`reach.CERT_FRACTIONS` of each segment) where the hand (fingers closed at
        ``width``) misses the clearance margin from the table or an obstacle
        (:func:`hand_check.hand_path_hit` with the object left out), else None: where it
        does, every branch fails the carry's collision check."""
        from ..grasps.hand_check import hand_path_hit

        key = ("carry", tuple(group), np.asarray(objMtcp, dtype=float).tobytes(), float(width))
        if key not in self.hand_hits:
            poses = np.array([M @ objMtcp for M in self._carry_objects(group)])
            away = np.eye(4)
            away[2, 3] = -100.0  # the held object is not the hand's obstacle
            self.hand_hits[key] = hand_path_hit(self.scene, poses, width, away,
                                                self.stages.plan.robot.clearance_margin,
                                                "carry", group)
        return self.hand_hits[key]

    def _carry_objects(self, group) -> list:
        """The object's poses (4x4) at the samples of the group's carry
        (:data:`reach.CERT_FRACTIONS` of each segment, in order), computed once per group:
        the carry checks of every grasp (:meth:`_carry_hit`,
        :meth:`_hand_clear_of_obstacles`, :meth:`_hand_above_table`) place the hand on them."""
        from ..grasps.reach import CERT_FRACTIONS
        from ..plan.screws import screw_displace

        key = tuple(group)
        if key not in self.carry_objects:
            self.carry_objects[key] = [
                screw_displace(self.segs[i].screw, self.segs[i].start_pose, float(f))
                for i in group for f in CERT_FRACTIONS]
        return self.carry_objects[key]

    def _way_hit(self, oMobj, oMtcp, d: float, w: int, phase: str, opening: float, group):
        """:func:`hand_check.hand_path_hit` (fingers at ``opening``, the object at rest at
        ``oMobj``) of the straight way ``w`` of :data:`grasp_screen.EXIT_WAYS`, ``d`` long, to
        (an ``approach``) or from (a ``retreat``) the TCP pose ``oMtcp``; once per way and
        pose (the angle search's :meth:`_hand_clear` and the tries' :meth:`_clear_way` look
        at the same ways of a grasp)."""
        from ..grasps.grasp_screen import exit_pose
        from ..grasps.hand_check import hand_path_hit
        from ..plan.sclerp import sclerp_path

        key = (phase, tuple(group), np.asarray(oMobj, dtype=float).tobytes(),
               np.asarray(oMtcp, dtype=float).tobytes(), float(d), int(w), float(opening))
        if key not in self.hand_hits:
            end = exit_pose(oMtcp, d, w)
            path = sclerp_path(end, oMtcp) if phase == "approach" else sclerp_path(oMtcp, end)
            self.hand_hits[key] = hand_path_hit(self.scene, path, opening, oMobj,
                                                self.stages.plan.robot.clearance_margin,
                                                phase, group)
        return self.hand_hits[key]

    def _hand_clear_of_obstacles(self, group, grasps: list) -> list:
        """The grasps whose hand (:func:`reach.hand_points`, fingers closed on the grasp)
        has no vertex inside an obstacle at any sample of the group's carry
        (:data:`reach.CERT_FRACTIONS` of each segment; :func:`grasp_screen.hand_clears_obstacles`):
        a vertex inside one is a collision on every branch."""
        if not self.scene.obstacles or not grasps:
            return grasps
        from ..grasps.grasp_screen import hand_clears_obstacles
        from ..grasps.reach import hand_points

        objs = self._carry_objects(group)
        keep = []
        for c in grasps:
            hand = hand_points(self.robot, float(c.width))
            if hand_clears_obstacles(hand, np.array([M @ c.objMtcp for M in objs]),
                                     self.scene.obstacles).all():
                keep.append(c)
        return keep

    def _hand_above_table(self, group, grasps: list) -> np.ndarray:
        """(G,) bool: the hand, fingers closed on each grasp, keeps the robot's clearance
        margin above the table at every sample of the group's carry
        (:data:`reach.CERT_FRACTIONS` of each segment; :func:`reach.hand_clears_table`, the
        screen's test)."""
        from ..grasps.reach import hand_clears_table, hand_points

        ok = np.ones(len(grasps), dtype=bool)
        if not grasps:
            return ok
        objs = np.array(self._carry_objects(group))
        widths = np.round([float(c.width) for c in grasps], 4)
        tcp = np.array([c.objMtcp for c in grasps])
        table, margin = self.stages.obj.table_height, self.stages.plan.robot.clearance_margin
        for w in np.unique(widths):
            sel = np.flatnonzero(widths == w)
            hand = hand_points(self.robot, float(w))
            for M in objs:
                ok[sel] &= hand_clears_table(hand, M[None] @ tcp[sel], table, margin)
        return ok

    def _other_ways(self, gi, group, cand, q_cur, release: bool, lead, failure):
        """The grasp tried again with the other ways in (an approach that failed) or out (a
        retreat that failed) of :data:`grasp_screen.EXIT_WAYS`, at the pre-grasp distance and
        at :data:`SHORT_BACK_M`: the screen picks the first way whose end the arm reaches at
        the full distance, but it checks no collision, the way changes the tracked path's
        branch, and near the edge of the reach a shorter way in or out may be the only one
        within the joint limits (the dense checks decide whether it clears the object).
        Returns the first attempt that works, else ``failure``.

        A failure that shows the others fail too (:attr:`MotionFailure.same_on`) ends the
        tries: ``"every way"`` (at a pose every way in and out shares), or on the ways out
        ``"ways out"`` (decided before the retreat: the ways out change only the path
        after the carry)."""
        from ..exceptions import MotionFailure
        from ..grasps.grasp_screen import EXIT_WAYS
        from .attempt import pregrasp_distance

        if failure.phase == "retreat" and not release:
            return failure

        def hopeless(f) -> bool:
            return f.same_on == "every way" or (f.same_on == "ways out"
                                                and failure.phase == "retreat")

        if hopeless(failure):
            return failure
        w_in, w_out = self.exits.get(cand, (0, 0))
        full = pregrasp_distance(cand)
        b_in, b_out = self.backs.get(cand, (full, full))
        variants = []
        for back in (full, min(full, SHORT_BACK_M)):
            for w in range(len(EXIT_WAYS)):
                if failure.phase == "approach":
                    ways, backs = (w, w_out), (back, b_out)
                else:
                    ways, backs = (w_in, w), (b_in, back)
                if (ways, backs) != ((w_in, w_out), (b_in, b_out)):  # not the one that failed
                    variants.append((ways, backs))

        def attempt(ways, backs):
            self.exits[cand], self.backs[cand] = ways, backs
            return self.try_grasp(gi, group, cand, q_cur, release=release, lead=lead)

        # the variants are independent tries (no failure is recorded between them, so the
        # transit's seed is the same): with 2 workers the next one runs in a child meanwhile
        ahead: dict = {}
        try:
            for i, (ways, backs) in enumerate(variants):
                out = self._taken(ahead, i)
                if out is None:
                    if i + 1 < len(variants):
                        ahead[i + 1] = self._speculate(
                            lambda v=variants[i + 1]: attempt(*v))
                    out = attempt(ways, backs)
                self.exits[cand], self.backs[cand] = ways, backs
                if isinstance(out, MotionFailure) and hopeless(out):
                    break  # the ways not tried yet fail the same
                if not isinstance(out, MotionFailure):
                    self.other_ways.append({
                        "group": list(group), "candidate": int(cand.cand_index),
                        "failed": f"{failure.phase}: {failure.cause}",
                        "way_in": EXIT_WAYS[ways[0]], "way_out": EXIT_WAYS[ways[1]],
                        "distance_in_m": round(backs[0], 3), "distance_out_m": round(backs[1], 3)})
                    return out
        finally:
            cancel_jobs(ahead)
        self.exits[cand] = (w_in, w_out)
        self.backs.pop(cand, None)
        return failure
