"""Command line: ``regrasp run | check | segment | sweep | tasks | simulate | export | execute``.

Only parses arguments and prints; the work is done by :mod:`regrasp_exec.executive`
(and :mod:`regrasp_exec.plan.segmentation`, :mod:`regrasp_exec.suite.sweep`,
:mod:`regrasp_exec.suite.tasks`, :mod:`regrasp_exec.physics.simulate`, :mod:`regrasp_exec.execution.export`,
:mod:`regrasp_exec.execution.execute`).
Exit codes: 0 feasible, 1 infeasible (report still written; with ``--simulate``, or for
``simulate``, also when the physics check fails; for ``execute``, when the run stopped
early: execution.json says where and why), 2 bad input (one clear line on stderr,
never a traceback).
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from pathlib import Path

EXIT_OK, EXIT_INFEASIBLE, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse's own errors: exit 2, one line
        self.print_usage(sys.stderr)
        print(f"regrasp: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="regrasp", description="Grasp/regrasp planner and executive for "
                "constant-screw manipulation plans (Franka Panda or Research 3).")
    p.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    r = sub.add_parser("run", help="plan grasps, regrasps and the robot motion of a plan skeleton")
    r.add_argument("plan", type=Path, help="plan skeleton YAML")
    r.add_argument("--out", type=Path, default=None, help="output folder (default out/<plan name>/)")
    r.add_argument("--no-motion", action="store_true", help="stop after the grasp partition")
    r.add_argument("--html", type=Path, default=None, help="write a self-contained 3-D HTML page")
    r.add_argument("--no-report", action="store_true",
                   help="write report.json and trajectory.npz only: no Markdown/HTML report, "
                        "no plots (nothing waits for them)")
    r.add_argument("--view", action="store_true", help="serve the meshcat 3-D view on 127.0.0.1")
    r.add_argument("--port", type=int, default=7000, help="meshcat port for --view (default 7000)")
    r.add_argument("--dump-metric", type=Path, default=None, metavar="FILE.npz",
                   help="write the metric's inputs and eta per segment")
    r.add_argument("--metric-solver", default="fast", choices=["fast", "ipopt", "cvxpy"],
                   help="grasp metric solver (default fast; ipopt is the CasADi reference)")
    r.add_argument("--workers", type=int, default=None, metavar="N",
                   help="processes that try a group's grasps (default: 3 on a machine with 2 "
                        "or more cores, else 1; the motion is the same for any number)")
    r.add_argument("--hand-metric", action="store_true",
                   help="rank the grasps with the Franka Hand's pads (gripper.pad_*, grasp_force) in the "
                        "grasp metric instead of the paper's soft finger (e_r, f_max)")
    r.add_argument("--relax", action="store_true",
                   help="relax each grasp's joint path along the arm's self-motion: faster "
                        "carries, but in MuJoCo more objects slip on pivots (DESIGN.md)")
    r.add_argument("--simulate", action="store_true",
                   help="check the motion's physics in MuJoCo (report.json simulation, simulation.png)")
    r.add_argument("--sim-friction", type=float, default=None, metavar="MU",
                   help="gripper friction in the simulation only (default: the plan's)")

    c = sub.add_parser("check", help="validate plan files (including their geometry)")
    c.add_argument("plans", type=Path, nargs="+")

    s = sub.add_parser("segment", help="split a demonstration (CSV of poses) into constant screws")
    s.add_argument("demo", type=Path, help="CSV with header t,x,y,z,qw,qx,qy,qz")
    s.add_argument("--object", type=Path, required=True, help="YAML with a plan's object: keys")
    s.add_argument("-o", "--output", type=Path, required=True, help="plan YAML to write")
    s.add_argument("--pos-tol", type=float, default=0.015, help="position tolerance (m)")
    s.add_argument("--rot-tol", type=float, default=0.15, help="orientation tolerance (quaternion distance)")

    w = sub.add_parser("sweep", help="run plans over many initial poses, or a random task suite")
    w.add_argument("plans", type=Path, nargs="*", help="plan files (none with --random-tasks)")
    w.add_argument("--poses", type=int, default=None,
                   help="initial poses per plan (default 4; not with --random-tasks)")
    w.add_argument("--random-tasks", type=int, default=None, metavar="N",
                   help="run N generated tasks (written to OUT/tasks/) once each instead of plans")
    w.add_argument("--seed", type=int, default=0, help="seed of the poses or of the task suite")
    w.add_argument("--clutter", type=int, default=0, metavar="K",
                   help="with --random-tasks: K boxes and cylinders around each task's object")
    w.add_argument("--workers", type=int, default=1)
    w.add_argument("--backend", choices=["process", "ray"], default="process")
    w.add_argument("--ray-address", default=None, help="address of an existing Ray cluster")
    w.add_argument("--no-motion", action="store_true", help="grasp partition only")
    w.add_argument("--simulate", action="store_true",
                   help="check every feasible motion in MuJoCo (a physics column in the summary)")
    w.add_argument("--grasp-choices", type=int, default=None, metavar="N",
                   help="feasible grasps compared per group, the fastest kept (default 1; "
                        "regrasp run compares 2)")
    w.add_argument("--last-grasp-choices", type=int, default=None, metavar="N",
                   help="the same for the last group (default 2; regrasp run compares 3)")
    w.add_argument("--hand-metric", action="store_true",
                   help="grasps by the hand's pads in the metric (regrasp run --hand-metric)")
    w.add_argument("--relax", action="store_true",
                   help="relax each grasp's joint path along the arm's self-motion (regrasp run --relax)")
    w.add_argument("--robot", default=None, metavar="NAME",
                   help="run every plan or task on robots/NAME.yaml (e.g. fr3) instead of its own")
    w.add_argument("--keep-runs", action="store_true",
                   help="keep each feasible trial's report.json and trajectory.npz in OUT/runs/ "
                        "(check them with tools/check_runs.py)")
    w.add_argument("--out", type=Path, default=Path("out/sweep"))

    t = sub.add_parser("tasks", help="write a random task suite (plan files)")
    t.add_argument("n", type=int, metavar="N", help="number of tasks")
    t.add_argument("--seed", type=int, default=0, help="suite seed (same seed, same files)")
    t.add_argument("--clutter", type=int, default=0, metavar="K",
                   help="K boxes and cylinders around each task's object (default 0)")
    t.add_argument("-o", "--output", type=Path, required=True, help="folder to write the plans to")

    m = sub.add_parser("simulate", help="check a run's motion in MuJoCo physics (OUT_DIR of regrasp run)")
    m.add_argument("out_dir", type=Path, metavar="OUT_DIR", help="folder with report.json and trajectory.npz")
    m.add_argument("--sim-friction", type=float, default=None, metavar="MU",
                   help="gripper friction in the simulation only (default: the plan's)")
    m.add_argument("--sensitivity", action="store_true",
                   help="also rerun with friction, torsion, grasp force, mass, centre of mass and "
                        "table height varied (report.json simulation.sensitivity)")

    e = sub.add_parser("export", help="write a run's motion for a real robot (ROS 2 YAML or 1 kHz CSV)")
    e.add_argument("out_dir", type=Path, metavar="OUT_DIR", help="folder with report.json and trajectory.npz")
    e.add_argument("--format", required=True, choices=["ros2", "csv"], dest="fmt")
    e.add_argument("-o", "--output", type=Path, default=None,
                   help="file to write (default OUT_DIR/trajectory_ros2.yaml or trajectory.csv)")
    e.add_argument("--stride", type=int, default=10,
                   help="ros2: a trajectory point every STRIDE 1 kHz samples (default 10)")

    x = sub.add_parser("execute", help="run a planned motion on a Franka arm and hand through "
                       "franky (OUT_DIR of regrasp run)")
    x.add_argument("out_dir", type=Path, metavar="OUT_DIR", help="folder with report.json and trajectory.npz")
    x.add_argument("--host", required=True,
                   help="the robot's address (franky-sim: 127.0.0.1); nothing else is contacted")
    x.add_argument("--move-to-start", action="store_true",
                   help="if the robot is not at the plan's start, move it there slowly first")
    x.add_argument("--max-joint-error", type=float, default=0.05, metavar="RAD",
                   help="stop when a joint is farther than this from its planned sample "
                        "(default 0.05 rad)")
    x.add_argument("--realtime", action="store_true",
                   help="require a realtime kernel (libfranka's default; not for a simulator)")
    return p


def _fmt_gamma(g) -> str:
    return "[" + ", ".join(f"{x:.2f}" for x in g) + "]"


def _print_summary(result, paths: dict) -> None:
    rep = result.report
    print(f"plan {rep['plan']}: {len(rep['segments'])} segments, "
          f"{rep['segments'][0]['candidates'] if rep['segments'] else 0} supported candidates, "
          f"metric solver {rep['metric_solver']}")
    if rep["alpha"] is None:
        print(f"no grasp partition: {rep['reason']}")
    else:
        print(f"alpha = {rep['alpha']} ({rep['regrasps']} regrasp{'s' if rep['regrasps'] != 1 else ''})"
              f", partition {rep['partition']} ({rep['partition_choice']})")
        if rep.get("alpha_executed") is not None:
            print(f"on graspable cells: alpha = {rep['alpha_executed']}")
            for k, (grp, gam) in enumerate(zip(rep["partition_executed"],
                                               rep["gamma_executed"])):
                kinds = ", ".join(rep["segments"][i]["kind"] for i in grp)
                grasp = rep["grasps"][k] if k < len(rep["grasps"]) else None
                width = f", width {grasp['width'] * 100:.1f} cm" if grasp and grasp["width"] else ""
                print(f"  grasp {k + 1}: segments {grp} ({kinds}), gamma {_fmt_gamma(gam)}{width}")
        if rep.get("partition_difference"):
            print(f"  {rep['partition_difference']}")
    m = rep.get("motion")
    if m is None:
        if rep.get("certified"):
            print("motion: not planned: the plan's own object motion cannot be done")
        elif rep["alpha"] is not None:
            print("motion: not planned (--no-motion)")
    elif m["feasible"]:
        worst = [p for p in m["phases"] if p.get("min_joint_margin") is not None]
        margin = min(p["min_joint_margin"] for p in worst) if worst else float("nan")
        clear = [p["min_clearance"] for p in m["phases"] if p.get("min_clearance") is not None]
        perr = [p["max_path_error"] for p in m["phases"] if p.get("max_path_error") is not None
                and p["name"] == "carry"]
        print(f"motion: feasible, {m['duration_s']:.2f} s, {len(m['phases'])} phases, "
              f"{m['regrasps_executed']} regrasps; min joint margin {margin:.3f} rad, "
              f"min clearance {min(clear) * 1000 if clear else float('nan'):.1f} mm, "
              f"carry path error {max(perr) * 1000 if perr else float('nan'):.2f} mm")
        closest = (rep.get("scene") or {}).get("min_clearance")
        if closest is not None:
            print(f"  obstacles: {len(rep['scene']['obstacles'])}, closest "
                  f"{closest['distance'] * 1000:.1f} mm (obstacle {closest['obstacle']} and "
                  f"{closest['body']})")
        if m.get("holds_object_at_end"):
            print("  the robot keeps holding the object at the end (it would not rest stably)")
        for sp in m["splits"]:
            print(f"  split group {sp['group']} into {sp['into']}: {sp['reason']}")
        for ins in m.get("inserted_segments", ()):
            print(f"  inserted step {ins['index']} ({ins['kind']}) after segment {ins['after']}: "
                  f"{ins['reason']}")
        for mg in m.get("merges", ()):
            print(f"  merged groups {mg['groups']} into {mg['into']}: {mg['reason']}")
    else:
        print(f"motion: INFEASIBLE: {m['reason']}")
    if rep.get("certified") is not None:
        print(f"certified infeasible: {rep['certificate']}" if rep["certified"] else
              "not certified: the planner gave up; no check shows the task itself impossible")
    t = rep["timings_s"]
    print("timings: " + ", ".join(f"{k} {v:.3f} s" for k, v in t.items()))
    for name in ("json", "md", "html"):
        if name in paths:
            print(f"report: {paths[name]}")
            break
    if "trajectory" in paths:
        print(f"trajectory: {paths['trajectory']}")


def _cmd_run(args) -> int:
    if args.sim_friction is not None:
        if not args.simulate:
            from .exceptions import InputError

            raise InputError("--sim-friction", "", "only with --simulate", args.sim_friction)
        _sim_params(args)  # bad input stops the run before it is planned
    workers = _run_workers(args.workers)

    from .executive import RunOptions, run_plan, write_outputs

    result = run_plan(args.plan, RunOptions(motion=not args.no_motion,
                                            metric_solver=args.metric_solver,
                                            workers=workers, relax=args.relax,
                                            hand_metric=args.hand_metric),
                      early_figures=not args.no_report)
    out = args.out or Path("out") / result.plan.name
    paths = write_outputs(result, out, human=not args.no_report)
    sim = None
    if args.simulate:
        sim = _simulate_run(args, result, out)
    code = _after_run(args, result, paths, sim)
    return EXIT_INFEASIBLE if code == EXIT_OK and sim is not None and not sim.ok else code


def _run_workers(n: int | None) -> int:
    """``regrasp run --workers``: the given number (at least 1), else 3 when the machine has
    2 or more cores (the last group's three compared tries at once: on two cores they end
    sooner than two, then one alone), else 1."""
    import os

    if n is None:
        return 3 if (os.cpu_count() or 1) >= 2 else 1
    if n < 1:
        from .exceptions import InputError

        raise InputError("--workers", "", "a number of processes >= 1", n)
    return n


def _sim_params(args):
    from .exceptions import InputError
    from .physics.simulate import SimParams

    if args.sim_friction is not None and not args.sim_friction > 0:
        raise InputError("--sim-friction", "", "a friction coefficient > 0", args.sim_friction)
    return SimParams(gripper_friction=args.sim_friction)


def _print_simulation(sim) -> None:
    status = "ok" if sim.ok else f"FAILED ({sim.cause})"
    print(f"physics (MuJoCo): {status}: {sim.detail}")
    print(f"  max slip in the hand {sim.max_slip_m * 1000:.1f} mm / "
          f"{sim.max_slip_rad * 57.29577951308232:.1f} deg, dropped {sim.dropped}, TCP tracking "
          f"{sim.tracking_error_m * 1000:.2f} mm; {sim.t[-1]:.2f} s simulated in "
          f"{sim.wall_time_s:.2f} s ({sim.realtime_factor:.0f}x real time); torques at most "
          f"{sim.max_torque_ratio * 100:.0f} % of the limits")


def _simulate_run(args, result, out: Path):
    """``run --simulate``: the physics check of the run just written to ``out``."""
    params = _sim_params(args)
    if result.trajectory is None:
        print("physics (MuJoCo): not simulated (no feasible motion)")
        return None
    from .physics.simulate import simulate, write_simulation

    sim = simulate(result.report, result.trajectory, plan=result.plan, params=params)
    write_simulation(out, sim, result.trajectory)
    return sim


def _after_run(args, result, paths: dict, sim=None) -> int:
    if args.dump_metric is not None:
        from .executive import RunOptions, dump_metric

        dump_metric(result, args.dump_metric,
                    RunOptions(hand_metric=bool(getattr(args, "hand_metric", False))))
        paths["metric"] = args.dump_metric
    if args.html is not None:
        from .visualization import write_static_html

        write_static_html(args.html, result.artifacts,
                          simulated=None if sim is None else sim.object_pose)
        paths["view_html"] = args.html
    _print_summary(result, paths)
    if sim is not None:
        _print_simulation(sim)
    if args.html is not None:
        print(f"3-D page: {args.html}")
    if args.view:
        from .visualization import serve

        vis, url = serve(result.artifacts, port=args.port)
        print(f"meshcat: {url} (Ctrl-C to stop)", flush=True)
        try:
            import time

            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
        finally:
            vis.close()
    return result.exit_code


def _cmd_check(args) -> int:
    from .executive import check_plan

    for p in args.plans:
        plan = check_plan(p)
        print(f"{p}: ok ({plan.name}: {len(plan.motions)} motions, object {plan.object.shape})")
    return EXIT_OK


def _cmd_segment(args) -> int:
    from .plan.segmentation import segment_demo_to_plan

    out = segment_demo_to_plan(args.demo, args.object, args.output,
                               pos_tol=args.pos_tol, rot_tol=args.rot_tol)
    print(f"{args.output}: {out.segments} constant-screw segments from {out.samples} poses")
    return EXIT_OK


def _cmd_sweep(args) -> int:
    from .exceptions import InputError
    from .suite.sweep import SweepOptions, run_sweep

    if args.random_tasks is not None and args.poses is not None:
        raise InputError("--poses", "", "no --poses with --random-tasks (each task runs once, "
                         "where the generator placed its object)", args.poses)
    if args.clutter and args.random_tasks is None:
        raise InputError("--clutter", "", "--clutter only with --random-tasks (a plan file "
                         "declares its obstacles in environment.obstacles)", args.clutter)
    choices = {k: v for k, v in (("grasp_choices", args.grasp_choices),
                                 ("last_grasp_choices", args.last_grasp_choices))
               if v is not None}  # else SweepOptions' defaults
    summary = run_sweep(args.plans, SweepOptions(
        poses=4 if args.poses is None else args.poses, seed=args.seed, workers=args.workers,
        backend=args.backend, ray_address=args.ray_address, motion=not args.no_motion,
        out=args.out, random_tasks=args.random_tasks, simulate=args.simulate, relax=args.relax,
        hand_metric=args.hand_metric,
        clutter=args.clutter, keep_runs=args.keep_runs,
        robot=args.robot, **choices,
    ), progress=sys.stderr)
    print(summary.table)
    print(f"trials: {summary.done} done ({summary.skipped} already in {args.out / 'trials.jsonl'}), "
          f"{summary.feasible} feasible, {summary.certified} certified infeasible; "
          f"{summary.trials_per_s:.2f} trials/s with {args.workers} worker(s)")
    if summary.median_robot_time_s is not None:
        print(f"robot time: median {summary.median_robot_time_s:.3f} s over the "
              f"{summary.feasible} feasible motions")
    print(f"summary: {args.out / 'summary.md'}, {args.out / 'summary.csv'}")
    if args.keep_runs:
        print(f"runs: the feasible trials' report.json and trajectory.npz in {args.out / 'runs'}")
    return EXIT_OK


def _cmd_tasks(args) -> int:
    from .exceptions import InputError
    from .suite.tasks import write_tasks

    if args.n < 1:
        raise InputError("N", "", "a positive number of tasks", args.n)
    if args.clutter < 0:
        raise InputError("--clutter", "", "a non-negative number of obstacles per task",
                         args.clutter)
    paths = write_tasks(args.n, args.seed, args.output, args.clutter)
    each = f", {args.clutter} obstacles each" if args.clutter else ""
    print(f"{len(paths)} tasks (seed {args.seed}{each}) in {args.output}/")
    return EXIT_OK


def _cmd_simulate(args) -> int:
    from .physics.simulate import simulate_dir

    if args.sensitivity:
        from .physics.sensitivity import sensitivity_dir

        sim, sens = sensitivity_dir(args.out_dir, _sim_params(args))
    else:
        sim, sens = simulate_dir(args.out_dir, _sim_params(args)), None
    _print_simulation(sim)
    if sens is not None:
        print(f"sensitivity: {sens['passed']}/{sens['total']} variations pass")
        for r in sens["runs"]:
            print(f"  {r['variation']}: {'ok' if r['ok'] else 'FAILED (' + r['cause'] + ')'}, "
                  f"max slip {r['max_slip_m'] * 1000:.1f} mm / {r['max_slip_rad'] * 57.29577951308232:.1f} deg")
    print(f"report: {args.out_dir / 'report.json'} (simulation), {args.out_dir / 'simulation.png'}")
    return EXIT_OK if sim.ok else EXIT_INFEASIBLE


def _cmd_export(args) -> int:
    from .execution.export import export_dir

    path = export_dir(args.out_dir, args.fmt, args.output, stride=args.stride)
    print(f"{args.fmt} export: {path}")
    return EXIT_OK


def _cmd_execute(args) -> int:
    from .exceptions import InputError
    from .execution.execute import ExecParams, execute

    if not args.max_joint_error > 0:
        raise InputError("--max-joint-error", "", "a positive angle (rad)", args.max_joint_error)
    res = execute(args.out_dir, args.host, ExecParams(
        move_to_start=args.move_to_start, max_joint_error_rad=args.max_joint_error,
        realtime=args.realtime))
    if res.ok:
        print(f"executed: every step ran and every grasp held; {res.duration_s:.2f} s "
              f"(planned {res.planned_duration_s:.2f} s)")
    else:
        at = res.stopped_at or {}
        print(f"stopped ({res.cause}) in phase {at.get('phase')} ({at.get('phase_name')}, plan "
              f"time {at.get('plan_time_s')} s): {res.detail}")
    if math.isfinite(res.max_tcp_error_m):
        worst = max((p for p in res.phases if p.get("max_tcp_error_m") is not None),
                    key=lambda p: p["max_tcp_error_m"])
        print(f"tracking: largest error {res.max_tcp_error_m * 1000:.2f} mm at the TCP "
              f"(phase {worst['phase']} {worst['name']}), "
              f"{res.max_joint_error_rad * 1000:.2f} mrad in a joint")
    print(f"execution: {Path(args.out_dir) / 'execution.json'}, "
          f"{Path(args.out_dir) / 'execution.png'}")
    return EXIT_OK if res.ok else EXIT_INFEASIBLE


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``regrasp`` console script."""
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    from .exceptions import InputError, RegraspError

    commands = {"run": _cmd_run, "check": _cmd_check, "segment": _cmd_segment, "sweep": _cmd_sweep,
                "tasks": _cmd_tasks, "simulate": _cmd_simulate, "export": _cmd_export,
                "execute": _cmd_execute}
    try:
        return commands[args.command](args)
    except InputError as e:
        print(f"regrasp: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except RegraspError as e:
        print(f"regrasp: failed: {e}", file=sys.stderr)
        return EXIT_INTERNAL
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # `regrasp run ... | head`: the reader left, not an error of ours
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK


if __name__ == "__main__":
    raise SystemExit(main())
