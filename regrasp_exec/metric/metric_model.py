"""The grasp metric's model (DESIGN.md section 4): its physical parameters and the
geometry of one segment's second-order cone program, shared by every solver.

For each contact pair, eta is the largest wrench ``t`` along the task direction ``v``
that the two soft fingers, the environment contacts and gravity produce together;
:func:`prepare_problem` gives the contact frames, the task direction and the moment arms
of a batch of pairs (:class:`Problem`), which :mod:`.metric_reference` (IPOPT, CVXPY) and,
in its own conic form, :mod:`.metric_fast` solve.

Units: SI (m, N, N m, kg).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import MetricError

if TYPE_CHECKING:  # pragma: no cover - type hints only
    from ..plan.parse import Plan

__all__ = ["GRAVITY", "MetricParams", "Problem", "contact_frames", "prepare_problem",
           "screw_parts", "task_direction"]

GRAVITY = np.array([0.0, 0.0, -9.81])
"""Gravitational acceleration in the world frame (m/s^2)."""


@dataclass(frozen=True)
class MetricParams:
    """Physical parameters of the metric.

    Attributes:
        mass: Object mass (kg).
        mu: Gripper pad friction coefficient.
        e_r: Soft-finger torsion length (m): ``||(fx, fy, mz/e_r)|| <= mu fz``.
        sigma: Torsional friction coefficient (m): ``|mz| <= sigma fz``.
        f_max: Largest normal force of one finger (N).
        mu_env: Table friction coefficient (static and kinetic).
    """

    mass: float
    mu: float = 0.4
    e_r: float = 0.2
    sigma: float = 0.6
    f_max: float = 30.0
    mu_env: float = 0.3

    def __post_init__(self) -> None:
        for name in ("mass", "mu", "e_r", "sigma", "f_max", "mu_env"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"MetricParams.{name} must be finite and >= 0 (got {value!r})")
        if self.e_r <= 0:
            raise ValueError(f"MetricParams.e_r must be > 0 (got {self.e_r!r})")

    @classmethod
    def from_plan(cls, plan: Plan) -> MetricParams:
        """The parameters of a validated plan: object mass, gripper file, plan friction."""
        g = plan.robot.gripper
        fr = plan.environment.friction
        return cls(
            mass=float(plan.object.mass),
            mu=float(fr.gripper),
            e_r=float(g.e_r),
            sigma=float(g.sigma),
            f_max=float(g.f_max),
            mu_env=float(fr.table),
        )


def contact_frames(normals: np.ndarray) -> np.ndarray:
    """Contact frames whose z axis is the given normal.

    The tangent ``x`` is ``n x a`` normalized, with ``a`` the world axis least
    aligned with ``n``; ``y = n x x``. The metric does not depend on this choice
    (the friction cones are isotropic).

    Args:
        normals: (..., 3) unit normals.

    Returns:
        (..., 3, 3) rotation matrices, columns ``(t1, t2, n)``.
    """
    n = np.asarray(normals, dtype=float)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    a = np.zeros_like(n)
    idx = np.argmin(np.abs(n), axis=-1)
    np.put_along_axis(a, idx[..., None], 1.0, axis=-1)
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1, axis=-1, keepdims=True)
    t2 = np.cross(n, t1)
    return np.stack([t1, t2, n], axis=-1)


def task_direction(axis: np.ndarray, translation: bool) -> np.ndarray:
    """Task wrench direction ``v`` (6,): ``[u; 0]`` for a translation, ``[0; u]`` otherwise."""
    u = np.asarray(axis, dtype=float).reshape(3)
    u = u / np.linalg.norm(u)
    return np.concatenate([u, np.zeros(3)]) if translation else np.concatenate([np.zeros(3), u])


@dataclass(frozen=True, eq=False)
class Problem:
    """World-frame geometry of one batch, moments about ``ref`` (internal).

    Attributes:
        c_rel: (N, 2, 3) finger contacts minus ref.
        frames: (N, 2, 3, 3) finger contact frames (columns t1, t2, n).
        env_rel: (M, 3) static environment contacts minus ref (empty when sliding).
        slide_rel: (3,) sliding contact minus ref, or None.
        slide_dir: (3,) ``ez - mu_env s`` (force per unit fn), or None.
        w_g: (6,) gravity wrench.
        v: (6,) task direction.
    """

    c_rel: np.ndarray
    frames: np.ndarray
    env_rel: np.ndarray
    slide_rel: np.ndarray | None
    slide_dir: np.ndarray | None
    w_g: np.ndarray
    v: np.ndarray


def screw_parts(screw: Any) -> tuple[np.ndarray, np.ndarray, bool]:
    """(axis, point, translation) of a :class:`regrasp_exec.plan.screws.Screw` (duck-typed)."""
    axis = np.asarray(screw.axis, dtype=float).reshape(3)
    point = np.asarray(screw.point, dtype=float).reshape(3)
    translation = bool(getattr(screw, "is_translation", not np.isfinite(float(screw.pitch))))
    return axis, point, translation


def prepare_problem(
    contacts: np.ndarray,
    normals: np.ndarray,
    axis: np.ndarray,
    point: np.ndarray,
    translation: bool,
    com: np.ndarray,
    env_points: np.ndarray,
    env_sliding: np.ndarray,
    params: MetricParams,
) -> Problem:
    contacts = np.asarray(contacts, dtype=float).reshape(-1, 2, 3)
    normals = np.asarray(normals, dtype=float).reshape(-1, 2, 3)
    com = np.asarray(com, dtype=float).reshape(3)
    env = np.asarray(env_points, dtype=float).reshape(-1, 3)
    s = np.asarray(env_sliding, dtype=float).reshape(3)
    ref = com if translation else np.asarray(point, dtype=float).reshape(3)
    f_g = params.mass * GRAVITY
    w_g = np.concatenate([f_g, np.cross(com - ref, f_g)])
    sliding = bool(np.linalg.norm(s) > 1e-9)
    if sliding:
        if env.shape[0] != 1:
            raise MetricError(
                f"a sliding segment needs exactly one environment contact (got {env.shape[0]})"
            )
        s = s / np.linalg.norm(s)
        slide_rel, slide_dir = env[0] - ref, np.array([0.0, 0.0, 1.0]) - params.mu_env * s
        env_rel = np.zeros((0, 3))
    else:
        slide_rel = slide_dir = None
        env_rel = env - ref
    return Problem(
        c_rel=contacts - ref,
        frames=contact_frames(normals),
        env_rel=env_rel,
        slide_rel=slide_rel,
        slide_dir=slide_dir,
        w_g=w_g,
        v=task_direction(axis, translation),
    )
