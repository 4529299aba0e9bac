"""SPEC §2 Example 1: GPMN-ENMPC on the inverted pendulum (He & Han), the study's part.

The document's CLF, rate, stage cost and tables, the closest setting of the study (the
reduced model with the rigid-body coefficient 0.1, Euler predictions at ``T_o = 0.1 s``,
``Z = 1e-4 I``, ``|theta_i| <= 300``), the cases of Tables 1-3 and the plants of the three
modes, each one :func:`plantlab.plants.rollout.rollout`:

paper
    :func:`paper_plant`: the reduced model integrated by RK4 at 0.01 s with the law
    evaluated as continuous state feedback, plans held for each optimisation interval,
    the cost integrated with the state; stopped at ``|x| < TOL``.
euler_plant
    :func:`euler_plant`: the predictor as the plant, Euler steps at the re-planning
    interval with the input held; SPEC's prototype reproduced Table 2's trend only here.
physics
    :func:`physics_plant`: the MuJoCo cart-pole at its 0.01 s sample, the rail made
    :data:`RAIL` long (the controllers balance the pole only, so the cart drifts on).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import mujoco
import numpy as np

from plantlab.controllers.clf import CLFProblem, QuadraticCLF
from plantlab.controllers.enmpc import (
    ENMPC,
    IntervalPolicy,
    PMNController,
    PrimbsRHC,
    QuadraticStageCost,
)
from plantlab.controllers.guides import BernsteinGuide
from plantlab.controllers.population import (
    Budget,
    CMAESOptimiser,
    GeneticOptimiser,
    Optimiser,
)
from plantlab.plants.cartpole import CartPole, CartPoleParams, pendulum_model
from plantlab.plants.metrics import columns, integral_cost
from plantlab.plants.model_plant import ModelPlant
from plantlab.plants.rollout import rollout
from plantlab.plants.trajectory import Trajectory

P = np.array([[151.57, 42.36], [42.36, 12.96]])
"""The CLF matrix of SPEC §2 Example 1 (used as given)."""
SIGMA_SCALE = 0.1
"""``sigma(x) = 0.1 |x|^2``."""
STAGE_Q, STAGE_R = np.diag([20.0, 1.0]), np.array([[0.01]])
"""``l = x' diag(20, 1) x + 0.01 u^2``."""
T_O, Z, THETA_BOUND = 0.1, 1e-4, 300.0
"""Prediction step, weight of ``theta - theta_last``, bound on ``|theta_i|`` (SPEC)."""
X0 = ((-1.0, 2.0), (0.5, -1.0))
"""Table 1 initial states (the second corrected from the extracted (0.5, 1), SPEC §2)."""
HORIZONS = (0.6, 0.8, 1.0, 1.5)
TABLE1 = {
    (0.6, 0, 1): 29.39, (0.6, 0, 2): 28.87, (0.6, 1, 1): 6.54, (0.6, 1, 2): 6.26,
    (0.8, 0, 1): 23.97, (0.8, 0, 2): 23.83, (0.8, 1, 1): 5.02, (0.8, 1, 2): 4.96,
    (1.0, 0, 1): 24.08, (1.0, 0, 2): 24.07, (1.0, 1, 1): 4.96, (1.0, 1, 2): 4.90,
    (1.5, 0, 1): 26.31, (1.5, 0, 2): 24.79, (1.5, 1, 1): 5.11, (1.5, 1, 2): 5.28,
}
"""Document's Table 1: ``(T, index of x0 in X0, k) -> J``."""
TABLE2 = {(100, 50): 26.2, (50, 50): 28.1, (50, 30): 30.8, (50, 20): 43.5, (50, 10): 45.7}
"""Document's Table 2: ``(G, PS) -> J`` (``x0 = (-1, 2), T = 1.5, k = 1``)."""
TABLE3 = {
    ("primbs", 0.1, 100, 50): (2.2075, 31.29), ("primbs", 0.1, 50, 50): (1.8027, 35.75),
    ("primbs", 0.05, 100, 50): (2.9910, 27.73), ("primbs", 0.05, 50, 50): (2.2463, 31.81),
    ("enmpc", 0.1, 50, 50): (1.3961, 28.1), ("enmpc", 0.1, 50, 30): (0.8557, 31.10),
}
"""Document's Table 3: ``(method, T_I, G, PS) -> (s per optimisation, J)``."""
PMN_RESULT = "infinite (converges too slowly)"
"""Table 1's entry for PMN."""
CMA_BUDGET_MS = 4.8
"""Real-time CMA-ES budget per optimisation (target: under 5 ms, SPEC)."""
CMA_GENERATIONS, CMA_RESTARTS = 20, 4
"""Reproducible CMA-ES budget: 20 generations of 48 after the 128 scouts (1088 evaluations
per optimisation), with up to 4 restarts inside it when a run converges early. Chosen with
the compiled criterion (issue #15): it meets Table 1 within 5 % at T = 0.8 and 1.0 and
stays below the document elsewhere, in paper and physics mode, in 3.2-4.4 ms median per
optimisation on the 2-core development machine (2026-12-22, docs/clf-nmpc.md)."""
RAIL = 1e4
"""Physics mode's rail half-length (m), beyond any cart's travel in 20 s (PMN's is the
longest: its pole stays tilted, so the cart keeps accelerating)."""
TOL = 1e-4
"""Paper and Euler runs stop at ``|x| < TOL``."""
DT = 0.01
"""Control sample ``T_s`` and paper mode's RK4 step (s)."""
MODES = ("paper", "euler_plant", "physics")


def model(printed: bool = False):
    """The reduced model (``printed=False``: coefficient 0.1, which reproduces Table 1)."""
    return pendulum_model(CartPoleParams(), printed=printed)


def stage_cost() -> QuadraticStageCost:
    """``l = x' diag(20, 1) x + 0.01 u^2``."""
    return QuadraticStageCost(STAGE_Q, STAGE_R)


def problem(printed: bool = False) -> CLFProblem:
    """``V = x' P x``, ``sigma = 0.1 |x|^2`` on :func:`model`."""
    return CLFProblem(model(printed), QuadraticCLF(P, SIGMA_SCALE))


def guide(order: int = 1) -> BernsteinGuide:
    """Bernstein guide of ``order`` in the two states, ``|theta_i| <= 300``."""
    return BernsteinGuide(2, order, 1, bound=THETA_BOUND)


def cma_budget(ms: float | None = None) -> Budget:
    """The CMA-ES budget: :data:`CMA_GENERATIONS` (reproducible), or ``ms`` of wall time
    per optimisation (real time, varies with the machine's load)."""
    if ms is not None:
        return Budget(evaluations=10**6, ms=ms)
    return Budget(evaluations=128 + 48 * CMA_GENERATIONS)


def cma_optimiser(seed: int = 0) -> CMAESOptimiser:
    """The study's CMA-ES (:data:`CMA_RESTARTS` restarts)."""
    return CMAESOptimiser(seed=seed, restarts=CMA_RESTARTS)


def enmpc(T: float, order: int = 1, optimiser: Optimiser | None = None,
          printed: bool = False, T_I: float = 0.1, budget: Budget | None = None,
          outputs: tuple[str, ...] | None = None) -> ENMPC:
    """:class:`ENMPC` in the study's closest setting; without an ``optimiser`` the
    study's CMA-ES (:func:`cma_optimiser`) under :func:`cma_budget` (unless ``budget``)."""
    if optimiser is None:
        optimiser, budget = cma_optimiser(), budget or cma_budget()
    return ENMPC(problem(printed), guide(order), stage_cost(), T, T_o=T_O, T_I=T_I, dt=DT,
                 Z=Z, optimiser=optimiser, bound=THETA_BOUND, budget=budget, outputs=outputs)


@dataclasses.dataclass(frozen=True)
class Case:
    """One closed loop of the study (hashable, so shared runs are computed once).

    ``method`` is ``"enmpc"``, ``"primbs"`` or ``"pmn"``; ``optimiser`` ``"ga"`` (``G``
    generations of ``PS``) or ``"cma_es"`` (GPMN-ENMPC only).
    """

    T: float
    x0: tuple[float, float] = X0[0]
    order: int = 1
    optimiser: str = "ga"
    G: int = 50
    PS: int = 50
    method: str = "enmpc"
    T_I: float = 0.1

    @property
    def optimiser_name(self) -> str:
        """Timing key: ``pmn``, ``cma_es``, ``ga_50x50``, ``primbs_T_I=0.1_ga_100x50``..."""
        if self.method == "pmn":
            return "pmn"
        if self.optimiser == "cma_es":
            return "cma_es"
        ga = f"ga_{self.G}x{self.PS}"
        return ga if self.method == "enmpc" else f"primbs_T_I={self.T_I:g}_{ga}"

    def label(self) -> str:
        """Legend text."""
        if self.method == "pmn":
            return "PMN"
        return f"{self.method} (k={self.order}, T={self.T:g}) {self.optimiser_name}"

    def describe(self) -> dict[str, Any]:
        """The case as JSON."""
        if self.method == "pmn":
            return {"method": "pmn", "x0": list(self.x0)}
        return {"method": self.method, "T": self.T, "x0": list(self.x0), "k": self.order,
                "T_I": self.T_I, "optimiser": self.optimiser_name}

    def policy(self, seed: int, outputs: tuple[str, ...] | None = None,
               cma_ms: float | None = None) -> IntervalPolicy:
        """A fresh controller (the GA seeded with ``seed``; CMA-ES budget
        :func:`cma_budget`), reading the model's states from ``outputs``."""
        if self.method == "pmn":
            return PMNController(problem(), DT, outputs)
        ga = GeneticOptimiser(population=self.PS, generations=self.G, seed=seed)
        if self.method == "primbs":
            return PrimbsRHC(problem(), stage_cost(), self.T, T_I=self.T_I, dt=DT,
                             optimiser=ga, outputs=outputs)
        if self.optimiser == "ga":
            return enmpc(self.T, self.order, ga, T_I=self.T_I, outputs=outputs)
        return enmpc(self.T, self.order, cma_optimiser(seed), T_I=self.T_I,
                     budget=cma_budget(cma_ms), outputs=outputs)


# ----------------------------------------------------------------------------- modes
def paper_plant() -> ModelPlant:
    """RK4 at :data:`DT` on the reduced model, the law continuous, the cost integrated."""
    return ModelPlant(model(), DT, method="rk4", hold="continuous", running_cost=stage_cost(),
                      name="pendulum-paper", units=("rad", "rad/s"))


def euler_plant(interval: float) -> ModelPlant:
    """The predictor as the plant: Euler steps of ``interval`` with the input held."""
    return ModelPlant(model(), interval, method="euler", hold="sample",
                      running_cost=stage_cost(), name="pendulum-euler", units=("rad", "rad/s"))


def physics_plant() -> CartPole:
    """The MuJoCo cart-pole on a :data:`RAIL` long rail."""
    return CartPole(rail_half_length=RAIL)


def converged(t: float, x: np.ndarray) -> bool:
    """Paper and Euler runs stop at ``|x| < TOL``."""
    return bool(np.linalg.norm(x) < TOL)


def simulate(case: Case, mode: str, seed: int, duration: float,
             cma_ms: float | None = None) -> Trajectory:
    """Run ``case`` in ``mode`` (one of :data:`MODES`) for at most ``duration`` s."""
    if mode == "physics":
        plant = physics_plant()
        policy = case.policy(seed, plant.output_signal.names, cma_ms)
        return rollout(plant, policy, None, duration, [0.0, case.x0[0], 0.0, case.x0[1]],
                       metadata={"case": case.describe(), "mode": mode})
    plant = paper_plant() if mode == "paper" else euler_plant(case.T_I if case.method ==
                                                              "primbs" else 0.1)
    return rollout(plant, case.policy(seed, cma_ms=cma_ms), None, duration, case.x0,
                   stop=converged, metadata={"case": case.describe(), "mode": mode})


def cost(traj: Trajectory) -> float:
    """``J = int l dt`` of a run in any mode (on the model's states)."""
    return integral_cost(traj, stage_cost(), states=model().state_names)


def model_states(traj: Trajectory) -> np.ndarray:
    """``[theta, theta']`` along a run in any mode."""
    return columns(traj, model().state_names)


# ----------------------------------------------------------------------- diagnostics
def cart_travel(traj: Trajectory) -> dict[str, Any]:
    """Cart travel, force peak, saturation and the final pole state of a physics run."""
    states = np.vstack([traj.state, traj.final_state])
    travel = float(np.abs(states[:, 0]).max())
    return {"max_abs_cart_position_m": travel,
            "final_cart_velocity_m_s": float(traj.final_state[2]),
            "reached_rail": travel >= RAIL,
            "max_abs_force_N": float(np.abs(traj.u_applied).max()),
            "saturated_samples": int(traj.saturated.any(axis=1).sum()),
            "final_pole_state_norm": float(np.linalg.norm(traj.final_state[[1, 3]]))}


def pole_model_error(traj: Trajectory) -> dict[str, float]:
    """Reduced model (coefficient 0.1) vs MuJoCo's pole acceleration along a physics run."""
    plant = physics_plant()
    reduced = model()
    gap, peak = 0.0, 0.0
    for x, u in zip(traj.state, traj.u_applied, strict=True):
        plant.set_state(x)
        plant.data.ctrl[:] = u
        mujoco.mj_forward(plant.model, plant.data)
        acc = plant.data.qacc[1]
        gap = max(gap, abs(reduced(x[[1, 3]], u)[1] - acc))
        peak = max(peak, abs(acc))
    return {"max_abs_error_rad_s2": float(gap), "max_abs_pole_acceleration_rad_s2": float(peak)}


def pmn_cost(duration: float) -> float:
    """PMN's ``J`` up to ``duration`` from ``(-1, 2)``: it grows without bound (the
    table's "infinite"; paper mode, not stopped on convergence)."""
    traj = rollout(paper_plant(), PMNController(problem(), DT), None, duration, X0[0])
    return cost(traj)
