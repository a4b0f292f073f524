"""The report's data: ``report.json`` and the arrays of the pictures, from a run's stages.

:mod:`report` renders (Markdown, HTML, PNGs); this module only decides what a run
reports: per segment its screw and region, the partition (as the paper defines it,
and as the robot can grasp it), the grasps, the motion and the timings.
"""

from __future__ import annotations

import numpy as np

from .phases import r_

__all__ = ["build_artifacts", "build_report", "grasp_choice", "segment_entry"]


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
    """The arrays the human report and the 3-D views draw (:class:`report.RunArtifacts`)."""
    from .report import RunArtifacts

    cands, segs = stages.candidates, stages.segments
    part = stages.executed if stages.executed.feasible else stages.partition
    poses = np.array([s.start_pose for s in segs] + [segs[-1].end_pose])
    groups, chosen, _ = grasp_choice(stages, motion)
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
    )
