"""GPMN-ENMPC vs feedback linearisation on the omni robot, paper mode (SPEC §2 Ex. 2, Table 4).

Paper mode only, on :func:`plants.omni.printed_model` (the document's model with its
printed constants, coupling sign +1). For each of Table 4's ten initial states the cost
``J = int 3(x1^2+x3^2+x5^2) + 5(x2^2+x4^2+x6^2) + |u|^2 dt`` is integrated by
:func:`controllers.enmpc.closed_loop_cost` (RK4 at ``h = 0.01`` s with the law as
continuous state feedback, the cost as an extra RK4 state, stop at ``|x| < 1e-3`` or
``t_final = 15`` s) for

- feedback linearisation, :class:`controllers.feedback_linearization.OmniFL` with
  ``kp = 1, kd = 2`` (a double pole at -1 per axis), unsaturated (``fl``), and the same law
  scaled onto the ball ``|u| <= 20`` (``fl_saturated``, extra, not in the document);
- GPMN-ENMPC: CLF ``V = x'Px`` with SPEC's ``P``, ``sigma = 0.1 |x|^2``, ball
  ``|u| <= 20``, Bernstein guide of order 1 over the six states for the three inputs
  (21 parameters, ``|theta_i| <= THETA_BOUND``), ``Z = 0.1 I``, ``T_I = 0.1``,
  ``T = 3.0`` s with ``T_o = 0.1`` (30 Euler steps), CMA-ES (``sigma0 = 0.5``, 10 %
  of the scouts uniform over the bounds, seeded) under a budget of ``BUDGET_MS = 60`` ms
  per optimisation (checked between batches, so a run overshoots by up to one batch).
  Tuning (first states): ``T = 1`` left theta at 0 (PMN, J ~ 5800, worse than FL); the
  default CMA-ES step (10) and bound (100) saturate the guide and never beat theta = 0;
  ``T = 2, 3`` with ``sigma0 = 0.5``, ``|theta| <= 10`` beat FL and the document.

:func:`omni_batch_dynamics` batches the printed model (checked against it on random
states at construction). Where ``K_V(x) ∩ U`` is empty (the CLF decrease cannot be met
within the ball) the law returns the ball point with the steepest decrease of ``V``,
``-20 a/|a|`` (``CLFProblem(on_empty="steepest")``), and the event is counted
(``infeasible_steps``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from controllers.clf import CLFProblem, QuadraticCLF
from controllers.enmpc import (
    ENMPC,
    Budget,
    CMAESOptimiser,
    IntervalPolicy,
    QuadraticStageCost,
    closed_loop_cost,
)
from controllers.feedback_linearization import OmniFL
from controllers.guides import BernsteinGuide
from plants.omni import ALPHA, printed_model
from plants.trajectory import write_json

_B = np.array([[1.125, 0.125], [0.125, 0.156]])
_B3 = np.array([[1.125, 0.125], [0.125, 1.156]])
OMNI_P = np.block([
    [_B, np.zeros((2, 4))],
    [np.zeros((2, 2)), _B, np.zeros((2, 2))],
    [np.zeros((2, 4)), _B3],
])
"""SPEC §2 Ex. 2 CLF matrix ``blkdiag(B, B, B3)``."""
U_BOUND = 20.0
THETA_BOUND = 10.0
BUDGET_MS = 60.0
HORIZON = 3.0
CMA_SIGMA0 = 0.5
CMA_EXPLORE = 0.1
T_FINAL = 15.0
FL_GAINS = (1.0, 2.0)
OMNI_TABLE4 = (
    ((10, 5, 10, 5, 1, 0), 2661.7, 1377.0),
    ((10, 5, 10, 5, -1, 0), 3619.5, 1345.5),
    ((-10, -5, 10, 5, 1, 0), 2784.9, 1388.5),
    ((-10, -5, 10, 5, -1, 0), 8429.2, 1412.0),
    ((-10, -5, -10, -5, 1, 0), 394970.0, 1349.9),
    ((-10, -5, -10, -5, -1, 0), 4181.6, 1370.9),
    ((10, 5, -10, -5, 1, 0), 3322.0, 1406.0),
    ((10, 5, -10, -5, -1, 0), 1574500000.0, 1452.1),
    ((-5, -2, -10, -5, 1, 0), 1411.2, 856.1),
    ((-10, -5, -5, -2, 1, 0), 1547.5, 850.9),
)
"""Document's Table 4: ``(x0, FL cost, GPMN-ENMPC cost)``."""


def stage_cost() -> QuadraticStageCost:
    """``3(x1^2+x3^2+x5^2) + 5(x2^2+x4^2+x6^2) + |u|^2``."""
    return QuadraticStageCost(np.diag([3.0, 5.0, 3.0, 5.0, 3.0, 5.0]), np.eye(3))


def omni_batch_dynamics(coupling_sign: float = 1.0):
    """Batched printed model ``X (B, 6) -> (f (B, 6), g (B, 6, 3))``.

    Same constants as :func:`plants.omni.printed_model`; verified against it on random
    states (raises ``AssertionError`` otherwise).
    """
    ct, cy, kt, ky, c = 2.3684, 0.2602, 2 * 0.8772, 1.4113, coupling_sign * 0.5921

    def dyn(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f = np.stack([x[:, 1], -ct * x[:, 1] + c * x[:, 3] * x[:, 5], x[:, 3],
                      -ct * x[:, 3] - c * x[:, 1] * x[:, 5], x[:, 5], -cy * x[:, 5]], 1)
        g = np.zeros((x.shape[0], 6, 3))
        ang = x[:, 4:5] + ALPHA
        g[:, 1], g[:, 3], g[:, 5] = kt * np.cos(ang), kt * np.sin(ang), -ky
        return f, g

    model = printed_model(coupling_sign)
    probe = np.random.default_rng(7).uniform(-10, 10, (5, 6))
    f, g = dyn(probe)
    for i, x in enumerate(probe):
        assert np.allclose(f[i], model.f(x), atol=1e-12) and np.allclose(g[i], model.g(x))
    return dyn


class FLPolicy(IntervalPolicy):
    """:class:`OmniFL` as an :class:`IntervalPolicy` (regulation to 0), optional ball."""

    name = "fl-omni"

    def __init__(self, problem: CLFProblem, saturate: bool, h: float = 0.01) -> None:
        super().__init__(problem, h, h)
        self.fl = OmniFL(problem.model, *FL_GAINS)
        self.saturate = saturate
        self.max_norm = 0.0

    def reset(self) -> None:
        """Clears the max-norm record."""
        super().reset()
        self.max_norm = 0.0

    def law(self, x: np.ndarray) -> np.ndarray:
        """``OmniFL.law(x, x)``, scaled onto ``|u| <= 20`` if ``saturate``."""
        u = self.fl.law(x, x)
        norm = float(np.linalg.norm(u))
        if self.saturate and norm > U_BOUND:
            u, norm = u * (U_BOUND / norm), U_BOUND
        self.max_norm = max(self.max_norm, norm)
        return u


def omni_problem() -> CLFProblem:
    """Printed model, ``V = x'Px``, ``sigma = 0.1 |x|^2``, ``|u| <= 20``."""
    return CLFProblem(printed_model(), QuadraticCLF(OMNI_P, 0.1), u_bound=U_BOUND,
                      on_empty="steepest")


def omni_enmpc(seed: int = 0, budget_ms: float = BUDGET_MS, T: float = HORIZON) -> ENMPC:
    """The GPMN-ENMPC of the module docstring."""
    return ENMPC(
        omni_problem(), BernsteinGuide(6, 1, 3, bound=THETA_BOUND), stage_cost(), T,
        T_o=0.1, T_I=0.1, dt=0.01, Z=0.1,
        optimiser=CMAESOptimiser(sigma0=CMA_SIGMA0, explore=CMA_EXPLORE, seed=seed),
        bound=THETA_BOUND, budget=Budget(evaluations=10**6, ms=budget_ms),
        dynamics=omni_batch_dynamics(),
    )


def _single_cost():
    q = stage_cost()
    return lambda x, u: float(q(x, u))


def run(out: Path, quick: bool = False, seed: int = 0) -> dict[str, Any]:
    """Table 4 in paper mode (``quick``: the first two initial states)."""
    out = Path(out)
    cases = OMNI_TABLE4[:2] if quick else OMNI_TABLE4
    cost = _single_cost()
    rows, times, max_norm, fl_norm, infeasible = [], [], 0.0, 0.0, 0
    converged = {}
    for x0, doc_fl, doc_enmpc in cases:
        x = np.array(x0, float)
        fl = FLPolicy(omni_problem(), saturate=False)
        r_fl = closed_loop_cost(fl, x, cost, t_final=T_FINAL, tol=1e-3)
        fl_norm = max(fl_norm, fl.max_norm)
        fls = FLPolicy(omni_problem(), saturate=True)
        r_fls = closed_loop_cost(fls, x, cost, t_final=T_FINAL, tol=1e-3)
        mpc = omni_enmpc(seed)
        r_mpc = closed_loop_cost(mpc, x, cost, t_final=T_FINAL, tol=1e-3)
        times.append(r_mpc.opt_ms)
        max_norm = max(max_norm, float(np.max(np.linalg.norm(r_mpc.inputs, axis=1))))
        infeasible += mpc.problem.empty_events
        converged[str(list(x0))] = {"fl": bool(r_fl.converged), "fl_saturated":
                                    bool(r_fls.converged), "enmpc": bool(r_mpc.converged),
                                    "enmpc_t_end": r_mpc.t_end}
        rows.append({"case": list(x0), "document": {"fl": doc_fl, "enmpc": doc_enmpc},
                     "paper_mode": {"fl": r_fl.cost, "fl_saturated": r_fls.cost,
                                    "enmpc": r_mpc.cost},
                     "physics_mode": None})
    ms = np.concatenate(times)
    metrics = {
        "table4": rows,
        "max_input_norm": max_norm,
        "fl_max_input_norm": fl_norm,
        "infeasible_steps": infeasible,
        "converged": converged,
        "optimiser_ms_median": float(np.median(ms)),
        "optimiser_ms_p99": float(np.percentile(ms, 99)),
        "count_enmpc_below_document_enmpc": sum(
            r["paper_mode"]["enmpc"] < r["document"]["enmpc"] for r in rows),
        "count_enmpc_below_fl": sum(r["paper_mode"]["enmpc"] < r["paper_mode"]["fl"]
                                    for r in rows),
        "count_enmpc_below_fl_saturated": sum(
            r["paper_mode"]["enmpc"] < r["paper_mode"]["fl_saturated"] for r in rows),
        "n_states": len(rows),
    }
    settings = {"model": "plants.omni.printed_model() (coupling sign +1)",
                "integrator": "RK4 h=0.01 s", "t_final": T_FINAL, "tol": 1e-3,
                "T": HORIZON, "T_o": 0.1, "T_I": 0.1, "Z": 0.1, "theta_bound": THETA_BOUND,
                "guide": "Bernstein order 1, 6 states, 3 inputs (21 params)",
                "optimiser": (f"CMAESOptimiser(sigma0={CMA_SIGMA0}, explore={CMA_EXPLORE}, "
                              f"seed={seed}) budget {BUDGET_MS} ms"),
                "fl_gains": {"kp": FL_GAINS[0], "kd": FL_GAINS[1]}, "u_bound": U_BOUND}
    result = {"experiment": "omni-enmpc", "mode": "paper", "metrics": metrics,
              "settings": settings}
    write_json(out / "metrics.json", result)
    return result
