"""ADP algorithms on the power plant: iterations, wall time and data to a relative error 1e-6.

Run ``python -m plantlab.bench.adp [--quick] [--json]``. Every algorithm solves the power plant of
SPEC §4 (Q = I, R = 1): the continuous ones (Kleinman, model-based CT HDP with T = 0.1 s,
integral RL) against scipy's CARE, the discrete ones (value iteration, Hewer, DHP,
data-based HDP, Q-learning in both schemes, AD-DHP) on the zero-order hold at 0.1 s against
the DARE. Each is first run to find the first iterate within 1e-6 relative error
(``||P - P*||_F / ||P*||_F``), then timed (best of the repeats) with exactly that many
iterations. The peer is python-control's ``lqr`` (``control.lqr``) on the same continuous
problem when ``import control`` works, else scipy's ``solve_continuous_are``.
Model-free methods also report the samples (transitions or trajectory segments) used.
The rest of the seeds' methods run to their own convergence, timed beside the scipy solve
that gives their reference: the F-16's DT game at gamma = 1 (value iteration, policy
iteration, DHP), the power plant's CT game under its load at gamma = 5 (HJI policy
iteration), its H-infinity static output feedback from x2, x3 at gamma = 20, its
fixed-final-time HJB (T = 5 s, against the Riccati differential equation), and the
model-free HDP on the Nevistić-Primbs plant against the model-based policy iteration
(Abu-Khalaf & Lewis) of the same value, and on the MuJoCo cart-pole's pole near upright
(physics transitions, quadratic critic) against the DARE of ``mjd_transitionFD``'s
linearisation.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.linalg

from plantlab.bench.common import emit, row
from plantlab.bench.common import parser as bench_parser
from plantlab.controllers.adp.basis import symmetric_from_weights, value_kernel
from plantlab.controllers.adp.continuous import (
    ct_hdp_model,
    integral_rl,
    kleinman,
    linear_simulator,
)
from plantlab.controllers.adp.discrete import (
    ad_dhp,
    dhp,
    hdp_data,
    linear_step,
    policy_iteration,
    q_learning,
    value_iteration,
)
from plantlab.controllers.adp.finite_horizon import finite_horizon_hjb
from plantlab.controllers.adp.hinf import game_dhp, game_policy_iteration, game_value_iteration
from plantlab.controllers.adp.hji import hji_policy_iteration
from plantlab.controllers.adp.nonlinear import (
    abu_khalaf_policy_iteration,
    hdp_model_free,
    odd_polynomial_basis,
    polynomial_basis,
)
from plantlab.controllers.adp.output_feedback import hinf_static_output_feedback
from plantlab.plants.cartpole import pendulum_model
from plantlab.plants.integrators import zoh
from plantlab.plants.nominal import linear_model
from plantlab.studies.adp import (
    F16_A,
    F16_B,
    F16_E,
    POWER_PLANT_E,
    POWER_PLANT_MEASURED,
    care,
    ct_game_riccati,
    game_riccati,
    hjb_example,
    load_input,
    pole_lqr,
    pole_step,
    riccati_differential,
    sampled,
)
from plantlab.studies.adp import POWER_PLANT_A as A
from plantlab.studies.adp import POWER_PLANT_B as B
from plantlab.studies.pendulum_enmpc import STAGE_Q, STAGE_R, physics_plant

Q, R, TOL = np.eye(4), np.eye(1), 1e-6
AD, BD = zoh(A, B, 0.1)
K0 = np.zeros((1, 4))  # the open-loop plant is stable, so K = 0 stabilises
X0 = np.array([1.0, 0.5, -0.5, 0.2])
UNKNOWNS = {"q_learning": 15, "ad_dhp": 25}
"""Unknowns per fit: H of [x; u] (15), AD-DHP's unsymmetric W (25), else P (10)."""


def _q_kernel(h: np.ndarray) -> np.ndarray:
    return value_kernel(h, 4)


def _half(w: np.ndarray) -> np.ndarray:  # DHP's costate critic W = 2P
    return 0.5 * w


def _gradient_kernel(w: np.ndarray) -> np.ndarray:  # AD-DHP's gradient critic W = 2H
    return value_kernel(0.25 * (w + w.T), 4)


def _algorithms() -> dict[str, tuple[Callable[[int], Any], str, Callable | None]]:
    """name -> (run with n iterations, reference, iterate -> P); model-free ones report
    samples."""
    step = linear_step(AD, BD)
    return {
        "kleinman": (lambda n: kleinman(A, B, Q, R, K0, max_iter=n, tol=1e-300), "care",
                     None),
        "ct_hdp_model": (lambda n: ct_hdp_model(A, B, Q, R, 0.1, iterations=n), "care", None),
        "integral_rl": (lambda n: integral_rl(linear_simulator(A, B), B, Q, R, X0,
                                              updates=n, probing=0.5, seed=0), "care", None),
        "value_iteration": (lambda n: value_iteration(AD, BD, Q, R, max_iter=n, tol=1e-300),
                            "dare", None),
        "policy_iteration": (lambda n: policy_iteration(AD, BD, Q, R, K0, max_iter=n,
                                                        tol=1e-300), "dare", None),
        "dhp": (lambda n: dhp(AD, BD, Q, R, max_iter=n, tol=1e-300), "dare", _half),
        "hdp_data": (lambda n: hdp_data(step, BD, Q, R, max_iter=n, tol=1e-300), "dare",
                     None),
        "q_learning_value": (lambda n: q_learning(step, 4, 1, Q, R, max_iter=n, tol=1e-300),
                             "dare", _q_kernel),
        "q_learning_policy": (lambda n: q_learning(step, 4, 1, Q, R, k0=K0, scheme="policy",
                                                   max_iter=n, tol=1e-300), "dare", _q_kernel),
        "ad_dhp": (lambda n: ad_dhp(step, 4, 1, Q, R, max_iter=n, tol=1e-300), "dare",
                   _gradient_kernel),
    }


def _model_based_pi() -> np.ndarray:
    """Abu-Khalaf & Lewis's model-based policy iteration on the same plant (weights of
    V* = x1^2/2 + x2^2)."""
    return abu_khalaf_policy_iteration(hjb_example(), np.eye(2), 1.0, polynomial_basis(2, 2),
                                       1.0, lambda x: np.array([-x[0] - 3.0 * x[1]])).weights


def _model_free_hdp() -> np.ndarray:
    """Model-free HDP's critic weights on the Nevistić-Primbs plant (RK4 at 0.02 s)."""
    model, dt = hjb_example(), 0.02
    return hdp_model_free(sampled(model, dt), model.g, np.eye(2), 1.0, polynomial_basis(2, 2),
                          odd_polynomial_basis(2, 3), 1.0, dt).weights


def _model_free_hdp_pole() -> np.ndarray:
    """Model-free HDP's critic weights on the physics pole near upright (quadratic)."""
    plant = physics_plant()
    return hdp_model_free(pole_step(plant), pendulum_model(plant.params, printed=False).g,
                          STAGE_Q, STAGE_R, polynomial_basis(2, 2), odd_polynomial_basis(2, 1),
                          [0.05, 0.1], plant.dt).weights


def _pole_dare() -> np.ndarray:
    p = pole_lqr(physics_plant(), STAGE_Q, STAGE_R).p
    return np.array([p[0, 0], 2 * p[0, 1], p[1, 1]])


def _games() -> dict[str, tuple[Callable[[], Any], Callable[[], np.ndarray], str, float]]:
    """name -> (run to the method's own convergence, exact reference, its solver's name,
    the relative error expected): the F-16 game (gamma = 1), the power plant's CT game under
    its load (gamma = 5), its output feedback from x2, x3 (gamma = 20), its fixed-final-time
    problem (T = 5 s) and the model-free HDP on the Nevistić-Primbs plant (V* known; the
    sampled problem's O(dt) bias)."""
    f16 = (F16_A, F16_B, F16_E, np.eye(3), 1.0, 1.0)
    k_lqr = B.T @ care()
    sof = hinf_static_output_feedback(A, B, POWER_PLANT_MEASURED, POWER_PLANT_E, Q, R, 20.0)

    return {
        "game_value_iteration": (lambda: game_value_iteration(*f16).p, game_riccati,
                                 "scipy augmented DARE", 1e-8),
        "game_policy_iteration": (lambda: game_policy_iteration(*f16).p, game_riccati,
                                  "scipy augmented DARE", 1e-8),
        "game_dhp": (lambda: game_dhp(*f16).p, game_riccati, "scipy augmented DARE", 1e-8),
        "hinf_static_output_feedback": (
            lambda: hinf_static_output_feedback(A, B, POWER_PLANT_MEASURED, POWER_PLANT_E, Q, R,
                                                20.0).p,
            lambda: scipy.linalg.solve_continuous_are(A, np.hstack([B, POWER_PLANT_E]),
                                                      Q + sof.l.T @ sof.l,
                                                      np.diag([1.0, -400.0])),
            "scipy CARE, final L", 1e-8),
        "hji_policy_iteration": (
            lambda: symmetric_from_weights(hji_policy_iteration(
                linear_model(A, B), load_input, Q, R, 5.0, polynomial_basis(4, 2), 1.0,
                lambda x: -k_lqr @ x, samples=100, inner=500).weights, 4),
            lambda: ct_game_riccati(5.0), "scipy game CARE", 1e-8),
        "finite_horizon_hjb": (
            lambda: symmetric_from_weights(finite_horizon_hjb(
                linear_model(A, B), Q, R, polynomial_basis(4, 2), 1.0, 5.0, terminal=2.0 * Q,
                samples=60).weights(0.0), 4),
            lambda: riccati_differential(5.0, 2.0 * Q)(0.0).reshape(4, 4), "scipy solve_ivp RDE",
            1e-6),
        "hdp_model_free": (_model_free_hdp, _model_based_pi, "model-based PI", 0.02),
        "hdp_model_free_physics_pole": (_model_free_hdp_pole, _pole_dare,
                                        "scipy DARE of mjd_transitionFD", 5e-3),
    }


def _timed(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    best, out = np.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def peer() -> tuple[str, Callable[[], Any]]:
    try:
        import control
    except ImportError:
        return "scipy CARE", lambda: scipy.linalg.solve_continuous_are(A, B, Q, R)
    return "python-control lqr", lambda: control.lqr(A, B, Q, R)


def run(quick: bool = False) -> list[dict[str, Any]]:
    """Bench rows (module docstring)."""
    repeats = 1 if quick else 5
    refs = {"care": scipy.linalg.solve_continuous_are(A, B, Q, R),
            "dare": scipy.linalg.solve_discrete_are(AD, BD, Q, R)}
    peer_name, peer_fn = peer()
    peer_s, _ = _timed(peer_fn, 20)
    rows = []
    for name, (algorithm, ref, to_p) in _algorithms().items():
        probe = algorithm(400)
        errors = probe.history.relative_errors(refs[ref], to_p)
        hits = np.flatnonzero(errors < TOL)
        if not hits.size:
            rows.append(row(f"adp/{name}/rel_err_at_cap", float(errors[-1]), "rel", "target",
                            TOL))
            continue
        n = int(hits[0]) + 1
        seconds, result = _timed(lambda a=algorithm, k=n: a(k), repeats)
        rows.append(row(f"adp/{name}/seconds_to_1e-6", seconds, "s", peer_name, peer_s))
        rows.append(row(f"adp/{name}/iterations_to_1e-6", n, "it", "Kleinman", 0.0))
        samples = getattr(result, "samples", 0) or (15 * n if name == "integral_rl" else 0)
        if samples:
            rows.append(row(f"adp/{name}/samples_to_1e-6", samples, "samples", "unknowns",
                            UNKNOWNS.get(name.split("_value")[0].split("_policy")[0], 10)))
    for name, (solve, reference, solver, target) in _games().items():
        seconds, p = _timed(solve, repeats)
        ref_seconds, ref = _timed(reference, 20)
        rows.append(row(f"adp/{name}/seconds", seconds, "s", solver, ref_seconds))
        rows.append(row(f"adp/{name}/rel_err", float(np.linalg.norm(p - ref)
                                                    / np.linalg.norm(ref)), "rel", "target",
                        target))
    kleinman_iters = next(r["value"] for r in rows
                          if r["name"] == "adp/kleinman/iterations_to_1e-6")
    for r in rows:
        if r["peer"] == "Kleinman":
            r["peer_value"] = kleinman_iters
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = bench_parser(__doc__, "one timing repeat")
    args = parser.parse_args(argv)
    emit(run(args.quick), args.json)


if __name__ == "__main__":
    main()
