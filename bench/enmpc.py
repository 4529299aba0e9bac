"""ENMPC optimisers on the same problems: per-optimisation time and final cost.

Run ``python -m bench.enmpc [--quick] [--json]``. The problems are the optimisation
instants of a paper-mode closed loop of the pendulum GPMN-ENMPC (SPEC §2 Ex. 1, from
x0 = (-1, 2), T = 1.5 s, guide order k = 1 and 2; the loop itself runs with the GA 50 x 50);
at each instant every optimiser minimises the same criterion from the same warm start:
the document's GA (50 generations x 50, batched) and our CMA-ES under a 4.5 ms budget.
Rows: median and p99 ms per optimisation, and the mean relative cost gap of CMA-ES to the
GA on the same problems (negative: CMA-ES found lower criteria). The target is <= 5 ms
median at T = 1.5, k = 1 with a cost no worse than the GA's.

Not yet here: the omni robot and CasADi/IPOPT on the same finite-horizon problem.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bench.common import emit, row
from bench.common import parser as bench_parser
from controllers.enmpc import (
    PENDULUM_X0,
    Budget,
    CMAESOptimiser,
    GeneticOptimiser,
    pendulum_enmpc,
)
from plants.cartpole import CartPoleParams, pendulum_model


def sampled_problems(T: float, order: int, count: int) -> list[tuple[Any, np.ndarray]]:
    """``count`` (controller, state) optimisation instants along a GA-driven closed loop."""
    controller = pendulum_enmpc(T, order, GeneticOptimiser())
    model = pendulum_model(CartPoleParams(), printed=False)
    x = np.array(PENDULUM_X0[0])
    out = []
    for _ in range(count):
        out.append((controller.theta.copy(), x.copy()))
        controller.update(0.0, x)
        for _ in range(10):  # 0.1 s of the GPMN law at 0.01 s (RK4)
            u = controller.problem.gpmn(x, controller.guide(x, controller.theta))
            x = model.rk4(x, u, 0.01)
    return out


def run(quick: bool = False) -> list[dict[str, Any]]:
    rows = []
    count = 8 if quick else 30
    for order in (1, 2):
        problems = sampled_problems(1.5, order, count)
        results: dict[str, dict[str, list[float]]] = {}
        for name, make in (("ga_50x50", lambda: (GeneticOptimiser(), None)),
                           ("cma_es", lambda: (CMAESOptimiser(), Budget(ms=4.5)))):
            ms, costs = [], []
            for theta, x in problems:
                optimiser, budget = make()
                controller = pendulum_enmpc(1.5, order, optimiser, budget=budget)
                controller.theta = theta
                res = optimiser.minimise(lambda th, c=controller, s=x: c.horizon_cost(s, th),
                                         theta, controller.bounds, budget)
                ms.append(res.ms)
                costs.append(res.cost)
            results[name] = {"ms": ms, "cost": costs}
        ga, cma = (np.asarray(results[k]["cost"]) for k in ("ga_50x50", "cma_es"))
        gap = float(np.mean((cma - ga) / np.maximum(np.abs(ga), 1e-9)))
        for name, r in results.items():
            rows.append(row(f"enmpc/pendulum_T1.5_k{order}/{name}/ms_median",
                            float(np.median(r["ms"])), "ms", "target", 5.0))
            rows.append(row(f"enmpc/pendulum_T1.5_k{order}/{name}/ms_p99",
                            float(np.percentile(r["ms"], 99)), "ms", "target", 5.0))
        rows.append(row(f"enmpc/pendulum_T1.5_k{order}/cma_es/cost_gap_vs_ga", gap, "rel",
                        "target", 0.0))
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = bench_parser(__doc__, "fewer problems")
    args = parser.parse_args(argv)
    emit(run(args.quick), args.json)


if __name__ == "__main__":
    main()
