"""GPMN-ENMPC on the inverted pendulum, paper mode (SPEC §2 Example 1, Table 1).

Each cell of Table 1 (T in {0.6, 0.8, 1.0, 1.5}, guide order k in {1, 2}, x0 in
{(-1, 2), (0.5, -1)}) is run in SPEC's closest setting: the reduced pendulum model with the
physical coefficient 0.1, RK4 at 0.01 s with the GPMN law as continuous state feedback,
theta re-optimised every 0.1 s (Euler predictions at T_o = 0.1, Z = 1e-4 I, |theta| <= 300)
and J integrated to 20 s. Two optimisers: the document's GA (50 generations x 50, batched)
and our CMA-ES under a 4.5 ms budget per optimisation. PMN's cost growth is reported too.

Not yet here (see the closing note of this session): physics mode on the MuJoCo cart-pole,
Table 2 (GA effort), Table 3 (Primbs), the omni-robot and helicopter experiments.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from controllers.enmpc import (
    PENDULUM_TABLE1,
    PENDULUM_X0,
    GeneticOptimiser,
    PMNController,
    closed_loop_cost,
    pendulum_enmpc,
    pendulum_setting,
)
from plants.trajectory import write_json

HORIZONS = (0.6, 0.8, 1.0, 1.5)


def _cell(T: float, index: int, order: int, optimiser: str, seed: int) -> dict[str, Any]:
    setting = pendulum_setting(order)
    opt = GeneticOptimiser(seed=seed) if optimiser == "ga" else None
    result = closed_loop_cost(pendulum_enmpc(T, order, opt), np.array(PENDULUM_X0[index]),
                              setting.stage_cost)
    return {"cost": result.cost, "converged": bool(result.converged),
            "opt_ms": np.asarray(result.opt_ms, float)}


def run(out: Path, quick: bool = False, seed: int = 0) -> dict[str, Any]:
    """Table 1 in paper mode (``quick``: the T = 0.8, k = 1 cells only)."""
    horizons = (0.8,) if quick else HORIZONS
    orders = (1,) if quick else (1, 2)
    rows, times = [], {"cma_es": [], "ga_50x50": []}
    for T in horizons:
        for index, x0 in enumerate(PENDULUM_X0):
            for order in orders:
                cells = {name: _cell(T, index, order, kind, seed)
                         for name, kind in (("cma_es", "cma"), ("ga_50x50", "ga"))}
                for name, cell in cells.items():
                    times[name].append(cell.pop("opt_ms"))
                rows.append({"case": {"T": T, "x0": list(x0), "k": order},
                             "document": PENDULUM_TABLE1[(T, index, order)],
                             "paper_mode": {name: cell["cost"] for name, cell in cells.items()},
                             "physics_mode": None})
    setting = pendulum_setting(1)
    pmn = {f"J({t:g} s)": closed_loop_cost(PMNController(setting.problem),
                                           np.array(PENDULUM_X0[0]), setting.stage_cost,
                                           t_final=t, tol=0.0).cost
           for t in ((10.0, 20.0) if not quick else (10.0,))}
    metrics = {
        "table1": rows,
        "pmn_cost_growth_from_(-1,2)": pmn,
        "optimiser_ms_median": {k: float(np.median(np.concatenate(v))) for k, v in times.items()},
        "optimiser_ms_p99": {k: float(np.percentile(np.concatenate(v), 99))
                             for k, v in times.items()},
    }
    result = {"experiment": "pendulum-enmpc", "mode": "paper", "metrics": metrics,
              "paper": {"table1": {str(k): v for k, v in PENDULUM_TABLE1.items()},
                        "pmn": "infinite (converges too slowly)"}}
    write_json(out / "metrics.json", result)
    return result
