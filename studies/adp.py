"""SPEC §4: adaptive dynamic programming (F. L. Lewis), the studies' part.

The power plant of Wang, Zhou & Wen (1993) with ``Q = I, R = 1`` and the document's two
printed matrices (its CT-HDP result after 40 updates and its "CARE" matrix, which is the
CT-HDP iterate 39 from ``P0 = 0``, not the converged solution); the discrete F-16
short-period game example of Al-Tamimi, Lewis & Abu-Khalaf (2007, T = 0.1 s, gamma = 1);
our model-free Q-learning cases on the MuJoCo cart-pole and helicopter; and the model-free
HDP case on the MuJoCo cart-pole's pole.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.integrate
import scipy.linalg

from plantlab.controllers.adp.basis import bisect_gamma
from plantlab.controllers.linear import LQR
from plantlab.plants.arrays import components, matrix, namespace, stack
from plantlab.plants.batch import open_loop_batch
from plantlab.plants.cartpole import CartPole
from plantlab.plants.errors import PlantError
from plantlab.plants.integrators import rk4
from plantlab.plants.linear import LinearPlant
from plantlab.plants.nominal import ControlAffineModel, output_positions

POWER_PLANT_A = np.array([[-0.0665, 8.0, 0.0, 0.0], [0.0, -3.663, 3.663, 0.0],
                          [-6.86, 0.0, -13.736, -13.736], [0.6, 0.0, 0.0, 0.0]])
POWER_PLANT_B = np.array([[0.0], [0.0], [13.736], [0.0]])
"""Power-plant model of SPEC §4 (Wang, Zhou & Wen 1993)."""
POWER_PLANT_E = np.array([[-8.0], [0.0], [0.0], [0.0]])
"""Its load disturbance input (ours, for the CT game): the load change enters the frequency
deviation ``x1`` with ``-Kp/Tp``, the negative of the generator's ``A[0, 1] = Kp/Tp``."""
POWER_PLANT_MEASURED = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
"""The outputs of the static output-feedback case (ours): ``x2`` and ``x3`` only."""
Q, R = np.eye(4), np.eye(1)
X0 = np.array([1.0, 0.5, -0.5, 0.2])
"""Initial state of the CT-HDP trajectory (ours)."""
DOCUMENT_CARE = np.array([[0.4750, 0.4766, 0.0601, 0.4751], [0.4766, 0.7831, 0.1237, 0.3829],
                          [0.0601, 0.1237, 0.0513, 0.0298], [0.4751, 0.3829, 0.0298, 2.3370]])
"""The document's printed "CARE" matrix (equal to the CT-HDP iterate 39, SPEC §4)."""
DOCUMENT_CT_HDP = np.array([[0.4753, 0.4771, 0.0602, 0.4770], [0.4771, 0.7838, 0.1238, 0.3852],
                            [0.0602, 0.1238, 0.0513, 0.0302], [0.4770, 0.3852, 0.0302, 2.3462]])
"""The document's CT-HDP ``P`` after 40 updates (60 s)."""
DOCUMENT_DT_ADHDP = np.array([[0.4802, 0.4768, 0.0603, 0.4754], [0.4768, 0.7887, 0.1239, 0.3834],
                              [0.0603, 0.1239, 0.0567, 0.0300], [0.4754, 0.3843, 0.0300, 2.3433]])
"""The document's DT ADHDP ``P`` after 400 updates at 0.01 s, as printed (not symmetric:
entry (2, 4) reads 0.3834, entry (4, 2) 0.3843, a misprint of one of them)."""
CT_HDP = {"T": 0.1, "sample_dt": 0.1, "segments_per_update": 15, "updates": 40}
"""The document's CT-HDP setting: samples every 0.1 s, an update every 1.5 s, 60 s."""
ADHDP = {"dt": 0.01, "updates": 400}
"""The document's DT ADHDP setting."""

F16_A = np.array([[0.906488, 0.0816012, -0.0005], [0.0741349, 0.90121, -0.000708383],
                  [0.0, 0.0, 0.132655]])
F16_B = np.array([[-0.00150808], [-0.0096], [0.867345]])
F16_E = np.array([[0.00951892], [0.00038373], [0.0]])
"""Discrete F-16 short-period model used by Al-Tamimi et al. (2007), T = 0.1 s."""
F16_GAMMA = 1.0

MUJOCO_CASES: dict[str, dict[str, Any]] = {
    "cartpole": {"rough": {"pole_mass": 3.0, "cart_mass": 6.0}, "x_scale": 0.003,
                 "probing": 1.0, "duration": 8.0},
    "helicopter": {"rough": {"mass": 2.6, "roll_inertia": 0.06, "pitch_inertia": 0.035},
                   "x_scale": 0.003, "probing": 0.01, "duration": 15.0},
}
"""Model-free Q-learning on the physics, per plant: the deliberately wrong model whose LQR
is the stabilising ``K0`` Bradtke's scheme needs, the state sampling scale and the probing
noise (input units), and the closed-loop comparison's duration (s)."""


POLE_STATES = ("pole_angle", "pole_rate")
"""The states of the model-free HDP case: the cart-pole's pole, ``[theta, theta']``."""
CARTPOLE_HDP: dict[str, Any] = {
    "region": (0.6, 1.0), "critic_degree": 4, "actor_degree": 3, "iterations": 1500,
    "model_based_samples": 512, "duration": 5.0, "fall_angle": 1.5,
    "starts": ((0.1, 0.0), (0.3, 0.0), (0.5, -1.0), (0.6, 0.0), (0.8, 0.0), (1.0, 0.0),
               (-1.0, 2.0), (1.1, 0.0), (1.2, 0.0)),
    "tilt_step": 0.05, "largest_tilt": 1.45,
}
"""Model-free HDP on the MuJoCo cart-pole's pole (ours): the pendulum study's stage cost
(:func:`plantlab.studies.pendulum_enmpc.stage_cost`) at its 0.01 s sample; trajectories
start in the box ``|theta| <= 0.6 rad, |theta'| <= 1 rad/s``; a quartic critic and a
cubic actor; the closed loops run ``duration`` s on the physics from ``starts``, and
from rest at tilts ``tilt_step, 2 tilt_step, ... largest_tilt`` (rad) for the largest tilt
balanced (``|theta|`` kept below ``fall_angle``)."""


def pole_step(plant: CartPole) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """``step(x, u)`` on the pole states ``[theta, theta']`` of the MuJoCo cart-pole: each
    sample starts with the cart at rest at the rail's centre, holds the force for one
    sample on the physics (``mujoco.rollout``) and measures the pole.

    Without cart damping the pole's motion does not depend on the cart's position or
    velocity, so this is the pole's exact sampled dynamics wherever the cart is.

    Raises
    ------
    PlantError
        If the cart is damped (the pole would then depend on the cart's velocity).
    """
    if plant.params.cart_damping != 0.0:
        raise PlantError("the pole is a subsystem of the cart-pole only without cart damping")
    pole = output_positions(POLE_STATES, plant.state_signal.names)

    def step(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        full = np.zeros((len(x), plant.nx))
        full[:, pole] = x
        return open_loop_batch(plant, full, np.asarray(u, float)[:, None, :], nthread=1
                               )[:, 0][:, pole]
    return step


def pole_lqr(plant: CartPole, q: np.ndarray, r: np.ndarray) -> LQR:
    """The LQR of the pole block of ``plant.linearize`` (``mujoco.mjd_transitionFD`` at the
    upright) for the sampled cost ``dt (x'Qx + u'Ru)`` on ``[theta, theta']``: the
    reference of the model-free HDP case (same stage cost, same sample)."""
    pole = output_positions(POLE_STATES, plant.state_signal.names)
    a, b = plant.linearize(np.zeros(plant.nx), np.zeros(plant.nu))
    return LQR(a[np.ix_(pole, pole)], b[pole], q * plant.dt, r * plant.dt)


def power_plant(dt: float = 0.1, **kwargs: Any) -> LinearPlant:
    """The continuous power-plant model, sampled at ``dt``."""
    return LinearPlant(POWER_PLANT_A, POWER_PLANT_B, dt=dt, name="power-plant", **kwargs)


def f16_short_period(**kwargs: Any) -> LinearPlant:
    """The discrete F-16 short-period game example (T = 0.1 s), disturbance through E."""
    return LinearPlant(F16_A, F16_B, F16_E, dt=0.1, continuous=False, name="f16", **kwargs)


HJI_GAMMA = 8.0
"""The attenuation level of :func:`hji_example`."""


def hji_example(gamma: float = HJI_GAMMA) -> dict[str, Any]:
    """A nonlinear CT game with a closed-form value, built by the converse-HJI method
    (as Nevistić & Primbs do for the HJB; the form of Vamvoudakis & Lewis's game
    examples): ``x1' = -x1 + x2``, ``x2' = -x1^3 - x2 + x2 c^2/4 - x2 s^2/(4 gamma^2) + c u
    + s d`` with ``c = cos(2 x1) + 2``, ``s = sin(4 x1^2) + 2``, ``q(x) = x1^4 + x2^2``,
    ``R = 1``: its HJI equation is solved by ``V*(x) = x1^4/4 + x2^2/2``, with
    ``u* = -c x2 / 2`` and ``d* = s x2 / (2 gamma^2)``.

    Returns
    -------
    dict
        ``model`` (ControlAffineModel, batch-first), ``disturbance`` (``k(x)``), ``q``
        (``q(x)`` on ``(K, 2)``), ``value`` (``V*`` on ``(..., 2)``), ``gamma``.
    """
    def c(x: np.ndarray) -> np.ndarray:
        return np.cos(2.0 * x[..., 0]) + 2.0

    def s(x: np.ndarray) -> np.ndarray:
        return np.sin(4.0 * x[..., 0] ** 2) + 2.0

    def column(values: np.ndarray) -> np.ndarray:  # (...,) -> (..., 2, 1), first row zero
        return np.stack([np.zeros_like(values), values], axis=-1)[..., None]

    def f(x: np.ndarray) -> np.ndarray:
        x1, x2 = x[..., 0], x[..., 1]
        return np.stack([-x1 + x2, -x1**3 - x2 + 0.25 * x2 * c(x) ** 2
                         - 0.25 * x2 * s(x) ** 2 / gamma**2], axis=-1)

    return {"model": ControlAffineModel(f, lambda x: column(c(x)), ("x1", "x2"), ("u",),
                                        "converse-HJI game example"),
            "disturbance": lambda x: column(s(x)),
            "q": lambda x: x[..., 0] ** 4 + x[..., 1] ** 2,
            "value": lambda x: 0.25 * x[..., 0] ** 4 + 0.5 * x[..., 1] ** 2,
            "gamma": gamma}


FINITE_HORIZON = {"horizon": 3.0, "terminal": 2.0, "x0": (1.0, -1.0), "region": 1.5,
                  "degree": 6}
"""The fixed-final-time HJB case (ours): :func:`hjb_example` on ``[0, 3]`` s with
``Q = I``, ``R = 1``, terminal cost ``2 |x(T)|^2``, from ``(1, -1)``, the weights projected
over ``|x_i| <= 1.5`` on the even polynomials up to degree 6."""


def hjb_example() -> ControlAffineModel:
    """The classic nonlinear HJB example (Nevistić & Primbs; Abu-Khalaf & Lewis; Vamvoudakis
    & Lewis): ``x1' = -x1 + x2``, ``x2' = -x1/2 - x2 (1 - c^2)/2 + c u``,
    ``c = cos(2 x1) + 2``; with ``Q = I``, ``R = 1`` its infinite-horizon value is
    ``x1^2/2 + x2^2``. Written with :mod:`plantlab.plants.arrays`, so it takes numpy
    batches and CasADi columns alike."""
    def c(x: Any) -> Any:
        return namespace(x).cos(2.0 * components(x, 2)[0]) + 2.0

    def f(x: Any) -> Any:
        x1, x2 = components(x, 2)
        return stack([-x1 + x2, -0.5 * x1 - 0.5 * x2 * (1.0 - c(x) ** 2)], x)

    return ControlAffineModel(f, lambda x: matrix([[0.0], [c(x)]], x), ("x1", "x2"), ("u",),
                              "Nevistic-Primbs / Vamvoudakis-Lewis HJB example")


def collocation_optimum(model: ControlAffineModel, q: np.ndarray, r: np.ndarray,
                        terminal: np.ndarray, horizon: float, x0: Any,
                        intervals: int = 400) -> float:
    """The fixed-final-time optimum ``min x(T)'S x(T) + integral x'Qx + u'Ru dt`` by
    direct collocation (trapezoidal, ``intervals`` steps) solved by CasADi / IPOPT: the
    reference for :func:`controllers.adp.finite_horizon.finite_horizon_hjb`'s closed loop."""
    import casadi as ca

    n, m = model.n, model.m
    opti = ca.Opti()
    x, u = opti.variable(n, intervals + 1), opti.variable(m, intervals + 1)
    h = horizon / intervals

    def xdot(k: int) -> Any:
        return model.f(x[:, k]) + model.g(x[:, k]) @ u[:, k]

    def running(k: int) -> Any:
        return x[:, k].T @ q @ x[:, k] + u[:, k].T @ r @ u[:, k]

    opti.subject_to(x[:, 0] == ca.DM(np.asarray(x0, dtype=float)))
    cost = x[:, -1].T @ terminal @ x[:, -1]
    for k in range(intervals):
        opti.subject_to(x[:, k + 1] == x[:, k] + 0.5 * h * (xdot(k) + xdot(k + 1)))
        cost += 0.5 * h * (running(k) + running(k + 1))
    opti.minimize(cost)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": 1e-10})
    return float(opti.solve().value(cost))


def load_input(x: np.ndarray) -> np.ndarray:
    """The power plant's load input ``k(x) = E`` for a batch of states (batch-first)."""
    return np.broadcast_to(POWER_PLANT_E, np.shape(x)[:-1] + POWER_PLANT_E.shape)


def sampled(model: ControlAffineModel, dt: float) -> Callable[[np.ndarray, np.ndarray],
                                                              np.ndarray]:
    """``step(x, u)``: one RK4 sample of ``model`` with ``u`` held, for batches (a plant
    seen only through its transitions, for the model-free methods)."""
    return lambda x, u: rk4(lambda z: model(z, u), x, dt)


def riccati_differential(horizon: float, terminal: np.ndarray) -> Any:
    """The power plant's Riccati differential equation ``-P' = A'P + PA + Q - P B R^-1 B'P``
    from ``P(T) = terminal``, integrated backwards by scipy (``solve_ivp``, dense output:
    ``P(t) = sol(t).reshape(4, 4)``)."""
    a, b = POWER_PLANT_A, POWER_PLANT_B

    def rde(_t: float, p: np.ndarray) -> np.ndarray:
        p = p.reshape(4, 4)
        return -(a.T @ p + p @ a + Q - p @ b @ np.linalg.solve(R, b.T) @ p).ravel()

    return scipy.integrate.solve_ivp(rde, (horizon, 0.0), np.asarray(terminal).ravel(),
                                     rtol=1e-12, atol=1e-14, dense_output=True).sol


def care() -> np.ndarray:
    """scipy's CARE solution for the power plant, the reference of every CT method."""
    return scipy.linalg.solve_continuous_are(POWER_PLANT_A, POWER_PLANT_B, Q, R)


def ct_game_riccati(gamma: float) -> np.ndarray:
    """The power plant's CT game Riccati solution under the load disturbance: scipy's CARE
    with inputs ``[B, E]`` and the indefinite weight ``diag(R, -gamma^2)``."""
    return scipy.linalg.solve_continuous_are(POWER_PLANT_A,
                                             np.hstack([POWER_PLANT_B, POWER_PLANT_E]), Q,
                                             np.diag([1.0, -gamma**2]))


def ct_game_riccati_minimum_gamma(rtol: float = 1e-9) -> float:
    """The smallest gamma with a stabilising, positive definite :func:`ct_game_riccati`
    solution (bisection on scipy's CARE), the reference of the HJI continuation."""
    def feasible(gamma: float) -> bool:
        try:
            p = ct_game_riccati(gamma)
        except (np.linalg.LinAlgError, ValueError):
            return False
        gains = np.hstack([POWER_PLANT_B, -POWER_PLANT_E / gamma**2])
        closed = POWER_PLANT_A - gains @ np.hstack([POWER_PLANT_B, POWER_PLANT_E]).T @ p
        return bool(np.linalg.eigvals(closed).real.max() < 0
                    and np.linalg.eigvalsh(0.5 * (p + p.T)).min() > 0)

    return bisect_gamma(feasible, rtol, 1e6)


def game_riccati(gamma: float = F16_GAMMA) -> np.ndarray:
    """The F-16 game Riccati solution: scipy's DARE with inputs ``[B, E]`` and the
    indefinite weight ``diag(R, -gamma^2)``."""
    return scipy.linalg.solve_discrete_are(F16_A, np.hstack([F16_B, F16_E]), np.eye(3),
                                           np.diag([1.0, -gamma**2]))
