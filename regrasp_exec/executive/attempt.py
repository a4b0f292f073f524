"""One grasp attempt: every phase of a group planned with one grasp.

The carry is tracked together with the approach and the retreat (one joint path whose
inverse-kinematics branch suits all three), then the transit to the pre-grasp is found,
every phase is collision-checked in the planner's scene and retimed. :class:`_Attempts`
is a mixin of :class:`planner._MotionPlanner`, whose constructor sets the robot, the scene,
the segments and the limits it uses.
"""

from __future__ import annotations

import itertools
import weakref

import numpy as np

CARRY_TOL_M, CARRY_TOL_RAD = 1e-3, 0.01  # the carry's Cartesian tolerance about the screws

#: the live planners by token: a :class:`SceneCheck` pickled in a forked try
#: (:mod:`.forked`) is unpickled as a check of the same planner in the parent
_PLANNERS: weakref.WeakValueDictionary = weakref.WeakValueDictionary()
_TOKENS = itertools.count()


def register(planner) -> int:
    """A token under which :class:`SceneCheck` finds ``planner`` again after a pickle."""
    token = next(_TOKENS)
    _PLANNERS[token] = planner
    return token


class SceneCheck:
    """``check(qs, **kw) -> CollisionReport``: the dense path check of one planner's scene
    with the object at rest at ``oMobj`` and the fingers at ``opening``.

    It pickles as a reference to its planner (by token), so that a try computed in a forked
    child (whose copy of the planner has the same token) comes back checking in the parent.
    """

    def __init__(self, planner, opening: float, oMobj: np.ndarray, phase: str, group):
        self.planner, self.opening, self.oMobj = planner, float(opening), oMobj
        self.phase, self.group = phase, tuple(group)

    def __call__(self, qs, opening=None, **kwargs):
        opening = self.opening if opening is None else opening  # or one per sample
        # not from the scene's distance rows: a retreat is checked again in a later try or
        # after the last one, where those rows depend on which process computed which try
        return self.planner._check(np.asarray(qs), opening, self.oMobj, held=False,
                                   object_table_allowed=True, phase=self.phase,
                                   segments=self.group, reuse=False, **kwargs)

    def __reduce__(self):
        return (_scene_check, (self.planner._token, self.opening, self.oMobj, self.phase,
                               self.group))


def _scene_check(token, opening, oMobj, phase, group) -> SceneCheck:
    return SceneCheck(_PLANNERS[token], opening, oMobj, phase, group)


def pregrasp_distance(cand) -> float:
    """How far a grasp's pre-grasp is backed off from it (m)."""
    return float(np.linalg.norm(cand.objMpre[:3, 3] - cand.objMtcp[:3, 3]))


def _rephase(f, phase: str, same_on: str | None = None):
    """The same failure, attributed to the phase whose sample failed (and with
    ``same_on``, :attr:`MotionFailure.same_on`)."""
    from ..exceptions import MotionFailure

    if f is None or (f.phase == phase and f.same_on == same_on):
        return f
    return MotionFailure(phase, f.cause, f.segments, f.joint, f.detail, same_on)


class _Attempts:
    """Plans one group with one grasp (:meth:`try_grasp`) and checks its paths."""

    def _check(self, q_path, opening, oMobj, **kwargs):
        """:func:`collision.check_path` in this scene, with the robot's safety margin."""
        from ..collision.check import check_path

        return check_path(self.scene, q_path, opening, oMobj,
                          margin=self.stages.plan.robot.clearance_margin, **kwargs)

    # -- one attempt -------------------------------------------------------
    def try_grasp(self, gi: int, group: tuple[int, ...], cand, q_cur: np.ndarray,
                  release: bool = True, lead=None):
        """:meth:`_try_grasp`, whose failures are kept (``self.failed_tries``, shared by the
        plans of one run: :func:`pipeline.plan_motion`): a try that failed is not made
        again with the same inputs (the run's stages, the group's segments, the grasp, its
        ways, hints and distances, the arm's configuration, the retreat before it, and the
        transit's seed, the number of failed tries, if the try used it) but its failure
        returned, with the bookkeeping it added (the transit methods and the uses of the
        seed). A run whose
        first plan fails plans again (widened regions, the angle search beyond them, the
        certificate check's leads), and its groups before the one that failed try the same
        grasps to the same ends."""
        from ..exceptions import MotionFailure

        key, keep = self._try_key(gi, group, cand, q_cur, release, lead)
        hit = self.failed_tries.get(key)
        # (the transit's seed, the number of failed tries, counts only when the try used
        # it: tries._Tries._speculate)
        if hit is not None and (hit[2] == 0 or hit[3] == len(self.attempts)):
            failure, methods, seed_uses, _, _ = hit
            self.transit_methods.extend(methods)
            self.seed_uses += seed_uses
            return failure
        n_methods, uses = len(self.transit_methods), self.seed_uses
        out = self._try_grasp(gi, group, cand, q_cur, release, lead)
        if isinstance(out, MotionFailure):
            self.failed_tries[key] = (out, self.transit_methods[n_methods:],
                                      self.seed_uses - uses, len(self.attempts), keep)
        return out

    def _try_key(self, gi, group, cand, q_cur, release, lead) -> tuple[tuple, tuple]:
        """``(key, keep)``: what a try of :meth:`_try_grasp` computes from, and the objects
        the key names by identity (kept alive with it, so no other object takes their id):
        of the stages, the plan, the object and the obstacles (a widened plan,
        :mod:`.widen`, has the same: it changes regions, partition and grasps), the options
        and the group's segments (the executive's inserted segments are new objects in
        each plan: their tries are not reused)."""
        def raw(a):
            return None if a is None else np.asarray(a, dtype=float).tobytes()

        st = self.stages
        segs = tuple(self.segs[s] for s in group)
        keep = (st.plan, st.obj, st.obstacles, self.options, segs)
        ahead = None if lead is None else (
            raw(lead.q), raw(lead.ref), float(lead.opening), raw(lead.oMobj), int(lead.gi),
            tuple(lead.group), float(lead.width))
        key = (tuple(id(x) for x in keep[:4]), tuple(id(x) for x in segs), int(gi),
               tuple(group), int(cand.cand_index), raw(cand.objMtcp), raw(cand.objMpre),
               float(cand.width), raw(q_cur), bool(release), ahead,
               self.exits.get(cand), self.backs.get(cand),
               raw(self.hints.get(cand)))
        return key, keep

    def _try_grasp(self, gi: int, group: tuple[int, ...], cand, q_cur: np.ndarray,
                   release: bool = True, lead=None):
        """Plan every phase of ``group`` with grasp ``cand``.

        The carry is the constrained part (the TCP must follow the object's screws), and
        the inverse-kinematics branch it starts on decides most joint-limit failures, so
        approach, carry and retreat are tracked as one path whose start configuration
        :func:`carry.plan_carry` chooses; the transit to the pre-grasp is a joint-space move
        (with via points when the straight line collides). Then every phase is
        collision-checked and retimed. With ``release=False`` the robot keeps holding the
        object at the end (no open, no retreat).

        Returns:
            ``(phases, q_end, oMobj_end, lead)``, or the :class:`MotionFailure` of the
            attempt. ``lead`` (a :class:`transit_timing.Lead`, None without release) is the retreat,
            not yet timed: the next group's transit takes it into one motion (``lead`` in,
            the previous group's), so the arm does not stop between the two.
        """
        from ..exceptions import MotionFailure
        from ..grasps.grasp_order import screw_tcp_path
        from ..grasps.grasp_screen import exit_pose
        from ..grasps.hand_check import hand_path_hit
        from ..grasps.torsion import torsion_capacity
        from ..motion.carry import plan_carry
        from ..motion.relax import relax_self_motion
        from ..motion.smoothing import smooth_self_motion
        from ..plan.sclerp import sclerp_path
        from ..timing.phase_timing import retimed_path, screw_breaks, static_phase
        from ..timing.phases import CLOSE_FROM_M, OPEN_MARGIN_M
        from ..timing.torque import Payload
        from ..timing.transit_timing import Lead, retimed_transit

        # A try reuses the pair distances of the configurations it checks again
        # (collision.check_path ``reuse``), none of another try's: so it computes the same
        # in this process and in a forked child (tries._Tries._speculate).
        self.scene.distance_rows.clear()
        segs, robot = self.segs, self.robot
        width = float(cand.width)
        open_w = min(self.grip.max_opening, width + OPEN_MARGIN_M)
        oMobj0 = segs[group[0]].start_pose
        back_dist = pregrasp_distance(cand)
        pre_way, exit_way = self.exits.get(cand, (0, 0))
        back_in, back_out = self.backs.get(cand, (back_dist, back_dist))
        oMgrasp = oMobj0 @ cand.objMtcp
        oMpre = exit_pose(oMgrasp, back_in, pre_way)

        carry_tcp, carry_obj, table_ok = [], [], []
        for s in group:
            seg = segs[s]
            p = screw_tcp_path(seg, cand.objMtcp)
            if carry_tcp:
                p = p[1:]
            carry_tcp.append(p)
            carry_obj.append(p @ np.linalg.inv(cand.objMtcp))
            table_ok.append(np.full(len(p), seg.kind in ("pivot", "slide", "pickup", "place")))
        carry_tcp = np.concatenate(carry_tcp)
        carry_obj = np.concatenate(carry_obj)
        table_ok = np.concatenate(table_ok)
        approach_path = sclerp_path(oMpre, oMgrasp)
        oMend = carry_tcp[-1]
        retreat_path = (sclerp_path(oMend, exit_pose(oMend, back_out, exit_way)) if release
                        else oMend[None])
        # The hand at the approach's and the retreat's TCP poses, before any IK: a collision
        # there fails every branch (hand_check.py)
        margin = self.stages.plan.robot.clearance_margin
        hit = hand_path_hit(self.scene, approach_path, open_w, oMobj0, margin, "approach",
                            group)
        if hit is None and release:
            hit = hand_path_hit(self.scene, retreat_path, open_w, carry_obj[-1], margin,
                                "retreat", group)
        if hit is not None:
            return hit
        # One tracked path: approach, carry, retreat, so that the branch chosen for the
        # carry also leaves room to approach and to retreat.
        whole = np.concatenate([approach_path, carry_tcp[1:], retreat_path[1:]])
        na, nc = len(approach_path), len(carry_tcp)
        seeds = np.array([q_cur, self.q_home])
        tracked = plan_carry(robot, whole, seeds, phase="carry", segments=group, opening=width,
                             hints=self.hints.get(cand), valid=self._arm_free(width))
        if not tracked.ok:
            f = tracked.failure
            k = -1 if tracked.failed_index is None else int(tracked.failed_index)
            phase = "approach" if 0 <= k < na else ("retreat" if k >= na + nc - 1 else "carry")
            # Decided by the approach and the carry alone (their na + nc - 1 samples, the
            # last of them where the retreat begins): every other way out fails the same
            # (plan_carry's forward build stopped at an empty layer before the retreat).
            # Or the layers disconnect before the retreat: the forward build to there is
            # every way out's, which changes only the branches its own end adds by the
            # backward continuation; argued, not proven: on 74 sequences of other ways out
            # of seed 5, 77 and 31 tasks, none worked after one failed before the retreat.
            early = release and (
                (tracked.decided_by is not None and tracked.decided_by <= na + nc - 1)
                or (tracked.gap is not None and tracked.gap <= na + nc - 2))
            return _rephase(f, phase, "ways out" if early else None)
        # kinks of the joint path where the TCP path is smooth would make the robot stop
        breaks = screw_breaks(whole)
        q_smooth, _ = smooth_self_motion(robot, whole, tracked.q, width, keep=breaks,
                                         exact=(na - 1, na + nc - 2))
        oMobj_end = carry_obj[-1]

        def timed(q_track):
            """The phases on joint path ``q_track``, collision-checked and timed, or the
            first failure."""
            appr_q = q_track[:na]
            carry_q = q_track[na - 1 : na - 1 + nc]
            retr_q = q_track[na + nc - 2 :]
            # The transit runs at the next grasp's opening, or (``late``) at the retreat's,
            # when at the next one the fingers hit the object where the retreat ended: they
            # then change their opening at the transit's end.
            transit_w, late = open_w, False
            if lead is not None and abs(lead.opening - open_w) > 1e-9 and not self._check(
                    q_cur[None], open_w, oMobj0, held=False, object_table_allowed=True,
                    phase="transit", segments=group).ok:
                transit_w, late = float(lead.opening), True
            tres = self._transit(q_cur, appr_q[0], transit_w, oMobj0, group)
            if not tres.ok:
                return tres.failure
            ap = self._check(appr_q, open_w, oMobj0, held=False, object_table_allowed=True,
                             phase="approach", segments=group)
            if not ap.ok:
                return self._hand_at_grasp(ap.failure, appr_q[-1], open_w, oMobj0, group)

            def check_carry(deviation=0.0):
                """The carry's collision reports, or the failure of its first colliding
                chunk (``deviation``: one bound, or one per interval of ``carry_q``)."""
                reports = []
                for allowed in (True, False):
                    idx = np.flatnonzero(table_ok == allowed)
                    if len(idx) == 0:
                        continue
                    # contiguous chunks of samples with the same object-table rule
                    for chunk in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1):
                        lo, hi = max(chunk[0] - 1, 0), chunk[-1] + 1
                        dev = deviation[lo:hi - 1] if np.ndim(deviation) == 2 else deviation
                        cr = self._check(carry_q[lo:hi], width, carry_obj[lo:hi], held=True,
                                         object_table_allowed=allowed, phase="carry",
                                         segments=group, deviation=dev)
                        if not cr.ok:
                            return cr.failure
                        reports.append(cr)
                return reports

            clear_carry = check_carry()
            if isinstance(clear_carry, MotionFailure):
                return clear_carry
            rt = None
            if release:
                rt = self._check(retr_q, open_w, oMobj_end, held=False,
                                 object_table_allowed=True, phase="retreat", segments=group)
                if not rt.ok:
                    return self._hand_at_grasp(rt.failure, retr_q[0], open_w, oMobj_end,
                                               group)
            # the grasp works: a shorter way there than round the via points?
            tres = self._faster(tres, transit_w, oMobj0, group)
            transit_q, tr = tres.q, tres.report
            way_there = retimed_transit(
                robot, gi, group, transit_q, open_w, oMobj0,
                lambda qs, opening=open_w, **kw: self._check(
                    qs, opening, oMobj0, held=False, object_table_allowed=True,
                    phase="transit", segments=group, **kw),
                tr, appr_q, approach_path, ap, lead=lead,
                close_to=min(open_w, width + CLOSE_FROM_M), late=late)
            if isinstance(way_there, MotionFailure):
                return way_there  # the fingers cannot change their opening for this grasp
            fric = self.stages.plan.environment.friction
            carry = retimed_path(robot, "carry", gi, group, carry_q, width, None,
                                 clear_carry or None, carry_tcp, cand.objMtcp,
                                 recheck=check_carry, payload=Payload.box(
                                     self.stages.plan.object.mass, self.stages.obj.box.extents,
                                     cand.objMtcp, torsion_capacity(
                                         fric.gripper, self.grip.pad_radius,
                                         self.grip.grasp_force),
                                     (fric.table, self.stages.obj.table_height)))
            off = self._timed_carry_off(carry, group)
            if off is not None:
                return off
            phases = [
                *way_there,
                # from where the fingers got to while approaching
                static_phase(robot, "close", gi, group, appr_q[-1],
                             float(way_there[-1].gripper[-1]), width, oMobj0, self.grip),
                carry,
            ]
            next_lead = None
            if release:
                # the open and the retreat, timed with the next transit (or alone, when
                # nothing follows)
                next_lead = Lead(retr_q, retreat_path, rt, open_w, oMobj_end, gi, group,
                                 SceneCheck(self, open_w, oMobj_end, "retreat", group), width)
            return phases, retr_q[-1], oMobj_end, next_lead

        # With ``RunOptions.relax``, the whole path relaxed along the self-motion (relax.py)
        # is planned first (it runs faster, mostly); when it fails a check, the path as
        # tracked is planned instead.
        relaxed = None
        if self.options.relax:
            relaxed = relax_self_motion(robot, whole, q_smooth, width, anchor=q_cur,
                                        exact=(na - 1, na + nc - 2))
        out = timed(relaxed) if relaxed is not None else None
        if out is None or isinstance(out, MotionFailure):
            out = timed(q_smooth)
        return out

    def _hand_at_grasp(self, failure, q, opening: float, oMobj, group):
        """``failure`` (of an approach's or a retreat's dense check), marked as one every
        way in and out of the grasp shares (:attr:`MotionFailure.same_on` ``"every way"``)
        when at ``q``, the approach's last configuration (at the grasp) or the retreat's
        first (at the release), the hand (the geometry rigid with the TCP, fingers at
        ``opening``, the object at rest at ``oMobj``) misses its requirement
        (:func:`hand_check.hand_path_hit` without slack: the dense check's pairs and
        requirements).

        Every way in ends, and every way out begins, at that same TCP pose, and the hand's
        place follows from the TCP pose alone: another way's tracked configuration there
        puts the TCP on the same target, within the tracking tolerance (0.05 mm, see
        :mod:`grasps.hand_check`). So the hand is where it is here on every way, and no way
        in or out gets it clear but by that tolerance."""
        from ..exceptions import MotionFailure
        from ..grasps.hand_check import hand_path_hit

        hit = hand_path_hit(self.scene, self.robot.tcp_pose(q)[None], opening, oMobj,
                            self.stages.plan.robot.clearance_margin, failure.phase, group,
                            slack=0.0)
        if hit is None:
            return failure
        return MotionFailure(failure.phase, failure.cause, failure.segments, failure.joint,
                             failure.detail, "every way")

    def _timed_carry_off(self, carry, group):
        """The failure of a timed carry that strays from its screws (the time law follows a
        spline through the joint samples, which may leave the TCP path between them) beyond
        the carry's tolerance, or pushes the object into the table by more than the screws'
        own tolerance where it slides or pivots on it; None when it does neither."""
        from ..exceptions import MotionFailure
        from ..plan.screws import TABLE_PENETRATION_TOL

        err = carry.max_path_error
        if err is not None and (err[0] > CARRY_TOL_M or err[1] > CARRY_TOL_RAD):
            return MotionFailure("carry", "tracking", group, None,
                                 f"the timed carry leaves the screw by {err[0] * 1e3:.2f} mm / "
                                 f"{err[1]:.4f} rad (tolerance {CARRY_TOL_M * 1e3:.0f} mm / "
                                 f"{CARRY_TOL_RAD} rad)")
        obj = self.stages.obj
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        corners = signs * 0.5 * np.asarray(obj.box.extents, dtype=float)  # (8,3), body frame
        P = carry.object_pose
        low = float((corners @ P[:, 2, :3].transpose() + P[:, 2, 3]).min())  # lowest corner z
        depth = obj.table_height - low
        if depth > TABLE_PENETRATION_TOL:
            return MotionFailure("carry", "tracking", group, None,
                                 f"the timed carry pushes the object {depth * 1e3:.2f} mm into "
                                 f"the table (tolerance {TABLE_PENETRATION_TOL * 1e3:.0f} mm)")
        return None

    def _transit_checks(self, opening, oMobj, group):
        """``(check(qs) -> CollisionReport, valid(q) -> bool)`` of a transit in this scene:
        the dense path check and the one-configuration check, the object at rest."""
        from ..collision.check import config_checker

        def check(qs):
            return self._check(np.asarray(qs), opening, oMobj, held=False,
                               object_table_allowed=True, phase="transit", segments=group)

        valid = config_checker(self.scene, opening, oMobj, held=False,
                               object_table_allowed=True,
                               margin=self.stages.plan.robot.clearance_margin)
        return check, valid

    def _transit(self, q_cur, pre_q, opening, oMobj, group):
        """A collision-free joint-space transit to the pre-grasp (:func:`transit.plan_transit`).

        Returns:
            The :class:`transit.TransitResult`; not ok when nothing was found (its failure
            says why).
        """
        from ..motion.transit import plan_transit
        from ..plan.screws import box_vertices

        check, valid = self._transit_checks(opening, oMobj, group)
        top = float(box_vertices(oMobj, self.stages.obj.box.extents)[:, 2].max())
        res = plan_transit(self.robot, check, q_cur, pre_q, q_home=self.q_home, top_z=top,
                           opening=opening, seed=len(self.attempts), check_config=valid,
                           segments=group)
        self.transit_methods.append(res.method)
        if any("rrtconnect" in a for a in res.attempts):
            self.seed_uses += 1  # the result depends on the seed (see tries._Tries._speculate)
        return res

    def _faster(self, found, opening, oMobj, group):
        """:func:`transit.faster_transit` of ``found`` in this scene."""
        from ..motion.transit import faster_transit

        if found.method in ("straight", "rrtconnect"):
            return found
        check, valid = self._transit_checks(opening, oMobj, group)
        self.seed_uses += 1
        out = faster_transit(self.robot, found, check, valid, seed=len(self.attempts))
        if out is not found:
            self.transit_methods[-1] = out.method
        return out

    def _arm_free(self, opening: float):
        """``valid(q)``: the arm clears itself and the table (the object is left out)."""
        from ..collision.check import config_checker

        key = round(float(opening), 4)
        if key not in self._arm_checkers:
            away = np.eye(4)
            away[2, 3] = -100.0  # the object far below: only the arm's own pairs count
            self._arm_checkers[key] = config_checker(
                self.scene, opening, away, held=False, object_table_allowed=True,
                margin=self.stages.plan.robot.clearance_margin)
        return self._arm_checkers[key]
