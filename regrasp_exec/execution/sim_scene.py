"""franky-sim with a planned run's scene: the FR3 at the plan's start, the table and the
object as MuJoCo bodies where the plan has them, serving the libfranka protocol on a
loopback address (``franky-sim -s mujoco`` with the scene; ``tools/franky_sim_scene.py``).

franky-sim's robot is its own MuJoCo model of the FR3 and the Franka Hand (its
``assets/fr3.xml``); only the table and the object come from the run: the table a box whose
top is at ``table_height`` (its Coulomb friction the plan's ``friction.table``), the object
a free box of the plan's extents and mass (``friction.gripper``; MuJoCo takes the larger
coefficient of two touching geoms).
"""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from .export import load_run

__all__ = ["SimScene", "object_pose", "start_scene"]


def _quat(R: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


def _f(v) -> str:
    return " ".join(f"{float(x):.9g}" for x in v)


class SimScene:
    """A running franky-sim server with the scene of a run (a context manager).

    Attributes:
        sim: The ``franky_sim`` MuJoCo simulator (``sim.model``, ``sim.data``).
        server: Its ``SimulationServer`` (``server.running = False`` drops the connection).
        hostname: The loopback address it serves on.
    """

    def __init__(self, out_dir: str | Path, hostname: str = "127.0.0.1",
                 initial_q=None, with_object: bool = True):
        import franky_sim
        from franky_sim.mujoco_simulator import MujocoSimulator

        from ..plan.parse import load_plan

        report, traj = load_run(out_dir)
        plan = load_plan(report["plan_file"])
        P0 = np.asarray(traj["object_pose"], float)[0]
        q0 = np.asarray(traj["q"], float)[0] if initial_q is None else np.asarray(initial_q)
        h = float(report["table_height"])
        fr = plan.environment.friction
        self.sim = MujocoSimulator()
        self.sim.__enter__()
        self.sim.add_robot(initial_q=tuple(float(x) for x in q0),
                           initial_hand_width=float(traj["gripper"][0]))
        world = self.sim.worldbody
        ET.SubElement(world, "geom", name="table", type="box", pos=_f([0.5, 0.0, h - 0.025]),
                      size="0.6 0.8 0.025", friction=f"{fr.table} 0.005 0.0001")
        if with_object:
            body = ET.SubElement(world, "body", name="object", pos=_f(P0[:3, 3]),
                                 quat=_f(_quat(P0[:3, :3])))
            ET.SubElement(body, "freejoint", name="object")
            ET.SubElement(body, "geom", name="object", type="box",
                          size=_f(0.5 * np.asarray(report["object"]["box_extents"], float)),
                          mass=str(float(report["object"]["mass"])),
                          friction=f"{fr.gripper} 0.005 0.0001")
        self.server = franky_sim.SimulationServer(self.sim, hostname_candidates=[hostname])
        self.hostname = hostname
        self.with_object = with_object

    def __enter__(self) -> SimScene:
        # the simulator's 1 kHz loop is a Python thread: let it take the interpreter back
        # within 0.5 ms (Python's default is 5 ms) from the executor in the same process
        self._switch = sys.getswitchinterval()
        sys.setswitchinterval(5e-4)
        self.server.__enter__()
        self.server.run_async()
        return self

    def __exit__(self, *exc) -> None:
        self.server.cleanup()
        self.sim.__exit__(None, None, None)
        sys.setswitchinterval(self._switch)

    def object_pose(self) -> np.ndarray:
        """The object's pose now (4x4, world)."""
        return object_pose(self.sim)


def object_pose(sim) -> np.ndarray:
    """The pose (4x4) of the free body ``object`` of a running franky-sim MuJoCo scene."""
    import mujoco

    m, d = sim.model, sim.data
    a = m.joint("object").qposadr[0]
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(d.qpos[a + 3:a + 7], float))
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R.reshape(3, 3), d.qpos[a:a + 3]
    return M


def start_scene(out_dir, hostname: str = "127.0.0.1", **kw) -> SimScene:
    """Start franky-sim with the scene of the run in ``out_dir`` (see :class:`SimScene`)."""
    return SimScene(out_dir, hostname, **kw).__enter__()
