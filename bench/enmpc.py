"""ENMPC optimisers on the same problems: per-optimisation time and final criterion.

Run ``python -m plantlab.bench.enmpc [--quick] [--json]``. Three problem families, each a list of
optimisation instants (warm start ``theta_last``, state ``x``) along a paper-mode closed loop
driven by the document's GA 50 x 50 (update, then ``theta`` held for 0.1 s of RK4 at 0.01 s
under the controller's own GPMN law, :meth:`ENMPC.law`); 30 instants (3 s) per family:

- ``pendulum_T1.5_k1``, ``pendulum_T1.5_k2``: SPEC §2 Ex. 1,
  :func:`plantlab.studies.pendulum_enmpc.enmpc` with
  T = 1.5 s and guide order k = 1, 2 (3 and 6 parameters), from x0 = (-1, 2);
- ``omni``: SPEC §2 Ex. 2, :func:`plantlab.studies.omni_enmpc.enmpc` (T = 3 s, 21 parameters,
  the ball ``|u| <= 20`` inside the projection), from Table 4's first initial state;
- ``helicopter_hinf``: SPEC §2 Ex. 3, the H-inf GPMN-ENMPC of
  :func:`plantlab.studies.helicopter_hinf.hinf_enmpc` on the chain coordinates (T = 2 s,
  100 steps, 18 parameters), from the hover at the origin under the known accelerations;
  its CMA-ES under the study's 800-evaluation budget, peer the 20 ms target; no IPOPT rows
  (measured: about 26 s and 2000+ iterations per solve of the 100-step rollout, failing
  on every instant).

At each instant every optimiser minimises the same criterion, ``ENMPC.horizon_cost``, from the
same warm start within ``|theta_i| <= bound``: the GA 50 x 50 (its rows are the driving loop's
own optimisations), the controller's default CMA-ES (pendulum: 4.8 ms budget; omni: ``sigma0 =
0.5`` under 60 ms) and CasADi/IPOPT (exact Hessian) on the same finite-horizon problem written
symbolically by :func:`symbolic_criterion`: the same ``theta`` parameterisation, Euler rollout,
CLF constraint ``K_V(x) = {a.u <= b}`` and GPMN projection in closed form (pendulum: the
halfspace, ``u = xi - max(a.xi - b, 0) a/|a|^2`` with ``fmax``; omni: the halfspace-ball
projection of :func:`controllers.clf.project_rows` with ``if_else``), so IPOPT faces the kinks
and branches as they are. The NLP is built once per family and re-solved with the parameters
``(x, theta_last)``; only the solve is timed. Every optimiser's final ``theta`` is scored by
the same numpy ``horizon_cost``.

Compiled criterion (issue #15): per family, one batch of 64 candidates (normal, sd 20,
around the first instant's warm start) through the compiled ``ENMPC.horizon_cost`` against
``ENMPC.reference_horizon_cost`` (numpy), median of 200; the GA 50 x 50's median
optimisation on the compiled criterion (the driving loop's) against the same GA on the
numpy one; and the first call of the pendulum's compiled criterion in a fresh process with
empty caches (everything compiles) against warm caches.

Rows per family and optimiser: median and p99 ms per optimisation (peer: the 5 ms target for
the pendulum, the omni controller's 60 ms budget for the omni robot) and the relative criterion
gap to the GA on the same instants, ``(J - J_GA) / |J_GA|``, mean and median (negative: lower
than the GA); for IPOPT also the solves that did not report success (``failures``), those that
ended at the warm start (``at_warm_start``: the criterion is flat wherever the projection is
active, e.g. around ``theta = 0``) and the mean iteration count. Closed-loop rows (pendulum,
T = 1.5, k = 1, 2, from x0 = (-1, 2)): ``J = int l dt`` of the paper-mode rollout over 20 s
with the CMA-ES default (repeated with 5 seeds, as its wall-time budget makes each loop
differ: median, best and worst) beside the GA 50 x 50, and the GA beside the document's
Table 1.
``--quick``: 5 instants per family, 1 s closed loops (no Table 1 row). The target is <= 5 ms
median at T = 1.5, k = 1 at a closed-loop cost no worse than the GA's.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from plantlab import plants
from plantlab.bench.common import emit, row
from plantlab.bench.common import parser as bench_parser
from plantlab.controllers.enmpc import ENMPC
from plantlab.controllers.enmpc_kernel import step_functions
from plantlab.controllers.population import Budget, GeneticOptimiser, Optimiser
from plantlab.plants.rollout import rollout
from plantlab.studies import helicopter_hinf as helicopter
from plantlab.studies import omni_enmpc as omni
from plantlab.studies import pendulum_enmpc as pendulum

T_PENDULUM = 1.5
INSTANTS, QUICK_INSTANTS = 30, 5
T_FINAL, QUICK_T_FINAL = 20.0, 1.0
TARGET_MS = 5.0
HELICOPTER_TARGET_MS = 20.0
CLOSED_LOOP_REPEATS = 5
KERNEL_BATCH, KERNEL_REPEATS = 64, 200
HOLD_STEPS, HOLD_H = 10, 0.01
IPOPT_OPTIONS = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                 "show_eval_warnings": False}
A_ZERO = 1e-30
"""``|a|^2`` below this counts as ``a = 0`` (``controllers.clf``'s threshold)."""
AT_START_TOL = 1e-6
"""IPOPT "ended at the warm start": ``max |theta - theta_last| <= AT_START_TOL * bound``."""


class Instant(NamedTuple):
    """One optimisation instant and the driving GA's result there."""

    theta_last: np.ndarray
    x: np.ndarray
    ga_ms: float
    ga_cost: float


@dataclasses.dataclass
class Family:
    """A problem family: instants, the controller that scores them (its own optimiser and
    budget are the ``cma_es`` rows) and the peer of the ms rows."""

    name: str
    controller: ENMPC
    instants: list[Instant]
    ms_peer: tuple[str, float]
    ipopt: bool = True


# ----------------------------------------------------------------------- problems
def closed_loop_instants(controller: ENMPC, x0: np.ndarray, count: int) -> list[Instant]:
    """``count`` instants along the controller's paper-mode loop (its optimiser drives it).

    At each instant: record ``(theta_last, x)``, :meth:`ENMPC.update`, then hold ``theta``
    for ``HOLD_STEPS`` RK4 steps of ``HOLD_H`` with :meth:`ENMPC.law`.
    """
    x, out = np.asarray(x0, float).copy(), []
    controller.horizon_cost(x, controller.theta)  # load the compiled criterion before timing
    for _ in range(count):
        theta = controller.theta.copy()
        controller.update(0.0, x)
        out.append(Instant(theta, x.copy(), controller.last["opt_ms"],
                           controller.last["predicted_cost"]))
        for _ in range(HOLD_STEPS):
            x = controller.model.step(x, controller.law(x), HOLD_H)
    return out


def pendulum_family(order: int, count: int) -> Family:
    """SPEC §2 Ex. 1 at T = 1.5 s, guide order ``order``, from the first Table 1 state; the
    scoring controller's CMA-ES under its real-time budget."""
    driver = pendulum.enmpc(T_PENDULUM, order, GeneticOptimiser())
    instants = closed_loop_instants(driver, np.array(pendulum.X0[0]), count)
    scorer = pendulum.enmpc(T_PENDULUM, order,
                            budget=pendulum.cma_budget(pendulum.CMA_BUDGET_MS))
    return Family(f"pendulum_T{T_PENDULUM}_k{order}", scorer, instants, ("target", TARGET_MS))


def omni_family(count: int) -> Family:
    """SPEC §2 Ex. 2 (the study's ENMPC) from Table 4's first initial state; the scoring
    controller's CMA-ES under its real-time budget."""
    driver = omni.enmpc()
    driver.optimiser, driver.budget = GeneticOptimiser(), None
    instants = closed_loop_instants(driver, np.array(omni.TABLE4[0][0], float), count)
    scorer = omni.enmpc(budget=omni.cma_budget(omni.CMA_BUDGET_MS))
    return Family("omni", scorer, instants, ("budget", omni.CMA_BUDGET_MS))


def helicopter_family(count: int) -> Family:
    """SPEC §2 Ex. 3's H-inf GPMN-ENMPC on the chain coordinates (T = 2 s, 100 steps, 18
    parameters, the H-infinity tightening inside ``K_V``, eq. 55's index through ``T^-1``)
    from the hover at the origin under the known accelerations; its CMA-ES under the
    study's reproducible budget (800 evaluations)."""
    plant = plants.make("helicopter-nominal")
    controller = helicopter.hinf_enmpc(plant).inner
    driver = helicopter.hinf_enmpc(plant, GeneticOptimiser()).inner
    instants = closed_loop_instants(driver, helicopter.chains(plant).z(np.zeros(8)), count)
    return Family("helicopter_hinf", controller, instants, ("target", HELICOPTER_TARGET_MS),
                  ipopt=False)


def optimiser_run(family: Family, optimiser: Optimiser, budget: Budget | None,
                  reference: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """``(ms, criterion)`` of ``optimiser`` on each instant of ``family`` (``reference``:
    on the numpy criterion instead of the compiled one)."""
    c, ms, cost = family.controller, [], []
    criterion = c.reference_horizon_cost if reference else c.horizon_cost
    for inst in family.instants:
        c.theta = inst.theta_last.copy()
        res = optimiser.minimise(lambda th, s=inst.x: criterion(s, th), c.theta,
                                 c.bounds, budget)
        ms.append(res.ms)
        cost.append(res.cost)
    return np.array(ms), np.array(cost)


# ----------------------------------------------------------------- CasADi / IPOPT
def halfspace_sx(a: Any, b: Any, xi: Any) -> Any:
    """``xi - max(a.xi - b, 0) a/|a|^2``, no step where ``|a|^2 <= A_ZERO`` (``project_rows``)."""
    import casadi as ca

    aa = ca.dot(a, a)
    flat = aa <= A_ZERO
    return xi - ca.if_else(flat, 0, ca.fmax(ca.dot(a, xi) - b, 0) / ca.if_else(flat, 1, aa)) * a


def _into_ball_sx(u: Any, radius: float) -> Any:
    """``u`` scaled onto ``|u| <= radius`` (squared test: no NaN derivative at ``u = 0``)."""
    import casadi as ca

    uu = ca.dot(u, u)
    return ca.if_else(uu <= radius**2, u, radius * u / ca.sqrt(ca.fmax(uu, 1e-300)))


def _orthogonal_sx(a: Any) -> Any:
    """Symbolic ``controllers.clf._orthogonal_unit``: ``e_argmin|a_i|`` minus its ``a`` part."""
    import casadi as ca

    eye = ca.DM.eye(a.shape[0])
    e, best = eye[:, 0], ca.fabs(a[0])
    for i in range(1, a.shape[0]):
        e = ca.if_else(ca.fabs(a[i]) < best, eye[:, i], e)
        best = ca.fmin(best, ca.fabs(a[i]))
    w = e - ca.dot(e, a) / ca.fmax(ca.dot(a, a), 1e-300) * a
    return w / ca.fmax(ca.norm_2(w), 1e-300)


def ball_sx(radius: float) -> Callable[[Any, Any, Any], Any]:
    """Symbolic :func:`controllers.clf.project_rows` with the ball ``|u| <= radius``.

    The same branches with ``if_else``: the ball or the halfspace projection where one is
    feasible, else the point of the sphere ``{a.u = b, |u| = R}`` nearest ``xi``; where the
    set is empty, the steepest-decrease point ``-R a/|a|``. Norms are compared squared and
    square roots sit inside the branches that need them (``if_else`` zeroes the other
    branch's derivative), so no derivative taken is NaN.
    """
    import casadi as ca

    r2 = radius**2

    def project(a: Any, b: Any, xi: Any) -> Any:
        aa, xa = ca.dot(a, a), ca.dot(xi, a)
        flat = aa <= A_ZERO
        safe = ca.if_else(flat, 1, aa)
        ball = _into_ball_sx(xi, radius)
        half = xi - ca.if_else(flat, 0, ca.fmax(xa - b, 0) / safe) * a
        ball_ok = ca.dot(ball, a) <= b
        both = ca.logic_and(ca.logic_not(ball_ok), ca.dot(half, half) > r2)
        w = xi - xa / safe * a
        ww = ca.dot(w, w)
        small = ww <= 1e-24 * ca.fmax(ca.dot(xi, xi), 1)
        w = ca.if_else(small, _orthogonal_sx(a), w / ca.sqrt(ca.fmax(ww, 1e-300)))
        rest = r2 - b * b / safe
        sphere = b / safe * a + ca.if_else(rest > 0, ca.sqrt(ca.fmax(rest, 1e-300)), 0) * w
        out = ca.if_else(both, sphere, ca.if_else(ball_ok, ball, half))
        empty = b < -radius * ca.sqrt(aa) - 1e-12 * (1 + ca.fabs(b))
        steepest = ca.if_else(aa > 0, -radius * a / ca.sqrt(ca.fmax(aa, 1e-300)), ball)
        return ca.if_else(empty, steepest, out)

    return project


def projection_sx(controller: ENMPC) -> Callable[[Any, Any, Any], Any]:
    """The symbolic GPMN projection matching the controller's ``batch.project``."""
    problem = controller.problem
    if problem.u_box is None and problem.u_bound is None:
        return halfspace_sx
    if problem.u_box is None and problem.m > 1:
        return ball_sx(problem.u_bound)
    raise NotImplementedError("symbolic projection: no input limits, or a ball with m > 1")


def symbolic_criterion(controller: ENMPC) -> Any:
    """``casadi.Function (theta, x0, theta_last) -> J``: ``controller.horizon_cost`` symbolically.

    The compiled kernel's two step halves (:func:`controllers.enmpc_kernel.step_functions`:
    the model's batch-first ``f``, ``g`` on CasADi symbols, ``K_V(x) = {a.u <= b}`` from the
    quadratic CLF (with the H-infinity tightening), the guide; the Euler step and the stage
    cost) around the symbolic GPMN projection, over
    ``controller.horizon`` steps of ``T_o``, plus ``(theta - theta_last)' Z (...)``.
    """
    import casadi as ca

    n, p = controller.n, controller.p
    theta, x0, last = ca.SX.sym("theta", p), ca.SX.sym("x0", n), ca.SX.sym("theta_last", p)
    project = projection_sx(controller)
    prepare, advance = step_functions(controller)
    x, cost = x0, 0
    for _ in range(controller.horizon):
        f, g, a, b, xi = prepare(x, theta)
        x, stage = advance(x, f, g, project(a, b, xi))
        cost += stage
    d = theta - last
    cost += ca.bilin(ca.DM(controller.Z), d, d)
    return ca.Function("enmpc_criterion", [theta, x0, last], [cost])


def ipopt_solver(family: Family) -> Any:
    """IPOPT on :func:`symbolic_criterion` (parameters ``[x0, theta_last]``)."""
    import casadi as ca

    c = family.controller
    criterion = symbolic_criterion(c)
    theta, params = ca.SX.sym("theta", c.p), ca.SX.sym("params", c.n + c.p)
    nlp = {"x": theta, "p": params, "f": criterion(theta, params[:c.n], params[c.n:])}
    return ca.nlpsol("enmpc_ipopt", "ipopt", nlp, IPOPT_OPTIONS)


def ipopt_run(family: Family, solver: Any) -> dict[str, np.ndarray]:
    """IPOPT on each instant: solve ms, numpy criterion of its theta, success, iterations."""
    c, out = family.controller, {"ms": [], "cost": [], "success": [], "iterations": [],
                                 "at_start": []}
    lo, hi = c.bounds
    for inst in family.instants:
        c.theta = inst.theta_last.copy()
        start = time.perf_counter()
        sol = solver(x0=c.theta, p=np.r_[inst.x, c.theta], lbx=lo, ubx=hi)
        out["ms"].append(1e3 * (time.perf_counter() - start))
        theta = np.asarray(sol["x"]).ravel()
        stats = solver.stats()
        out["cost"].append(float(c.horizon_cost(inst.x, theta)[0]))
        out["success"].append(bool(stats["success"]))
        out["iterations"].append(stats["iter_count"])
        out["at_start"].append(np.max(np.abs(theta - c.theta)) <= AT_START_TOL * c.bound)
    return {k: np.asarray(v) for k, v in out.items()}


# ------------------------------------------------------------------------- rows
def gap_rows(prefix: str, cost: np.ndarray, ga_cost: np.ndarray) -> list[dict[str, Any]]:
    """Mean and median relative criterion gap to the GA, ``(J - J_GA) / |J_GA|``."""
    rel = (cost - ga_cost) / np.maximum(np.abs(ga_cost), 1e-9)
    return [row(f"{prefix}/cost_gap_vs_ga", float(np.mean(rel)), "rel", "target", 0.0),
            row(f"{prefix}/cost_gap_vs_ga_median", float(np.median(rel)), "rel", "target", 0.0)]


def timing_rows(prefix: str, ms: np.ndarray, peer: tuple[str, float]) -> list[dict[str, Any]]:
    """Median and p99 ms beside the family's peer."""
    return [row(f"{prefix}/ms_median", float(np.median(ms)), "ms", *peer),
            row(f"{prefix}/ms_p99", float(np.percentile(ms, 99)), "ms", *peer)]


def family_rows(family: Family) -> list[dict[str, Any]]:
    """The compiled criterion against numpy; GA, CMA-ES and (when available) IPOPT on
    ``family``'s instants."""
    base = f"enmpc/{family.name}"
    ga_cost = np.array([i.ga_cost for i in family.instants])
    ga_ms = np.array([i.ga_ms for i in family.instants])
    rows = kernel_rows(family, ga_ms) + timing_rows(f"{base}/ga_50x50", ga_ms, family.ms_peer)
    c = family.controller
    ms, cost = optimiser_run(family, c.optimiser, c.budget)
    rows += timing_rows(f"{base}/cma_es", ms, family.ms_peer)
    rows += gap_rows(f"{base}/cma_es", cost, ga_cost)
    return rows + (ipopt_rows(family, ga_cost) if family.ipopt else [])


def kernel_rows(family: Family, ga_ms: np.ndarray) -> list[dict[str, Any]]:
    """The compiled horizon cost against the numpy reference: one batch of
    ``KERNEL_BATCH`` candidates around the first instant's warm start (median of
    ``KERNEL_REPEATS``), and the GA 50 x 50's optimisations on the same instants."""
    c, first = family.controller, family.instants[0]
    base = f"enmpc/{family.name}"
    thetas = first.theta_last + np.random.default_rng(0).normal(0.0, 20.0,
                                                                (KERNEL_BATCH, c.p))

    def median_ms(criterion: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> float:
        times = []
        for _ in range(KERNEL_REPEATS):
            start = time.perf_counter()
            criterion(first.x, thetas)
            times.append(1e3 * (time.perf_counter() - start))
        return float(np.median(times))

    c.theta = first.theta_last.copy()
    numpy_ga_ms, _ = optimiser_run(family, GeneticOptimiser(), None, reference=True)
    return [row(f"{base}/horizon_batch{KERNEL_BATCH}_ms", median_ms(c.horizon_cost), "ms",
                "numpy reference", median_ms(c.reference_horizon_cost)),
            row(f"{base}/ga_50x50/ms_median_compiled", float(np.median(ga_ms)), "ms",
                "numpy reference", float(np.median(numpy_ga_ms)))]


def compile_rows() -> list[dict[str, Any]]:
    """First-call time of the pendulum's compiled criterion in a fresh process: with empty
    caches (numba's and the generated modules', so everything compiles) against the same
    caches warm."""
    code = ("import time, numpy as np; start = time.perf_counter(); "
            "from plantlab.studies import pendulum_enmpc as p; c = p.enmpc(1.5, 1); "
            "c.horizon_cost(np.zeros(2), np.zeros((1, c.p))); "
            "print(time.perf_counter() - start)")
    with tempfile.TemporaryDirectory() as folder:
        env = {**os.environ, "PLANTLAB_KERNEL_CACHE": folder, "NUMBA_CACHE_DIR": folder}
        cold, warm = (float(subprocess.run([sys.executable, "-c", code], env=env, check=True,
                                           capture_output=True, text=True).stdout)
                      for _ in range(2))
    return [row("enmpc/kernel/first_call_s_cold_cache", cold, "s", "warm cache", warm)]


def ipopt_rows(family: Family, ga_cost: np.ndarray) -> list[dict[str, Any]]:
    """IPOPT on ``family``: timing, gaps, failures, stalls, iterations."""
    solver = ipopt_solver(family)
    base, n = f"enmpc/{family.name}/casadi_ipopt", len(family.instants)
    r = ipopt_run(family, solver)
    return [
        *timing_rows(base, r["ms"], family.ms_peer),
        *gap_rows(base, r["cost"], ga_cost),
        row(f"{base}/failures", float(np.sum(~r["success"])), "count", "problems", n),
        row(f"{base}/at_warm_start", float(np.sum(r["at_start"])), "count", "problems", n),
        row(f"{base}/iterations_mean", float(np.mean(r["iterations"])), "iter", "problems", n),
    ]


def closed_loop_rows(order: int, t_final: float, repeats: int) -> list[dict[str, Any]]:
    """Pendulum closed-loop ``J`` over ``t_final``: CMA-ES default vs GA 50 x 50 (vs document).

    The CMA-ES stops on wall time, so its loop is repeated ``repeats`` times with seeds
    0, 1, ...: rows for the median, best and worst ``J`` (the GA is seeded and
    deterministic).
    """
    x0 = np.array(pendulum.X0[0])
    name = f"enmpc/pendulum_T{T_PENDULUM}_k{order}"

    def closed_loop(controller: ENMPC) -> float:
        traj = rollout(pendulum.paper_plant(), controller, None, t_final, x0,
                       stop=pendulum.converged)
        return pendulum.cost(traj)

    ga = closed_loop(pendulum.enmpc(T_PENDULUM, order, GeneticOptimiser()))
    budget = pendulum.cma_budget(pendulum.CMA_BUDGET_MS)
    cma = np.array([closed_loop(pendulum.enmpc(T_PENDULUM, order, pendulum.cma_optimiser(s),
                                               budget=budget)) for s in range(repeats)])
    label = f"closed_loop_J{t_final:g}s"
    rows = [row(f"{name}/cma_es/{label}_{stat}", float(fn(cma)), "J", "ga_50x50", ga)
            for stat, fn in (("median", np.median), ("best", np.min), ("worst", np.max))]
    if t_final >= T_FINAL:
        rows.append(row(f"{name}/ga_50x50/{label}", ga, "J", "document",
                        pendulum.TABLE1[(T_PENDULUM, 0, order)]))
    return rows


def run(quick: bool = False) -> list[dict[str, Any]]:
    """All rows (module docstring); ``quick``: fewer instants, shorter closed loops."""
    count = QUICK_INSTANTS if quick else INSTANTS
    families = [lambda: pendulum_family(1, count), lambda: pendulum_family(2, count),
                lambda: omni_family(count), lambda: helicopter_family(count)]
    rows = compile_rows() + [r for make in families for r in family_rows(make())]
    for order in (1, 2):
        rows += closed_loop_rows(order, QUICK_T_FINAL if quick else T_FINAL,
                                 1 if quick else CLOSED_LOOP_REPEATS)
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = bench_parser(__doc__, f"{QUICK_INSTANTS} instants, {QUICK_T_FINAL:g} s closed loops")
    args = parser.parse_args(argv)
    emit(run(args.quick), args.json)


if __name__ == "__main__":
    main()
