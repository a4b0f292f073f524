"""Task-dependent grasp metric eta (DESIGN.md section 4).

Stage 4 of the pipeline. For every antipodal contact pair on the grip faces of
the object's bounding box (:func:`make_candidates`) and every constant-screw
segment of the plan, eta is the largest wrench magnitude ``t`` along the task
direction ``v`` that the two soft-finger contacts, the environment contacts and
gravity can produce together (a second-order cone program):

* finger k = 1, 2 (contact frame, z = inward normal): ``(fx, fy, fz, mz)`` with
  ``||(fx, fy, mz/e_r)|| <= mu fz``, ``|mz| <= sigma fz``, ``0 <= fz <= f_max``;
* static environment point contact j (world frame): ``(gx, gy, gz)`` with
  ``||(gx, gy)|| <= mu_env gz``;
* sliding environment contact: force ``fn (ez - mu_env s)``, ``fn >= 0``;
* gravity ``m g`` at the box centre;
* ``sum(contact wrenches) + gravity wrench = t v`` with ``v = [u; 0]`` for a pure
  translation (moments about the box centre) and ``v = [0; u]`` otherwise
  (moments about the screw point ``r``); wrenches are ``[force; moment]``.

``eta = max t`` (``t`` is free: a negative eta means the grasp cannot even hold
the object against the task, e.g. a too-heavy pickup); infeasible: ``-inf``.

Solvers:

* ``"ipopt"``: CasADi + IPOPT. One parametric NLP per contact structure
  (number of static environment contacts, sliding or not), built once and
  cached at module level, with all geometry in the parameter vector; every
  candidate of every segment calls the same ``nlpsol``. The cones are written
  ``y - ||x||^2 / y >= 0`` (convex and smooth inside the bounds, no degenerate
  apex); each candidate is warm-started from the previous one; a phase-1
  problem (least wrench residual) decides infeasibility when IPOPT does not
  converge. Agrees with Clarabel to about 1e-8 relative.
* ``"cvxpy"``: CVXPY + Clarabel (the paper's approach), the independent
  reference; a dev dependency, imported lazily.
* ``"fast"``: :func:`regrasp_exec.metric_fast.solve_eta_batch` (batched), imported lazily.

Units: SI (m, N, N m, kg).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .exceptions import CloudError, MetricError

if TYPE_CHECKING:  # pragma: no cover - type hints only
    from .plan import Plan

log = logging.getLogger(__name__)

__all__ = [
    "GRAVITY",
    "SOLVERS",
    "Candidates",
    "MetricParams",
    "MetricResult",
    "contact_frames",
    "dump_metric",
    "evaluate_segments",
    "make_candidates",
    "solve_eta",
    "task_direction",
]

GRAVITY = np.array([0.0, 0.0, -9.81])
"""Gravitational acceleration in the world frame (m/s^2)."""

SOLVERS = ("fast", "ipopt", "cvxpy")
"""Valid values of the ``solver`` argument."""

DEFAULT_SOLVER = "fast"
"""Solver used when none is given: the batched interior-point path of metric_fast (IPOPT is the reference)."""

FACE_TOLERANCE = 0.01
"""A cloud point supports a face cell when it is within this distance (m) of the face plane."""


# ---------------------------------------------------------------------------
# Candidates
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Candidates:
    """Antipodal contact pairs on the grip faces of the bounding box (body frame).

    Candidate ``i`` has contact 0 on the ``+axis`` face (inward normal ``-e_axis``)
    and contact 1 on the ``-axis`` face (inward normal ``+e_axis``). Candidates are
    ordered by closing axis (0, 1, 2), then row-major over the face grid.

    Attributes:
        contacts_body: (N, 2, 3) contact points in the box frame (m).
        normals_body: (N, 2, 3) inward unit normals in the box frame.
        axis: (N,) closing-axis index 0/1/2.
        cell: (N, 2) in-face cell indices along the other two axes, in increasing axis order.
        shape: Grid shape ``(n_b, n_c)`` per closing axis (only grip-face pairs appear).
        width: (N,) face separation (m).
        supported: (N,) True where the cloud has a point in the cell on either face.
        grid: Requested cell size (m).
        extents: (3,) box extents (m).
    """

    contacts_body: np.ndarray
    normals_body: np.ndarray
    axis: np.ndarray
    cell: np.ndarray
    shape: dict[int, tuple[int, int]]
    width: np.ndarray
    supported: np.ndarray
    grid: float = 0.01
    extents: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.axis.shape[0])

    @property
    def n(self) -> int:
        """Number of candidates."""
        return len(self)


def _cells_per_side(length: float, grid: float) -> int:
    """``ceil(length / grid)`` robust to round-off (0.06 / 0.01 -> 6), at least 1."""
    return max(1, math.ceil(round(length / grid, 9)))


def make_candidates(
    extents: np.ndarray,
    points_body: np.ndarray,
    max_opening: float,
    grid: float = 0.01,
    *,
    file: str | Path = "object",
    key_path: str = "object.size",
) -> Candidates:
    """Antipodal candidate contact pairs on the object's bounding box (DESIGN.md section 4).

    Every pair of opposite faces whose separation is at most ``max_opening`` is a
    grip-face pair. Each grip face is cut into ``ceil(L / grid)`` equal cells per
    side of length ``L``; a candidate is the pair of cell centres at the same
    in-face coordinates on the two faces. It is supported when at least one cloud
    point lies in that cell (in-face coordinates) within :data:`FACE_TOLERANCE` of
    either face plane.

    Args:
        extents: (3,) box extents in its body frame (m); the box centre is the origin.
        points_body: (P, 3) cloud points in the box frame (m); may be empty.
        max_opening: Largest gripper opening (m).
        grid: Cell size (m).
        file: File named in the error (the plan file, by the executive).
        key_path: Key path named in the error.

    Returns:
        The candidates.

    Raises:
        CloudError: When no pair of opposite faces fits in the gripper.
        ValueError: On a non-positive grid or extents.
    """
    ext = np.asarray(extents, dtype=float).reshape(3)
    if not (grid > 0 and np.all(ext > 0) and np.all(np.isfinite(ext))):
        raise ValueError(f"grid ({grid}) and extents ({ext.tolist()}) must be positive")
    pts = np.asarray(points_body, dtype=float).reshape(-1, 3)
    grip_axes = [a for a in range(3) if ext[a] <= max_opening + 1e-12]
    if not grip_axes:
        raise CloudError(
            file,
            key_path,
            f"an object narrower than the gripper opening ({max_opening:g} m) "
            "on at least one pair of faces",
            tuple(round(float(e), 4) for e in ext),
        )
    contacts, normals, axes, cells, widths, supported = [], [], [], [], [], []
    shape: dict[int, tuple[int, int]] = {}
    for a in grip_axes:
        b, c = (k for k in range(3) if k != a)
        nb, nc = _cells_per_side(ext[b], grid), _cells_per_side(ext[c], grid)
        shape[a] = (nb, nc)
        db, dc = ext[b] / nb, ext[c] / nc
        ib, ic = np.meshgrid(np.arange(nb), np.arange(nc), indexing="ij")
        ib, ic = ib.ravel(), ic.ravel()
        n = ib.size
        p0 = np.zeros((n, 3))
        p0[:, a] = ext[a] / 2
        p0[:, b] = -ext[b] / 2 + (ib + 0.5) * db
        p0[:, c] = -ext[c] / 2 + (ic + 0.5) * dc
        p1 = p0.copy()
        p1[:, a] = -ext[a] / 2
        n0 = np.zeros(3)
        n0[a] = -1.0
        contacts.append(np.stack([p0, p1], axis=1))
        normals.append(np.broadcast_to(np.stack([n0, -n0]), (n, 2, 3)).copy())
        axes.append(np.full(n, a, dtype=int))
        cells.append(np.stack([ib, ic], axis=1))
        widths.append(np.full(n, ext[a]))
        supported.append(_support_mask(pts, ext, a, b, c, nb, nc, db, dc))
    cand = Candidates(
        contacts_body=np.concatenate(contacts),
        normals_body=np.concatenate(normals),
        axis=np.concatenate(axes),
        cell=np.concatenate(cells).astype(int),
        shape=shape,
        width=np.concatenate(widths),
        supported=np.concatenate(supported),
        grid=float(grid),
        extents=ext.copy(),
    )
    log.debug(
        "candidates: %d (%d supported), grip axes %s, shape %s",
        len(cand),
        int(cand.supported.sum()),
        grip_axes,
        shape,
    )
    return cand


def _support_mask(
    pts: np.ndarray,
    ext: np.ndarray,
    a: int,
    b: int,
    c: int,
    nb: int,
    nc: int,
    db: float,
    dc: float,
) -> np.ndarray:
    """(nb*nc,) bool: cells of the face pair along ``a`` with a cloud point near either face."""
    mask = np.zeros((nb, nc), dtype=bool)
    if pts.shape[0] == 0:
        return mask.ravel()
    near = np.abs(np.abs(pts[:, a]) - ext[a] / 2) <= FACE_TOLERANCE
    q = pts[near]
    tol = 1e-9
    ub = (q[:, b] + ext[b] / 2) / db
    uc = (q[:, c] + ext[c] / 2) / dc
    inside = (ub >= -tol) & (ub <= nb + tol) & (uc >= -tol) & (uc <= nc + tol)
    ib = np.clip(np.floor(ub[inside]).astype(int), 0, nb - 1)
    ic = np.clip(np.floor(uc[inside]).astype(int), 0, nc - 1)
    mask[ib, ic] = True
    return mask.ravel()


# ---------------------------------------------------------------------------
# Parameters and problem geometry
# ---------------------------------------------------------------------------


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
class _Problem:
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


def _screw_parts(screw: Any) -> tuple[np.ndarray, np.ndarray, bool]:
    """(axis, point, translation) of a :class:`regrasp_exec.screws.Screw` (duck-typed)."""
    axis = np.asarray(screw.axis, dtype=float).reshape(3)
    point = np.asarray(screw.point, dtype=float).reshape(3)
    translation = bool(getattr(screw, "is_translation", not np.isfinite(float(screw.pitch))))
    return axis, point, translation


def _prepare(
    contacts: np.ndarray,
    normals: np.ndarray,
    axis: np.ndarray,
    point: np.ndarray,
    translation: bool,
    com: np.ndarray,
    env_points: np.ndarray,
    env_sliding: np.ndarray,
    params: MetricParams,
) -> _Problem:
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
    return _Problem(
        c_rel=contacts - ref,
        frames=contact_frames(normals),
        env_rel=env_rel,
        slide_rel=slide_rel,
        slide_dir=slide_dir,
        w_g=w_g,
        v=task_direction(axis, translation),
    )


# ---------------------------------------------------------------------------
# Solvers
# ---------------------------------------------------------------------------


def solve_eta(
    contacts: np.ndarray,
    normals: np.ndarray,
    screw: Any,
    com: np.ndarray,
    env_points: np.ndarray,
    env_sliding: np.ndarray,
    params: MetricParams,
    solver: str = DEFAULT_SOLVER,
) -> np.ndarray:
    """eta of a batch of contact pairs for one segment (world frame).

    Args:
        contacts: (N, 2, 3) finger contact points (m).
        normals: (N, 2, 3) inward unit normals.
        screw: The segment's :class:`regrasp_exec.screws.Screw` (axis, point, pitch,
            ``is_translation``).
        com: (3,) box centre, where gravity acts (m).
        env_points: (M, 3) environment contact points (m).
        env_sliding: (3,) unit horizontal sliding direction, zeros when the contacts are static.
        params: Physical parameters.
        solver: ``"ipopt"``, ``"cvxpy"`` or ``"fast"``.

    Returns:
        (N,) eta (N for a translation, N m for a rotation); ``-inf`` where infeasible.

    Raises:
        MetricError: Unknown or unavailable solver, or a solver failure.
    """
    axis, point, translation = _screw_parts(screw)
    if solver == "fast":
        try:
            from .metric_fast import solve_eta_batch
        except ImportError as e:
            raise MetricError(
                f'solver "fast" is not available (regrasp_exec.metric_fast: {e}); '
                f"use one of {[s for s in SOLVERS if s != 'fast']}"
            ) from None
        return np.asarray(
            solve_eta_batch(
                contacts, normals, axis, point, translation, com, env_points, env_sliding, params
            ),
            dtype=float,
        )
    if solver not in SOLVERS:
        raise MetricError(f'solver "{solver}" not in {list(SOLVERS)}')
    prob = _prepare(
        contacts, normals, axis, point, translation, com, env_points, env_sliding, params
    )
    if solver == "ipopt":
        return _solve_ipopt(prob, params)
    return _solve_cvxpy(prob, params)


# --- CasADi / IPOPT ----------------------------------------------------------

_IPOPT_CACHE: dict[tuple[int, bool], dict[str, Any]] = {}
"""NLPs per contact structure ``(number of static env contacts, sliding)``, built once."""

_IPOPT_OPTIONS: dict[str, Any] = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "ipopt.tol": 1e-9,
    "ipopt.acceptable_tol": 1e-7,
    "ipopt.max_iter": 150,
    "ipopt.mu_strategy": "monotone",
    "ipopt.bound_relax_factor": 0.0,
    "print_time": False,
    "error_on_fail": False,
}

_IPOPT_WARM_OPTIONS: dict[str, Any] = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.mu_init": 1e-4,
    "ipopt.warm_start_bound_push": 1e-6,
    "ipopt.warm_start_mult_bound_push": 1e-6,
    "ipopt.warm_start_slack_bound_push": 1e-6,
    "ipopt.max_iter": 60,
}
"""Options of the warm-started solve (from the previous candidate's primal-dual solution)."""

_WARM_START = True

_IPOPT_OK = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
_IPOPT_INFEASIBLE = ("Infeasible_Problem_Detected",)

_APEX_TOL = 1e-9
"""``mu f_max`` (N) or ``mu_env`` at or below this: the cone is its apex (see :func:`_ipopt_nlp`)."""

_FEAS_TOL = 1e-6
"""Largest wrench residual (N, N m) of the phase-1 problem for which the SOCP counts as feasible."""


def _ipopt_nlp(n_env: int, sliding: bool) -> dict[str, Any]:
    """Build (once) the two parametric NLPs of one contact structure.

    Decision vector ``x = [t, (fx, fy, fz, mz) x 2, (gx, gy, gz) x n_env, fn?]``;
    parameter vector ``p = [c_rel_k (3), R_k (9, column-major) for k = 1, 2,
    env_rel_j (3) x n_env, slide_rel (3), slide_dir (3) if sliding, w_g (6), v (6),
    mu, 1/e_r, sigma, mu_env, d_f, d_e]``.

    Each cone ``||x|| <= y`` (``y = mu fz`` or ``mu_env gz``) is written in the
    quadratic-over-linear form ``y - ||x||^2 / y >= 0``: concave for ``y > 0``
    (the NLP is convex, so IPOPT's KKT points are the optimum) and with a
    gradient that never vanishes (no degenerate apex, unlike ``y^2 - ||x||^2``).
    IPOPT keeps ``fz`` and ``gz`` strictly inside their bounds (bound relaxation
    is off), so ``y > 0`` at every iterate. A cone reduced to its apex
    (``mu f_max = 0`` for the fingers, ``mu_env = 0`` for the table) would divide
    by zero: there the variable bounds already pin the cone's ``x`` to 0 and the
    flag ``d_f`` / ``d_e`` = 1 turns the constraint into ``(y + 1) - ||x||^2 /
    (y + 1) >= 0``, always satisfied (the flags are 0 otherwise).

    ``eta``: minimize ``-t`` subject to the wrench balance ``r(x, p) = 0`` and the
    cones. ``feas`` (phase 1, always feasible): minimize ``||r(x, p)||^2``
    subject to the cones; a positive optimum proves the SOCP infeasible.
    """
    key = (n_env, sliding)
    if key in _IPOPT_CACHE:
        return _IPOPT_CACHE[key]
    import casadi as ca

    nx = 1 + 8 + 3 * n_env + (1 if sliding else 0)
    np_ = 2 * 12 + 3 * n_env + (6 if sliding else 0) + 12 + 6
    x = ca.SX.sym("x", nx)
    p = ca.SX.sym("p", np_)

    def soc(vec: Any, y: Any) -> Any:
        # ||vec|| <= y, with y > 0 inside the variable bounds
        return y - ca.sumsqr(vec) / y

    ip = 0
    fingers = []
    for _ in range(2):
        fingers.append((p[ip : ip + 3], ca.reshape(p[ip + 3 : ip + 12], 3, 3)))
        ip += 12
    env_rel = []
    for _ in range(n_env):
        env_rel.append(p[ip : ip + 3])
        ip += 3
    if sliding:
        slide_rel, slide_dir = p[ip : ip + 3], p[ip + 3 : ip + 6]
        ip += 6
    w_g, v = p[ip : ip + 6], p[ip + 6 : ip + 12]
    mu, inv_er, sigma, mu_env = p[ip + 12], p[ip + 13], p[ip + 14], p[ip + 15]
    d_f, d_e = p[ip + 16], p[ip + 17]

    t = x[0]
    force = ca.SX.zeros(3)
    moment = ca.SX.zeros(3)
    cones, ineq = [], []
    ix = 1
    for c, R in fingers:
        fx, fy, fz, mz = x[ix], x[ix + 1], x[ix + 2], x[ix + 3]
        ix += 4
        f = ca.mtimes(R, ca.vertcat(fx, fy, fz))
        force += f
        moment += ca.cross(c, f) + mz * R[:, 2]
        cones.append(soc(ca.vertcat(fx, fy, mz * inv_er), mu * fz + d_f))
        ineq += [sigma * fz - mz, sigma * fz + mz]
    for pe in env_rel:
        g = x[ix : ix + 3]
        ix += 3
        force += g
        moment += ca.cross(pe, g)
        cones.append(soc(g[:2], mu_env * g[2] + d_e))
    if sliding:
        f = x[ix] * slide_dir
        force += f
        moment += ca.cross(slide_rel, f)
    resid = ca.vertcat(force, moment) + w_g - t * v
    g_cone = ca.vertcat(*cones, *ineq)
    n_in = len(cones) + len(ineq)
    eta_nlp = {"x": x, "p": p, "f": -t, "g": ca.vertcat(resid, g_cone)}
    tag = f"{n_env}_{int(sliding)}"
    solver = ca.nlpsol(f"eta_ipopt_{tag}", "ipopt", eta_nlp, _IPOPT_OPTIONS)
    warm = ca.nlpsol(
        f"eta_ipopt_warm_{tag}",
        "ipopt",
        eta_nlp,
        {**_IPOPT_OPTIONS, **_IPOPT_WARM_OPTIONS},
    )
    feas = ca.nlpsol(
        f"eta_feas_{tag}",
        "ipopt",
        {"x": x, "p": p, "f": ca.sumsqr(resid), "g": g_cone},
        _IPOPT_OPTIONS,
    )
    entry = {
        "solver": solver,
        "warm": warm,
        "feas": feas,
        "nx": nx,
        "n_env": n_env,
        "sliding": sliding,
        "lbg": np.zeros(6 + n_in),
        "ubg": np.concatenate([np.zeros(6), np.full(n_in, np.inf)]),
        "lbg_feas": np.zeros(n_in),
        "ubg_feas": np.full(n_in, np.inf),
    }
    _IPOPT_CACHE[key] = entry
    log.debug("built IPOPT NLPs: %d static env contacts, sliding=%s", n_env, sliding)
    return entry


def _ipopt_bounds(nlp: dict[str, Any], params: MetricParams) -> tuple[np.ndarray, ...]:
    """Variable bounds ``(lbx, ubx)`` and the initial point ``x0``.

    Besides ``0 <= fz <= f_max``, ``gz >= 0`` and ``fn >= 0``, every contact force
    component gets a box implied by the cones and the force balance (for rotations
    and horizontal translations the environment's normal forces sum to at most
    ``m g + 2 sqrt(1 + mu^2) f_max``; the box is twice that). These boxes do not
    change the optimum; they keep IPOPT's iterates away from the null directions of
    the wrench map (internal forces between two contacts on the pivot axis).
    """
    nx, n_env, sliding = nlp["nx"], nlp["n_env"], nlp["sliding"]
    fm = params.f_max
    big = 2.0 * (params.mass * abs(GRAVITY[2]) + 2.0 * math.sqrt(1.0 + params.mu**2) * fm) + 1.0
    lbx = np.full(nx, -np.inf)
    ubx = np.full(nx, np.inf)
    x0 = np.zeros(nx)
    m_max = min(params.sigma, params.mu * params.e_r) * fm
    for k in range(2):
        i = 1 + 4 * k
        lbx[i : i + 4] = [-params.mu * fm, -params.mu * fm, 0.0, -m_max]
        ubx[i : i + 4] = [params.mu * fm, params.mu * fm, fm, m_max]
        x0[i + 2] = 0.5 * fm
    for j in range(n_env):
        i = 9 + 3 * j
        lbx[i : i + 3] = [-params.mu_env * big, -params.mu_env * big, 0.0]
        ubx[i : i + 3] = [params.mu_env * big, params.mu_env * big, big]
        x0[i + 2] = params.mass * abs(GRAVITY[2]) / max(n_env, 1)
    if sliding:
        lbx[nx - 1], ubx[nx - 1] = 0.0, big
        x0[nx - 1] = params.mass * abs(GRAVITY[2])
    return lbx, ubx, x0


def _ipopt_params(prob: _Problem, params: MetricParams, i: int) -> np.ndarray:
    parts = []
    for k in range(2):
        parts += [prob.c_rel[i, k], prob.frames[i, k].ravel(order="F")]
    parts += list(prob.env_rel)
    if prob.slide_rel is not None:
        parts += [prob.slide_rel, prob.slide_dir]
    parts += [
        prob.w_g,
        prob.v,
        np.array(
            [
                params.mu,
                1.0 / params.e_r,
                params.sigma,
                params.mu_env,
                float(params.mu * params.f_max <= _APEX_TOL),
                float(params.mu_env <= _APEX_TOL),
            ]
        ),
    ]
    return np.concatenate(parts)


def _solve_ipopt(prob: _Problem, params: MetricParams) -> np.ndarray:
    """eta of every candidate of the batch with the cached IPOPT NLPs.

    Candidate ``i`` is warm-started from candidate ``i - 1``'s primal-dual solution
    (neighbouring cells have nearly the same optimum); when that does not
    converge it is solved again from the fixed cold-start point. When IPOPT still
    does not converge (or reports infeasibility), the phase-1 problem decides: a
    wrench residual above :data:`_FEAS_TOL` proves infeasibility (``-inf``);
    otherwise the eta NLP is solved from the phase-1 point.

    Raises:
        MetricError: IPOPT fails on a feasible candidate.
    """
    sliding = prob.slide_rel is not None
    nlp = _ipopt_nlp(int(prob.env_rel.shape[0]), sliding)
    cold, warm, feas = nlp["solver"], nlp["warm"], nlp["feas"]
    lbx, ubx, x0 = _ipopt_bounds(nlp, params)
    bounds = {"lbx": lbx, "ubx": ubx, "lbg": nlp["lbg"], "ubg": nlp["ubg"]}
    n = prob.c_rel.shape[0]
    eta = np.empty(n)
    last = None  # previous candidate's solution, for the warm start
    last_infeasible = False
    for i in range(n):
        p = _ipopt_params(prob, params, i)
        status = "not tried"
        if not last_infeasible:
            if last is not None and _WARM_START:
                sol = warm(x0=last["x"], lam_x0=last["lam_x"], lam_g0=last["lam_g"], p=p, **bounds)
                status = warm.stats()["return_status"]
            if status not in _IPOPT_OK and status not in _IPOPT_INFEASIBLE:
                sol = cold(x0=x0, p=p, **bounds)
                status = cold.stats()["return_status"]
            if status in _IPOPT_OK:
                eta[i] = -float(sol["f"])
                last = sol
                continue
        # Phase 1: after an infeasible neighbour, or when IPOPT did not converge.
        ph1 = feas(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=nlp["lbg_feas"], ubg=nlp["ubg_feas"])
        f_status = feas.stats()["return_status"]
        if f_status not in _IPOPT_OK:
            raise MetricError(
                f"IPOPT failed on candidate {i} of {n}: {status}; phase 1: {f_status}"
            )
        residual = math.sqrt(max(float(ph1["f"]), 0.0))
        last_infeasible = residual > _FEAS_TOL
        if last_infeasible:
            eta[i] = -np.inf
            continue
        sol = cold(x0=ph1["x"], p=p, **bounds)
        status2 = cold.stats()["return_status"]
        if status2 not in _IPOPT_OK:
            raise MetricError(
                f"IPOPT failed on candidate {i} of {n}: {status}, then {status2} from a "
                f"feasible point (phase-1 residual {residual:.1e})"
            )
        eta[i] = -float(sol["f"])
        last = sol
    return eta


# --- CVXPY / Clarabel ---------------------------------------------------------

_CVXPY_CACHE: dict[tuple[int, bool], dict[str, Any]] = {}


def _cvxpy_problem(n_env: int, sliding: bool) -> dict[str, Any]:
    """The parametric (DPP) CVXPY problem of one contact structure, built once."""
    key = (n_env, sliding)
    if key in _CVXPY_CACHE:
        return _CVXPY_CACHE[key]
    import cvxpy as cp

    t = cp.Variable(name="t")
    fingers = [cp.Variable(4, name=f"finger{k}") for k in range(2)]
    G = [cp.Parameter((6, 4), name=f"G{k}") for k in range(2)]
    mu = cp.Parameter(nonneg=True, name="mu")
    inv_er = cp.Parameter(nonneg=True, name="inv_er")
    sigma = cp.Parameter(nonneg=True, name="sigma")
    f_max = cp.Parameter(nonneg=True, name="f_max")
    mu_env = cp.Parameter(nonneg=True, name="mu_env")
    w_g = cp.Parameter(6, name="w_g")
    v = cp.Parameter(6, name="v")
    total = w_g
    cons = []
    for k in range(2):
        f = fingers[k]
        total = total + G[k] @ f
        cons += [
            cp.SOC(mu * f[2], cp.hstack([f[0], f[1], inv_er * f[3]])),
            cp.abs(f[3]) <= sigma * f[2],
            f[2] >= 0,
            f[2] <= f_max,
        ]
    E = [cp.Parameter((6, 3), name=f"E{j}") for j in range(n_env)]
    env = [cp.Variable(3, name=f"env{j}") for j in range(n_env)]
    for j in range(n_env):
        total = total + E[j] @ env[j]
        cons += [cp.SOC(mu_env * env[j][2], env[j][:2]), env[j][2] >= 0]
    w_s = fn = None
    if sliding:
        w_s = cp.Parameter(6, name="w_s")
        fn = cp.Variable(nonneg=True, name="fn")
        total = total + fn * w_s
    cons.append(total == t * v)
    problem = cp.Problem(cp.Maximize(t), cons)
    entry = {
        "problem": problem,
        "G": G,
        "E": E,
        "w_s": w_s,
        "w_g": w_g,
        "v": v,
        "mu": mu,
        "inv_er": inv_er,
        "sigma": sigma,
        "f_max": f_max,
        "mu_env": mu_env,
    }
    _CVXPY_CACHE[key] = entry
    return entry


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _finger_wrench_matrix(c: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(6, 4) map of ``(fx, fy, fz, mz)`` in the contact frame to the world wrench about ref."""
    G = np.zeros((6, 4))
    G[:3, :3] = R
    G[3:, :3] = _skew(c) @ R
    G[3:, 3] = R[:, 2]
    return G


def _solve_cvxpy(prob: _Problem, params: MetricParams) -> np.ndarray:
    try:
        import cvxpy as cp
    except ImportError as e:  # pragma: no cover - dev dependency
        raise MetricError(
            f'solver "cvxpy" needs the dev dependencies cvxpy and clarabel ({e})'
        ) from None
    sliding = prob.slide_rel is not None
    P = _cvxpy_problem(int(prob.env_rel.shape[0]), sliding)
    P["mu"].value = params.mu
    P["inv_er"].value = 1.0 / params.e_r
    P["sigma"].value = params.sigma
    P["f_max"].value = params.f_max
    P["mu_env"].value = params.mu_env
    P["w_g"].value = prob.w_g
    P["v"].value = prob.v
    for j, pe in enumerate(prob.env_rel):
        P["E"][j].value = np.vstack([np.eye(3), _skew(pe)])
    if sliding:
        d = prob.slide_dir
        P["w_s"].value = np.concatenate([d, np.cross(prob.slide_rel, d)])
    n = prob.c_rel.shape[0]
    eta = np.empty(n)
    problem = P["problem"]
    for i in range(n):
        for k in range(2):
            P["G"][k].value = _finger_wrench_matrix(prob.c_rel[i, k], prob.frames[i, k])
        try:
            problem.solve(solver=cp.CLARABEL)
        except cp.error.SolverError as e:
            raise MetricError(f"Clarabel failed on candidate {i} of {n}: {e}") from None
        if problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            eta[i] = float(problem.value)
        elif problem.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            eta[i] = -np.inf
        else:
            raise MetricError(f"Clarabel failed on candidate {i} of {n}: {problem.status}")
    return eta


# ---------------------------------------------------------------------------
# Segments
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class MetricResult:
    """Raw eta of every candidate for every segment.

    Attributes:
        eta: (S, N) raw eta (N for a translation, N m otherwise); ``-inf`` where
            infeasible, ``nan`` for unsupported candidates (not solved).
        solver: The solver used (``fast``, ``ipopt`` or ``cvxpy``).
        time_s: Total wall time (s).
        per_segment_time_s: (S,) wall time per segment (s); with the fast solver, which
            solves segments of the same structure in one batch, each segment's share
            of its batch by candidates.
        n_solved: (S,) number of SOCPs solved per segment (the supported candidates).
        n_infeasible: (S,) number of infeasible supported candidates per segment.
    """

    eta: np.ndarray
    solver: str
    time_s: float
    per_segment_time_s: np.ndarray
    n_solved: np.ndarray | None = None
    n_infeasible: np.ndarray | None = None


def _world_geometry(candidates: Candidates, oMb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Candidate contacts and inward normals (N, 2, 3) in the world at box pose ``oMb``."""
    R, p = oMb[:3, :3], oMb[:3, 3]
    return candidates.contacts_body @ R.T + p, candidates.normals_body @ R.T


def _check_extents(candidates: Candidates, object_model: Any) -> None:
    box = getattr(object_model, "box", None)
    if candidates.extents is None or box is None:
        return
    if not np.allclose(candidates.extents, np.asarray(box.extents, dtype=float), atol=1e-9):
        raise MetricError(
            f"candidates were made for box extents {candidates.extents.tolist()}, "
            f"but the object's box has extents {np.asarray(box.extents).tolist()}"
        )


def evaluate_segments(
    candidates: Candidates,
    object_model: Any,
    segments: Any,
    params: MetricParams,
    solver: str = DEFAULT_SOLVER,
) -> MetricResult:
    """eta of every supported candidate for every segment (at the segment's start pose).

    The segment poses are poses of the object's box frame, so a body-frame point
    ``b`` is at ``segment.start_pose @ b`` in the world; gravity acts at the box
    centre ``segment.start_pose[:3, 3]``.

    Args:
        candidates: From :func:`make_candidates` on ``object_model.box.extents``.
        object_model: The :class:`regrasp_exec.point_cloud.ObjectModel`.
        segments: The :class:`regrasp_exec.screws.Segment` sequence.
        params: Physical parameters.
        solver: ``"ipopt"``, ``"cvxpy"`` or ``"fast"``.

    Returns:
        The :class:`MetricResult`.

    Raises:
        MetricError: Solver unavailable or failed, or candidates of another box.
    """
    if solver not in SOLVERS:
        raise MetricError(f'solver "{solver}" not in {list(SOLVERS)}')
    _check_extents(candidates, object_model)
    segments = tuple(segments)
    n = len(candidates)
    idx = np.flatnonzero(candidates.supported)
    eta = np.full((len(segments), n), np.nan)
    seg_time = np.zeros(len(segments))
    n_inf = np.zeros(len(segments), dtype=int)
    t_all = time.perf_counter()
    if solver == "fast" and idx.size:
        # All segments in one call: those of the same SOCP structure share a batch.
        eta, seg_time = _evaluate_fast(candidates, idx, segments, params, eta)
    for s, seg in enumerate(segments):
        if solver != "fast" and idx.size:
            t0 = time.perf_counter()
            oMb = np.asarray(seg.start_pose, dtype=float)
            contacts, normals = _world_geometry(candidates, oMb)
            eta[s, idx] = solve_eta(
                contacts[idx],
                normals[idx],
                seg.screw,
                oMb[:3, 3],
                seg.env_points,
                seg.env_sliding,
                params,
                solver=solver,
            )
            seg_time[s] = time.perf_counter() - t0
        n_inf[s] = int(np.sum(np.isneginf(eta[s, idx])))
        log.info(
            "metric segment %d (%s): %d candidates solved (%d infeasible) in %.3f s with %s",
            s,
            getattr(seg, "kind", "?"),
            idx.size,
            n_inf[s],
            seg_time[s],
            solver,
        )
    return MetricResult(
        eta=eta,
        solver=solver,
        time_s=time.perf_counter() - t_all,
        per_segment_time_s=seg_time,
        n_solved=np.full(len(segments), idx.size, dtype=int),
        n_infeasible=n_inf,
    )


def _evaluate_fast(
    candidates: Candidates, idx: np.ndarray, segments: tuple, params: MetricParams, eta: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The fast path of :func:`evaluate_segments`: every segment through one call of
    :func:`regrasp_exec.metric_fast.solve_batches` (segments of the same SOCP
    structure share a batch). Returns (eta filled in, per-segment share of the time)."""
    from .metric_fast import raise_on_failure, solve_batches

    problems = []
    for seg in segments:
        oMb = np.asarray(seg.start_pose, dtype=float)
        contacts, normals = _world_geometry(candidates, oMb)
        axis, point, translation = _screw_parts(seg.screw)
        problems.append(
            dict(
                contacts=contacts[idx],
                normals=normals[idx],
                screw_axis=axis,
                screw_point=point,
                translation=translation,
                com=oMb[:3, 3],
                env_points=seg.env_points,
                env_sliding=seg.env_sliding,
                params=params,
            )
        )
    sols = solve_batches(problems)
    for s, sol in enumerate(sols):
        raise_on_failure(sol, f" of segment {s}")
        eta[s, idx] = sol.eta
    return eta, np.array([sol.time_s for sol in sols])


def dump_metric(
    path: str | Path,
    candidates: Candidates,
    object_model: Any,
    segments: Any,
    params: MetricParams,
    result: MetricResult,
) -> Path:
    """Write the ``--dump-metric`` npz (DESIGN.md section 7).

    Per segment ``i`` (0-based): ``contacts_i`` (N, 2, 3) and ``normals_i`` (N, 2, 3,
    inward) in the world at the segment's start pose, ``eta_i`` (N,) raw eta (nan
    for unsupported candidates), ``screw_i`` (7: axis, point, pitch; pitch inf for a
    translation), ``translation_i`` (bool), ``env_points_i`` (M, 3),
    ``env_sliding_i`` (3, zeros when static), ``com_i`` (3); scalars ``mass``,
    ``mu``, ``e_r``, ``sigma``, ``f_max``, ``mu_env``. Also ``n_segments``,
    ``supported`` (N,), ``solver`` and ``time_s``.

    Args:
        path: The ``.npz`` file to write (its folder must exist).
        candidates: The candidates.
        object_model: The object (its box must match the candidates).
        segments: The segments.
        params: The parameters the metric was computed with.
        result: The :class:`MetricResult` of :func:`evaluate_segments`.

    Returns:
        The path written.

    Raises:
        MetricError: When ``result`` does not match the segments and candidates.
    """
    _check_extents(candidates, object_model)
    segments = tuple(segments)
    if result.eta.shape != (len(segments), len(candidates)):
        raise MetricError(
            f"metric result of shape {result.eta.shape} does not match "
            f"{len(segments)} segments x {len(candidates)} candidates"
        )
    out: dict[str, np.ndarray] = {
        "n_segments": np.array(len(segments)),
        "supported": candidates.supported.copy(),
        "solver": np.array(result.solver),
        "time_s": np.array(result.time_s),
        "mass": np.array(params.mass),
        "mu": np.array(params.mu),
        "e_r": np.array(params.e_r),
        "sigma": np.array(params.sigma),
        "f_max": np.array(params.f_max),
        "mu_env": np.array(params.mu_env),
    }
    for i, seg in enumerate(segments):
        oMb = np.asarray(seg.start_pose, dtype=float)
        contacts, normals = _world_geometry(candidates, oMb)
        axis, point, translation = _screw_parts(seg.screw)
        out[f"contacts_{i}"] = contacts
        out[f"normals_{i}"] = normals
        out[f"eta_{i}"] = result.eta[i].copy()
        out[f"screw_{i}"] = np.concatenate([axis, point, [float(seg.screw.pitch)]])
        out[f"translation_{i}"] = np.array(translation)
        out[f"env_points_{i}"] = np.asarray(seg.env_points, dtype=float).reshape(-1, 3)
        out[f"env_sliding_{i}"] = np.asarray(seg.env_sliding, dtype=float).reshape(3)
        out[f"com_{i}"] = oMb[:3, 3].copy()
    path = Path(path)
    with path.open("wb") as fh:
        np.savez(fh, **out)
    log.info("metric dump: %d segments x %d candidates -> %s", len(segments), len(candidates), path)
    return path
