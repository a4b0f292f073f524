"""The reference solvers of the grasp metric: CasADi + IPOPT and CVXPY + Clarabel.

* ``"ipopt"`` (:func:`solve_ipopt`): CasADi + IPOPT. One parametric NLP per contact structure
  (number of static environment contacts, sliding or not), built once and
  cached at module level, with all geometry in the parameter vector; every
  candidate of every segment calls the same ``nlpsol``. The cones are written
  ``y - ||x||^2 / y >= 0`` (convex and smooth inside the bounds, no degenerate
  apex); each candidate is warm-started from the previous one; a phase-1
  problem (least wrench residual) decides infeasibility when IPOPT does not
  converge. Agrees with Clarabel to about 1e-8 relative.
* ``"cvxpy"`` (:func:`solve_cvxpy`): CVXPY + Clarabel (the paper's approach), the independent
  reference; a dev dependency, imported lazily.

Both solve the model of :mod:`.metric_model` one candidate at a time; the executive's
default is the batched :mod:`.metric_fast`, checked against these.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from ..exceptions import MetricError
from .metric_model import GRAVITY, MetricParams, Problem

log = logging.getLogger(__name__)

__all__ = ["solve_cvxpy", "solve_ipopt"]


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


def _ipopt_params(prob: Problem, params: MetricParams, i: int) -> np.ndarray:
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


def solve_ipopt(prob: Problem, params: MetricParams) -> np.ndarray:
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


def solve_cvxpy(prob: Problem, params: MetricParams) -> np.ndarray:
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
