"""Sensitivity of the physics check: the same motion simulated again with the quantities
the plan cannot know exactly varied over stated ranges (``regrasp simulate OUT
--sensitivity``), and which variations still pass: a margin, not one number.

The variations (:data:`VARIATIONS`), each alone, all others at the run's values:

- gripper friction ``mu`` x 0.7 and x 1.3 (the pads' torsion, ``mu * r_pad``, with it);
- the pads' torsional coefficient x 0.5 and x 2;
- the grasp force x 0.7 and x 1.3;
- the object's mass x 0.8 and x 1.2;
- its centre of mass 1 cm off the box centre along each of its axes, both ways;
- the table (and the object resting on it) 2 mm lower and higher than planned.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np

from .sim_model import SimParams, contact_params
from .simulate import SimulationResult, read_run, simulate, write_simulation

logger = logging.getLogger(__name__)

__all__ = ["VARIATIONS", "Variation", "sensitivity", "sensitivity_dir"]


@dataclasses.dataclass(frozen=True)
class Variation:
    """One varied quantity: ``name`` (its ``simulation.params`` key), the factor or
    offset, and a label."""

    name: str
    value: float | tuple
    label: str


VARIATIONS = (
    Variation("friction", 0.7, "mu x0.7"), Variation("friction", 1.3, "mu x1.3"),
    Variation("torsion", 0.5, "torsion x0.5"), Variation("torsion", 2.0, "torsion x2"),
    Variation("force", 0.7, "grasp force x0.7"), Variation("force", 1.3, "grasp force x1.3"),
    Variation("mass", 0.8, "mass x0.8"), Variation("mass", 1.2, "mass x1.2"),
    *(Variation("com", tuple(s * 0.01 * np.eye(3)[a]), f"centre of mass {'+-'[s < 0]}1 cm {'xyz'[a]}")
      for a in range(3) for s in (1, -1)),
    Variation("table", -0.002, "table -2 mm"), Variation("table", 0.002, "table +2 mm"),
)


def _varied(v: Variation, params: SimParams, plan) -> SimParams:
    fr, grip = plan.environment.friction, plan.robot.gripper
    mu = fr.gripper if params.gripper_friction is None else params.gripper_friction
    cp = contact_params(grip, mu, fr.table, params)
    if v.name == "friction":  # the torsion follows mu unless it is overridden
        return dataclasses.replace(params, gripper_friction=mu * v.value)
    if v.name == "torsion":
        return dataclasses.replace(params, torsion=cp.torsion * v.value)
    if v.name == "force":
        return dataclasses.replace(params, grasp_force=cp.grasp_force * v.value)
    if v.name == "mass":
        return dataclasses.replace(params, mass_scale=params.mass_scale * v.value)
    if v.name == "com":
        return dataclasses.replace(params, com_offset=tuple(
            float(a + b) for a, b in zip(params.com_offset, v.value)))
    if v.name == "table":
        return dataclasses.replace(params, table_offset=params.table_offset + v.value)
    raise ValueError(f"unknown variation {v.name!r}")


def sensitivity(report: dict, trajectory: dict, plan, params: SimParams | None = None,
                variations=VARIATIONS) -> dict:
    """Simulate the motion once per variation; the ``simulation.sensitivity`` key of
    ``report.json``: ``runs`` (label, the varied ``params`` entry, ok, cause, largest
    slip) and ``passed`` / ``total``."""
    params = params or SimParams()
    runs = []
    for v in variations:
        p = _varied(v, params, plan)
        sim = simulate(report, trajectory, plan=plan, params=p)
        key = {"friction": "friction_gripper", "torsion": "torsion_m", "force": "grasp_force_n",
               "mass": "object_mass_kg", "com": "com_offset_m", "table": "table_offset_m"}[v.name]
        runs.append({"variation": v.label, key: sim.params[key], "ok": bool(sim.ok),
                     "cause": sim.cause, "max_slip_m": round(sim.max_slip_m, 7),
                     "max_slip_rad": round(sim.max_slip_rad, 7), "detail": sim.detail})
        logger.info("sensitivity %s: %s", v.label, "ok" if sim.ok else sim.cause)
    return {"runs": runs, "passed": sum(r["ok"] for r in runs), "total": len(runs)}


def sensitivity_dir(out_dir: str | Path, params: SimParams | None = None
                    ) -> tuple[SimulationResult, dict]:
    """``regrasp simulate OUT_DIR --sensitivity``: the run simulated as it is and with
    each variation; written to the folder (``simulation`` with its ``sensitivity``)."""
    from ..plan.parse import load_plan

    out = Path(out_dir)
    report, trajectory = read_run(out)
    plan = load_plan(report["plan_file"])
    result = simulate(report, trajectory, plan=plan, params=params)
    sens = sensitivity(report, trajectory, plan, params)
    write_simulation(out, result, trajectory, sens)
    return result, sens
