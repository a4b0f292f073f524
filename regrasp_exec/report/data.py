"""The report's data: ``report.json`` and the arrays of the pictures, from a run's stages.

:mod:`report` writes the files (with :mod:`report_plots`, :mod:`report_pool` and
:mod:`report_render`); this module only decides what a run reports: per segment its
screw and region, the partition (as the paper defines it, and as the robot can grasp
it), the grasps, the motion and the timings (:func:`build_report`), the arrays the
pictures draw (:class:`RunArtifacts`, :func:`build_artifacts`), and how ``report.json``
stays strictly JSON (:func:`json_safe`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..timing.phases import r_

__all__ = ["RunArtifacts", "build_artifacts", "build_report", "grasp_choice", "json_safe",
           "segment_entry"]


@dataclass(frozen=True, eq=False)
class RunArtifacts:
    """Everything the report plots and the 3D scene need, as plain arrays.

    Attributes:
        plan_name: Name of the plan.
        points_body: (P,3) object cloud in the object's body (box) frame (m).
        extents: (3,) box extents (m); the box is centred at the body origin.
        object_poses: (S+1,4,4) world poses g1..g_{S+1} of the body frame.
        table_height: Height of the table plane (m).
        segment_kinds: (S,) ``'pivot'``, ``'slide'``, ...
        contacts_body: (N,2,3) candidate contact pairs, body frame (m).
        axis: (N,) closing-axis index of each candidate (0, 1, 2).
        cell: (N,2) int in-face cell indices along the two other axes (increasing axis order).
        grid_shape: Closing axis -> (cells along the first in-face axis, along the second).
        supported: (N,) bool, the cloud supports the candidate.
        eta: (S,N) raw metric (nan unsupported, -inf infeasible).
        eta_n: (S,N) normalized metric (nan where not feasible or not supported).
        regions: (S,N) bool grasping regions.
        groups: The partition, 0-based segment indices per grasp.
        intersections: (G,N) bool, the intersection of each group's regions.
        grasp_poses: Per group: world TCP pose (4x4) at the group's start pose, or None.
        grasp_widths: Per group: finger opening at the grasp (m), or None.
        trajectory: None without motion; else a dict with ``t`` (T,) s, ``q`` (T,7) rad,
            ``gripper`` (T,) finger opening (m), ``phase`` (T,) int index into
            ``phase_names``, ``object_pose`` (T,4,4), ``phase_names`` list[str],
            ``q_min``/``q_max``/``v_max`` (7,).
        robot_spec: The :class:`regrasp_exec.plan.parse.RobotSpec` (to load the Panda meshes), None
            without motion.
        oMbase: (4,4) robot base placement in the world, None without motion.
    """

    plan_name: str
    points_body: np.ndarray
    extents: np.ndarray
    object_poses: np.ndarray
    table_height: float
    segment_kinds: tuple[str, ...]
    contacts_body: np.ndarray
    axis: np.ndarray
    cell: np.ndarray
    grid_shape: dict[int, tuple[int, int]]
    supported: np.ndarray
    eta: np.ndarray
    eta_n: np.ndarray
    regions: np.ndarray
    groups: tuple[tuple[int, ...], ...]
    intersections: np.ndarray
    grasp_poses: tuple[np.ndarray | None, ...]
    grasp_widths: tuple[float | None, ...]
    trajectory: dict | None = None
    robot_spec: object | None = None
    oMbase: np.ndarray | None = None
    #: the grasp poses are those the motion executed (False: the best-ranked candidates of
    #: the partition's groups, the motion having split or put down some of them, or failed)
    grasps_executed: bool = True
    #: the cell's obstacles, each ``{"index", "kind", "oMo" (4,4), "size", "vertices" (V,3)
    #: and "faces" (F,3) in its frame (mesh and hull; else None), "source"}``
    obstacles: tuple = ()

    @property
    def n_segments(self) -> int:
        """Number of segments S."""
        return len(self.segment_kinds)

    def group_of(self, segment: int) -> int | None:
        """Index of the group holding ``segment``, or None."""
        for g, members in enumerate(self.groups):
            if segment in members:
                return g
        return None

    def face_axes(self, closing_axis: int) -> tuple[int, int]:
        """The two in-face axes (increasing order) of the grip faces closing along ``closing_axis``."""
        b, c = (a for a in range(3) if a != closing_axis)
        return b, c

    def cell_size(self, closing_axis: int) -> tuple[float, float]:
        """Cell sizes (m) along the two in-face axes of the grip faces of ``closing_axis``."""
        b, c = self.face_axes(closing_axis)
        nb, nc = self.grid_shape[closing_axis]
        return float(self.extents[b]) / nb, float(self.extents[c]) / nc

    def grasp_cell(self, group: int) -> tuple[int, tuple[float, float]] | None:
        """Closing axis and in-face body coordinates (m) of the chosen grasp of ``group``.

        Derived from the TCP pose: its y axis is the closing direction, its origin
        lies between the two contacts. None when the group has no grasp.
        """
        oMtcp = self.grasp_poses[group] if group < len(self.grasp_poses) else None
        if oMtcp is None or not self.groups[group]:
            return None
        oMobj = self.object_poses[self.groups[group][0]]
        objMtcp = np.linalg.solve(oMobj, np.asarray(oMtcp, dtype=float))
        a = int(np.argmax(np.abs(objMtcp[:3, 1])))
        b, c = self.face_axes(a)
        return a, (float(objMtcp[b, 3]), float(objMtcp[c, 3]))


# --------------------------------------------------------------------- JSON


def json_safe(obj: Any) -> Any:
    """A strictly JSON-serializable copy of ``obj``.

    numpy arrays and scalars become lists and Python numbers, tuples and sets lists,
    paths strings, dataclasses dicts, dict keys strings; NaN becomes ``None`` (``null``)
    and +inf / -inf the strings ``"inf"`` / ``"-inf"``.
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        if math.isnan(x):
            return None
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return x
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        return [json_safe(v) for v in obj]
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return json_safe({f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)})
    return str(obj)


# ------------------------------------------------------------- from stages


def _screw_dict(s) -> dict:
    return {
        "axis": r_(s.axis),
        "point": r_(s.point),
        "pitch": "inf" if np.isinf(s.pitch) else r_(s.pitch),
        "angle": r_(s.angle),
        "distance": r_(s.distance),
    }


def segment_entry(s) -> dict:
    """A segment's kind, key path, screw and end poses as report.json gives them."""
    return {"kind": s.kind, "key_path": s.key_path, "screw": _screw_dict(s.screw),
            "start_pose": r_(s.start_pose), "end_pose": r_(s.end_pose)}


def build_report(stages, motion, options, timings: dict, feasible: bool,
                 certificate: str | None = None) -> dict:
    """The ``report.json`` content of a run (DESIGN.md, outputs).

    ``certificate``: for an infeasible run, the text of the check that shows the task
    itself cannot be done (``certified: true``); None when the planner gave up without
    such evidence (``certified: false``). Feasible runs have ``certified: null``.
    """
    plan, part, segs, cands = stages.plan, stages.partition, stages.segments, stages.candidates
    ex = stages.executed
    segments = []
    for i, s in enumerate(segs):
        eta = stages.metric.eta[i]
        segments.append(
            {
                **segment_entry(s),
                "candidates": int(np.count_nonzero(cands.supported)),
                "feasible_candidates": int(np.count_nonzero(np.isfinite(eta))),
                "region_size": int(np.count_nonzero(stages.regions[i])),
                # the cells the robot may use (differs where no cell of the region can be held)
                "region_executed_size": int(np.count_nonzero(
                    (stages.regions if stages.regions_executed is None
                     else stages.regions_executed)[i])),
                "eta_range": r_([np.nanmax(np.where(np.isfinite(eta), eta, np.nan))
                                 if np.isfinite(eta).any() else None,
                                 np.nanmin(np.where(np.isfinite(eta), eta, np.nan))
                                 if np.isfinite(eta).any() else None][::-1]),
            }
        )
    groups, chosen, executed = grasp_choice(stages, motion)
    grasps = [_grasp_entry(segs, group, cand, len(opts), executed)
              for group, cand, opts in zip(groups, chosen, stages.grasps)]
    report = {
        "plan": plan.name,
        "plan_file": str(plan.path),
        "feasible": feasible,
        "reason": None if part.feasible else part.reason,
        "alpha": int(part.alpha) if part.feasible else None,
        "regrasps": int(part.alpha) - 1 if part.feasible else None,
        "table_height": r_(stages.obj.table_height),
        "object": {
            "source": stages.obj.source,
            "points": int(len(stages.obj.points_world)),
            "box_extents": r_(stages.obj.box.extents),
            "box_pose": r_(stages.obj.box.oMb),
            "mass": plan.object.mass,
            "segmentation": stages.obj.segmentation,  # point_cloud / scene counts, or None
        },
        "thresholds": {"eta": plan.thresholds.eta, "gamma": plan.thresholds.gamma},
        "partition": [list(g) for g in part.groups] if part.feasible else [],
        "gamma": [r_(list(g), 4) for g in part.gammas] if part.feasible else [],
        "partition_choice": (
            "max-min gamma among minimum-alpha partitions (differs from the greedy one "
            f"{[list(g) for g in part.greedy_groups]})" if part.feasible and part.maxmin
            else "greedy (Algorithm 1); it already maximizes the smallest gamma"
        ),
        "alpha_executed": int(ex.alpha) if ex.feasible else None,
        "partition_executed": [list(g) for g in ex.groups] if ex.feasible else [],
        "gamma_executed": [r_(list(g), 4) for g in ex.gammas] if ex.feasible else [],
        "partition_difference": stages.partition_difference,
        "segments": segments,
        "grasps": grasps,
        "metric_solver": stages.metric.solver,
        "certified": None if feasible else certificate is not None,
        "certificate": None if feasible else certificate,
        "motion": motion.to_report() if motion is not None else None,
        "timings_s": {k: round(v, 4) for k, v in timings.items()},
    }
    if motion is not None and not motion.feasible:
        if report["reason"] is None:
            report["reason"] = motion.reason
        if report["motion"]["failure"] is not None:
            report["motion"]["failure"]["certified"] = certificate is not None
            report["motion"]["failure"]["certificate"] = certificate
    return report


def grasp_choice(stages, motion):
    """Per partition group, the grasp to report: the one the robot used when the motion
    executed the partition as it is, else the best-ranked candidate (and False)."""
    part = stages.executed if stages.executed.feasible else stages.partition
    groups = [tuple(g) for g in part.groups] if part.feasible else []
    if motion is not None and motion.feasible and tuple(motion.groups) == tuple(groups):
        return groups, list(motion.chosen_grasps), True
    return groups, [opts[0] if opts else None for opts in stages.grasps], False


def _grasp_entry(segs, group, cand, n_options: int, executed: bool) -> dict:
    if cand is None:
        return {"segments": list(group), "contacts": None, "ee_pose": None, "width": None,
                "options": n_options, "executed": False}
    oMobj = segs[group[0]].start_pose
    contacts = (oMobj[:3, :3] @ cand.contacts_body.T).T + oMobj[:3, 3]
    return {
        "segments": list(group),
        "contacts": r_(contacts),
        "ee_pose": r_(oMobj @ cand.objMtcp),
        "width": r_(cand.width),
        "options": n_options,
        "executed": executed,
    }


def build_artifacts(stages, motion):
    """The arrays the human report and the 3-D views draw (:class:`RunArtifacts`)."""
    cands, segs = stages.candidates, stages.segments
    part = stages.executed if stages.executed.feasible else stages.partition
    poses = np.array([s.start_pose for s in segs] + [segs[-1].end_pose])
    groups, chosen, executed = grasp_choice(stages, motion)
    grasp_poses = [segs[g[0]].start_pose @ c.objMtcp if c is not None else None
                   for g, c in zip(groups, chosen)]
    widths = [c.width if c is not None else None for g, c in zip(groups, chosen)]
    traj = None
    robot_spec = oMbase = None
    if motion is not None:
        robot_spec = stages.plan.robot
        oMbase = stages.plan.robot_base.matrix()
        if motion.trajectory is not None:
            traj = dict(motion.trajectory)
            traj["phase_names"] = [p.name for p in motion.phases]
            traj["q_min"] = np.array(robot_spec.q_min)
            traj["q_max"] = np.array(robot_spec.q_max)
            traj["v_max"] = np.array(robot_spec.v_max)
    n_inter = part.intersections if part.feasible else np.zeros((0, len(cands.supported)), bool)
    return RunArtifacts(
        plan_name=stages.plan.name,
        points_body=stages.obj.points_body,
        extents=np.asarray(stages.obj.box.extents),
        object_poses=poses,
        table_height=float(stages.obj.table_height),
        segment_kinds=tuple(s.kind for s in segs),
        contacts_body=cands.contacts_body,
        axis=cands.axis,
        cell=cands.cell,
        grid_shape=dict(cands.shape),
        supported=cands.supported,
        eta=stages.metric.eta,
        eta_n=stages.eta_n,
        regions=stages.regions,
        groups=tuple(tuple(g) for g in part.groups) if part.feasible else (),
        intersections=np.asarray(n_inter),
        grasp_poses=tuple(grasp_poses),
        grasp_widths=tuple(widths),
        trajectory=traj,
        robot_spec=robot_spec,
        oMbase=oMbase,
        grasps_executed=bool(executed),
        obstacles=tuple(
            {"index": ob.index, "kind": ob.kind, "oMo": np.asarray(ob.oMo), "size": ob.size,
             "vertices": ob.vertices if ob.faces is not None else None, "faces": ob.faces,
             "source": ob.source} for ob in getattr(stages, "obstacles", ())),
    )
