"""NNGPC optimiser speed and accuracy against peer solvers on the same criterion.

Run ``python -m plantlab.bench.nngpc [--quick] [--json] [--model PATH.npz]``. The problems are the
samples of a closed loop of :class:`controllers.nngpc.NNGPC` (defaults N1=1, N2=10, Nu=2,
rho=0.05, u in [-5, 5]) on the model itself following steps of increasing amplitude
(0.02 .. 0.24 m); each sample's criterion and warm start are recorded, then every solver
minimises the same problems from the same warm start:

- ``ours``: BFGS + soft line search (:mod:`controllers.optim`) as the controller runs it
  (previous sample's inverse Hessian; solver and criterion compiled together,
  :meth:`GPCCriterion.minimize`), ``ours, B0=I`` (the document's start), ``ours, Python
  BFGS`` (:func:`controllers.optim.minimize_bfgs` on the compiled criterion) and ``ours,
  numpy criterion`` (the Python solver on :meth:`GPCCriterion.reference_value_and_grad`);
- ``scipy BFGS (analytic)``: ``scipy.optimize.minimize(method="BFGS")`` with our gradient;
- ``scipy BFGS (FD grad)``: the same with finite-difference gradients;
- ``LM (npccon2)``: Levenberg-Marquardt on the residual vector (NNCTRL ``npccon2`` style,
  lambda halved/doubled by the ratio of actual to predicted decrease);
- bounded (``u`` in [-5, 5]): ours (active set), ``L-BFGS-B`` and CasADi/IPOPT (exact
  Hessian).

The criterion itself: median time of one ``value_and_grad`` (compiled) against
``reference_value_and_grad`` (numpy) over the recorded problems.

Per solver: median and p99 over the problems of the best of three solve times (ms), mean
iterations and criterion evaluations, the
largest and p99 relative cost gap to the best peer (not ours) on each problem,
``(J - J_best) / max(J_best, 1e-8)`` (negative: better than every peer; the criterion is
not convex, so on a rare problem solvers can end in different local minima). ``--json``
rows compare ours with each peer and with the targets (median <= 0.5 ms, p99 <= 2 ms,
gap <= 1e-6).

The default model is NNARX(4,4,1) with 12 units identified on the MuJoCo pneumatic servo
(:func:`plantlab.identification.pipeline.collect_and_fit`, one LM restart; ``--model``
loads a model file). ``--synthetic`` uses a seeded synthetic NNARX(4,4,1) with 12 tanh units and a
pneumatic-like scaling (y_std 0.1 m, u_std 2 V): 8 units carry an orthogonally mixed
integrating ARX (poles 0.995, 0.6, +/-0.67j; mildly saturating), 4 units are random.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from typing import Any

import numba
import numpy as np
import scipy.optimize

from plantlab.bench.common import parser as bench_parser
from plantlab.bench.common import row
from plantlab.controllers.nngpc import NNGPC, GPCCriterion
from plantlab.controllers.nngpc_kernel import value_and_grad
from plantlab.controllers.optim import LinearConstraints, minimize_bfgs
from plantlab.identification.nnarx import NNARXModel, Scaling
from plantlab.studies import pneumatic_servo as study

LEVELS = (0.02, 0.05, -0.05, 0.1, -0.1, 0.2, -0.2, 0.24)
TARGETS = {"median_ms": 0.5, "p99_ms": 2.0, "gap_max": 1e-6}
#: issue #15's targets for the compiled solve and criterion
COMPILED_TARGETS = {"median_ms": 0.05, "p99_ms": 0.2, "criterion_us": 3.0}
GAP_FLOOR = 1e-8
#: runs per solver and problem, the best timed: a 20 us solve right after another solver's
#: 4 ms one measures that solver's cache misses (the first solver run on each problem took
#: 0.10 ms median once, 0.03 ms as the best of 3)
SOLVE_REPEATS = 3
U_LIMIT = 5.0


def pneumatic_like_model(seed: int = 0, hidden: int = 12, alpha: float = 0.25) -> NNARXModel:
    """A seeded synthetic NNARX(4,4,1) plant model (see the module docstring).

    ``alpha`` sets how far the ARX-carrying units leave the linear part of tanh (0.25: the
    one-sample gain shrinks by about 10 % at the ends of the stroke).
    """
    rng = np.random.default_rng(seed)
    arx = np.real(np.poly([0.995, 0.6, 0.67j, -0.67j]))
    target = np.r_[-arx[1:], 0.15, 0.24, 0.09, 0.03]
    w1, w2 = np.zeros((hidden, 9)), np.zeros(hidden + 1)
    mix = np.linalg.qr(rng.normal(size=(8, 8)))[0]
    w1[:8, :8] = alpha * mix.T
    w2[:8] = mix.T @ target / alpha
    w1[8:] = rng.normal(0.0, 0.3, (hidden - 8, 9))
    w2[8:hidden] = rng.normal(0.0, 0.03, hidden - 8)
    w2[-1] = -w2[:hidden] @ np.tanh(w1[:, -1])
    return NNARXModel(study.LAGS, w1, w2, Scaling(0.0, 0.1, 0.0, 2.0),
                      {"dt": 0.1, "source": "plantlab.bench.nngpc.pneumatic_like_model",
                       "seed": seed})


def identified_model(seed: int = 0) -> NNARXModel:
    """NNARX(4,4,1), 12 units, identified on the MuJoCo pneumatic servo (one LM restart)."""
    from plantlab.identification.pipeline import collect_and_fit

    return collect_and_fit("pneumatic", study.SAMPLES, study.HIDDEN, study.LAGS, restarts=1,
                           seed=seed).model


def simulate(model: NNARXModel, controller: NNGPC, reference: np.ndarray,
             record: Callable[[NNGPC], None] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Closed loop of ``controller`` on ``model`` as the plant; ``record`` after each step."""
    lags = model.lags
    start = lags.max_lag
    y, u = np.zeros(reference.size), np.zeros(reference.size)
    for t in range(start, reference.size):
        phi = np.r_[y[t - lags.n:t][::-1], u[t - lags.d - lags.m + 1:t - lags.d + 1][::-1]]
        y[t] = model.predict(phi)
        u[t] = controller.compute(t * controller.dt, np.array([y[t]]),
                                  np.array([reference[t]]))[0]
        if record is not None:
            record(controller)
    return y, u


def sample_problems(model: NNARXModel, samples: int) -> list[dict[str, Any]]:
    """Each closed-loop sample's problem: criterion data and the controller's warm start."""
    controller = NNGPC(model, model.metadata.get("dt", 0.1))
    hold = samples // len(LEVELS)
    reference = np.repeat(LEVELS, hold)
    problems: list[dict[str, Any]] = []

    def record(c: NNGPC) -> None:
        warm, hessian = c.warm_start
        problems.append({"problem": c.criterion.problem, "warm": warm, "hessian": hessian,
                         "solve_ms": c.stats["solve_ms"]})

    simulate(model, controller, reference, record)
    return problems


def _timed(fn: Callable[[], tuple[np.ndarray, int, int]]) -> tuple[float, np.ndarray, int, int]:
    """Best of ``SOLVE_REPEATS`` runs (ms) and the run's outcome."""
    times = []
    for _ in range(SOLVE_REPEATS):
        start = time.perf_counter()
        x, iterations, evaluations = fn()
        times.append(1e3 * (time.perf_counter() - start))
    return min(times), x, iterations, evaluations


def levenberg_marquardt(crit: GPCCriterion, x0: np.ndarray, max_iterations: int = 100,
                        tol: float = 1e-9) -> tuple[np.ndarray, int, int]:
    """npccon2-style LM on ``crit.residuals`` (lambda /2 if ratio > 0.75, x2 if < 0.25)."""
    x, lam = x0.copy(), 1e-3
    res, jac = crit.residuals(x)
    value, evaluations, iterations = res @ res, 1, 0
    while iterations < max_iterations:
        iterations += 1
        grad = jac.T @ res
        step = np.linalg.solve(jac.T @ jac + lam * np.eye(x.size), -grad)
        res_new, jac_new = crit.residuals(x + step)
        evaluations += 1
        value_new = res_new @ res_new
        predicted = -(2.0 * grad @ step + step @ (jac.T @ jac) @ step)
        ratio = (value - value_new) / predicted if predicted > 0 else -1.0
        lam = lam / 2 if ratio > 0.75 else lam * 2 if ratio < 0.25 else lam
        if value_new < value:
            x, res, jac, value = x + step, res_new, jac_new, value_new
        if np.abs(step).max() < tol:
            break
    return x, iterations, evaluations


def _casadi_solver(model: NNARXModel, crit: GPCCriterion) -> Callable[..., Any]:
    """IPOPT on the same criterion built symbolically."""
    import casadi as ca

    n, m, d = model.lags.as_tuple()
    sc, nu, past = model.scaling, crit.Nu, crit.n_past_inputs
    u = ca.SX.sym("u", nu)
    p = ca.SX.sym("p", n + past + crit.N2 + 1)
    y_hist = [(p[i] - sc.y_mean) / sc.y_std for i in range(n)]
    u_past = [(p[n + q] - sc.u_mean) / sc.u_std for q in range(past)]
    w1, w2 = ca.DM(model.w1), ca.DM(model.w2)
    outputs: list[Any] = []
    gain, cost = sc.y_std / crit.output_scale, 0
    for k in range(crit.N2):
        ys = [outputs[k - i] if k - i >= 0 else y_hist[i - k - 1] for i in range(1, n + 1)]
        us = []
        for j in range(m):
            offset = k + 1 - d - j
            us.append(u_past[-offset - 1] if offset < 0
                      else (u[min(offset, nu - 1)] - sc.u_mean) / sc.u_std)
        phi = ca.vertcat(*ys, *us, 1)
        outputs.append(ca.dot(w2[:-1], ca.tanh(w1 @ phi)) + w2[-1])
        if k >= crit.N1 - 1:
            err = ((p[n + past + k] - sc.y_mean) / sc.y_std - outputs[k]) * gain
            cost += err**2
    du = u - ca.vertcat(p[-1], u[:-1])
    cost += crit.rho * ca.dot(du, du)
    opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.tol": 1e-12,
            "ipopt.sb": "yes"}
    return ca.nlpsol("gpc", "ipopt", {"x": u, "p": p, "f": cost}, opts)


def solve_all(model: NNARXModel, problems: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Every solver on every problem: times, costs, iterations, evaluations."""
    reference = NNGPC(model, model.metadata.get("dt", 0.1))
    crit = reference.criterion
    nu = crit.Nu
    box = LinearConstraints.box(np.full(nu, -U_LIMIT), np.full(nu, U_LIMIT))
    bounds = [(-U_LIMIT, U_LIMIT)] * nu
    opts = reference.options
    ipopt = _casadi_solver(model, crit)

    def ours(x0: np.ndarray, hessian: np.ndarray | None, limits: LinearConstraints | None,
             criterion: Callable[[np.ndarray], tuple[float, np.ndarray]] | None = None
             ) -> Callable[[], tuple[np.ndarray, int, int]]:
        """The compiled solver, or minimize_bfgs (Python) on ``criterion``."""
        def run() -> tuple[np.ndarray, int, int]:
            if criterion is None:
                r = crit.minimize(x0, limits, hessian, **opts)
            else:
                r = minimize_bfgs(criterion, x0, constraints=limits, inverse_hessian=hessian,
                                  **opts)
            return r.x, r.iterations, r.evaluations
        return run

    def scipy_min(x0: np.ndarray, **kw: Any) -> Callable[[], tuple[np.ndarray, int, int]]:
        def run() -> tuple[np.ndarray, int, int]:
            r = scipy.optimize.minimize(**kw, x0=x0)
            return r.x, r.nit, r.nfev
        return run

    def run_ipopt(x0: np.ndarray, params: np.ndarray) -> Callable[[], tuple[np.ndarray, int, int]]:
        def run() -> tuple[np.ndarray, int, int]:
            sol = ipopt(x0=x0, p=params, lbx=-U_LIMIT, ubx=U_LIMIT)
            stats = ipopt.stats()
            return np.asarray(sol["x"]).reshape(-1), stats["iter_count"], \
                stats["n_call_nlp_f"]
        return run

    value_grad = crit.value_and_grad
    fd_value = crit.value
    results: dict[str, dict[str, Any]] = {}
    for item in problems:
        y_hist, u_hist, ref, u_prev = item["problem"]
        crit.set_problem(y_hist, u_hist, ref, u_prev)
        warm = item["warm"]
        inside = np.clip(warm, -U_LIMIT, U_LIMIT)
        runs = {
            ("free", "ours"): ours(warm, item["hessian"], None),
            ("free", "ours, B0=I"): ours(warm, None, None),
            ("free", "ours, Python BFGS"): ours(warm, item["hessian"], None,
                                               crit.value_and_grad),
            ("free", "ours, numpy criterion"): ours(warm, item["hessian"], None,
                                                   crit.reference_value_and_grad),
            ("free", "scipy BFGS (analytic)"): scipy_min(
                warm, fun=value_grad, jac=True, method="BFGS", options={"gtol": 1e-9}),
            ("free", "scipy BFGS (FD grad)"): scipy_min(
                warm, fun=fd_value, method="BFGS", options={"gtol": 1e-7}),
            ("free", "LM (npccon2)"): lambda w=warm: levenberg_marquardt(crit, w),
            ("bounded", "ours"): ours(inside, item["hessian"], box),
            ("bounded", "L-BFGS-B"): scipy_min(
                inside, fun=value_grad, jac=True, method="L-BFGS-B", bounds=bounds,
                options={"ftol": 1e-15, "gtol": 1e-10}),
            ("bounded", "CasADi/IPOPT"): run_ipopt(inside, np.r_[y_hist, u_hist, ref, u_prev]),
        }
        for key, fn in runs.items():
            ms, x, iterations, evaluations = _timed(fn)
            entry = results.setdefault("/".join(key), {"ms": [], "cost": [], "iterations": [],
                                                       "evaluations": []})
            entry["ms"].append(ms)
            entry["cost"].append(crit.value(x))
            entry["iterations"].append(iterations)
            entry["evaluations"].append(evaluations)
    for group in ("free", "bounded"):
        names = [k for k in results if k.startswith(group + "/")]
        best = np.min([results[k]["cost"] for k in names if "ours" not in k], axis=0)
        for k in names:
            gap = (np.asarray(results[k]["cost"]) - best) / np.maximum(best, GAP_FLOOR)
            results[k]["gap"] = gap
    return results


@numba.njit(cache=True)
def _repeated_criterion(u: np.ndarray, args: tuple, grad: np.ndarray, n: int) -> float:
    """``n`` criterion + gradient evaluations called from compiled code (as the compiled
    solver calls it)."""
    total = 0.0
    for _ in range(n):
        total += value_and_grad(u, *args, grad)
    return total


def criterion_us(model: NNARXModel, problems: list[dict[str, Any]]
                 ) -> tuple[float, float, float]:
    """Median microseconds of one criterion + gradient at each recorded problem's warm
    start: compiled and called from Python (best of 20 calls), compiled and called from
    compiled code (best of 5 x 200), numpy (best of 20)."""
    crit = NNGPC(model, model.metadata.get("dt", 0.1)).criterion
    grad = np.empty(crit.Nu)
    times: tuple[list[float], list[float], list[float]] = ([], [], [])
    for item in problems:
        crit.set_problem(*item["problem"])
        warm = item["warm"]
        calls = (lambda u=warm: crit.value_and_grad(u),
                 lambda u=warm: _repeated_criterion(u, crit.compiled_arguments, grad, 200),
                 lambda u=warm: crit.reference_value_and_grad(u))
        for fn, per_call, repeats, out in zip(calls, (1, 200, 1), (20, 5, 20), times,
                                              strict=True):
            best = np.inf
            for _ in range(repeats):
                start = time.perf_counter()
                fn()
                best = min(best, time.perf_counter() - start)
            out.append(1e6 * best / per_call)
    return tuple(float(np.median(t)) for t in times)


def summarise(results: dict[str, dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Per solver: median/p99 ms, mean iterations/evaluations, max/p99 relative cost gap."""
    table = {}
    for name, r in results.items():
        if "ms" not in r:
            continue
        table[name] = {"median_ms": float(np.median(r["ms"])),
                       "p99_ms": float(np.percentile(r["ms"], 99)),
                       "iterations": float(np.mean(r["iterations"])),
                       "evaluations": float(np.mean(r["evaluations"])),
                       "gap_max": float(np.max(r["gap"])),
                       "gap_p99": float(np.percentile(r["gap"], 99))}
    return table


def rows(table: dict[str, dict[str, float]], loop_ms: list[float],
         criterion: tuple[float, float, float]) -> list[dict[str, Any]]:
    """JSON rows: ours vs each peer of its group, and vs the targets; the criterion's time
    compiled vs numpy."""
    units = {"median_ms": "ms", "p99_ms": "ms", "iterations": "iter", "gap_max": "rel"}
    out = [row("nngpc/criterion/value_and_grad_us", criterion[0], "us", "numpy reference",
               criterion[2]),
           row("nngpc/criterion/value_and_grad_us[from compiled code]", criterion[1], "us",
               "issue #15 target", COMPILED_TARGETS["criterion_us"])]
    for group in ("free", "bounded"):
        ours = table[f"{group}/ours"]
        for metric, unit in units.items():
            if metric in TARGETS:
                out.append(row(f"nngpc/{group}/{metric}", ours[metric], unit, "target",
                                TARGETS[metric]))
            if metric in COMPILED_TARGETS:
                out.append(row(f"nngpc/{group}/{metric}", ours[metric], unit,
                                "issue #15 target", COMPILED_TARGETS[metric]))
            for name, peer in table.items():
                if name.startswith(group + "/") and name != f"{group}/ours":
                    out.append(row(f"nngpc/{group}/{metric}", ours[metric], unit,
                                    name.split("/", 1)[1], peer[metric]))
    out.append(row("nngpc/closed_loop/compute_ms_median", float(np.median(loop_ms)), "ms",
                    "target", TARGETS["median_ms"]))
    out.append(row("nngpc/closed_loop/compute_ms_p99", float(np.percentile(loop_ms, 99)), "ms",
                    "target", TARGETS["p99_ms"]))
    return out


def format_table(table: dict[str, dict[str, float]], loop_ms: list[float],
                 criterion: tuple[float, float, float]) -> str:
    width = max(len(k) for k in table)
    head = (f"{'solver':<{width}}  {'median ms':>9}  {'p99 ms':>8}  {'iter':>6}  {'evals':>6}"
            f"  {'gap max':>9}  {'gap p99':>9}")
    lines = [head]
    for name, t in table.items():
        lines.append(f"{name:<{width}}  {t['median_ms']:>9.3f}  {t['p99_ms']:>8.3f}  "
                     f"{t['iterations']:>6.2f}  {t['evaluations']:>6.2f}  {t['gap_max']:>9.2e}"
                     f"  {t['gap_p99']:>9.2e}")
    lines.append(f"closed-loop NNGPC.compute (whole sample): median {np.median(loop_ms):.3f} ms, "
                 f"p99 {np.percentile(loop_ms, 99):.3f} ms over {len(loop_ms)} samples")
    lines.append(f"criterion + gradient (median): {criterion[0]:.2f} us compiled called from "
                 f"Python, {criterion[1]:.2f} us called from compiled code (the compiled "
                 f"solver's), {criterion[2]:.2f} us numpy")
    return "\n".join(lines)


def run(quick: bool = False, model_path: str | None = None, synthetic: bool = False
        ) -> tuple[dict[str, dict[str, float]], list[float], tuple[float, float, float]]:
    """Solve the sampled problems with every solver (module docstring)."""
    if synthetic:
        model = pneumatic_like_model()
    else:
        model = NNARXModel.load(model_path) if model_path else identified_model()
    problems = sample_problems(model, 120 if quick else 400)
    results = solve_all(model, problems)
    return (summarise(results), [p["solve_ms"] for p in problems],
            criterion_us(model, problems))


def main(argv: list[str] | None = None) -> None:
    parser = bench_parser(__doc__, "fewer problems")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--model", help="NNARX model file (.npz)")
    source.add_argument("--synthetic", action="store_true",
                        help="the synthetic pneumatic-like model instead of an identified one")
    args = parser.parse_args(argv)
    table, loop_ms, criterion = run(args.quick, args.model, args.synthetic)
    print(json.dumps(rows(table, loop_ms, criterion), indent=2) if args.json
          else format_table(table, loop_ms, criterion))


if __name__ == "__main__":
    main()
