"""Our CMA-ES against pycma (the ``cma`` package) on the same budgets and problems.

Run ``python -m plantlab.bench.optimisers [--quick] [--json]``.

- Test functions with known optima (0 at ``x* = 0``, Rosenbrock at ``x* = 1``) in 3, 6 and
  18 dimensions on the box ``[-5, 5]^n``: sphere, Rosenbrock, Rastrigin; 2500 evaluations,
  population 48, ``sigma0 = 2``, starts uniform in ``[-4, 4]^n``, seeds 0-4: the median
  final ``f`` and the median wall time per run.
- The ENMPC problems of :mod:`plantlab.bench.enmpc` (pendulum T = 1.5 s, k = 1, 2; omni;
  the helicopter's H-inf ENMPC): at each optimisation instant both minimise the compiled
  ``ENMPC.horizon_cost`` from the same warm start with the study's own CMA-ES settings
  (``sigma0``, population) and reproducible evaluation budget; the median gap to the
  GA 50 x 50 at the same instant and the median ms per optimisation; and pycma again, held
  to the median wall time ours took (``same_time``), as a real-time budget would hold it.

pycma runs its ask-and-tell loop (one ``tell`` per batch of 48, the whole batch evaluated at
once, its own bound handling); ours adds its scouting batch (``theta0``, uniform and
Gaussian scouts). ``--quick``: seeds 0-1, 5 instants.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from plantlab.bench import enmpc as enmpc_bench
from plantlab.bench.common import emit, row
from plantlab.bench.common import parser as bench_parser
from plantlab.controllers.population import Budget, CMAESOptimiser, OptimiseResult

DIMENSIONS, EVALUATIONS, POPULATION, SIGMA0, BOX = (3, 6, 18), 2500, 48, 2.0, 5.0


def sphere(x: np.ndarray) -> np.ndarray:
    return np.sum(x**2, axis=-1)


def rosenbrock(x: np.ndarray) -> np.ndarray:
    return np.sum(100.0 * (x[..., 1:] - x[..., :-1] ** 2) ** 2 + (1.0 - x[..., :-1]) ** 2,
                  axis=-1)


def rastrigin(x: np.ndarray) -> np.ndarray:
    return 10.0 * x.shape[-1] + np.sum(x**2 - 10.0 * np.cos(2.0 * np.pi * x), axis=-1)


FUNCTIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "sphere": sphere, "rosenbrock": rosenbrock, "rastrigin": rastrigin}


class PyCMA:
    """pycma's ``CMAEvolutionStrategy`` behind :class:`plantlab.controllers.population.
    Optimiser`'s interface (the stopping tolerances off; a batch is started only if the
    budget's evaluations and, predicted from the last batch, its time allow it)."""

    def __init__(self, population: int, sigma0: float, seed: int) -> None:
        self.population, self.sigma0, self.seed = population, sigma0, seed

    def minimise(self, cost_batch: Callable[[np.ndarray], np.ndarray], theta0: np.ndarray,
                 bounds: tuple[np.ndarray, np.ndarray], budget: Budget) -> OptimiseResult:
        import cma

        start = time.perf_counter()
        lo, hi = (np.broadcast_to(np.asarray(b, float), np.shape(theta0)) for b in bounds)
        fixed = lo == hi                         # pycma refuses zero-width bounds
        free = ~fixed
        options = {"bounds": [lo[free].tolist(), hi[free].tolist()],
                   "popsize": self.population, "seed": self.seed + 1,
                   "maxfevals": budget.evaluations, "verbose": -9, "tolfun": 0.0,
                   "tolfunhist": 0.0, "tolx": 1e-12, "tolstagnation": 10**9}
        es = cma.CMAEvolutionStrategy(np.clip(theta0, lo, hi)[free], self.sigma0, options)
        best = np.clip(theta0, lo, hi)     # the warm start first, as ours scouts it
        best_cost, evaluations, batch_ms = float(cost_batch(best[None])[0]), 1, 0.0
        while not es.stop() and budget.allows(evaluations + self.population,
                                              1e3 * (time.perf_counter() - start), batch_ms):
            batch_start = time.perf_counter()
            asked = np.array(es.ask())
            full = np.broadcast_to(lo, (len(asked), lo.size)).copy()
            full[:, free] = asked
            cost = np.asarray(cost_batch(full), float)
            evaluations += len(asked)
            es.tell(list(asked), np.where(np.isfinite(cost), cost, 1e300).tolist())
            k = int(np.argmin(cost))
            if cost[k] < best_cost:
                best_cost, best = float(cost[k]), full[k].copy()
            batch_ms = 1e3 * (time.perf_counter() - batch_start)
        return OptimiseResult(best, best_cost, evaluations, 1e3 * (time.perf_counter() - start))


def function_rows(seeds: int) -> list[dict[str, Any]]:
    """Median final ``f`` and ms per run on the test functions (module docstring)."""
    rows = []
    for name, fn in FUNCTIONS.items():
        for n in DIMENSIONS:
            bounds = (np.full(n, -BOX), np.full(n, BOX))
            results: dict[str, list[OptimiseResult]] = {"ours": [], "pycma": []}
            for seed in range(seeds):
                x0 = np.random.default_rng(100 + seed).uniform(-4.0, 4.0, n)
                ours = CMAESOptimiser(population=POPULATION, generations=10**6, scouts=128,
                                      sigma0=SIGMA0, seed=seed, tol=1e-12)
                for label, optimiser in (("ours", ours), ("pycma", PyCMA(POPULATION, SIGMA0,
                                                                         seed))):
                    results[label].append(optimiser.minimise(
                        fn, x0, bounds, Budget(evaluations=EVALUATIONS)))
            median = {k: (float(np.median([r.cost for r in v])),
                          float(np.median([r.ms for r in v]))) for k, v in results.items()}
            rows += [row(f"optimisers/{name}_n{n}/f_median", median["ours"][0], "f", "pycma",
                         median["pycma"][0]),
                     row(f"optimisers/{name}_n{n}/ms_median", median["ours"][1], "ms",
                         "pycma", median["pycma"][1])]
    return rows


def enmpc_rows(count: int) -> list[dict[str, Any]]:
    """Median gap to the GA and ms per optimisation on the ENMPC instants."""
    families = {
        "pendulum_T1.5_k1": lambda: enmpc_bench.pendulum_family(1, count),
        "pendulum_T1.5_k2": lambda: enmpc_bench.pendulum_family(2, count),
        "omni": lambda: enmpc_bench.omni_family(count),
        "helicopter_hinf": lambda: enmpc_bench.helicopter_family(count),
    }
    rows = []
    for name, make in families.items():
        family = make()
        c = family.controller
        ours = c.optimiser
        budget = Budget(evaluations=reproducible_evaluations(name, c))
        ga = np.array([i.ga_cost for i in family.instants])
        out = {}
        pycma = PyCMA(ours.population, ours.sigma0, 0)
        for label, optimiser in (("ours", ours), ("pycma", pycma)):
            out[label] = enmpc_bench.optimiser_run(family, optimiser, budget)
        # pycma again, held to the wall time ours took at each instant's median
        same_time = Budget(evaluations=budget.evaluations, ms=float(np.median(out["ours"][0])))
        out["pycma_same_time"] = enmpc_bench.optimiser_run(family, pycma, same_time)
        gap = {k: float(np.median((cost - ga) / np.maximum(np.abs(ga), 1e-9)))
               for k, (_, cost) in out.items()}
        rows += [row(f"optimisers/enmpc_{name}/gap_vs_ga_median", gap["ours"], "rel",
                     "pycma", gap["pycma"]),
                 row(f"optimisers/enmpc_{name}/gap_vs_ga_median_same_time", gap["ours"], "rel",
                     "pycma in ours' time", gap["pycma_same_time"]),
                 row(f"optimisers/enmpc_{name}/ms_median", float(np.median(out["ours"][0])),
                     "ms", "pycma", float(np.median(out["pycma"][0])))]
    return rows


def reproducible_evaluations(name: str, controller: Any) -> int:
    """The study's reproducible evaluation budget of ``controller``'s family."""
    from plantlab.studies import helicopter_hinf, omni_enmpc, pendulum_enmpc

    if name.startswith("pendulum"):
        return pendulum_enmpc.cma_budget().evaluations
    if name == "omni":
        return omni_enmpc.cma_budget().evaluations
    return helicopter_hinf.cma_budget().evaluations


def run(quick: bool = False) -> list[dict[str, Any]]:
    """All rows (module docstring)."""
    return function_rows(2 if quick else 5) + enmpc_rows(
        enmpc_bench.QUICK_INSTANTS if quick else enmpc_bench.INSTANTS)


def main(argv: list[str] | None = None) -> None:
    parser = bench_parser(__doc__, "seeds 0-1, 5 instants")
    args = parser.parse_args(argv)
    emit(run(args.quick), args.json)


if __name__ == "__main__":
    main()
