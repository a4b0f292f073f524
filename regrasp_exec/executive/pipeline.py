"""The run: a plan through the grasp stages, the motion and the report, to its output files.

``run_plan`` calls the stages in the order of DESIGN.md section 2 (:func:`_grasp_stages`:
geometry, metric, partition, grasp poses), then :func:`plan_motion` (the motion planner of
:mod:`.planner`) and the report; :func:`write_outputs` writes what the run produced.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..exceptions import InputError
from ..plan import Plan, load_plan
from .planner import _MotionPlanner

logger = logging.getLogger(__name__)

__all__ = ["RunOptions", "RunResult", "run_plan", "check_plan", "write_outputs", "dump_metric", "plan_motion"]

METRIC_SOLVERS = ("fast", "ipopt", "cvxpy")


@dataclass(frozen=True)
class RunOptions:
    """What a run computes.

    Attributes:
        motion: Plan the robot motion (IK, collision, timing) after the partition.
        metric_solver: ``fast`` (default), ``ipopt`` (CasADi reference) or ``cvxpy``.
        max_grasp_tries: Grasps tried per group (each candidate and its flipped twin count
            as two) before the group is split.
        grasp_choices: Feasible grasps compared per group: the one whose motion (transit
            to it, approach, carry and the retreat timed alone) is fastest is kept.
        choice_tries: Most further grasps tried, after the first feasible one, to find
            the other choices.
        last_grasp_choices, last_choice_tries: The same for the last group, whose choice
            no later group depends on (the fastest of more choices is then the fastest).
        workers: Processes that try a group's grasps (1: one after the other; 2: the next
            try is computed in a forked child meanwhile, see :mod:`.forked`). The motion
            is the same for any number.
        relax: Relax each grasp's joint path (approach, carry, retreat) along the arm's
            self-motion toward the shortest one (:mod:`regrasp_exec.relax`) and plan that
            first: faster carries (the 48-trial sweep's median task 5.38 -> 5.18 s), but in
            MuJoCo the faster pivots make more objects slip in the hand (35 of its 48
            motions pass instead of 47), so it is not the default (DESIGN.md).
    """

    motion: bool = True
    metric_solver: str = "fast"
    max_grasp_tries: int = 12
    grasp_choices: int = 2
    choice_tries: int = 2
    last_grasp_choices: int = 3
    last_choice_tries: int = 2
    workers: int = 1
    relax: bool = False


@dataclass(frozen=True, eq=False)
class Stages:
    """Intermediate results of the grasp stages (inputs of the report and the views)."""

    plan: Plan
    obj: object  # point_cloud.ObjectModel
    segments: tuple
    candidates: object  # grasp_metric.Candidates
    metric: object  # grasp_metric.MetricResult
    eta_n: np.ndarray
    regions: np.ndarray
    partition: object  # partition.Partition (the paper's: every candidate of the regions)
    grasps: tuple  # per group of ``executed``: list[grasp_poses.GraspCandidate]
    graspable: np.ndarray  # (S,N) cell graspable at segment s's start pose
    executed: object  # partition.Partition over the graspable cells (what the robot executes)
    partition_difference: str | None = None  # why ``executed`` differs from ``partition``
    from_below: bool = False  # ``executed`` needs approaches from below (physical limits only)
    #: (S,N) the regions ``executed`` uses: the paper's, or for a segment none of whose
    #: region's cells can be held, its best holdable cells (:func:`regions.holdable_regions`)
    regions_executed: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class RunResult:
    """Everything a run produced.

    Attributes:
        plan: The validated plan.
        report: The ``report.json`` content (DESIGN.md section 7).
        artifacts: Arrays for the human report and the 3-D views.
        feasible: Whether the task can be done (partition, and motion when planned).
        trajectory: ``trajectory.npz`` content, or None without a feasible motion.
        stages: Intermediate results.
    """

    plan: Plan
    report: dict
    artifacts: object  # report.RunArtifacts
    feasible: bool
    trajectory: dict | None
    stages: Stages
    timings: dict = field(default_factory=dict)
    early_plots: tuple | None = None  # (PlotPool ticket, segments) of plots drawn during the run

    @property
    def exit_code(self) -> int:
        return 0 if self.feasible else 1


def _as_plan(plan: Plan | str | Path) -> Plan:
    return plan if isinstance(plan, Plan) else load_plan(plan)


def check_plan(plan: Plan | str | Path) -> Plan:
    """Validate a plan, including what needs its geometry (object size, motions into the table).

    Raises:
        InputError: With the file, key path and what is expected.
    """
    plan = _as_plan(plan)
    obj, segments = _geometry(plan)
    from ..grasp_metric import make_candidates

    make_candidates(
        obj.box.extents, obj.points_body, plan.robot.gripper.max_opening, plan.grid,
        file=str(plan.path), key_path="object",
    )
    return plan


def _geometry(plan: Plan):
    from ..point_cloud import build_object
    from ..screws import plan_segments

    obj = build_object(plan.object, plan.environment.table_height)
    segments = plan_segments(
        plan.motions, obj.box.oMb, obj.box.extents, obj.table_height, file=str(plan.path)
    )
    return obj, segments


def _grasp_stages(plan: Plan, options: RunOptions, timings: dict) -> Stages:
    from ..grasp_metric import MetricParams, evaluate_segments, make_candidates
    from ..grasp_poses import explain_ungraspable, graspable_mask
    from ..partition import explain_partition_difference, minimal_partition
    from ..regions import GAMMA_ANY, grasping_regions, holdable_regions

    t0 = time.perf_counter()
    obj, segments = _geometry(plan)
    grip = plan.robot.gripper
    cands = make_candidates(
        obj.box.extents, obj.points_body, grip.max_opening, plan.grid,
        file=str(plan.path), key_path="object",
    )
    timings["geometry"] = time.perf_counter() - t0

    params = MetricParams(
        mass=plan.object.mass,
        mu=plan.environment.friction.gripper,
        e_r=grip.e_r,
        sigma=grip.sigma,
        f_max=grip.f_max,
        mu_env=plan.environment.friction.table,
    )
    t0 = time.perf_counter()
    metric = evaluate_segments(cands, obj, segments, params, solver=options.metric_solver)
    timings["metric"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    eta_n, regions = grasping_regions(metric.eta, cands.supported, plan.thresholds.eta)
    partition = minimal_partition(regions, plan.thresholds.gamma)
    # The same partition over the cells the fingers can grasp at each group's start.
    ext, table = obj.box.extents, obj.table_height
    graspable = graspable_mask(cands, np.stack([s.start_pose for s in segments]), ext, table,
                               grip.finger_depth, grip.max_opening)
    # A region the fingers cannot hold anywhere is executed with the best cells they can.
    held_regions, replaced = holdable_regions(
        metric.eta, cands.supported, regions, np.logical_or.accumulate(graspable, axis=0),
        plan.thresholds.eta)
    executed = minimal_partition(held_regions, plan.thresholds.gamma, start_mask=graspable)

    def why(s, cells):
        return explain_ungraspable(cands, cells, segments[s].start_pose, ext, table,
                                   grip.finger_depth, grip.max_opening)

    difference = explain_partition_difference(partition, executed, held_regions, graspable,
                                              why=why)
    if replaced:
        difference = "; ".join(filter(None, [
            _replaced_text(regions, held_regions, replaced, metric.eta, plan.thresholds.eta),
            difference]))
    from_below = False
    if not executed.feasible:
        # No graspable partition at the plan's gamma: one whose groups share any graspable
        # cell (gamma > 0) is still a way to do the task, with less margin.
        low = minimal_partition(held_regions, GAMMA_ANY, start_mask=graspable)
        if not low.feasible:
            # ... and failing that, grasps approached from below too, where the fingers
            # can physically be (the collision checks decide whether the hand fits)
            below = graspable_mask(cands, np.stack([s.start_pose for s in segments]), ext,
                                   table, grip.finger_depth, grip.max_opening,
                                   physical_only=True)
            below_regions, below_replaced = holdable_regions(
                metric.eta, cands.supported, regions, np.logical_or.accumulate(below, axis=0),
                plan.thresholds.eta)
            low = minimal_partition(below_regions, GAMMA_ANY, start_mask=below)
            from_below = low.feasible
            graspable, held_regions = below, below_regions
            if from_below and below_replaced != replaced:
                difference = "; ".join(filter(None, [_replaced_text(
                    regions, held_regions, below_replaced, metric.eta,
                    plan.thresholds.eta), difference]))
        if low.feasible:
            executed = low
            difference = (f"{difference}; executing instead the graspable partition "
                          f"{[list(g) for g in low.groups]} whose groups share fewer cells "
                          f"(gamma {min(min(g) for g in low.gammas):.2f} < "
                          f"{plan.thresholds.gamma})"
                          + ("; with approaches from below allowed" if from_below else ""))
    timings["partition"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    grasps = (group_grasps(cands, executed, eta_n, segments, ext, table, grip, from_below)
              if executed.feasible else ())
    timings["grasps"] = time.perf_counter() - t0
    return Stages(plan, obj, tuple(segments), cands, metric, eta_n, regions, partition,
                  tuple(grasps), graspable, executed, difference, from_below, held_regions)


def group_grasps(cands, executed, eta_n, segments, ext, table, grip, from_below) -> tuple:
    """Per group of the partition ``executed``: its grasps on the group's cells
    (:func:`grasp_poses.grasp_candidates`, closed at the group's first start pose)."""
    from ..grasp_poses import grasp_candidates

    return tuple(
        grasp_candidates(cands, inter, eta_n[list(group)], ext, segments[group[0]].start_pose,
                         table, grip.finger_depth, grip.max_opening, from_below=from_below)
        for group, inter in zip(executed.groups, executed.intersections))


def _replaced_text(regions, held_regions, replaced, eta, eta_th: float) -> str:
    """One sentence on the segments executed with holdable cells instead of their region."""
    parts = []
    for i in replaced:
        cells = held_regions[i]
        parts.append(f"segment {i}'s grasping region ({int(regions[i].sum())} cells) has no "
                     f"cell the fingers can hold, so it is executed with the "
                     f"{int(cells.sum())} best holdable cells (eta_n >= {eta_th:g} of the range "
                     f"up to the best holdable cell; eta {float(eta[i, cells].min()):.3g} to "
                     f"{float(eta[i, cells].max()):.3g}, all > 0: each still resists the task)")
    return "; ".join(parts)


def run_plan(plan: Plan | str | Path, options: RunOptions | None = None, pool=None) -> RunResult:
    """Run the whole pipeline on a plan.

    Args:
        plan: A :class:`Plan` or the path of a plan YAML file.
        options: What to compute (default: everything, fast metric).
        pool: A :class:`report.PlotPool`: the per-segment metric plots are drawn on it
            while the robot motion is planned (:func:`write_outputs` collects them).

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
    stages = _grasp_stages(plan, options, timings)
    early = None
    if pool is not None:
        from ..report import segment_plot_calls
        from ..report_data import build_artifacts

        early_art = build_artifacts(stages, None)
        early = (pool.submit(early_art, segment_plot_calls(early_art)), early_art.n_segments)

    motion = None
    if options.motion and stages.partition.feasible:
        t0 = time.perf_counter()
        motion = plan_motion(stages, options)
        # no cell of a failed segment's region follows it: cells of lower positive metric
        # that do, once more (executive/widen.py); at most once per segment
        for _ in stages.segments:
            if motion.feasible:
                break
            from .widen import widened

            wide = widened(stages, motion)
            if wide is None:
                break
            stages, motion = wide, plan_motion(wide, options)
        timings["motion"] = time.perf_counter() - t0
    certificate = None
    if options.motion and (not stages.partition.feasible or not motion.feasible):
        t0 = time.perf_counter()
        from ..certificates import certify_run

        certificate = certify_run(stages, motion)
        timings["certify"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_start

    from ..report_data import build_artifacts, build_report

    feasible = bool(stages.partition.feasible) and (motion is None or motion.feasible)
    report = build_report(stages, motion, options, timings, feasible, certificate)
    artifacts = build_artifacts(stages, motion)
    trajectory = motion.trajectory if motion is not None and motion.feasible else None
    return RunResult(plan, report, artifacts, feasible, trajectory, stages, timings, early)


def write_outputs(result: RunResult, out_dir: str | Path, pool=None) -> dict[str, Path]:
    """Write report.json, the human report (Markdown, HTML, PNGs) and trajectory.npz into ``out_dir``.

    Args:
        result: The run.
        out_dir: Output folder (created).
        pool: A :class:`report.PlotPool` to draw the plots in parallel (optional).
    """
    from ..report import write_reports

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pre = None
    if pool is not None and result.early_plots is not None:
        ticket, n = result.early_plots
        pre = {f"metric_seg{s}.png": png for s, png in zip(range(n), pool.collect(ticket))}
    paths = write_reports(out, result.report, result.artifacts, pool=pool, prerendered=pre)
    traj_path = out / "trajectory.npz"
    if result.trajectory is not None:
        keys = ("t", "q", "gripper", "phase", "object_pose")
        np.savez_compressed(traj_path, **{k: result.trajectory[k] for k in keys})
        paths["trajectory"] = traj_path
    elif traj_path.exists():
        traj_path.unlink()  # a stale trajectory of an earlier feasible run must not survive
    return paths


def plan_motion(stages: Stages, options: RunOptions):
    """Plan the robot motion of every grasp group (DESIGN.md section 6)."""
    return _MotionPlanner(stages, options).run()


def dump_metric(result: RunResult, path: str | Path) -> Path:
    """Write the metric's inputs and raw eta per segment (DESIGN.md section 7, ``--dump-metric``)."""
    from ..grasp_metric import MetricParams
    from ..grasp_metric import dump_metric as _dump

    st = result.stages
    plan = st.plan
    grip = plan.robot.gripper
    params = MetricParams(mass=plan.object.mass, mu=plan.environment.friction.gripper,
                          e_r=grip.e_r, sigma=grip.sigma, f_max=grip.f_max,
                          mu_env=plan.environment.friction.table)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _dump(path, st.candidates, st.obj, st.segments, params, st.metric)
    return path
