"""The group loop: which grasps each group tries, and what happens when none works.

Per group of the executed partition, in order: groups the object cannot be let go between
are merged (or a put-down and a re-lift are inserted), the grasps are ordered and
screened for reach, tried until enough work, the fastest kept; a group no grasp can do is
split where the object rests, or the run fails with the evidence. :class:`_GroupLoop` is
a mixin of :class:`planner._MotionPlanner` (it calls :meth:`attempt._Attempts.try_grasp`).
"""

from __future__ import annotations

import numpy as np

from .tries import _covered, _Tries


class _GroupLoop(_Tries):
    """Takes the groups in order (:meth:`run`) and chooses each one's grasp."""

    # -- regrasp by putting the object down ---------------------------------
    def _insert_put_down(self, after: int, why: str) -> tuple[int, int] | None:
        """Steps that put the object down after segment ``after`` and lift it back.

        For an object held in the air with a face level (e.g. after a pickup): ``place``
        lowers it straight down onto the table (held by the grasp before), ``lift``
        raises it back (held by the grasp after), so the regrasp happens with the object
        at rest. Both are evaluated with the grasp metric like the plan's segments; a
        cell serves them when its metric is feasible and positive (the object is held).

        Returns:
            The indices of the two inserted segments, or None when the object cannot be
            put down this way (tilted: it would not rest on a face; or lowering it would
            move it into an obstacle).
        """
        from ..grasps.grasp_poses import graspable_mask
        from ..metric.grasp_metric import evaluate_segments
        from ..metric.regions import normalize
        from ..plan.parse import Motion
        from ..plan.screws import box_vertices, plan_segments
        from .grasp_stages import metric_params

        self.put_down_after.add(after)

        st = self.stages
        ext, table = st.obj.box.extents, st.obj.table_height
        oMp = self.segs[after].end_pose
        tilt = float(np.arccos(np.clip(np.max(np.abs(oMp[2, :3])), -1.0, 1.0)))
        drop = float(box_vertices(oMp, ext)[:, 2].min() - table)
        if tilt > np.radians(3.0) or drop <= 0.005:
            return None
        place, lift = plan_segments(
            [Motion("translate", f"inserted.place_after_{after}", direction=(0.0, 0.0, -1.0),
                    distance=drop),
             Motion("pickup", f"inserted.lift_after_{after}", height=drop)],
            oMp, ext, table)
        import dataclasses

        place = dataclasses.replace(place, kind="place")
        if self.scene.obstacles:
            # the placement must be free: the object lowered onto the table clear of them
            from ..collision.object_sweep import object_sweep_hit

            if object_sweep_hit([place], ext, self.scene.obstacles,
                                box_object=st.plan.object.shape == "box",
                                points_body=st.obj.points_body) is not None:
                return None
        plan = st.plan
        grip = plan.robot.gripper
        params = metric_params(plan, self.options)
        eta = evaluate_segments(st.candidates, st.obj, [place, lift], params,
                                solver=self.options.metric_solver).eta
        held = np.isfinite(eta) & (eta > 0) & np.asarray(st.candidates.supported)[None]
        eta_n = normalize(np.where(held, eta, -np.inf), st.candidates.supported)
        k = len(self.segs)
        for i, seg in enumerate((place, lift)):
            seg = dataclasses.replace(seg, index=k + i)
            self.segs.append(seg)
        self.regions = np.vstack([self.regions, held])
        self.useful = np.vstack([self.useful, held])
        self.eta_n = np.vstack([self.eta_n, np.where(held, np.nan_to_num(eta_n, nan=0.0), np.nan)])
        starts = np.stack([place.start_pose, lift.start_pose])
        self.mask = np.vstack([self.mask, graspable_mask(
            st.candidates, starts, ext, table, grip.finger_depth, grip.max_opening)])
        from ..report.data import segment_entry

        for i, seg in enumerate(self.segs[k:]):
            self.inserted.append({"index": k + i, "after": after,
                                  "reason": f"no common grasp the robot can use for the segments before and after "
                                            f"the regrasp, and {why}",
                                  **segment_entry(seg)})
        return k, k + 1

    # -- the whole plan ----------------------------------------------------
    def _merge_unrested(self, group, queue: list, unrest, merges: list, merged_from: dict):
        """``group``, with the next groups of ``queue`` merged in while the object cannot
        be let go at its end.

        A regrasp needs the object at rest on the table: where it is not (in the air, or
        tilted on an edge), the next group is merged in, so that one common grasp serves
        both (with a lower gamma); where the two share no cell, the object is put down and
        lifted again between them instead (:meth:`_insert_put_down`), and where it cannot
        be put down either (tilted), the common grasp may be any cell of positive metric in
        all the merged segments (``self.useful``). ``merges`` and
        ``merged_from`` (merged group -> (head, tail, why)) record the merges.
        """
        from ..metric.regions import group_cells, group_gammas

        while queue and unrest(group[-1]) is not None:
            nxt = queue.pop(0)
            merged = group + nxt
            why = unrest(group[-1])
            if not group_cells(self.regions, merged, self.mask).any():
                # No common grasp: put the object down, regrasp it there, lift it again.
                down = self._insert_put_down(group[-1], why)
                if down is not None:
                    place, lift = down
                    group, nxt = group + (place,), (lift,) + nxt
                    queue.insert(0, nxt)
                    continue
                # Nor a put-down: a cell of positive metric in every segment (below the
                # region threshold in some) is still one grasp that resists each task.
                common = group_cells(self.useful, merged, self.mask)
                if common.any():
                    for s in merged:
                        self.regions[s] |= common
                    why = (f"{why}; the segments' regions share no cell, so the common grasp "
                           f"is one of the {int(common.sum())} cells of positive metric in all "
                           f"of them")
            merges.append({"groups": [list(group), list(nxt)], "into": list(merged),
                           "reason": f"no regrasp after segment {group[-1]}: {why}",
                           "gamma": [round(g, 4) for g in
                                     group_gammas(self.regions, merged, self.mask)]})
            merged_from[merged] = (group, nxt, why)
            group = merged
        return group
    def run(self):
        from ..exceptions import MotionFailure
        from ..metric.regions import group_cells, group_gammas
        from ..plan.screws import rest_problem
        from ..timing.phases import MotionResult, concat_phases

        st = self.stages
        part = st.executed if st.executed.feasible else st.partition
        queue = [tuple(g) for g in part.groups]
        options_cache = ({tuple(g): opts for g, opts in zip(part.groups, st.grasps)}
                         if st.executed.feasible else {})
        q_cur = self.q_home.copy()
        lead = None  # the last retreat, timed with the next transit
        phases: list = []
        chosen, executed, splits, merges, compared = [], [], [], [], []
        weak_grasps: list[dict] = []
        merged_from: dict = {}  # merged group -> (head, tail, why the object can't be let go)
        reason = None
        gi = 0
        ext, table = st.obj.box.extents, st.obj.table_height

        def unrest(seg_index: int) -> str | None:
            """Why the object cannot be let go after segment ``seg_index`` (None: it can)."""
            return rest_problem(self.segs[seg_index].end_pose, ext, table)

        while queue:
            group = self._merge_unrested(queue.pop(0), queue, unrest, merges, merged_from)
            if group not in options_cache:
                inter = group_cells(self.regions, group, self.mask)
                options_cache[group] = self._group_grasps(group, inter)
                if not options_cache[group]:
                    # no holdable cell in the regions' intersection: a common cell of
                    # positive metric (below a region's threshold) still resists each task
                    useful = group_cells(self.useful, group, self.mask)
                    weak = self._group_grasps(group, useful) if useful.any() else []
                    if weak:
                        options_cache[group] = weak
                        weak_grasps.append({
                            "group": list(group), "cells": int(np.count_nonzero(useful)),
                            "reason": f"none of the {int(np.count_nonzero(inter))} cells of the "
                                      "regions' intersection can be held: grasped on a common "
                                      "cell of positive metric instead"})
            opts = options_cache[group]
            last = not queue
            release = not last or unrest(group[-1]) is None
            can_split = any(unrest(group[k]) is None for k in range(len(group) - 1))
            tries = self._grasps_to_try(group, opts, release, can_split)
            self.next_screen = self._next_group(queue, unrest, options_cache)
            found, failures = self._compare_grasps(gi, group, tries, q_cur, release, lead, last)
            self.next_screen = None
            if not found and not can_split and opts:
                rescue = self._rescue_tries(group, opts, release, tries)
                found, more = self._compare_grasps(gi, group, rescue, q_cur, release, lead,
                                                   last)
                failures += more
                if not found:
                    followers = self._follower_tries(group, opts, tries + rescue, release)
                    found, more = self._compare_grasps(gi, group, followers, q_cur, release,
                                                       lead, last)
                    failures += more
            if found:
                # a motion whose every phase the collision check covers first, then the
                # fastest (an uncovered phase: its timed spline may pass nearer than checked)
                _, _, cand, result = min(found, key=lambda f: (not _covered(f[3]), *f[:2]))
                ph, q_cur, _, lead = result
                phases.extend(ph)
                chosen.append(cand)
                compared.append(tuple((int(c.cand_index), t) for t, _, c, _ in found))
                executed.append(group)
                gi += 1
                continue
            tried = f"{len(failures)} tried"
            if not failures and self.no_way.get(group):
                # no grasp tried: none keeps the hand clear along the carry and some way
                # in (and out); their hand-check failures are the evidence
                failures = list(self.no_way[group])
                tried = (f"none tried: the hand check fails along the carry or on every way "
                         f"in or out of each grasp looked at ({len(failures)} checks)")
            if failures:
                evidence = _summarize(failures)
            else:
                n_cells = int(np.count_nonzero(group_cells(self.regions, group)))
                if n_cells == 0:
                    evidence = ("the regions of the group's segments share no cell: no single "
                                "grasp serves all of them")
                else:
                    evidence = (f"none of the {n_cells} cells of the group's intersection can "
                                f"be grasped (contacts at most {self.grip.finger_depth * 100:.0f}"
                                " cm below the face the fingers come from, no approach from "
                                "below the table)")
            # A merged group that no grasp can do: put the object down between its parts.
            if group in merged_from:
                head, tail, why = merged_from.pop(group)
                down = self._insert_put_down(head[-1], why)
                if down is not None:
                    splits.append({"group": list(group), "into": [list(head) + [down[0]],
                                                                  [down[1]] + list(tail)],
                                   "reason": f"{evidence}; the object is put down between "
                                             f"segments {head[-1]} and {tail[0]} instead",
                                   "gamma": []})
                    queue[:0] = [head + (down[0],), (down[1],) + tail]
                    continue
            # Split where the object can be let go: the last such boundary inside the group.
            cut = [k for k in range(len(group) - 1) if unrest(group[k]) is None]
            if cut:
                k = cut[-1] + 1
                head, tail = group[:k], group[k:]
                splits.append({"group": list(group), "into": [list(head), list(tail)],
                               "reason": evidence,
                               "gamma": [list(group_gammas(self.regions, head, self.mask)),
                                         list(group_gammas(self.regions, tail, self.mask))]})
                queue[:0] = [head, tail]
                continue
            # Nowhere to let go inside the group (the object in the air between its
            # segments): put it down at the first such boundary of the plan's and regrasp.
            down = self._put_down_inside(group, unrest)
            if down is not None:
                k, (place, lift) = down
                head, tail = group[:k + 1], group[k + 1:]
                splits.append({"group": list(group), "into": [list(head) + [place],
                                                              [lift] + list(tail)],
                               "reason": f"{evidence}; the object is put down between "
                                         f"segments {group[k]} and {group[k + 1]} instead",
                               "gamma": []})
                queue[:0] = [head + (place,), (lift,) + tail]
                continue
            reason = f"group {list(group)}: no feasible grasp among {len(opts)} candidates " \
                     f"({tried}): {evidence}"
            if any(m["into"] == list(group) for m in merges):
                reason += ("; the object cannot be let go inside this group, so one grasp must "
                           "serve all of it")
            self.failure = (_most_common(failures) if failures else
                            MotionFailure("grasp", "no_grasp", group, detail=evidence))
            break
        self._prefetched_screen(None, False)  # a screen prefetched for no group: stopped
        feasible = reason is None
        if feasible and lead is not None:
            phases.extend(lead.alone(self.robot))  # the last open and retreat: nothing follows
        traj = concat_phases(phases) if feasible and phases else None
        return MotionResult(feasible, reason, tuple(phases), tuple(executed), tuple(chosen),
                            tuple(splits), tuple(self.attempts), traj,
                            None if feasible else self.failure, holds_at_end=not release,
                            merges=tuple(merges), inserted=tuple(self.inserted),
                            compared=tuple(compared), weak_grasps=tuple(weak_grasps),
                            other_ways=tuple(self.other_ways))

    def _next_group(self, queue, unrest, options_cache):
        """``(group, release, options)`` of the group the loop takes next should the current
        one work (:meth:`tries._Tries._prefetch_screen` screens it meanwhile), or None where
        that is not known yet (it would be merged with the one after it) or there is none."""
        from ..metric.regions import group_cells

        if not queue or (len(queue) > 1 and unrest(queue[0][-1]) is not None):
            return None
        nxt = queue[0]
        release = len(queue) > 1 or unrest(nxt[-1]) is None
        cached = options_cache.get(nxt)

        def options():
            if cached is not None:
                return cached
            return self._group_grasps(nxt, group_cells(self.regions, nxt, self.mask))

        return nxt, release, options

    def _put_down_inside(self, group, unrest):
        """``(k, (place, lift))``: the put-down and re-lift inserted after ``group[k]``, the
        first boundary of the group where the object is in the air after a segment of the
        plan (not an inserted one) and can be put down (:meth:`_insert_put_down`), at most
        once per boundary; None when there is none."""
        n_plan = len(self.stages.segments)
        for k in range(len(group) - 1):
            s = group[k]
            why = unrest(s)
            if why is None or s >= n_plan or s in self.put_down_after:
                continue
            down = self._insert_put_down(s, why)
            if down is not None:
                return k, down
        return None

    def _group_grasps(self, group, cells) -> list:
        """:func:`grasp_poses.grasp_candidates` of ``group`` on ``cells`` (N,) bool."""
        from ..grasps.grasp_poses import grasp_candidates

        st = self.stages
        return grasp_candidates(
            st.candidates, cells, self.eta_n[list(group)], st.obj.box.extents,
            self.segs[group[0]].start_pose, st.obj.table_height,
            self.grip.finger_depth, self.grip.max_opening, from_below=st.from_below,
        )

def _most_common(failures):
    """The first failure of the most frequent (phase, cause)."""
    from collections import Counter

    (phase, cause), _ = Counter((f.phase, f.cause) for f in failures).most_common(1)[0]
    return next(f for f in failures if (f.phase, f.cause) == (phase, cause))

def _summarize(failures) -> str:
    """The most frequent failure cause with its first evidence."""
    from collections import Counter

    counts = Counter((f.phase, f.cause) for f in failures)
    (phase, cause), n = counts.most_common(1)[0]
    first = next(f for f in failures if (f.phase, f.cause) == (phase, cause))
    others = ", ".join(f"{c} in {p} x{k}" for (p, c), k in counts.items() if (p, c) != (phase, cause))
    return f"{cause} in {phase} x{n} (first: {first})" + (f"; also {others}" if others else "")
