"""Serve franky-sim (MuJoCo) with a planned run's table and object, for ``regrasp execute``.

    .venv/bin/python tools/franky_sim_scene.py OUT_DIR [--hostname 127.0.0.1] [--home]

``franky-sim -s mujoco`` with the scene of ``OUT_DIR`` (a ``regrasp run`` of an FR3 plan):
the robot at the plan's start (``--home``: at franky-sim's default configuration, far from
it, to try ``--move-to-start``), the table and the object as MuJoCo bodies where the plan
has them. Serves on a loopback address only; Ctrl-C stops it and prints where the object
ended against where the plan puts it.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from regrasp_exec.execution.export import load_run  # noqa: E402
from regrasp_exec.execution.sim_scene import SimScene  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out_dir", type=Path)
    ap.add_argument("--hostname", default="127.0.0.1", help="a loopback address (127.x.y.z)")
    ap.add_argument("--home", action="store_true", help="start at franky-sim's default joints")
    args = ap.parse_args()
    if not args.hostname.startswith("127."):
        ap.error("--hostname: a loopback address (127.x.y.z)")
    _, traj = load_run(args.out_dir)
    q0 = (0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785) if args.home else None
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    scene = SimScene(args.out_dir, args.hostname, initial_q=q0).__enter__()
    print(f"franky-sim serving {args.out_dir}'s scene on {scene.hostname}; Ctrl-C to stop",
          flush=True)
    while not stop.wait(0.2):
        pass
    M, P = scene.object_pose(), np.asarray(traj["object_pose"], float)[-1]
    c = 0.5 * (np.trace(P[:3, :3].T @ M[:3, :3]) - 1.0)
    print(f"object: {np.linalg.norm(M[:3, 3] - P[:3, 3]) * 1000:.1f} mm and "
          f"{math.degrees(math.acos(max(-1.0, min(1.0, c)))):.2f} deg from the plan's "
          "final pose", flush=True)
    scene.server.running = False  # the serving threads are daemons: no join needed
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
