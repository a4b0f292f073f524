"""Certified failures: does a check show the task itself impossible, to a stated resolution?

When the motion fails, :func:`certify_run` looks for a certificate in this order: the
metric finds no partition; a segment none of whose cells of positive metric (the cells
that resist its task at all, in its grasping region or not) can be held where its grasp
could close (:func:`graspability_certificate`); a chain of segments the object can be
neither let go nor put down between, with no cell of positive metric in all of them; no
partition with any common holdable cell of positive metric; no contact pair of positive
metric of a failed segment, in either closing direction, at any approach angle about its
closing line (the circle covered in bins, each ruled out as a whole by an interval bound:
:mod:`..grasps.free_angle`), keeps the hand out of the object and the collision scene's
table box and stays reachable over the segment (the failed segments; every other segment
of the plan by the bounds alone, which need no inverse kinematics); the 5-D relaxation of
:func:`certify.certify_task`. The first three hold for every grasp the metric allows; the
last two hold for the cells of positive metric and say their resolution (bins, samples,
restarts, near-miss margin). The free-angle check rules a target out by sound bounds
first (the hand in the object's box or the table box at every angle of a bin, the last
joint's origin out of the arm's reach), then by inverse kinematics on what is left, the
angle free from sample to sample (a relaxation of the rigid grasp). What that relaxation
leaves is held to one fixed angle in windows (:mod:`..grasps.angle_windows`): a window is
ruled out only by a bound covering every angle of it (palm depth in the object's box, the
hand in the table, the wrist out of reach); a window the inverse kinematics alone fails
is undecided, so the segment is certified only when the bounds rule out every window (else
``certified: false``, ``certificate_check`` counting the undecided windows), and the
windows' grasps that follow the segment at one fixed angle are leads for the planner. A
kinematic certificate is said only after a second search finds no grasp either
(:func:`_cross_checked`): the targets only the inverse kinematics ruled out, again with
finer bins, three times the restarts and another seed (a target the bounds ruled out is
ruled out by any finer bin too), and other contact pairs (each cell's moved by a quarter
cell along both face axes); a grasp it finds is handed to the planner as a lead, and the
run is not certified. No check drops a cell by the bounding-box finger-depth rule (the
planner's preference, not a necessary condition: issue 26). None found: the planner gave up (``certified: false``, and
``CertifyOutcome.not_certified`` says what the checks left).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..grasps.angle_windows import BUDGET
from ..grasps.free_angle import NEAR_POS, NEAR_ROT, STEP_DEG
from ..metric.regions import GAMMA_ANY, positive_cells
from ..plan.screws import rest_problem

__all__ = ["CERT_RESTARTS", "CHECK_RESTARTS", "CHECK_STEP_DEG", "CertifyOutcome", "certify_run",
           "graspability_certificate", "scene_table_box"]

#: Random restarts per contact pair, sign and sample of the free-angle certificate.
CERT_RESTARTS = 16
#: The cross-check: bins half as wide, three times the restarts, another seed.
CHECK_STEP_DEG = 1.25
CHECK_RESTARTS = 48
#: The windows of the angle held fixed (:mod:`..grasps.angle_windows`): finer widths after
#: the certificate's bins, and after the cross-check's (each a fifth of the one before).
FINE_DEG = (0.5, 0.1)
CHECK_FINE_DEG = (0.25, 0.05)
#: Restarts of the cross-check's windows (another seed than the certificate's).
CHECK_WINDOW_RESTARTS = 16
#: The most windows of the moved contact pairs (4 per cell) the cross-check follows.
MOVED_BUDGET = 3 * BUDGET


@dataclass(frozen=True, eq=False)
class CertifyOutcome:
    """What :func:`certify_run` found.

    Attributes:
        text: The certificate (``certified: true``), or None.
        not_certified: Why a would-be certificate was not issued (the cross-check found a
            grasp, or a near miss), or None.
        leads: Segment -> grasps (:class:`grasp_poses.GraspCandidate`) the cross-check found
            to follow it pointwise: the planner tries them (they are what it missed).
        check: ``certificate_check`` of report.json: what was searched, how long.
    """

    text: str | None
    not_certified: str | None = None
    leads: dict = field(default_factory=dict)
    check: dict | None = None


def scene_table_box(scene):
    """The collision scene's table as a :class:`free_angle.TableBox` (world, axis-aligned),
    read from the scene's geometry (its placement and half sides), not from a constant."""
    from ..grasps.free_angle import TableBox

    go = scene.geom_model.geometryObjects[scene.table_id]
    R = np.asarray(go.placement.rotation)
    half = np.abs(R) @ np.asarray(go.geometry.halfSide, dtype=float)  # an axis-aligned bound
    if not np.allclose(np.abs(R), np.eye(3), atol=1e-9):
        raise ValueError("the scene's table box is not axis-aligned")
    return TableBox(tuple(float(v) for v in go.placement.translation),
                    tuple(float(v) for v in half))


def certify_run(stages, motion) -> CertifyOutcome:
    """Whether a check shows the task infeasible (module docstring), every kinematic
    certificate cross-checked by a denser search before it is said.

    A partition that does not exist is the grasp metric's verdict on the task (some
    segment has no grasp in its region): certified by the partition's reason. Else the
    graspability checks, then the reach checks on every cell of positive metric of a failed
    segment (:func:`_free_angle_certificate`: the approach angle about the closing line
    covered as a continuum in bins, the hand out of the object and the scene's table box),
    then the 5-D relaxation :func:`certify.certify_task`. A would-be reach certificate of
    segment i is cross-checked (:func:`_cross_check`); when that finds a grasp that follows
    the segment pointwise, the run is not certified and the grasp is a lead for the planner.
    """
    if not stages.partition.feasible:
        return CertifyOutcome(f"the grasp metric finds no partition: {stages.partition.reason}")
    from .certify import certify_task

    ctx = _context(stages)
    robot, grip, regions = ctx.robot, stages.plan.robot.gripper, ctx.regions
    text = graspability_certificate(stages, ctx)
    if text is not None:
        return CertifyOutcome(text)
    failed = [i for i in (motion.failure.segments if motion is not None
                          and motion.failure is not None else ()) if i < len(stages.segments)]
    checks: list[dict] = []
    left: list[str] = []  # why the reach checks certify nothing
    # the failed segments first, then the others: each must be carried by some grasp, so a
    # segment none can follow makes the task impossible wherever the planner stopped (with
    # obstacles it may stop earlier than without, before a segment certified without them)
    order = sorted(set(failed))
    if stages.obstacles or not order:
        order += [i for i in range(len(stages.segments)) if i not in order]
    leads: dict = {}  # segment -> grasps at one fixed angle the windows found
    # First the bounds alone (no inverse kinematics, a few hundredths of a second per
    # segment) on every segment, the failed ones first: a segment no contact pair of
    # positive metric can follow at any angle makes the task impossible, whichever grasps
    # serve the others, and needs none of the searches below.
    bounded: set[int] = set()
    for i in order + [k for k in range(len(stages.segments)) if k not in order]:
        t0 = time.perf_counter()
        follow = ctx.follow(i, STEP_DEG, CERT_RESTARTS, seed=0, bounds_only=True)
        if follow is None or follow.alive.any():
            continue
        bounded.add(i)
        checks.append(_record("certificate (bounds)", i, follow, STEP_DEG, CERT_RESTARTS, t0))
        out = _cross_checked(ctx, i, _free_angle_text(ctx, i, follow), checks, follow)
        if out.text is not None:
            return out
        left.append(out.not_certified)
        leads.update(out.leads)
    for i in order:
        if i in bounded:
            continue
        t0 = time.perf_counter()
        follow = ctx.follow(i, STEP_DEG, CERT_RESTARTS, seed=0)
        checks.append(_record("certificate", i, follow, STEP_DEG, CERT_RESTARTS, t0))
        if follow is None:
            continue
        win = None
        if follow.alive.any():
            # the angle may change from sample to sample in the follow: held fixed, in windows
            t0 = time.perf_counter()
            win = ctx.windows(i, follow, CERT_RESTARTS, seed=0)
            checks.append(_window_record("fixed-angle windows", i, win, t0))
            if not win.proven:
                # a window the inverse kinematics alone did not pass is undecided: only the
                # bounds rule a window out, so no certificate from these windows
                left.append(f"the reach check of segment {i} leaves {int(follow.alive.sum())} "
                            f"contact pairs and signs reachable at every sample "
                            f"({int(follow.exact.sum())} converged, the others within "
                            f"{NEAR_POS * 1e3:.0f} mm / {NEAR_ROT:g} rad), and with the angle "
                            f"held fixed in windows {int(win.left.sum())} pass every sample "
                            f"({int(win.exact.sum())} converged at every sample in a "
                            f"{win.finest.step_deg if win.finest else 0:g} deg window, the "
                            f"others within "
                            f"{win.near[0] * 1e3:g} mm / {win.near[1]:g} rad of one), "
                            f"{int(win.ruled_out.sum())} are ruled out by the bounds in every "
                            f"window and {int((win.undecided & ~win.left).sum())} undecided "
                            f"({win.undecided_windows} windows failed some sample by the "
                            f"inverse kinematics alone, which proves nothing; "
                            f"{win.limits_windows} more are out of the joint limits' "
                            f"reach at some sample)"
                            + (f"; {win.stopped:g} deg windows not followed: more than "
                               f"{BUDGET} windows in all" if win.stopped is not None
                               else ""))
                grasps = _window_leads(ctx, i, follow, win, checks)
                if grasps:
                    leads[i] = grasps
                continue
        out = _cross_checked(ctx, i, _free_angle_text(ctx, i, follow, win), checks, follow,
                             windows=win)
        if out.text is not None or win is None:
            if out.text is None and leads:
                out = CertifyOutcome(None, out.not_certified, {**leads, **out.leads}, out.check)
            return out
        # the windows' would-be certificate was not confirmed: the other segments and the
        # 5-D relaxation may still certify the task (as when the windows leave targets)
        left.append(out.not_certified)
        leads.update(out.leads)
    cert = certify_task(robot, stages.segments, stages.candidates, regions,
                        extents=stages.obj.box.extents, max_opening=grip.max_opening,
                        cells_name="cells of positive metric", holdable=ctx.holdable())
    if cert is None:
        return CertifyOutcome(None, "; ".join(left) or None, leads, _check_report(checks))
    out = _cross_checked(ctx, cert.segment, cert.text, checks)
    if out.text is None and leads:
        out = CertifyOutcome(None, out.not_certified, {**leads, **out.leads}, out.check)
    return out


def _context(stages) -> _Context:
    """The robot, the collision scene's table box and the cells of positive metric of a run."""
    from ..collision.collision_scene import build_scene
    from ..kinematics.robots import load_robot
    from ..plan.screws import box_vertices

    plan = stages.plan
    robot = load_robot(plan.robot, plan.robot_base.matrix())
    scene = build_scene(robot, stages.obj.table_height,
                        box_vertices(np.eye(4), stages.obj.box.extents))
    # every cell that resists a segment's task (positive metric), in its region or not: a
    # certificate on these holds for every grasp the metric allows
    regions = positive_cells(stages.metric.eta, stages.candidates.supported)
    return _Context(robot, stages, regions, scene_table_box(scene), plan.robot.clearance_margin,
                    plan.robot.gripper.max_opening, {}, tuple(getattr(stages, "obstacles", ())))


@dataclass(frozen=True, eq=False)
class _Context:
    """What the reach checks of one run share."""

    robot: object
    stages: object
    regions: np.ndarray
    table: object
    margin: float
    max_opening: float
    _palm: dict  # cell -> its (2,K) palm_admissible at STEP_DEG, computed once
    obstacles: tuple = ()  # the cell's obstacles: a bin must keep the hand margin from them

    def palm(self, cells=None) -> np.ndarray:
        """:func:`free_angle.palm_admissible` (C,2,K) of ``cells`` (default all) at
        :data:`free_angle.STEP_DEG`: pose independent, so computed once per cell."""
        from ..grasps.free_angle import palm_admissible

        c = self.stages.candidates
        cells = np.arange(len(c.axis)) if cells is None else np.asarray(cells, dtype=int)
        new = np.array([k for k in cells.tolist() if k not in self._palm], dtype=int)
        if len(new):
            for k, a in zip(new.tolist(), palm_admissible(c, new, self.stages.obj.box.extents,
                                                          self.robot, STEP_DEG)):
                self._palm[k] = a
        return np.array([self._palm[k] for k in cells.tolist()]).reshape(len(cells), 2, -1)

    def holdable(self) -> np.ndarray:
        """(N,) bool: the cells of positive metric of some segment no wider than the opening
        that some bin keeps the hand out of the object's box at (pose independent)."""
        c = self.stages.candidates
        out = np.zeros(len(c.axis), dtype=bool)
        cols = np.flatnonzero(self.regions.any(axis=0) & (np.asarray(c.width, dtype=float)
                                                          <= self.max_opening + 1e-12))
        out[cols] = self.palm(cols).any(axis=(1, 2))
        return out

    def cells(self, i: int) -> np.ndarray:
        c = self.stages.candidates
        ok = (self.regions[i] & np.asarray(c.supported, dtype=bool)
              & (np.asarray(c.width, dtype=float) <= self.max_opening + 1e-12))
        return np.flatnonzero(ok)

    def poses(self, i: int) -> np.ndarray:
        from ..grasps.reach import CERT_FRACTIONS
        from ..plan.screws import screw_displace

        seg = self.stages.segments[i]
        return np.array([screw_displace(seg.screw, seg.start_pose, float(f))
                         for f in CERT_FRACTIONS])

    def follow(self, i: int, step_deg: float, restarts: int, seed: int, cells=None,
               bounds_only: bool = False):
        from ..grasps.free_angle import follow_free_angle

        cells = self.cells(i) if cells is None else np.asarray(cells, dtype=int)
        if not len(cells):
            return None
        palm = self.palm(cells) if step_deg == STEP_DEG else None
        return follow_free_angle(self.robot, self.poses(i), self.stages.candidates, cells,
                                 self.stages.obj.box.extents, self.table, self.margin,
                                 step_deg=step_deg, restarts=restarts, seed=seed, palm=palm,
                                 bounds_only=bounds_only, obstacles=self.obstacles)

    def windows(self, i: int, follow, restarts: int, seed: int, candidates=None,
                budget: int | None = None):
        """The targets ``follow`` left with the angle held fixed in windows
        (:func:`angle_windows.follow_windows`, at the widths for the follow's bins)."""
        from ..grasps.angle_windows import follow_windows

        fine = CHECK_FINE_DEG if follow.step_deg == CHECK_STEP_DEG else FINE_DEG
        return follow_windows(self.robot, self.poses(i),
                              self.stages.candidates if candidates is None else candidates,
                              follow, self.stages.obj.box.extents, self.table, self.margin,
                              restarts, seed, fine_deg=fine, obstacles=self.obstacles,
                              budget=budget)

    def follow_shifted(self, i: int, restarts: int, seed: int):
        """The follow of the contact pairs moved by a quarter cell along both face axes
        from each cell of :meth:`cells` (4 per cell: pairs the grid does not hold), and
        those pairs (:class:`_Pairs`)."""
        from ..grasps.free_angle import follow_free_angle

        pairs = _shifted_pairs(self.stages.candidates, self.cells(i), self.stages.obj.box.extents)
        if not len(pairs.axis):
            return None, pairs
        return follow_free_angle(self.robot, self.poses(i), pairs, np.arange(len(pairs.axis)),
                                 self.stages.obj.box.extents, self.table, self.margin,
                                 step_deg=STEP_DEG, restarts=restarts, seed=seed,
                                 obstacles=self.obstacles), pairs


@dataclass(frozen=True, eq=False)
class _Pairs:
    """Contact pairs as :func:`free_angle.follow_free_angle` reads them (body frame)."""

    contacts_body: np.ndarray  # (N,2,3)
    axis: np.ndarray  # (N,)
    width: np.ndarray  # (N,)
    of_cell: np.ndarray  # (N,) the candidate each was moved from


def _shifted_pairs(candidates, cells, extents) -> _Pairs:
    """Each contact pair of ``cells`` moved, both contacts together, by a quarter of the
    cell's size along each of its face's two axes (4 pairs per cell: the grid's other
    pairs within the cell, still on the two faces)."""
    cells = np.asarray(cells, dtype=int)
    ext = np.asarray(extents, dtype=float)
    c = np.asarray(candidates.contacts_body, dtype=float)[cells]
    axis = np.asarray(candidates.axis, dtype=int)[cells]
    out = []
    for a in np.unique(axis):
        b, cc = [d for d in range(3) if d != a]
        nb, nc = candidates.shape[int(a)]
        sel = np.flatnonzero(axis == a)
        for sb in (-1.0, 1.0):
            for sc in (-1.0, 1.0):
                d = np.zeros(3)
                d[b], d[cc] = sb * ext[b] / nb / 4, sc * ext[cc] / nc / 4
                out.append((c[sel] + d, np.full(len(sel), a), sel))
    if not out:
        return _Pairs(np.zeros((0, 2, 3)), np.zeros(0, int), np.zeros(0), np.zeros(0, int))
    cb = np.concatenate([o[0] for o in out])
    sel = np.concatenate([o[2] for o in out])
    return _Pairs(cb, np.concatenate([o[1] for o in out]),
                  np.asarray(candidates.width, dtype=float)[cells][sel], cells[sel])


def _record(what: str, i: int, follow, step_deg: float, restarts: int, t0: float) -> dict:
    return {"search": what, "segment": int(i), "step_deg": step_deg, "restarts": restarts,
            "contact_pairs": 0 if follow is None else len(follow.cells) // 2,
            "solves": 0 if follow is None else int(follow.solves),
            "left": 0 if follow is None else int(follow.alive.sum()),
            "ruled_out_by_bounds": (0 if follow is None or follow.by_bounds is None
                                    else int(follow.by_bounds.sum())),
            "exact": 0 if follow is None else int(follow.exact.sum()),
            "time_s": round(time.perf_counter() - t0, 3)}


def _window_record(what: str, i: int, win, t0: float) -> dict:
    """``certificate_check`` of a windows search: per width, the windows the bounds ruled
    out, those followed and of them those undecided (failed a sample by the inverse
    kinematics alone) and those the joint limits' proof ruled out (before the inverse
    kinematics, or at the sample it failed; the proof's cost in boxes); the margins; the targets left (some window passed every sample),
    undecided and ruled out (every window by the bounds: only these are proven)."""
    return {"search": what, "segment": int(i),
            "widths_deg": [lv.step_deg for lv in win.levels],
            "windows": [lv.windows for lv in win.levels],
            "ruled_out_by_bounds": [lv.ruled_by_bounds for lv in win.levels],
            "undecided": [lv.undecided for lv in win.levels],
            "ruled_out_by_limits": [lv.ruled_by_limits for lv in win.levels],
            "ruled_out_before_solving": [lv.ruled_before_solving for lv in win.levels],
            "limit_proof_boxes": int(sum(lv.limit_boxes for lv in win.levels)),
            "near_mm": win.near[0] * 1e3, "near_rad": win.near[1], "restarts": win.restarts,
            "solves": int(win.solves), "left": int(win.left.sum()),
            "undecided_targets": int((win.undecided & ~win.left).sum()),
            "ruled_out_targets": int(win.ruled_out.sum()),
            "exact": int(win.exact.sum()), "stopped_at_deg": win.stopped,
            "time_s": round(time.perf_counter() - t0, 3)}


def _window_leads(ctx: _Context, i: int, follow, win, checks: list[dict],
                  candidates=None) -> list:
    """Grasps at one fixed angle from the windows that converged at every sample
    (:func:`angle_windows.window_grasps`), as the planner takes leads."""
    from ..grasps.angle_windows import window_grasps

    if not win.exact.any():
        return []
    st = ctx.stages
    cands = st.candidates if candidates is None else candidates
    t0 = time.perf_counter()
    found = window_grasps(ctx.robot, st.segments, (i,), cands, follow, win, st.obj.box.extents,
                          ctx.table, ctx.margin)
    checks.append({"search": "window leads", "segment": int(i),
                   "tried": int(found.cells_searched), "found": len(found.cells),
                   "time_s": round(time.perf_counter() - t0, 3)})
    return [_lead(st, cands, int(c), M, float(a))
            for M, c, a in zip(found.objMtcp, found.cells, found.angles)]


def _lead(st, cands, c: int, objMtcp, angle: float):
    """The grasp of pair ``c`` of ``cands`` at ``objMtcp``, as the planner takes a lead: a
    pair of the grid is its cell; a moved pair (:class:`_Pairs`, a quarter cell from the
    centre of the cell it was moved from, so inside that cell) is named by that cell and
    keeps its own contacts and width."""
    from ..grasps.grasp_poses import grasp_from_pose

    g = grasp_from_pose(cands, c, objMtcp, st.obj.box.extents, 0.0, 0.1, angle)
    of_cell = getattr(cands, "of_cell", None)
    return g if of_cell is None else replace(g, cand_index=int(of_cell[c]))


def _pair_leads(ctx: _Context, i: int, pairs, rows, checks: list[dict]) -> list:
    """Grasps at one fixed angle on the moved pairs ``rows`` of ``pairs`` that follow
    segment ``i`` pointwise (:func:`free_angle.free_angle_leads`), named by their cells."""
    from ..grasps.free_angle import free_angle_leads

    st = ctx.stages
    t0 = time.perf_counter()
    found = free_angle_leads(ctx.robot, st.segments, (i,), pairs, rows, st.obj.box.extents,
                             ctx.table, ctx.margin, want=8, restarts=CHECK_RESTARTS,
                             step_deg=STEP_DEG, seed=11, obstacles=ctx.obstacles)
    checks.append({"search": "other pairs leads", "segment": int(i), "step_deg": STEP_DEG,
                   "contact_pairs": int(found.cells_searched), "solves": int(found.solves),
                   "found": len(found.cells), "time_s": round(time.perf_counter() - t0, 3)})
    return [_lead(st, pairs, int(c), M, float(a))
            for M, c, a in zip(found.objMtcp, found.cells, found.angles)]


def _check_report(checks: list[dict]) -> dict:
    return {"searches": checks, "time_s": round(sum(c["time_s"] for c in checks), 3)}


def _free_angle_text(ctx: _Context, i: int, follow, windows=None) -> str:
    from ..grasps.free_angle import AXIS_TOL, NEAR_POS, NEAR_ROT, POS_TOL
    from ..grasps.reach import CERT_FRACTIONS
    from ..kinematics.axis_ik import arm_chain

    chain = arm_chain(ctx.robot)
    seg = ctx.stages.segments[i]
    c, h = np.asarray(ctx.table.center), np.asarray(ctx.table.half)
    n_b = int(follow.by_bounds.sum()) if follow.by_bounds is not None else 0
    gone = (f"{n_b} of the {len(follow.cells)} contact pairs and signs ruled out by the "
            f"bounds before any inverse kinematics, a bin also when, at every angle of it, the "
            f"last joint's origin is farther than {chain.wrist_reach:.4f} m from the "
            f"shoulder, or the circle about the last joint's axis where the joint before it "
            f"must be is everywhere farther than {chain.penult_reach:.4f} m (the arm's "
            f"reach within its joint limits)"
            + (f", the others gone at sample {follow.last}" if n_b < len(follow.cells) else ""))
    return (f"no grasp can follow segment {i} ({seg.kind}): each of the {len(follow.cells) // 2} "
            f"cells of positive metric no wider than the opening, in both closing directions, "
            f"at every approach angle about its closing line (the whole circle in "
            f"{follow.step_deg:g} deg bins, a bin ruled out only as a whole: a vertex of the "
            f"hand, finger or last-link collision meshes inside the object's bounding box, or "
            f"within {ctx.margin * 1e3:.0f} mm of the collision scene's table box (centre "
            f"{c.round(3).tolist()} m, half sides {h.round(3).tolist()} m)"
            f"{_obstacles_text(ctx)}, at every angle of "
            f"the bin at some sample) has no inverse kinematics within the joint limits at "
            f"some sample of the segment (samples every {100 * CERT_FRACTIONS[1]:.0f}%, "
            f"{gone}; the angle free within the bins left, a relaxation of the rigid grasp; "
            f"none converging from the previous "
            f"sample's solution, home and {follow.restarts} seeded random restarts per cell, "
            f"sign and sample, to {POS_TOL * 1e3:.0f} mm / {AXIS_TOL:g} rad, a restart ending "
            f"within {NEAR_POS * 1e3:.0f} mm / {NEAR_ROT:g} rad of the bins counts as reached)"
            + (f"; and the {int(follow.alive.sum())} that this left (the angle free from sample "
               f"to sample) with {windows.text()}: the bounds rule out every window of each, "
               f"none was ruled out by the inverse kinematics"
               if windows is not None else ""))


def _obstacles_text(ctx: _Context) -> str:
    """How the free-angle check's bins minded the cell's obstacles (empty without any)."""
    if not ctx.obstacles:
        return ""
    names = ", ".join(ob.name for ob in ctx.obstacles)
    weak = [ob.name for ob in ctx.obstacles if ob.kind in ("mesh", "hull")]
    return (f", or within {ctx.margin * 1e3:.0f} mm of one of the {len(ctx.obstacles)} "
            f"obstacles ({names}; by an upper bound of its signed distance, exact for a box, "
            f"a cylinder and an octree's cells"
            + (f", none outside a hull or near a mesh surface: {', '.join(weak)} rule out only "
               "what is inside a hull" if weak else "") + ")")


def _cross_checked(ctx: _Context, i: int, text: str, checks: list[dict],
                   first=None, windows=None) -> CertifyOutcome:
    """``text``, a would-be certificate on segment ``i``, after the cross-check, a second
    search the first did not do:

    * the targets (contact pair and sign) the first search (``first``, a
      :class:`free_angle.FreeFollow`; None: every target) ruled out only by the inverse
      kinematics not converging, searched again with bins of :data:`CHECK_STEP_DEG`,
      :data:`CHECK_RESTARTS` restarts and another seed (a target the bounds ruled out is
      ruled out at any finer bin too: the bound of a sub-bin is only tighter);
    * other contact pairs: each cell's pair moved by a quarter cell along both face axes
      (:func:`_shifted_pairs`), followed like the first search (another seed);
    * ``windows`` (the :class:`angle_windows.WindowFollow` of the first search, which held
      the angle fixed in windows for what its free follow left, and ruled every window out
      by the bounds: a window the inverse kinematics alone failed is undecided and makes
      no certificate): what each of the two searches above leaves is held to windows too
      (:data:`CHECK_FINE_DEG` after the dense bins), confirming only when those windows
      too are every one ruled out by the bounds;

    then the angles the dense search's solutions took tried fixed
    (:func:`free_angle.free_angle_leads`, the check of :func:`reach.follow_grasps` with its
    own seeds), or the windows' angles (:func:`angle_windows.window_grasps`). A grasp
    found: not certified, the grasp a lead. A near miss, or a moved pair left: not
    certified (undecided). Nothing: certified, the text saying so."""
    from ..grasps.free_angle import free_angle_leads
    from ..grasps.grasp_poses import grasp_from_pose

    st = ctx.stages
    t0 = time.perf_counter()
    if first is None:
        redo = ctx.cells(i)
    else:
        by_bounds = (first.by_bounds if first.by_bounds is not None
                     else np.zeros(len(first.cells), dtype=bool))
        redo = np.unique(first.cells[~first.alive & ~by_bounds])
    follow = (ctx.follow(i, CHECK_STEP_DEG, CHECK_RESTARTS, seed=7, cells=redo) if len(redo)
              else None)
    checks.append(_record("cross-check", i, follow, CHECK_STEP_DEG, CHECK_RESTARTS, t0))
    dense_win = None
    if windows is not None and follow is not None and follow.alive.any():
        t0 = time.perf_counter()
        dense_win = ctx.windows(i, follow, CHECK_WINDOW_RESTARTS, seed=7)
        checks.append(_window_record("cross-check windows", i, dense_win, t0))
    t0 = time.perf_counter()
    moved, pairs = ctx.follow_shifted(i, CERT_RESTARTS, seed=11)
    checks.append(dict(_record("other pairs", i, moved, STEP_DEG, CERT_RESTARTS, t0),
                       contact_pairs=len(pairs.axis)))
    moved_win = None
    if windows is not None and moved is not None and moved.alive.any():
        t0 = time.perf_counter()
        moved_win = ctx.windows(i, moved, CHECK_WINDOW_RESTARTS, seed=11, candidates=pairs,
                                budget=MOVED_BUDGET)
        checks.append(_window_record("other pairs windows", i, moved_win, t0))
    # windows decide a target only when the bounds rule out every window of it
    dense_left = follow is not None and (follow.alive.any() if dense_win is None
                                         else not dense_win.proven)
    moved_left = moved is not None and (moved.alive.any() if moved_win is None
                                        else not moved_win.proven)
    if not dense_left and not moved_left:
        n_ik = 0 if follow is None else len(follow.cells)
        held = ("" if windows is None else
                f"; what these left held fixed in windows too, each ruled out by the bounds "
                f"(down to {CHECK_FINE_DEG[-1]:g} and {FINE_DEG[-1]:g} deg, "
                f"{CHECK_WINDOW_RESTARTS} restarts)")
        what = (f"; cross-checked by a second search that found none either: the {n_ik} "
                f"contact pairs and signs only the inverse kinematics had ruled out again "
                f"({CHECK_STEP_DEG:g} deg bins, {CHECK_RESTARTS} restarts, another seed), and "
                f"{len(pairs.axis)} other contact pairs (each cell's moved by a quarter cell "
                f"along both face axes; {STEP_DEG:g} deg bins, {CERT_RESTARTS} restarts, "
                f"another seed){held}")
        return CertifyOutcome(text + what, check=_check_report(checks))
    grasps = []
    if dense_left and dense_win is not None:
        grasps = _window_leads(ctx, i, follow, dense_win, checks)
        why = (f"the would-be certificate on segment {i} was not confirmed: the cross-check's "
               f"windows left {int(dense_win.left.sum())} contact pairs and signs passing "
               f"every sample ({int(dense_win.exact.sum())} converged at every sample in a "
               f"{dense_win.finest.step_deg if dense_win.finest else 0:g} deg window) and "
               f"{int((dense_win.undecided & ~dense_win.left).sum())} undecided (windows "
               f"failed by the inverse kinematics alone)"
               + (f"; {len(grasps)} grasps at one fixed angle follow the segment pointwise "
                  f"(e.g. contact pair {grasps[0].cand_index})" if grasps else ""))
    elif dense_left:
        t0 = time.perf_counter()
        exact_cells = np.unique(follow.cells[follow.exact])
        leads = free_angle_leads(ctx.robot, st.segments, (i,), st.candidates, exact_cells,
                                 st.obj.box.extents, ctx.table, ctx.margin, want=8,
                                 restarts=CHECK_RESTARTS, step_deg=CHECK_STEP_DEG, seed=7,
                                 obstacles=ctx.obstacles)
        checks.append({"search": "leads", "segment": int(i), "step_deg": CHECK_STEP_DEG,
                       "contact_pairs": int(leads.cells_searched), "solves": int(leads.solves),
                       "found": len(leads.cells), "time_s": round(time.perf_counter() - t0, 3)})
        grasps = [grasp_from_pose(st.candidates, int(c), M, st.obj.box.extents, 0.0, 0.1,
                                  float(a))
                  for M, c, a in zip(leads.objMtcp, leads.cells, leads.angles)]
        if grasps:
            why = (f"the would-be certificate on segment {i} was refuted by the cross-check: "
                   f"{len(grasps)} grasps at one approach angle each follow the segment "
                   f"pointwise (e.g. contact pair {int(leads.cells[0])} at "
                   f"{np.degrees(leads.angles[0]):.0f} deg)")
        else:
            why = (f"the would-be certificate on segment {i} was not confirmed: the cross-check "
                   f"left {int(follow.alive.sum())} contact pairs and signs reachable or nearly "
                   f"reachable at every sample ({int(follow.exact.sum())} converged), though "
                   f"none at one fixed angle it tried")
    else:
        n_left = int(moved.alive.sum() if moved_win is None else
                     (moved_win.left | (moved_win.undecided if moved_win.undecided is not None
                                        else False)).sum())
        how = ("" if moved_win is None else
               f", with the angle held fixed in windows down to "
               f"{moved_win.finest.step_deg if moved_win.finest else 0:g} deg")
        # the moved pairs that follow are grasps of their cells the grid's centres missed:
        # leads for the planner, as the dense search's are
        if moved_win is not None:
            grasps = _window_leads(ctx, i, moved, moved_win, checks, candidates=pairs)
        elif moved.exact.any():
            grasps = _pair_leads(ctx, i, pairs, np.unique(moved.cells[moved.exact]), checks)
        why = (f"the would-be certificate on segment {i} was not confirmed: of the "
               f"{len(pairs.axis)} contact pairs moved by a quarter cell from the cells "
               f"searched, {n_left} (with a sign) stay reachable or nearly "
               f"reachable at every sample{how} (or undecided there: a window the inverse "
               f"kinematics alone failed)"
               + (f"; {len(grasps)} grasps at one fixed angle on them follow the segment "
                  f"pointwise (e.g. in cell {grasps[0].cand_index})" if grasps else ""))
    return CertifyOutcome(None, why, {i: grasps} if grasps else {}, _check_report(checks))


def graspability_certificate(stages, ctx: _Context | None = None) -> str | None:
    """A segment none of whose useful cells can be held where a grasp could begin.

    A cell is useful for segment i when its metric is positive: the grasp resists the
    task's wrench (the grasping region, ``eta_n >= thresholds.eta``, is a choice among
    those, and a segment whose region cannot be held is executed with other useful
    cells: :func:`regions.holdable_regions`). The grasp that serves segment i is closed
    at the start of some segment j <= i (where its group begins). A cell that at every
    such start pose is wider than the opening, or at every approach angle about its
    closing line, with either closing sign, has a vertex of the hand's, fingers' or last
    link's collision meshes inside the object's box or within the clearance margin of the
    collision scene's table box (:func:`free_angle.holdable_cells`: bins of
    :data:`free_angle.STEP_DEG`, each ruled out only as a whole), cannot serve segment i.
    When that holds for every useful cell of some segment, no grasp can do the task. The
    chain and partition checks below use the useful cells in the same way. (No
    finger-depth rule: the bounding-box depth of :mod:`..grasps.approach_geometry` is the
    planner's preference, not a necessary condition; issue 26.)
    """
    from ..grasps.free_angle import holdable_cells
    from ..metric.partition import minimal_partition

    ctx = _context(stages) if ctx is None else ctx
    grip = stages.plan.robot.gripper
    starts = np.stack([s.start_pose for s in stages.segments])
    useful = positive_cells(stages.metric.eta, stages.candidates.supported)
    cols = np.flatnonzero(useful.any(axis=0))
    ok = np.zeros(useful.shape, dtype=bool)
    ok[:, cols] = holdable_cells(stages.candidates, cols, stages.obj.box.extents, ctx.robot,
                                 starts, ctx.table, ctx.margin, grip.max_opening, STEP_DEG,
                                 palm=ctx.palm(cols))
    how = (f"wider than {grip.max_opening * 100:.0f} cm, or at every approach angle about its "
           f"closing line, in both closing directions ({STEP_DEG:g} deg bins, each ruled out as "
           f"a whole), puts a vertex of the hand, finger or last-link collision meshes inside "
           f"the object's box or within {ctx.margin * 1e3:.0f} mm of the collision scene's "
           f"table box")
    ever = np.logical_or.accumulate(ok, axis=0)  # held at some start pose j <= i
    for i, seg in enumerate(stages.segments):
        region = useful[i]
        if region.any() and not (region & ever[i]).any():
            return (f"segment {i} ({seg.kind}): none of the {int(region.sum())} cells whose "
                    f"metric is positive (that resist the task at all) can be held at the "
                    f"start pose of any segment 0..{i}: each is {how}")
    # Where the object can be neither let go nor put down (tilted on an edge, or tilted in
    # the air), one grasp must hold it across the boundary: the segments on both sides
    # form a chain that one grasp serves, so their regions must share a cell.
    from ..metric.regions import group_cells

    ext, table = stages.obj.box.extents, stages.obj.table_height
    chain = [0]
    for b in range(len(stages.segments) - 1):
        M = stages.segments[b].end_pose
        tilted = float(np.arccos(np.clip(np.max(np.abs(M[2, :3])), -1.0, 1.0))) > np.radians(3.0)
        if rest_problem(M, ext, table) is not None and tilted:
            chain.append(b + 1)
            if not group_cells(useful, tuple(chain)).any():
                return (f"after segment {b} the object is tilted ({rest_problem(M, ext, table)}): it "
                        f"can be neither let go nor put down on a face, so one grasp must hold it "
                        f"through segments {chain}, but no cell has a positive metric in all of "
                        f"them")
        else:
            chain = [b + 1]
    # Every partition into groups, each closing its grasp at its first segment's start on
    # a cell common to all its regions that can be held there (any gamma > 0).
    phys = minimal_partition(useful, GAMMA_ANY, start_mask=ok)
    if not phys.feasible:
        return (f"no partition of the segments into groups that share a cell of positive "
                f"metric that can be held at the group's first start pose (a cell cannot "
                f"when it is {how}; any gamma > 0): {phys.reason}")
    return None
