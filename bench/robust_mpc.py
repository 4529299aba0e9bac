"""Robust MPC's FHOCP: IPOPT against scipy's SLSQP on the same problems, same warm starts.

Run ``python -m plantlab.bench.robust_mpc [--quick] [--json]``. Problems: the FHOCPs of
Algorithm 1 (:mod:`plantlab.studies.robust_mpc`, tightened at ``gamma_max``) met along a
paper-mode closed loop under the outward disturbance, recorded per step
(:attr:`plantlab.controllers.robust_mpc.RobustMPC.last_problem`: initial state, the shifted
previous plan as warm start, bounds): the cart-pole at ``N = 20`` (the study's) and
``N = 10``, the omni robot at ``N = 10``; each closed loop starts on a ray out of the origin,
halved until feasible (:func:`plantlab.studies.robust_mpc.feasible_start`).

Both solvers get the same CasADi NLP (:attr:`Transcription.nlp`: multiple shooting on the
plant's own model) with exact first derivatives from CasADi, and the same primal warm start:
IPOPT (the controller's settings; exact Hessian) and SLSQP (``scipy.optimize.minimize``,
its own BFGS Hessian; equality rows as equalities, finite bounds of the other rows as
inequalities, the variable bounds as bounds; ``ftol = 1e-10``, 500 iterations). IPOPT runs
cold in the duals here; ``ipopt_dual_warm`` rows repeat it with the previous solve's duals,
as the controller does. Only the solve is timed.

Rows per problem and solver: median and p99 ms per solve (IPOPT beside the 5 ms target at
``N = 20`` on the cart-pole, the issue's; the others beside IPOPT), the relative cost gap to
IPOPT, failures (no success reported) and the largest constraint violation of the returned
point. ``--quick``: 10 steps per closed loop (default 60).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import scipy.optimize

from plantlab.bench.common import emit, row
from plantlab.bench.common import parser as bench_parser
from plantlab.controllers.robust_mpc import RobustMPC
from plantlab.studies import robust_mpc as study

STEPS, QUICK_STEPS = 60, 10
TARGET_MS = 5.0
PROBLEMS = (("cartpole", 20), ("cartpole", 10), ("omni", 10))
SLSQP_OPTIONS = {"maxiter": 500, "ftol": 1e-10}


def instants(name: str, horizon: int, steps: int) -> tuple[RobustMPC, list[dict[str, Any]]]:
    """Algorithm 1 of ``name`` at ``horizon`` and the FHOCPs of ``steps`` closed-loop
    samples."""
    prob = study.problem(name)
    des = study.design(prob, steps=(1,), horizon=horizon)
    ctrl = study.controller(des, "algorithm1", des.gamma_max)
    ray = 0.5 * np.asarray(prob.x_bound) * np.eye(len(prob.x_bound))[prob.doa_axes[0]]
    x0 = study.feasible_start(ctrl, ray)
    plant = study.paper_plant(des)
    disturbance = study.Disturbance("outward", des.gamma_max, plant,
                                    des.algorithms[1].terminal.p)
    y, recorded = plant.reset(x0), []
    for k in range(steps):
        u = ctrl.compute(k * prob.dt, y, np.zeros_like(y))
        recorded.append(dict(ctrl.last_problem))
        y = plant.step(u, disturbance(k * prob.dt))[0]
    return ctrl, recorded


def _violation(g: np.ndarray, z: np.ndarray, p: dict[str, Any]) -> float:
    """Largest violation of the row and variable bounds at ``z``."""
    with np.errstate(invalid="ignore"):
        parts = [p["lbg"] - g, g - p["ubg"], p["lbx"] - z, z - p["ubx"]]
    return float(max(0.0, *(np.nanmax(v) for v in parts)))


def ipopt_run(ctrl: RobustMPC, problems: list[dict[str, Any]], duals: bool
              ) -> dict[str, np.ndarray]:
    """IPOPT on each problem from its warm start (``duals``: the previous solve's duals)."""
    solver = ctrl.transcription.solver
    ms, cost, ok, viol = [], [], [], []
    previous: dict[str, Any] = {}
    for p in problems:
        bounds = {k: p[k] for k in ("lbx", "ubx", "lbg", "ubg")}
        start = time.perf_counter()
        sol = solver(x0=p["z0"], p=p["x0"], **bounds, **(previous if duals else {}))
        ms.append(1e3 * (time.perf_counter() - start))
        success = bool(solver.stats()["success"])
        previous = ({"lam_x0": sol["lam_x"], "lam_g0": sol["lam_g"]} if success else {})
        z = np.asarray(sol["x"]).ravel()
        ok.append(success)
        cost.append(float(sol["f"]))
        viol.append(_violation(np.asarray(sol["g"]).ravel(), z, p))
    return {"ms": np.array(ms), "cost": np.array(cost), "ok": np.array(ok),
            "violation": np.array(viol)}


def slsqp_run(ctrl: RobustMPC, problems: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """SLSQP on each problem from the same warm start, with CasADi's exact gradient and
    constraint Jacobian."""
    import casadi as ca

    nlp = ctrl.transcription.nlp
    f = ca.Function("f", [nlp["x"], nlp["p"]], [nlp["f"], ca.gradient(nlp["f"], nlp["x"])])
    g = ca.Function("g", [nlp["x"], nlp["p"]], [nlp["g"], ca.jacobian(nlp["g"], nlp["x"])])
    ms, cost, ok, viol = [], [], [], []
    for p in problems:
        start = time.perf_counter()
        res = _slsqp(f, g, p)
        ms.append(1e3 * (time.perf_counter() - start))
        ok.append(bool(res.success))
        cost.append(float(res.fun))
        viol.append(_violation(np.asarray(g(res.x, p["x0"])[0]).ravel(), res.x, p))
    return {"ms": np.array(ms), "cost": np.array(cost), "ok": np.array(ok),
            "violation": np.array(viol)}


def _slsqp(f: Any, g: Any, p: dict[str, Any]) -> scipy.optimize.OptimizeResult:
    """One problem by SLSQP: rows with equal bounds as equalities, the other finite row
    bounds as inequalities, the variable bounds as bounds."""
    x0, lbg, ubg = p["x0"], p["lbg"], p["ubg"]
    eq = np.flatnonzero(lbg == ubg)
    upper = np.flatnonzero(np.isfinite(ubg) & (lbg != ubg))
    lower = np.flatnonzero(np.isfinite(lbg) & (lbg != ubg))

    def objective(z: np.ndarray) -> tuple[float, np.ndarray]:
        value, grad = f(z, x0)
        return float(value), np.asarray(grad).ravel()

    def rows(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        value, jac = g(z, x0)
        return np.asarray(value).ravel(), np.asarray(jac)

    def inequality(z: np.ndarray) -> np.ndarray:
        value = rows(z)[0]
        return np.concatenate([ubg[upper] - value[upper], value[lower] - lbg[lower]])

    def inequality_jac(z: np.ndarray) -> np.ndarray:
        jac = rows(z)[1]
        return np.vstack([-jac[upper], jac[lower]])

    constraints = [{"type": "eq", "fun": lambda z: rows(z)[0][eq] - lbg[eq],
                    "jac": lambda z: rows(z)[1][eq]},
                   {"type": "ineq", "fun": inequality, "jac": inequality_jac}]
    return scipy.optimize.minimize(objective, p["z0"], jac=True, method="SLSQP",
                                   bounds=scipy.optimize.Bounds(p["lbx"], p["ubx"]),
                                   constraints=constraints, options=SLSQP_OPTIONS)


def problem_rows(name: str, horizon: int, steps: int) -> list[dict[str, Any]]:
    """Rows of one problem (module docstring)."""
    ctrl, problems = instants(name, horizon, steps)
    base = f"robust_mpc/{name}_N{horizon}"
    ipopt = ipopt_run(ctrl, problems, duals=False)
    runs = {"ipopt": ipopt, "ipopt_dual_warm": ipopt_run(ctrl, problems, duals=True),
            "slsqp": slsqp_run(ctrl, problems)}
    ipopt_ms = float(np.median(ipopt["ms"]))
    count = len(problems)
    rows = []
    for solver, r in runs.items():
        peer = (("target", TARGET_MS) if solver == "ipopt" and (name, horizon)
                == ("cartpole", 20) else ("ipopt", ipopt_ms))
        rows += [row(f"{base}/{solver}/ms_median", float(np.median(r["ms"])), "ms", *peer),
                 row(f"{base}/{solver}/ms_p99", float(np.percentile(r["ms"], 99)), "ms",
                     *peer)]
        if solver != "ipopt":
            gap = (r["cost"] - ipopt["cost"]) / np.maximum(np.abs(ipopt["cost"]), 1e-12)
            rows.append(row(f"{base}/{solver}/cost_gap_vs_ipopt_max", float(np.max(gap)),
                            "rel", "target", 0.0))
        rows += [row(f"{base}/{solver}/failures", float(np.sum(~r["ok"])), "count",
                     "problems", count),
                 row(f"{base}/{solver}/max_violation", float(np.max(r["violation"])), "abs",
                     "ipopt_tol", 1e-8)]
    return rows


def run(quick: bool = False) -> list[dict[str, Any]]:
    """All rows (module docstring)."""
    steps = QUICK_STEPS if quick else STEPS
    return [r for name, horizon in PROBLEMS for r in problem_rows(name, horizon, steps)]


def main(argv: list[str] | None = None) -> None:
    parser = bench_parser(__doc__, f"{QUICK_STEPS} closed-loop steps per problem")
    args = parser.parse_args(argv)
    emit(run(args.quick), args.json)


if __name__ == "__main__":
    main()
