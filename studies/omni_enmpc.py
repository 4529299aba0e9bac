"""SPEC §2 Example 2: GPMN-ENMPC vs feedback linearisation on the omni robot (Table 4).

The document's printed model, CLF, stage cost and Table 4; our GPMN-ENMPC settings
(Bernstein guide of order 1 over the six states for the three inputs, 21 parameters,
``|theta_i| <= THETA_BOUND``, ``Z = 0.1 I``, ``T_I = 0.1``, ``T = 3`` s with ``T_o =
0.1``, CMA-ES with ``sigma0 = 0.5`` and 10 % uniform scouts; see docs/clf-nmpc.md for the
tuning); the FL baseline (``kp = 1, kd = 2``, optionally scaled onto the input ball); the
plants of paper mode (the printed model, RK4 at 0.01 s, the law continuous) and physics
mode (the MuJoCo robot at its 2 ms sample); and the physics diagnostics (wheel slip,
spin-up, base hop, convergence).

Physics mode bounds both laws by the traction ball ``|u| <= OmniRobot.traction_limit()``
(1.84 N m: the document's ball of 20 N m makes the wheels slip, so ``J`` would measure the
friction, not the laws) and holds the guide's constant terms at 0
(``vanish_at_origin``: with them free a yaw offset of 0.36-0.47 rad remains near the
origin on the MJCF-derived model).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from plantlab.controllers.clf import CLFProblem, QuadraticCLF
from plantlab.controllers.enmpc import ENMPC, IntervalPolicy, QuadraticStageCost
from plantlab.controllers.feedback_linearization import OmniFL
from plantlab.controllers.guides import BernsteinGuide
from plantlab.controllers.population import Budget, CMAESOptimiser
from plantlab.plants.metrics import integral_cost
from plantlab.plants.model_plant import ModelPlant
from plantlab.plants.nominal import ControlAffineModel
from plantlab.plants.omni import WHEELS, OmniRobot, omni_model
from plantlab.plants.trajectory import Trajectory

_B = np.array([[1.125, 0.125], [0.125, 0.156]])
_B3 = np.array([[1.125, 0.125], [0.125, 1.156]])
P = np.block([
    [_B, np.zeros((2, 4))],
    [np.zeros((2, 2)), _B, np.zeros((2, 2))],
    [np.zeros((2, 4)), _B3],
])
"""SPEC §2 Ex. 2 CLF matrix ``blkdiag(B, B, B3)``."""
SIGMA_SCALE = 0.1
U_BOUND = 20.0
"""The document's input ball ``|u| <= 20``."""
THETA_BOUND = 10.0
HORIZON, T_O, T_I, Z_WEIGHT = 3.0, 0.1, 0.1, 0.1
CMA_SIGMA0, CMA_EXPLORE = 0.5, 0.1
CMA_BUDGET_MS = 60.0
"""Real-time CMA-ES budget per optimisation (ms)."""
CMA_GENERATIONS = 10
"""Reproducible CMA-ES budget: generations of 48 after the 128 scouts (the optimiser's cap
of 10 generations took 40 ms median in paper mode on the idle development machine, under
:data:`CMA_BUDGET_MS`; 2026-12-15)."""
T_FINAL, PAPER_TOL = 15.0, 1e-3
"""Paper mode runs for ``T_FINAL`` s or until ``|x| < PAPER_TOL``."""
PAPER_DT = 0.01
FL_GAINS = (1.0, 2.0)
PHYSICS_TOL = 1.0
"""Physics mode reports the first time ``|x| < PHYSICS_TOL``."""
TABLE4 = (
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


def printed_model(coupling_sign: float = 1.0) -> ControlAffineModel:
    """The document's printed model (constants 2.3684, 0.5921, 0.2602, 0.8772, 1.4113).

    The garbled text leaves the sign of the ``0.5921`` coupling open; ``coupling_sign = +1``
    (default) reads ``x2' = ... + 0.5921 x4 x6``, ``x4' = ... - 0.5921 x2 x6`` (the sign
    pattern of body-frame Coriolis terms), ``-1`` the opposite.
    """
    return omni_model(
        2.3684, 0.2602, 2 * 0.8772, 1.4113, coupling=coupling_sign * 0.5921,
        description=f"printed model of SPEC §2 Ex. 2 (coupling sign {coupling_sign:+g})",
    )


def stage_cost() -> QuadraticStageCost:
    """``3(x1^2+x3^2+x5^2) + 5(x2^2+x4^2+x6^2) + |u|^2``."""
    return QuadraticStageCost(np.diag([3.0, 5.0, 3.0, 5.0, 3.0, 5.0]), np.eye(3))


def problem(model: ControlAffineModel | None = None, u_bound: float = U_BOUND) -> CLFProblem:
    """``V = x'Px``, ``sigma = 0.1 |x|^2``, ``|u| <= u_bound`` on ``model`` (default: the
    printed model); an empty ``K_V ∩ U`` gives the steepest-decrease point (counted)."""
    return CLFProblem(model or printed_model(), QuadraticCLF(P, SIGMA_SCALE), u_bound=u_bound,
                      on_empty="steepest")


def cma_budget(ms: float | None = None, generations: int = CMA_GENERATIONS) -> Budget:
    """``generations`` of CMA-ES after the scouts (reproducible), or ``ms`` of wall time per
    optimisation."""
    if ms is not None:
        return Budget(evaluations=10**6, ms=ms)
    return Budget(evaluations=128 + 48 * generations)


def enmpc(seed: int = 0, budget: Budget | None = None, T: float = HORIZON,
          clf_problem: CLFProblem | None = None, dt: float = PAPER_DT,
          vanish_at_origin: bool = False, outputs: Sequence[str] | None = None) -> ENMPC:
    """The study's GPMN-ENMPC on ``clf_problem`` (default :func:`problem`), law sampled
    every ``dt``; ``vanish_at_origin`` holds the guide's constant terms at 0."""
    guide = BernsteinGuide(6, 1, 3, bound=THETA_BOUND, vanish_at_origin=vanish_at_origin)
    return ENMPC(
        clf_problem or problem(), guide, stage_cost(), T, T_o=T_O, T_I=T_I, dt=dt,
        Z=Z_WEIGHT, optimiser=CMAESOptimiser(sigma0=CMA_SIGMA0, explore=CMA_EXPLORE,
                                             seed=seed),
        bound=THETA_BOUND, budget=budget or cma_budget(), outputs=outputs,
    )


class FLPolicy(IntervalPolicy):
    """:class:`OmniFL` as an :class:`IntervalPolicy` (regulation to 0), optional ball.

    ``saturate`` scales the law onto the problem's ball ``|u| <= problem.u_bound``; the
    largest norm it commanded is :attr:`max_norm`.
    """

    name = "fl-omni"

    def __init__(self, clf_problem: CLFProblem, saturate: bool, h: float = PAPER_DT,
                 outputs: Sequence[str] | None = None) -> None:
        super().__init__(clf_problem, h, h, outputs)
        self.fl = OmniFL(clf_problem.model, *FL_GAINS)
        self.saturate = saturate
        self.max_norm = 0.0

    def reset(self) -> None:
        """Clears the max-norm record."""
        super().reset()
        self.max_norm = 0.0

    def law(self, x: np.ndarray) -> np.ndarray:
        """``OmniFL.law(x, x)``, scaled onto the ball if ``saturate``."""
        u = self.fl.law(x, x)
        norm = float(np.linalg.norm(u))
        bound = self.problem.u_bound
        if self.saturate and norm > bound:
            u, norm = u * (bound / norm), bound
        self.max_norm = max(self.max_norm, norm)
        return u


# ----------------------------------------------------------------------------- modes
def paper_plant() -> ModelPlant:
    """The printed model, RK4 at 0.01 s, the law continuous, the cost integrated."""
    return ModelPlant(printed_model(), PAPER_DT, method="rk4", hold="continuous",
                      running_cost=stage_cost(), name="omni-paper",
                      units=OmniRobot.state_signal.units)


def paper_controllers(seed: int, budget: Budget | None = None) -> dict[str, IntervalPolicy]:
    """``fl`` (unsaturated, the document's), ``fl_saturated`` (extra) and ``enmpc``."""
    return {"fl": FLPolicy(problem(), saturate=False),
            "fl_saturated": FLPolicy(problem(), saturate=True),
            "enmpc": enmpc(seed, budget)}


def paper_converged(t: float, x: np.ndarray) -> bool:
    """Paper mode stops at ``|x| < PAPER_TOL``."""
    return bool(np.linalg.norm(x) < PAPER_TOL)


def physics_controllers(plant: OmniRobot, u_bound: float, seed: int,
                        budget: Budget | None = None) -> dict[str, IntervalPolicy]:
    """FL scaled onto ``|u| <= u_bound`` and the GPMN-ENMPC (``xi(0) = 0``), both on
    ``plant.nominal``, sampled at ``plant.dt``."""
    model, outputs = plant.nominal, plant.output_signal.names
    return {
        "fl": FLPolicy(problem(model, u_bound), saturate=True, h=plant.dt, outputs=outputs),
        "enmpc": enmpc(seed, budget, clf_problem=problem(model, u_bound), dt=plant.dt,
                       vanish_at_origin=True, outputs=outputs),
    }


def cost(traj: Trajectory) -> float:
    """``J = int l dt`` (RK4-integrated in paper mode; Riemann sum of the applied torques in
    physics mode)."""
    return integral_cost(traj, stage_cost())


# ----------------------------------------------------------------------- diagnostics
def _qpos_columns(plant: OmniRobot, joints: tuple[str, ...]) -> np.ndarray:
    """``qpos`` addresses of named joints."""
    m = plant.model
    return np.array([m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)]
                     for j in joints])


def wheel_slip(plant: OmniRobot, traj: Trajectory, window: float = T_I
               ) -> tuple[np.ndarray, float]:
    """Wheel slip along the drive directions over ``window``-long intervals.

    Returns the mean slip speed ``r (wheel turn - no-slip turn) / window`` (m/s, shape
    ``(K, 3)``; the no-slip rate :meth:`plantlab.plants.omni.OmniRobot.no_slip_wheel_speeds`
    integrated by trapezoids) and the largest wheel rate over the largest no-slip rate
    (1 without slip; wheels spinning up give far more). Averaging over ``window`` removes
    the ripple of the instantaneous rate at roller hand-overs.
    """
    angle = traj.qpos[:, _qpos_columns(plant, WHEELS)]
    no_slip = np.array([plant.no_slip_wheel_speeds(x) for x in traj.state])
    rolled = np.vstack([np.zeros(3), np.cumsum(0.5 * (no_slip[1:] + no_slip[:-1]), 0)])
    slip = plant.constants().wheel_radius * (angle - angle[0] - rolled * traj.dt)
    n = max(1, round(window / traj.dt))
    speed = np.diff(slip[::n], axis=0) / (n * traj.dt)
    ratio = np.abs(np.diff(angle, axis=0)).max() / traj.dt / np.abs(no_slip).max()
    return speed, float(ratio)


def physics_diagnostics(plant: OmniRobot, traj: Trajectory, policy: IntervalPolicy,
                        u_bound: float) -> dict[str, Any]:
    """Cost, input peak, slip, base hop, convergence and CLF events of a physics run."""
    slip, ratio = wheel_slip(plant, traj)
    norm = np.linalg.norm(np.vstack([traj.state, traj.final_state]), axis=1)
    below = np.flatnonzero(norm[:-1] < PHYSICS_TOL)
    height = traj.qpos[:, _qpos_columns(plant, ("z",))[0]]
    empty = policy.problem.empty_events  # FL never projects: 0
    return {
        "cost": cost(traj),
        "max_input_norm": float(np.linalg.norm(traj.u_applied, axis=1).max()),
        "input_bound": u_bound,
        "plant_saturated_samples": int(traj.saturated.any(axis=1).sum()),
        "max_slip_m_s": float(np.abs(slip).max()),
        "max_wheel_speed_ratio": ratio,
        "max_base_height_deviation_m": float(np.abs(height - height[0]).max()),
        "initial_norm": float(norm[0]),
        "max_norm": float(norm.max()),
        "final_norm": float(norm[-1]),
        f"time_to_norm_{PHYSICS_TOL:g}": float(traj.time[below[0]]) if below.size else None,
        "infeasible_samples": int(empty),
        "infeasible_s": empty * traj.dt,
    }
