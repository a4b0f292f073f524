"""Which grasps a group tries, and the comparison of those that work.

The grasps of a group are ordered for the robot, screened for reach (:meth:`_Tries._screen`)
and tried in that order until enough work (:meth:`_Tries._compare_grasps`; the fastest is
kept by the group loop); a grasp whose way in or out fails is tried on the other ways
(:meth:`ways._Ways._other_ways`; the ways in and out, and the hand checks that keep a
grasp without a clear one from being tried, are in :mod:`.ways`); when every screened
grasp fails in a group that cannot be split, the grasps of a strong screen and those the exhaustive reach check keeps are tried.
With ``RunOptions.workers`` 2 the next try runs in a forked child meanwhile
(:meth:`_Tries._speculate`, :mod:`.forked`). :class:`_Tries` is a mixin of
:class:`planner._MotionPlanner` (it calls :meth:`attempt._Attempts.try_grasp`).
"""

from __future__ import annotations

import numpy as np

from .forked import cancel_jobs
from .ways import _Ways

UNSCREENED_TRIES = 2  # grasps tried that failed the reach screen (a group that cannot be split)
RESCUE_TRIES = 6  # grasps tried that only a strong screen passes, when all the others failed
FOLLOWER_TRIES = 8  # grasps tried that the exhaustive reach check keeps, when all else failed
SPLIT_SCREEN_AT = 16  # grasps in each half, at least, for the screen to be split in two
SCREEN_CHUNK = 48  # grasps screened first when only the first few that pass are needed
SMOOTH_STEP_RAD = 0.6  # rad: a follower's joints move at most this between check samples


class _Tries(_Ways):
    """Orders, screens and tries the grasps of one group."""

    # -- which grasps to try first -----------------------------------------
    def _screen(self, group: tuple[int, ...], grasps: list, release: bool = True,
                strong: bool = False, enough: int | None = None) -> list:
        """:func:`grasp_screen.screen_grasps` on this group; keeps the hints and ways.

        Returns the grasps that pass, in their order, then the others. With ``enough``, the
        grasps are screened in order, :data:`SCREEN_CHUNK` first, then twice as many each
        time, until ``enough`` of them pass (a grasp's screen does not depend on the others
        screened with it): the passed ones are then the first ``enough`` of the whole
        screen's, and those not screened come after them."""
        from .forked import Forked, can_fork

        def screen(part: list) -> tuple[list, list, list]:
            return self._screen_part(group, part, release, strong)

        def split(part: list) -> tuple[list, list, list]:
            # Each grasp's screen is independent of the others in the batch: with 2 workers
            # the second half is screened in a forked child meanwhile (the same result).
            half = len(part) // 2 if self.options.workers > 1 and can_fork() else 0
            job = Forked(lambda: screen(part[half:])) if half >= SPLIT_SCREEN_AT else None
            try:
                passed, hints, ways = screen(part[:half] if job is not None else part)
            except BaseException:
                if job is not None:
                    job.cancel()
                raise
            if job is not None:
                ok, rest = job.result()
                rest = rest if ok else screen(part[half:])
                passed += [half + i for i in rest[0]]
                hints += rest[1]
                ways += rest[2]
            return passed, hints, ways

        grasps = list(grasps)
        early = self._prefetched_screen(group, release) if enough is not None and not strong \
            else self._prefetched_screen(None, release)
        passed, hints, ways = [], [], []
        done, size = 0, len(grasps) if enough is None else SCREEN_CHUNK
        while done < len(grasps) and (enough is None or len(passed) < enough):
            chunk = grasps[done:done + size]
            if done == 0 and early is not None and early[0] == [_grasp_key(g) for g in chunk]:
                p, h, w = early[1]  # screened in a child while the last group was tried
            else:
                p, h, w = split(chunk)
            passed += [done + i for i in p]
            hints += h
            ways += w
            done, size = min(len(grasps), done + size), 2 * size
        for i, q, w in zip(passed, hints, ways):
            self.hints[grasps[i]] = q
            self.exits[grasps[i]] = w
        self.screened.append({"group": list(group), "grasps": len(grasps), "screened": done,
                              "reachable": len(passed), "strong": strong})
        keep = set(passed)
        return [grasps[i] for i in passed] + [g for i, g in enumerate(grasps) if i not in keep]

    def _screen_part(self, group, part: list, release: bool, strong: bool
                     ) -> tuple[list, list, list]:
        """:func:`grasp_screen.screen_grasps` of the grasps ``part``: the indices in ``part``
        of those that pass, their hints and their ways."""
        from ..grasps.grasp_screen import screen_grasps

        res = screen_grasps(self.robot, self.segs, group, part, self.q_home,
                            self.stages.obj.table_height,
                            self.stages.plan.robot.clearance_margin, release=release,
                            strong=strong, obstacles=self.scene.obstacles)
        index = {id(g): i for i, g in enumerate(part)}
        return [index[id(g)] for g in res.passed], list(res.hints), list(res.ways)

    # -- the next group's screen, while a try runs alone ----------------------
    def _use_idle_core(self) -> None:
        """Where a try runs with no forked try beside it: the next group's screen
        (:meth:`_prefetch_screen`) and the run's own idle work (``self.idle``, once) in
        forked children."""
        self._prefetch_screen()
        if self.idle is not None and self.options.workers > 1:
            self.idle.start()

    def _prefetch_screen(self) -> None:
        """Start the reach screen of the next group's first :data:`SCREEN_CHUNK` grasps
        (``self.next_screen``: ``(group, release, options)``, set by the group loop when the
        next group is known should this one work) in a forked child, once: called where a
        try runs with no forked try beside it, so the second core would be idle. The screen
        depends on the grasps, the robot and the scene only (not on this group's outcome);
        :meth:`_screen` takes the result if it screens that group's same first grasps."""
        from .forked import Forked, can_fork

        nxt = self.next_screen
        if nxt is None or self.options.workers < 2 or not can_fork():
            return
        self.next_screen = None
        group, release, options = nxt

        def job():
            part = self._ordered(group, options())[:SCREEN_CHUNK]
            return [_grasp_key(g) for g in part], self._screen_part(group, part, release, False)

        self.prefetched = (group, release, Forked(job))

    def _prefetched_screen(self, group, release: bool):
        """The prefetched screen (:meth:`_prefetch_screen`) of ``group``: ``(grasp keys,
        (passed, hints, ways))``, or None (none, another group's or a failed child's: then
        it is stopped)."""
        pre, self.prefetched = self.prefetched, None
        if pre is None:
            return None
        g, rel, job = pre
        if g != group or rel != release:
            job.cancel()
            return None
        ok, value = job.result()
        return value if ok else None

    def _ordered(self, group, opts) -> list:
        """The group's grasps ordered for the robot (:func:`grasp_order.order_for_robot`),
        each followed by its turned twin."""
        from ..grasps.grasp_order import order_for_robot, with_flips
        from ..grasps.torsion import prefer_holding, torsion_capacity
        from ..plan.screws import screw_displace

        carry_poses = [self.segs[group[0]].start_pose] + [
            screw_displace(self.segs[s].screw, self.segs[s].start_pose, f)
            for s in group for f in (0.5, 1.0)]
        ordered = order_for_robot(opts, self.segs[group[0]].start_pose, self.robot.oMbase,
                                  carry_poses)
        # those whose pads' torsion would not hold the object against the table's friction
        # and its weight, behind the others (grasps/torsion.py)
        st, fric = self.stages, self.stages.plan.environment.friction
        ordered, _ = prefer_holding(ordered, carry_poses, st.obj.box.extents,
                                    st.plan.object.mass, fric.table, st.obj.table_height,
                                    torsion_capacity(fric.gripper, self.grip.pad_radius,
                                                     self.grip.grasp_force))
        return with_flips(ordered)

    def _grasps_to_try(self, group, opts, release: bool, can_split: bool) -> list:
        """The group's grasps in the order to try them, as many as may be tried
        (:meth:`_ordered`), those the reach screen passed first. Grasps the screen failed
        are tried only a few times (its seeds are few), and not at all in a group that can
        still be split (the parts are easier)."""
        tries = self._screen(group, self._ordered(group, opts), release=release,
                             enough=self.options.max_grasp_tries)
        n_pass = self.screened[-1]["reachable"] if self.screened and tries else 0
        passed = self._with_clear_ways(group, tries[:n_pass], release,
                                       self.options.max_grasp_tries)
        rest = [] if can_split else self._with_clear_ways(group, tries[n_pass:], release,
                                                          UNSCREENED_TRIES)
        return (passed + rest)[:self.options.max_grasp_tries]

    def _rescue_tries(self, group, opts, release: bool, tried: list) -> list:
        """When every grasp tried failed in a group that cannot be split: the grasps a
        strong screen passes (:func:`grasp_screen.screen_grasps` with ``strong``: many more
        seeds at every key pose and way, so grasps and ways in or out that the quick
        screen's few seeds missed), not tried yet, at most ``RESCUE_TRIES``."""
        done = {_grasp_key(c) for c in tried}
        passed = self._screen(group, self._ordered(group, opts), release=release, strong=True)
        passed = passed[: self.screened[-1]["reachable"]]
        return self._with_clear_ways(group, [c for c in passed if _grasp_key(c) not in done],
                                     release, RESCUE_TRIES)

    def _follower_tries(self, group, opts, tried: list, release: bool) -> list:
        """When the screened and the rescue grasps all failed in a group that cannot be
        split: the grasps whose TCP the exhaustive reach check
        (:func:`reach.follow_grasps`) keeps reachable all along the group, not tried yet,
        at most ``FOLLOWER_TRIES`` (the screens' seeds are few and their key poses far
        apart, so they can miss the few grasps that do follow the group)."""
        from ..grasps.reach import follow_grasps

        done = {_grasp_key(c) for c in tried}
        leads = [c for s in group for c in self.leads.get(s, ())]  # the certificate check's
        todo = leads + [c for c in self._ordered(group, opts) if _grasp_key(c) not in done]
        # the hand (fingers closed on the grasp) through the table (in the last plan) or an
        # obstacle at a sample of the carry holds nothing on any branch: such grasps would
        # only crowd out the others
        if self.beyond_regions:
            todo = [c for c, ok in zip(todo, self._hand_above_table(group, todo)) if ok]
        todo = self._hand_clear_of_obstacles(group, todo)
        if todo:
            along: list = []  # per sample of the check, each grasp's solution
            alive = follow_grasps(self.robot, self.segs, group,
                                  np.array([c.objMtcp for c in todo]), solutions=along)
            along = np.stack(along, axis=1)  # (G, samples, 7)
            todo = [(c, q) for c, q, ok in zip(todo, along, alive) if ok]
        # Reached pointwise is not yet followed: where the solutions at two samples of the
        # check are far apart in joint space the arm may have to change its branch there
        # (a wrist flip), which the carry's layers cannot join. When fewer than
        # FOLLOWER_TRIES move at most SMOOTH_STEP_RAD between samples, the approach angles
        # between the sampled ones (grasps/free_angle.py) are searched too, and those of
        # its grasps that move that little are tried after the followers (the followers
        # first, in the robot's order: they are the better grasps when they work). With
        # obstacles, followers whose solutions clear them come first, and when fewer than
        # FOLLOWER_TRIES have a clear way in and out the angles are searched if not yet.
        if self.scene.obstacles:
            todo.sort(key=lambda t: not self._along_free(t[1], int(t[0].cand_index)))
        smooth = sum(_largest_step(q) <= SMOOTH_STEP_RAD for _, q in todo)
        parts = [(todo, FOLLOWER_TRIES)]
        # (before the last plan, as far as the search goes: FOLLOWER_TRIES followers)
        have = smooth if self.beyond_regions else len(todo)
        searched = have < FOLLOWER_TRIES and bool(opts)
        if searched:
            extra = self._free_angle_tries(group, opts, FOLLOWER_TRIES - have, release)
            if len(todo) >= FOLLOWER_TRIES:  # then only the smooth ones, after the followers
                extra = [cq for cq in extra if _largest_step(cq[1]) <= SMOOTH_STEP_RAD]
                parts.append((extra, len(extra)))
            else:
                parts = [(todo + extra, FOLLOWER_TRIES)]
        # and some way in (and out) that the arm reaches too (:meth:`_with_some_way`): of
        # each part, the first ones in the order that have both (the rest are not looked at)
        out = []
        for part, limit in parts:
            out += self._with_some_way(group, part, release, limit)
        if self.scene.obstacles and len(out) < FOLLOWER_TRIES and opts and not searched:
            more = self._free_angle_tries(group, opts, FOLLOWER_TRIES - len(out), release)
            out += self._with_some_way(group, more, release, FOLLOWER_TRIES - len(out))
        return out

    def _free_angle_tries(self, group, opts, want: int, release: bool = True) -> list:
        """``(grasp, its solutions along the group)`` of up to ``want`` grasps on the
        group's contact pairs at approach angles between the sampled ones that follow the
        group pointwise (:func:`free_angle.free_angle_leads`: the angle about the closing
        line searched as a continuum, the hand kept out of the object and the scene's
        table box), best contact pairs first; when the group's own cells give fewer, the
        other cells of positive metric in every segment of the group, best metric first
        (they resist each task too, below the region's threshold: :mod:`.widen` reasons
        the same way, there with the 15 deg samples of :func:`reach.reachable_cells`)."""
        ranked = list(dict.fromkeys(int(c.cand_index) for c in self._ordered(group, opts)))
        score = {int(c.cand_index): float(c.score) for c in opts}
        out = self._free_angle_search(group, ranked, want, opts[0], score, "region", release)
        if len(out) < want and self.beyond_regions:
            out += self._free_angle_search(group, self._useful_cells(group, set(ranked)),
                                           want - len(out), opts[0], score,
                                           "positive metric", release)
        return out

    def _useful_cells(self, group, exclude: set) -> list[int]:
        """The cells of positive metric in every segment of ``group`` no wider than the
        opening, not in ``exclude``, the best smallest normalized metric over the group
        first."""
        rows = list(group)
        useful = np.asarray(self.useful, dtype=bool)[rows].all(axis=0)
        useful &= np.asarray(self.stages.candidates.width, dtype=float) <= self.grip.max_opening
        eta = np.nan_to_num(np.asarray(self.eta_n, dtype=float)[rows], nan=-np.inf).min(axis=0)
        cells = [int(k) for k in np.flatnonzero(useful) if int(k) not in exclude]
        return sorted(cells, key=lambda k: -eta[k])

    def _free_angle_search(self, group, cells: list, want: int, like, score: dict,
                           what: str, release: bool = True) -> list:
        """:meth:`_free_angle_tries` on the contact pairs ``cells`` (best first), recorded in
        ``free_angle_searches`` with ``what`` cells they are."""
        import time

        from ..grasps.free_angle import STEP_DEG, free_angle_leads
        from ..grasps.grasp_poses import grasp_from_pose
        from ..motion.certificates import scene_table_box
        from .attempt import pregrasp_distance

        if not cells or want <= 0:
            return []
        st = self.stages
        t0 = time.perf_counter()
        leads = free_angle_leads(self.robot, self.segs, group, st.candidates, cells,
                                 st.obj.box.extents, scene_table_box(self.scene),
                                 st.plan.robot.clearance_margin, want, wide=self.beyond_regions,
                                 clear=lambda M, cell: self._hand_clear(group, M, cell, like,
                                                                        release),
                                 obstacles=self.scene.obstacles,
                                 valid=self._along_free if self.scene.obstacles else None)
        self.free_angle_searches.append({
            "group": list(group), "cells": len(cells), "of": what,
            "cells_searched": leads.cells_searched, "step_deg": STEP_DEG,
            "solves": leads.solves, "found": len(leads.cells),
            "time_s": round(time.perf_counter() - t0, 3)})
        back = pregrasp_distance(like)
        return [(grasp_from_pose(st.candidates, cell, M, st.obj.box.extents, score.get(cell, 0.0),
                                 back, ang), q)
                for M, cell, ang, q in zip(leads.objMtcp, leads.cells, leads.angles,
                                           leads.q_along)]

    def _compare_grasps(self, gi, group, tries, q_cur, release: bool, lead, last: bool = False):
        """Try the grasps in order until ``grasp_choices`` work (at most ``choice_tries``
        more after the first that does; ``last_grasp_choices`` and ``last_choice_tries``
        for the ``last`` group).

        Returns:
            ``(found, failures)``: ``(robot time, try index, grasp, try_grasp result)`` of
            each grasp that worked, and the :class:`MotionFailure` of each that did not.
        """
        from ..exceptions import MotionFailure
        from ..timing.phases import failure_dict

        o = self.options
        choices, more = ((o.last_grasp_choices, o.last_choice_tries) if last
                         else (o.grasp_choices, o.choice_tries))
        found, failures, first_ok = [], [], None
        ahead = {}  # try index -> the try computed in a forked child (:meth:`_speculate`)
        try:
            for k, cand in enumerate(tries):
                if first_ok is not None and (len(found) >= choices or k - first_ok > more):
                    break
                out = self._taken(ahead, k)
                if out is None:  # computed here, the next one meanwhile in a child
                    # (unless try k working would end the comparison: then the child would
                    # only slow this process down, most tries of screened grasps work)
                    ends = first_ok is not None and (len(found) + 1 >= choices
                                                     or k + 1 - first_ok > more)
                    if k + 1 < len(tries) and not ends:
                        # and, with more workers, the tries after it that the comparison
                        # makes whatever the outcomes (the last group's three choices)
                        for j in [k + 1] + [j for j in range(k + 2, min(len(tries),
                                                                        k + o.workers))
                                            if _certain(j, k, len(found), first_ok, choices,
                                                        more)]:
                            if j not in ahead:
                                ahead[j] = self._speculate(
                                    lambda c=tries[j]: self.try_grasp(gi, group, c, q_cur,
                                                                      release=release,
                                                                      lead=lead))
                    else:  # no try beside this one: the next group's screen instead
                        self._use_idle_core()
                    out = self.try_grasp(gi, group, cand, q_cur, release=release, lead=lead)
                if (isinstance(out, MotionFailure) and out.phase in ("approach", "retreat")
                        and first_ok is None):  # once a grasp works, the others only compete
                    out = self._other_ways(gi, group, cand, q_cur, release, lead, out)
                if isinstance(out, MotionFailure):
                    failures.append(out)
                    self.attempts.append({"group": list(group),
                                          "candidate": int(cand.cand_index),
                                          **failure_dict(out)})
                    continue
                # a retreat runs into the next transit, which checks it joined: timed alone
                # here only to compare (the last one is timed alone at the end)
                alone = out[3].alone_durations(self.robot) if out[3] is not None else None
                found.append((_robot_time(out, alone), k, cand, out))
                first_ok = k if first_ok is None else first_ok
        finally:
            cancel_jobs(ahead)
        return found, failures

    def _speculate(self, attempt):
        """``attempt()`` (one try, :meth:`try_grasp`) started in a forked child
        (:mod:`.forked`) while this process computes the try before it; None with
        ``RunOptions.workers`` 1.

        The child's copy of the planner is this one as it is now, so the child computes
        what this process would, except for one input: the transit's seed is the number of
        failed tries so far, and the child assumes the try before it does not fail (or
        is not recorded, as the other ways of one grasp). :meth:`_taken` keeps the child's
        result only if that held or no transit of the try used its seed."""
        from .forked import Forked, can_fork

        if self.options.workers < 2 or not can_fork():
            return None
        seed = len(self.attempts)

        def job():
            n_methods, uses = len(self.transit_methods), self.seed_uses
            out = attempt()
            return out, self.transit_methods[n_methods:], self.seed_uses > uses

        return Forked(job), seed

    def _taken(self, ahead: dict, k: int):
        """The forked try ``k`` of :meth:`_speculate` if it is the one this process would
        compute now (its bookkeeping added as if computed here), else None."""
        job = ahead.pop(k, None)
        if job is None:
            return None
        forked, seed = job
        ok, value = forked.result()
        if ok:
            out, methods, used_seed = value
            if not used_seed or seed == len(self.attempts):
                self.transit_methods.extend(methods)
                self.forked_tries[0] += 1
                return out
        self.forked_tries[1] += 1
        return None


def _certain(j: int, k: int, n_found: int, first_ok: int | None, choices: int, more: int
             ) -> bool:
    """Whether :meth:`_Tries._compare_grasps`, about to make try ``k`` with ``n_found``
    grasps found, makes try ``j`` > ``k`` whatever tries ``k .. j-1`` give: even if all of
    them work, fewer than ``choices`` are found and ``j`` is within ``more`` tries of the
    first that worked."""
    first = k if first_ok is None else first_ok
    return n_found + (j - k) < choices and j - first <= more


def _largest_step(q_along: np.ndarray) -> float:
    """The largest change of any joint between consecutive samples of a grasp's solutions
    along a group (rad; 0 for one sample)."""
    q = np.asarray(q_along, dtype=float)
    return float(np.abs(np.diff(q, axis=0)).max()) if len(q) > 1 else 0.0


def _grasp_key(c) -> tuple:
    """A grasp's identity across screens (each screen works on fresh twin objects)."""
    return (int(c.cand_index), tuple(np.round(c.objMtcp, 6).ravel()))


def _covered(out) -> bool:
    """Whether the collision check covers every phase of a planned group (its timed spline
    included; the retreat, checked with the next transit, is not among them)."""
    return all(p.covered for p in out[0])


def _robot_time(out, alone) -> float:
    """Seconds of a planned group: its phases and its open and retreat timed ``alone`` (their
    durations, :meth:`transit_timing.Lead.alone_durations`, or None)."""
    return sum([p.duration for p in out[0]] + list(alone or ()))
