"""Sweeps: every plan at N initial object poses, or a random task suite, on local
processes or a Ray cluster.

Plan sweeps (:func:`run_sweep` with plan files): each trial moves a plan's object to a sampled pose on the table (position and
yaw, seeded, within the Panda's reach) and runs the whole pipeline. The task
moves with the object: slide/translate directions, screw axes and points and
``pose`` motions are transformed by the same planar displacement (pivot edges
are named by world direction; for yaw changes under 45 degrees that picks the
same body edge). Results are appended to ``trials.jsonl`` as each trial ends, so
an interrupted sweep loses nothing and a rerun skips the trials already done; a
failing or crashing trial is recorded with its error. At the end
``summary.md`` and ``summary.csv`` count, per object and skeleton, the trials,
the feasible ones, min and max alpha and the failure reasons (like the paper's
Table I; :mod:`regrasp_exec.suite.sweep_summary`). With ``keep_runs`` each feasible
trial's ``report.json`` and ``trajectory.npz`` are kept in ``runs/<trial>/`` (its record's
``kept``), for checks of the motions themselves (``tools/check_runs.py`` runs the
independent trajectory check on them).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import logging
import math
import os
import time
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..exceptions import InputError
from .sweep_summary import failure_lines, median_robot_time, summarize, summary_tables

logger = logging.getLogger(__name__)

__all__ = ["SweepOptions", "SweepSummary", "Trial", "describe_object", "make_task_trials",
           "make_trials", "run_sweep", "run_trial", "summarize", "summary_tables"]

# Where sampled object centres may go (robot base frame, m) and the yaw change (rad).
REACH_X = (0.42, 0.62)
REACH_Y = (-0.15, 0.15)
YAW = (-math.radians(40), math.radians(40))


@dataclass(frozen=True)
class SweepOptions:
    """How a sweep runs.

    Attributes:
        poses: Initial poses per plan.
        seed: Seed of the pose sampling.
        workers: Parallel workers (processes or Ray tasks at once).
        backend: ``process`` or ``ray``.
        ray_address: Address of an existing Ray cluster (None: a local instance).
        motion: Plan the robot motion too (else the grasp partition only).
        out: Output folder.
        random_tasks: Run this many generated tasks (:mod:`regrasp_exec.suite.tasks`, suite
            ``seed``) instead of plan files; ``poses`` is then not used.
        simulate: Check every feasible motion in MuJoCo (:mod:`regrasp_exec.physics.simulate`):
            a ``physics`` record per trial, a physics column and section in the summary.
        grasp_choices, last_grasp_choices: Feasible grasps compared per group and for the
            last group (:class:`executive.RunOptions`; a group tries ``grasp_choices`` more
            grasps after its first feasible one, the last group ``last_grasp_choices - 1``).
            Fewer than a single run's 2 and 3: a sweep is a feasibility study, and the
            comparison is a third of its planning time (DESIGN.md, "The robot motion");
            2 and 3 give the trials of ``regrasp run``.
        relax: :class:`executive.RunOptions` ``relax`` of each trial.
        hand_metric: :class:`executive.RunOptions` ``hand_metric`` of each trial.
        clutter: With ``random_tasks``: obstacles per task (:func:`tasks.draw_clutter`).
        robot: Run every plan (or task) on this robot (``robots/<name>.yaml``) instead of
            its own; None: the plan's.
        keep_runs: Keep each feasible trial's ``report.json`` and ``trajectory.npz`` in
            ``out/runs/<trial>/`` (:func:`run_dir_name`).
    """

    poses: int = 4
    seed: int = 0
    workers: int = 1
    backend: str = "process"
    ray_address: str | None = None
    motion: bool = True
    out: Path = Path("out/sweep")
    random_tasks: int | None = None
    simulate: bool = False
    grasp_choices: int = 1
    last_grasp_choices: int = 2
    relax: bool = False
    hand_metric: bool = False
    clutter: int = 0
    robot: str | None = None
    keep_runs: bool = False

    def run_options(self):
        """The :class:`executive.RunOptions` of each trial."""
        from ..executive import RunOptions

        return RunOptions(motion=self.motion, grasp_choices=self.grasp_choices,
                          choice_tries=self.grasp_choices,
                          last_grasp_choices=self.last_grasp_choices,
                          last_choice_tries=self.last_grasp_choices - 1, relax=self.relax,
                          hand_metric=self.hand_metric)


@dataclass(frozen=True)
class Trial:
    """One trial: a plan with its object moved to ``(x, y)`` and turned by ``dyaw`` (rad).

    A trial with ``perturb`` False runs the plan as written (``x``, ``y`` then say where
    its object is); ``kind`` and ``skeleton`` are set for generated tasks.
    """

    id: str
    plan: str
    pose_index: int
    x: float
    y: float
    dyaw: float
    perturb: bool = True
    kind: str | None = None
    skeleton: str | None = None
    robot: str | None = None


@dataclass(frozen=True)
class SweepSummary:
    """What a sweep did: counts, throughput and the summary table (Markdown)."""

    total: int
    done: int
    skipped: int
    feasible: int
    elapsed_s: float
    trials_per_s: float
    table: str
    certified: int = 0
    median_robot_time_s: float | None = None  # of the feasible motions


def _rng(seed: int, plan: Path, index: int) -> np.random.Generator:
    return np.random.default_rng([seed, zlib.crc32(plan.name.encode()), index])


def make_trials(plan_paths: list[Path], poses: int, seed: int, robot: str | None = None
                ) -> list[Trial]:
    """The trials of a sweep, deterministic in (plans, poses, seed); ``robot`` replaces
    each plan's robot."""
    if poses < 1:
        raise InputError("--poses", "", "a positive number of poses", poses)
    trials = []
    for p in plan_paths:
        p = Path(p)
        for k in range(poses):
            rng = _rng(seed, p, k)
            x, y = rng.uniform(*REACH_X), rng.uniform(*REACH_Y)
            dyaw = rng.uniform(*YAW)
            trials.append(Trial(f"{p.stem}#{k}", str(p), k, round(float(x), 4),
                                round(float(y), 4), round(float(dyaw), 4), robot=robot))
    return trials


def make_task_trials(tasks, paths: list[Path], seed: int, robot: str | None = None
                     ) -> list[Trial]:
    """One unperturbed trial per generated task (:class:`regrasp_exec.suite.tasks.Task`) and its file."""
    return [Trial(f"{p.stem}#s{seed}", str(p), 0, t.x, t.y, 0.0, perturb=False, kind=t.kind,
                  skeleton=t.skeleton, robot=robot) for t, p in zip(tasks, paths)]


def _robot_spec(name: str):
    """The robot file ``robots/<name>.yaml``.

    Raises:
        InputError: No such robot file (naming the ones there are).
    """
    from ..plan.parse import ROBOTS_DIR, available_robots, load_robot_spec

    names = available_robots(ROBOTS_DIR)
    if name not in names:
        raise InputError("--robot", "", f"a robot name, one of {', '.join(names)}", name)
    return load_robot_spec(ROBOTS_DIR / f"{name}.yaml")


def with_robot(plan, name: str):
    """The plan on another robot: its robot file, and that file's base unless the plan
    places the base itself (its ``robot_base`` differs from its robot file's)."""
    spec = _robot_spec(name)
    base = spec.base if plan.robot_base == plan.robot.base else plan.robot_base
    return dataclasses.replace(plan, robot=spec, robot_base=base)


def describe_object(spec) -> str:
    """The object of a plan (:class:`regrasp_exec.plan.parse.ObjectSpec`) in a few words:
    ``box 0.158x0.060x0.210``, ``cylinder r0.0375 h0.250``, ``scan of box ...``, ``cloud f.ply``."""
    if spec.shape == "cloud":
        if spec.cloud is None and getattr(spec, "depth_image", None) is not None:
            return f"depth image {Path(spec.depth_image.path).name}"
        return f"cloud {Path(spec.cloud).name}"
    if spec.shape == "cylinder":
        text = f"cylinder r{spec.size[0]:.4f} h{spec.size[1]:.3f}"
    else:
        text = f"{spec.shape} " + "x".join(f"{v:.3f}" for v in spec.size)
    return f"scan of {text}" if spec.scan is not None else text


def run_dir_name(trial_id: str) -> str:
    """The folder of a kept trial under ``runs/`` (its id, ``#`` as ``_``)."""
    return trial_id.replace("#", "_").replace("/", "_")


def _certified(report: dict) -> tuple[bool | None, str | None]:
    """(certified, certificate) of a report: None when feasible; absent counts as not certified.

    Read from the report's top level, else from ``motion.failure``."""
    if report.get("feasible"):
        return None, None
    failure = (report.get("motion") or {}).get("failure") or {}
    certified = report.get("certified", failure.get("certified"))
    certificate = report.get("certificate") or failure.get("certificate")
    return bool(certified), certificate


def _moved_plan(plan, trial: Trial, work_dir: Path):
    """The plan with its object (and the task) displaced to the trial's pose."""
    from ..perception.point_cloud import build_object
    from ..plan.parse import PoseSpec, matrix_to_rpy

    obj = build_object(plan.object, plan.environment.table_height)
    c = obj.box.oMb[:3, 3]
    cz, sz = math.cos(trial.dyaw), math.sin(trial.dyaw)
    D = np.eye(4)
    D[:3, :3] = [[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]]
    D[:3, 3] = np.array([trial.x, trial.y, c[2]]) - D[:3, :3] @ c

    def move_pose(ps: PoseSpec) -> PoseSpec:
        M = D @ ps.matrix()
        return PoseSpec(tuple(float(v) for v in M[:3, 3]), matrix_to_rpy(M[:3, :3]))

    def rot(v):
        return None if v is None else tuple(float(a) for a in D[:3, :3] @ np.asarray(v, float))

    def pt(v):
        return None if v is None else tuple(float(a) for a in D[:3, :3] @ np.asarray(v, float) + D[:3, 3])

    ospec = plan.object
    if ospec.shape == "cloud":
        work_dir.mkdir(parents=True, exist_ok=True)
        path = work_dir / f"{trial.id.replace('#', '_')}.npy"
        pts = obj.points_world @ D[:3, :3].T + D[:3, 3]
        np.save(path, pts)
        # the saved points are the object's, already cut out and in the base frame
        ospec = dataclasses.replace(ospec, cloud=path.resolve(), depth_image=None,
                                    camera_pose=None, near=None, crop=None, voxel=0.0)
    else:
        ospec = dataclasses.replace(ospec, pose=move_pose(ospec.pose or PoseSpec()))
    motions = []
    for m in plan.motions:
        motions.append(dataclasses.replace(
            m, direction=rot(m.direction), axis=rot(m.axis), point=pt(m.point),
            pose=move_pose(m.pose) if m.pose is not None else None,
        ))
    return dataclasses.replace(plan, object=ospec, motions=tuple(motions),
                               name=f"{plan.name}#{trial.pose_index}")


def _category(report: dict) -> str | None:
    """A short failure reason for counting (None when feasible)."""
    if report.get("feasible"):
        return None
    if report.get("motion") is None and report.get("certified") and \
            "into obstacle" in str(report.get("certificate")):
        return "object motion into an obstacle"
    if report.get("alpha") is None:
        return "no grasp partition: " + str(report.get("reason", ""))[:60]
    m = report.get("motion") or {}
    f = m.get("failure")
    if f:
        return f"{f['cause']} in {f['phase']}"
    return str(m.get("reason") or report.get("reason") or "infeasible")[:60]


def grasp_metric_of(values: np.ndarray, grasp: dict) -> float | None:
    """The smallest of ``values`` (S,N) (the metric per segment and candidate) over the
    segments of an executed grasp (``report.json`` ``grasps_executed`` entry); segments the
    executive added (a pour's way back) have no metric row and are left out (None: none)."""
    rows = [s for s in grasp["segments"] if s < len(values)]
    return round(float(min(values[s, grasp["cand_index"]] for s in rows)), 4) if rows else None


def _physics(result, plan) -> dict | None:
    """The MuJoCo check of a feasible trial (None without a trajectory), with the metric of
    the grasps it used (smallest eta_n and raw eta over each group's segments)."""
    if result.trajectory is None:
        return None
    from ..physics.simulate import simulate

    sim = simulate(result.report, result.trajectory, plan=plan)
    eta, eta_n = result.stages.metric.eta, result.stages.eta_n
    used = (result.report.get("motion") or {}).get("grasps_executed") or []
    return {**sim.to_report(), "detail": sim.detail,
            "grasp_eta_n": [grasp_metric_of(eta_n, g) for g in used],
            "grasp_eta": [grasp_metric_of(eta, g) for g in used],
            "tracking_error_m": round(sim.tracking_error_m, 6),
            "wall_time_s": round(sim.wall_time_s, 3)}


def run_trial(trial: Trial, motion, work_dir: str, simulate: bool = False,
              keep_dir: str | None = None) -> dict:
    """Run one trial (and its physics check with ``simulate``); never raises (errors are
    recorded). ``motion``: a :class:`executive.RunOptions`, or a bool (plan the motion or
    not, with the run's defaults). With ``keep_dir``, a feasible trial's ``report.json``
    and ``trajectory.npz`` are written to ``keep_dir/<run_dir_name(id)>/`` (the record's
    ``kept``: that folder's name)."""
    from ..executive import RunOptions, run_plan, write_outputs
    from ..plan.parse import load_plan

    t0 = time.perf_counter()
    rec = dataclasses.asdict(trial)
    try:
        plan = load_plan(trial.plan)
        if trial.robot is not None:
            plan = with_robot(plan, trial.robot)
        rec["object"] = describe_object(plan.object)
        rec["kind"] = trial.kind or rec["object"]
        rec["motions"] = ",".join(m.kind for m in plan.motions)
        rec["skeleton"] = trial.skeleton or rec["motions"]
        run = _moved_plan(plan, trial, Path(work_dir)) if trial.perturb else plan
        options = motion if isinstance(motion, RunOptions) else RunOptions(motion=bool(motion))
        result = run_plan(run, options)
        rep = result.report
        certified, certificate = _certified(rep)
        rec.update({
            "feasible": bool(result.feasible),
            "alpha": rep.get("alpha"),
            "partition": rep.get("partition"),
            "gamma": rep.get("gamma"),
            "reason": rep.get("reason"),
            "failure": _category(rep),
            "certified": certified,
            "certificate": certificate,
            "duration_s": (rep.get("motion") or {}).get("duration_s"),
            "regrasps_executed": (rep.get("motion") or {}).get("regrasps_executed"),
            "obstacles": len((rep.get("scene") or {}).get("obstacles") or ()),
            # certified by an obstacle: the plan's own object motion runs into one
            "obstacle_certified": bool(certified) and "into obstacle" in str(certificate),
            "obstacle_clearance": ((rep.get("scene") or {}).get("min_clearance") or {}).get(
                "distance"),
            # seconds of the certificate checks (with their cross-check), when they ran
            "certify_s": (rep.get("timings_s") or {}).get("certify"),
            "error": None,
        })
        if simulate:
            rec["physics"] = _physics(result, run)
        if keep_dir is not None and result.feasible and result.trajectory is not None:
            name = run_dir_name(trial.id)
            write_outputs(result, Path(keep_dir) / name, human=False)
            rec["kept"] = name
    except Exception as e:  # a crashing trial must not stop the others
        known = {k: rec[k] for k in ("object", "kind", "skeleton") if rec.get(k)}
        rec.update({**_crash_record(trial, e), **known})
    rec["elapsed_s"] = round(time.perf_counter() - t0, 3)
    return rec


def _load_done(path: Path) -> dict[str, dict]:
    """Completed trial records; a line cut by an interruption is dropped (and the file mended)."""
    done: dict[str, dict] = {}
    if not path.exists():
        return done
    raw = path.read_bytes()
    if raw and not raw.endswith(b"\n"):
        raw = raw[: raw.rfind(b"\n") + 1]
        path.write_bytes(raw)
    for line in raw.decode().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(rec, dict) and "id" in rec:
            done[rec["id"]] = rec
    return done


class _Progress:
    def __init__(self, stream, total: int, already: int):
        self.stream, self.total, self.n, self.feasible = stream, total, already, 0
        self.t0 = time.perf_counter()
        self.new = 0

    def update(self, rec: dict) -> None:
        self.n += 1
        self.new += 1
        self.feasible += bool(rec.get("feasible"))
        if self.stream is None:
            return
        rate = self.new / max(time.perf_counter() - self.t0, 1e-9)
        width = 30
        fill = int(width * self.n / max(self.total, 1))
        bar = "#" * fill + "." * (width - fill)
        end = "\r" if getattr(self.stream, "isatty", lambda: False)() else "\n"
        self.stream.write(f"[{bar}] {self.n}/{self.total} trials, {self.feasible} feasible (new), "
                          f"{rate:.2f} trials/s  {rec['id']}{end}")
        self.stream.flush()


def _crash_record(t: Trial, e: BaseException) -> dict:
    return {**dataclasses.asdict(t), "feasible": False, "alpha": None, "partition": None,
            "gamma": None, "object": "?", "kind": t.kind or "?", "skeleton": t.skeleton or "?",
            "failure": f"error: {type(e).__name__}", "certified": False, "certificate": None,
            "reason": f"{type(e).__name__}: {e or 'the worker process died'}",
            "error": f"{type(e).__name__}: {e or 'the worker process died'}"}


def _run_process(todo, options, work_dir, emit, trial_fn=None):
    """Trials in worker processes (also for one worker: a crash in native code then
    takes down only its worker). When a worker dies, the trials it left unfinished are
    rerun one per fresh process, so the one that crashes is recorded and the others run."""
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool
    from multiprocessing import get_context

    if trial_fn is None:
        import functools

        trial_fn = functools.partial(run_trial, simulate=options.simulate,
                                     keep_dir=_keep_dir(options))
    ctx = get_context("spawn")
    broken: list[Trial] = []
    with ProcessPoolExecutor(max_workers=options.workers, mp_context=ctx) as ex:
        futures = {ex.submit(trial_fn, t, options.run_options(), work_dir): t for t in todo}
        for f in as_completed(futures):
            try:
                emit(f.result())
            except BrokenProcessPool:
                broken.append(futures[f])
            except Exception as e:  # e.g. the result could not be sent back
                emit(_crash_record(futures[f], e))
    for t in sorted(broken, key=todo.index):
        with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as ex:
            try:
                emit(ex.submit(trial_fn, t, options.run_options(), work_dir).result())
            except Exception as e:
                emit(_crash_record(t, e))


def _keep_dir(options: SweepOptions) -> str | None:
    """Where the trials keep their runs (``out/runs``, absolute: the workers' own working
    folder may differ), or None without ``keep_runs``."""
    return str((Path(options.out) / "runs").resolve()) if options.keep_runs else None


def _run_ray(todo, options, work_dir, emit):
    try:
        import ray
    except ImportError:
        raise InputError("--backend", "", "ray installed (pip install 'regrasp-exec[ray]')", "ray") from None
    started = False
    if not ray.is_initialized():
        if options.ray_address:
            ray.init(address=options.ray_address, log_to_driver=False)
        else:
            # A local instance on the loopback interface only.
            ray.init(num_cpus=max(options.workers, 1), include_dashboard=False, log_to_driver=False,
                     _node_ip_address="127.0.0.1")
        started = True
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(run_trial)
        pending = [remote.remote(t, options.run_options(), work_dir, options.simulate,
                                 _keep_dir(options)) for t in todo]
        index = {p: t for p, t in zip(pending, todo)}
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for r in ready:
                try:
                    rec = ray.get(r)
                except Exception as e:
                    rec = _crash_record(index[r], e)
                emit(rec)
    finally:
        if started:
            ray.shutdown()


def run_sweep(plan_paths: list[Path], options: SweepOptions, progress=None) -> SweepSummary:
    """Run (or resume) a sweep and write trials.jsonl, summary.md, summary.csv and failures.txt.

    Args:
        plan_paths: Plan files (none with ``options.random_tasks``).
        options: Sweep settings.
        progress: A text stream for the progress bar (None: silent).
    """
    from ..plan.parse import load_plan

    if options.backend not in ("process", "ray"):
        raise InputError("--backend", "", "one of process, ray", options.backend)
    if options.workers < 1:
        raise InputError("--workers", "", "at least 1 worker", options.workers)
    for key, n in (("--grasp-choices", options.grasp_choices),
                   ("--last-grasp-choices", options.last_grasp_choices)):
        if n < 1:
            raise InputError(key, "", "at least 1 grasp compared", n)
    if options.robot is not None:
        _robot_spec(options.robot)  # a bad name stops the sweep before it starts
    out = Path(options.out)
    if options.random_tasks is not None:
        if plan_paths:
            raise InputError("--random-tasks", "", "either plan files or --random-tasks, not both",
                             [str(p) for p in plan_paths])
        if options.random_tasks < 1:
            raise InputError("--random-tasks", "", "a positive number of tasks",
                             options.random_tasks)
        from .tasks import make_tasks, save_tasks

        if options.clutter < 0:
            raise InputError("--clutter", "", "a non-negative number of obstacles per task",
                             options.clutter)
        tasks = make_tasks(options.random_tasks, options.seed, options.clutter)
        trials = make_task_trials(tasks, save_tasks(tasks, out / "tasks", options.seed),
                                  options.seed, options.robot)
        what = (f"{len(trials)} random tasks (seed {options.seed}, "
                f"{options.clutter} obstacles each, plans in {out / 'tasks'}), one trial each")
    else:
        if not plan_paths:
            raise InputError("plans", "", "at least one plan file (or --random-tasks N)")
        for p in plan_paths:
            load_plan(p)  # bad input stops the sweep before it starts, with its message
        trials = make_trials([Path(p) for p in plan_paths], options.poses, options.seed,
                             options.robot)
        what = f"{len(plan_paths)} plans x {options.poses} poses, seed {options.seed}"
    out.mkdir(parents=True, exist_ok=True)
    jsonl = out / "trials.jsonl"
    done = _load_done(jsonl)
    wanted = {t.id for t in trials}
    todo = [t for t in trials if t.id not in done]
    skipped = len(trials) - len(todo)
    bar = _Progress(progress, len(trials), skipped)
    t0 = time.perf_counter()
    fh = jsonl.open("a")

    def emit(rec: dict) -> None:
        fh.write(json.dumps(rec, default=str) + "\n")
        fh.flush()
        os.fsync(fh.fileno())
        done[rec["id"]] = rec
        bar.update(rec)

    work_dir = str((out / "clouds").resolve())
    try:
        if todo:
            (_run_ray if options.backend == "ray" else _run_process)(todo, options, work_dir, emit)
    finally:
        fh.close()
    elapsed = time.perf_counter() - t0
    records = [done[t.id] for t in trials if t.id in done and t.id in wanted]
    table, rows = summarize(records)
    (out / "summary.md").write_text(
        f"# Sweep summary\n\n{len(records)} trials ({what}, motion "
        f"{'on' if options.motion else 'off'}; feasible grasps compared per group "
        f"{options.grasp_choices}, for the last {options.last_grasp_choices}"
        f"{'; joint paths relaxed (--relax)' if options.relax else ''}"
        f"{'; grasps by the hand metric (--hand-metric)' if options.hand_metric else ''})\n\n"
        f"{summary_tables(records)}\n")
    buf = io.StringIO()
    csv.writer(buf).writerows(rows)
    (out / "summary.csv").write_text(buf.getvalue())
    (out / "failures.txt").write_text(failure_lines(records))
    return SweepSummary(
        total=len(trials), done=len(todo), skipped=skipped,
        feasible=sum(bool(r.get("feasible")) for r in records), elapsed_s=elapsed,
        trials_per_s=len(todo) / elapsed if elapsed > 0 and todo else 0.0, table=table,
        certified=sum(r.get("certified") is True for r in records),
        median_robot_time_s=median_robot_time(records),
    )
