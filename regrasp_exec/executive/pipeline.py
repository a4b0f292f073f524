"""The run: a plan through the grasp stages, the motion and the report, to its output files.

``run_plan`` calls the stages in the order of DESIGN.md section 2 (:func:`.grasp_stages.grasp_stages`:
geometry, metric, partition, grasp poses), then :func:`plan_motion` (the motion planner of
:mod:`.planner`) and the report; :func:`write_outputs` writes what the run produced.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np

from ..exceptions import InputError
from ..plan.parse import Plan, load_plan
from .grasp_stages import cell_obstacles, grasp_stages, metric_params, object_geometry
from .options import METRIC_SOLVERS, RunOptions, RunResult, Stages
from .planner import _MotionPlanner

logger = logging.getLogger(__name__)

__all__ = ["RunOptions", "RunResult", "run_plan", "check_plan", "write_outputs", "dump_metric", "plan_motion"]


def _as_plan(plan: Plan | str | Path) -> Plan:
    return plan if isinstance(plan, Plan) else load_plan(plan)


def check_plan(plan: Plan | str | Path) -> Plan:
    """Validate a plan, including what needs its geometry (object size, motions into the table).

    Raises:
        InputError: With the file, key path and what is expected.
    """
    plan = _as_plan(plan)
    obj, segments = object_geometry(plan)
    cell_obstacles(plan, obj)
    from ..metric.grasp_metric import make_candidates

    make_candidates(
        obj.box.extents, obj.points_body, plan.robot.gripper.max_opening, plan.grid,
        file=str(plan.path), key_path="object",
    )
    return plan


def run_plan(plan: Plan | str | Path, options: RunOptions | None = None,
             early_figures: bool = False) -> RunResult:
    """Run the whole pipeline on a plan.

    Args:
        plan: A :class:`Plan` or the path of a plan YAML file.
        options: What to compute (default: everything, fast metric).
        early_figures: Draw the report's metric figures in a forked child where a grasp try
            of the motion runs alone (a core is idle there; ``options.workers`` >= 2):
            ``result.early_figures``, which :func:`write_outputs` writes instead of drawing
            them again (when the run's metric and regions are the ones drawn).

    Returns:
        The run's result; ``result.feasible`` says whether the task can be done.

    Raises:
        InputError: Bad input (exit code 2 at the CLI).
    """
    options = options or RunOptions()
    if options.metric_solver not in METRIC_SOLVERS:
        raise InputError("--metric-solver", "", f"one of {', '.join(METRIC_SOLVERS)}",
                         options.metric_solver)
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    plan = _as_plan(plan)
    timings["load"] = time.perf_counter() - t0
    stages = grasp_stages(plan, options, timings)
    early = _early_figures(stages) if early_figures and options.workers > 1 else None

    motion = None
    searches: list[dict] = []  # the planner's searches of the approach angle as a continuum
    certificate = None
    sweep = None
    if stages.obstacles:
        # the plan's own object motion into an obstacle: impossible whatever the robot does
        t0 = time.perf_counter()
        sweep = object_sweep(stages)
        timings["object_sweep"] = time.perf_counter() - t0
        if sweep is not None:
            certificate = sweep.text
    tried: dict = {}  # the failed grasp tries of every plan of this run, by their inputs
    if options.motion and stages.partition.feasible and sweep is None:
        t0 = time.perf_counter()
        motion = plan_motion(stages, options, searches=searches, failed_tries=tried,
                             idle=early[0] if early is not None else None)
        # no cell of a failed segment's region follows it: cells of lower positive metric
        # that do, once more (executive/widen.py); at most once per segment
        for _ in stages.segments:
            if motion.feasible:
                break
            from .widen import widened

            wide = widened(stages, motion)
            if wide is None:
                break
            stages, motion = wide, plan_motion(wide, options, searches=searches,
                                               failed_tries=tried)
        timings["motion"] = time.perf_counter() - t0
        if not motion.feasible:
            # once more, the follower tries' angle search also on the cells of positive
            # metric outside the regions (after the widening: it may find a partition
            # with fewer regrasps, which this search would pre-empt)
            t0 = time.perf_counter()
            motion = plan_motion(stages, options, searches=searches, beyond_regions=True,
                                 failed_tries=tried)
            timings["motion_beyond_regions"] = time.perf_counter() - t0
    outcome = None
    if options.motion and sweep is None and (not stages.partition.feasible
                                             or not motion.feasible):
        t0 = time.perf_counter()
        from ..motion.certificates import certify_run

        outcome = certify_run(stages, motion)
        timings["certify"] = time.perf_counter() - t0
        if outcome.leads and motion is not None:
            # the cross-check found grasps that follow a segment pointwise: the planner
            # missed them, so it plans once more with them as leads
            t0 = time.perf_counter()
            motion = plan_motion(stages, options, leads=outcome.leads, searches=searches,
                                 beyond_regions=True, failed_tries=tried)
            timings["motion_leads"] = time.perf_counter() - t0
        certificate = outcome.text
    timings["total"] = time.perf_counter() - t_start

    from ..report.data import build_artifacts, build_report

    feasible = (bool(stages.partition.feasible) and (motion is None or motion.feasible)
                and sweep is None)
    report = build_report(stages, motion, options, timings, feasible, certificate)
    if outcome is not None:
        report["certificate_check"] = dict(outcome.check or {}, not_certified=outcome.not_certified,
                                           leads={str(i): len(g) for i, g in outcome.leads.items()})
    if searches:
        report["free_angle_searches"] = searches
    if sweep is not None and report.get("reason") is None:
        report["reason"] = sweep.text
    t0 = time.perf_counter()
    report["scene"] = scene_report(stages, motion)
    for ph, c in zip((report.get("motion") or {}).get("phases", ()),
                     report["scene"].get("per_phase", ())):
        ph["obstacle_clearance"] = c
    if stages.obstacles:
        report["timings_s"]["obstacle_clearance"] = round(time.perf_counter() - t0, 4)
    artifacts = build_artifacts(stages, motion)
    trajectory = motion.trajectory if motion is not None and motion.feasible else None
    figures = None
    if early is not None:
        from ..report.plots import same_metric_figure

        job, drawn = early
        ok, pngs = job.result()
        if ok and all(same_metric_figure(drawn, artifacts, s) for s in range(len(pngs))):
            figures = {f"metric_seg{s}.png": png for s, png in enumerate(pngs)}
    return RunResult(plan, report, artifacts, feasible, trajectory, stages, timings, figures)


def _early_figures(stages: Stages):
    """``(OnIdle job, the artifacts it draws)``: the report's metric figures of the grasp
    stages (PNG bytes per segment), drawn in a child once a core is idle."""
    from ..report.data import build_artifacts
    from ..report.plots import plot_segment_metric
    from .forked import OnIdle, can_fork

    if not can_fork():
        return None
    art = build_artifacts(stages, None)
    return OnIdle(lambda: [plot_segment_metric(art, s, None) for s in range(art.n_segments)]), art


def scene_report(stages: Stages, motion) -> dict:
    """``report.json`` ``scene``: the obstacles (kind, pose, size, source) and, with a
    feasible motion, the smallest distance of the robot and the object to any of them
    (also per phase, ``motion.phases[k].obstacle_clearance``)."""
    from ..perception.obstacles import obstacle_entry

    out = {"obstacles": [obstacle_entry(ob) for ob in stages.obstacles],
           "clutter": stages.plan.object.clutter if stages.plan.object.shape == "cloud"
           else None, "min_clearance": None,
           "removed": [dict(r) for r in getattr(stages, "obstacles_removed", ())]}
    if not stages.obstacles or motion is None or not motion.feasible:
        return out
    from ..collision.clearance import CLEARANCE_STRIDE, obstacle_clearances
    from ..collision.collision_scene import build_scene
    from ..kinematics.robots import load_robot
    from ..plan.screws import box_vertices

    plan = stages.plan
    robot = load_robot(plan.robot, plan.robot_base.matrix())
    scene = build_scene(robot, stages.obj.table_height,
                        box_vertices(np.eye(4), stages.obj.box.extents),
                        obstacles=stages.obstacles)
    per_phase, per_obstacle = obstacle_clearances(scene, motion.trajectory, len(motion.phases))
    out["per_phase"] = per_phase
    out["per_obstacle"] = per_obstacle
    known = [c for c in per_phase if c is not None]
    if known:
        out["min_clearance"] = min(known, key=lambda c: c["distance"])
    out["clearance_note"] = (f"signed distance (m) at every {CLEARANCE_STRIDE}th trajectory "
                             "sample of each phase and its last, robot links (the base "
                             "excepted) and the object")
    return out


def object_sweep(stages: Stages):
    """:func:`collision.object_sweep.object_sweep_hit` of the plan's segments (a box object
    is its box, any other its points)."""
    from ..collision.object_sweep import object_sweep_hit

    return object_sweep_hit(stages.segments, stages.obj.box.extents, stages.obstacles,
                            box_object=stages.plan.object.shape == "box",
                            points_body=stages.obj.points_body)


def write_outputs(result: RunResult, out_dir: str | Path, human: bool = True) -> dict[str, Path]:
    """Write report.json, the human report (Markdown, HTML, PNGs) and trajectory.npz into ``out_dir``.

    Args:
        result: The run.
        out_dir: Output folder (created).
        human: Write the human report; False: report.json and trajectory.npz only (no
            plot is drawn), and the human report of an earlier run in ``out_dir`` is
            removed (it would not describe this one).
    """
    from ..report.write import HUMAN_FILES, write_json, write_reports
    from .forked import Forked, can_fork

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if human:
        # the joint plots drawn in a forked child meanwhile: the planner's cores are free now
        paths = write_reports(out, result.report, result.artifacts,
                              fork=Forked if can_fork() else None,
                              prerendered=result.early_figures)
    else:
        paths = {"json": write_json(out, result.report)}
        for pattern in HUMAN_FILES:
            for stale in out.glob(pattern):
                stale.unlink()
    traj_path = out / "trajectory.npz"
    if result.trajectory is not None:
        keys = ("t", "q", "gripper", "phase", "object_pose")
        np.savez_compressed(traj_path, **{k: result.trajectory[k] for k in keys})
        paths["trajectory"] = traj_path
    elif traj_path.exists():
        traj_path.unlink()  # a stale trajectory of an earlier feasible run must not survive
    return paths


def plan_motion(stages: Stages, options: RunOptions, leads: dict | None = None,
                searches: list | None = None, beyond_regions: bool = False,
                failed_tries: dict | None = None, idle=None):
    """Plan the robot motion of every grasp group (DESIGN.md section 6).

    ``leads``: segment -> grasps that follow it pointwise (the certificate check's), tried
    among a group's followers; ``searches`` (a list) gets the record of every search of the
    approach angle as a continuum the planner made (:meth:`tries._Tries._free_angle_tries`);
    ``beyond_regions``: that search also on the cells of positive metric outside the
    regions when the group's own give too few grasps; ``failed_tries`` (a dict): the grasp
    tries that failed, by their inputs, shared with the other plans of the run
    (:meth:`attempt._Attempts.try_grasp`: they are not made again); ``idle``: a
    :class:`forked.OnIdle` started where a try runs alone.
    """
    planner = _MotionPlanner(stages, options, leads, beyond_regions, failed_tries, idle)
    out = planner.run()
    if searches is not None:
        searches.extend(planner.free_angle_searches)
    return out


def dump_metric(result: RunResult, path: str | Path, options: RunOptions | None = None) -> Path:
    """Write the metric's inputs and raw eta per segment (DESIGN.md section 7, ``--dump-metric``),
    with the parameters the run's metric used (``options.hand_metric``: the hand's pads)."""
    from ..metric.grasp_metric import dump_metric as _dump

    st = result.stages
    params = metric_params(st.plan, options or RunOptions())
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _dump(path, st.candidates, st.obj, st.segments, params, st.metric)
    return path
