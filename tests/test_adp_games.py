"""The rest of the Lewis ADP games (issue #16): CT H-infinity policy iteration on the HJI
equation, DT game policy iteration and game DHP, AD-DHP, each against an exact solution."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from plantlab.controllers.adp.basis import ADPError, symmetric_from_weights
from plantlab.controllers.adp.discrete import ad_dhp, linear_step, q_learning
from plantlab.controllers.adp.hinf import game_dhp, game_policy_iteration, game_value_iteration
from plantlab.controllers.adp.hji import hji_minimum_gamma, hji_policy_iteration
from plantlab.controllers.adp.nonlinear import polynomial_basis
from plantlab.controllers.adp.output_feedback import hinf_norm
from plantlab.plants.integrators import zoh
from plantlab.plants.nominal import linear_model
from plantlab.studies.adp import (
    F16_A,
    F16_B,
    F16_E,
    POWER_PLANT_A,
    POWER_PLANT_B,
    POWER_PLANT_E,
    POWER_PLANT_MEASURED,
    care,
    ct_game_riccati,
    ct_game_riccati_minimum_gamma,
    game_riccati,
    hji_example,
    load_input,
    riccati_differential,
)

Q3, Q4, R1 = np.eye(3), np.eye(4), np.eye(1)
PLANT = linear_model(POWER_PLANT_A, POWER_PLANT_B)


def rel(x, ref):
    return np.linalg.norm(x - ref) / np.linalg.norm(ref)


def lqr_gain():
    return POWER_PLANT_B.T @ care()


# ------------------------------------------------------------------------- CT: the HJI
@pytest.mark.parametrize("gamma", [20.0, 4.0])
def test_hji_policy_iteration_is_the_game_care_on_a_linear_plant(gamma):
    """With a quadratic basis the value equation is exact: the limit is scipy's game CARE
    (inputs [B E], weight diag(R, -gamma^2)) to 1e-8, from the LQR control."""
    k = lqr_gain()
    res = hji_policy_iteration(PLANT, load_input, Q4, R1, gamma, polynomial_basis(4, 2), 1.0,
                               lambda x: -k @ x, samples=100, inner=500)
    assert res.converged
    assert rel(symmetric_from_weights(res.weights, 4), ct_game_riccati(gamma)) < 1e-8
    x = np.array([0.3, -0.2, 0.1, 0.4])
    p = ct_game_riccati(gamma)
    np.testing.assert_allclose(res.policy(x), -POWER_PLANT_B.T @ p @ x, rtol=1e-7)
    np.testing.assert_allclose(res.worst_disturbance(x), POWER_PLANT_E.T @ p @ x / gamma**2,
                               rtol=1e-7)
    assert len({j for j in res.history.times}) > 1  # outer iterations recorded


def test_hji_policy_iteration_refuses_a_control_with_too_large_a_gain():
    """The LQR's L2 gain from the load is 3.76: below it the inner loop from u0 has no
    admissible value."""
    k = lqr_gain()
    with pytest.raises(ADPError, match="not admissible"):
        hji_policy_iteration(PLANT, load_input, Q4, R1, 3.0, polynomial_basis(4, 2), 1.0,
                             lambda x: -k @ x, samples=100)


def test_hji_minimum_gamma_approaches_the_riccati_bound_from_above():
    """The smallest gamma with a stabilising game CARE solution (scipy, bisection) is
    2.5228; the continuation reaches within 5 % from above, its control keeps the closed
    loop's H-infinity norm from the load to [x; u] below the gamma it reports, and no
    control gets below the Riccati bound (the bounded real lemma, checked independently)."""
    assert 2.52 < ct_game_riccati_minimum_gamma() < 2.53
    hi = ct_game_riccati_minimum_gamma()
    k = lqr_gain()
    gamma, res = hji_minimum_gamma(PLANT, load_input, Q4, R1, polynomial_basis(4, 2), 1.0,
                                   lambda x: -k @ x, rtol=1e-3, samples=100, inner=5000)
    assert hi < gamma < 1.05 * hi
    gain = POWER_PLANT_B.T @ symmetric_from_weights(res.weights, 4)
    c = np.vstack([Q4, -gain])
    norm = hinf_norm(POWER_PLANT_A - POWER_PLANT_B @ gain, POWER_PLANT_E, c)
    assert norm < gamma
    assert norm >= 0.999 * hi


def test_hji_policy_iteration_finds_the_closed_form_value_of_a_nonlinear_game():
    """The converse-HJI example: V* = x1^4/4 + x2^2/2 lies in the degree-4 basis and the
    iteration from u0 = -x1 - 3 x2 reaches its weights to 1e-10 (the HJI residual of V*
    itself is zero to rounding, checked independently here)."""
    ex = hji_example()
    gamma = ex["gamma"]
    x = np.random.default_rng(3).uniform(-1, 1, (200, 2))
    vx = np.stack([x[:, 0] ** 3, x[:, 1]], axis=1)
    gx, kx = ex["model"].g(x)[..., 0], ex["disturbance"](x)[..., 0]
    hji = (ex["q"](x) + np.sum(vx * ex["model"].f(x), axis=1)
           - 0.25 * np.sum(vx * gx, axis=1) ** 2 + np.sum(vx * kx, axis=1) ** 2 / (4 * gamma**2))
    assert np.abs(hji).max() < 1e-12
    basis = polynomial_basis(2, 4)
    res = hji_policy_iteration(ex["model"], ex["disturbance"], ex["q"], 1.0, gamma, basis, 1.0,
                               lambda s: np.array([-s[0] - 3 * s[1]]), samples=400)
    assert res.converged
    np.testing.assert_allclose(res.value(x), ex["value"](x), atol=1e-10)
    np.testing.assert_allclose(res.policy(x)[:, 0], -0.5 * gx[:, 1] * x[:, 1], atol=1e-9)


def test_hji_policy_iteration_checks_its_arguments():
    k = lqr_gain()
    args = (PLANT, load_input, Q4, R1)
    with pytest.raises(ADPError, match="gamma"):
        hji_policy_iteration(*args, 0.0, polynomial_basis(4, 2), 1.0, lambda x: -k @ x)
    with pytest.raises(ADPError, match="disturbance matrix"):
        hji_policy_iteration(PLANT, lambda x: np.ones((len(x), 3, 1)), Q4, R1, 10.0,
                             polynomial_basis(4, 2), 1.0, lambda x: -k @ x)
    with pytest.raises(ADPError, match="outer and inner"):
        hji_policy_iteration(*args, 10.0, polynomial_basis(4, 2), 1.0, lambda x: -k @ x,
                             inner=0)


# ------------------------------------------------------------------------- DT games
@pytest.mark.parametrize("method", [game_policy_iteration, game_dhp, game_value_iteration])
def test_dt_game_methods_reach_the_augmented_dare(method):
    """F-16, gamma = 1: every game method's P to the augmented DARE (scipy) to 1e-8."""
    res = method(F16_A, F16_B, F16_E, Q3, R1, 1.0)
    assert res.converged and rel(res.p, game_riccati(1.0)) < 1e-8
    p = game_riccati(1.0)
    g = np.hstack([F16_B, F16_E])
    gains = np.linalg.solve(np.diag([1.0, -1.0]) + g.T @ p @ g, g.T @ p @ F16_A)
    np.testing.assert_allclose(np.vstack([res.k, res.l]), gains, rtol=1e-6, atol=1e-9)


def test_game_policy_iteration_is_newton_fast_and_needs_a_stabilising_pair():
    """A handful of Lyapunov solves against hundreds of value iterations; an unstable
    start is refused."""
    pi = game_policy_iteration(F16_A, F16_B, F16_E, Q3, R1, 1.0)
    vi = game_value_iteration(F16_A, F16_B, F16_E, Q3, R1, 1.0)
    assert len(pi.history) <= 8 < len(vi.history)
    with pytest.raises(ADPError, match="not stabilising"):
        game_policy_iteration(F16_A, F16_B, F16_E, Q3, R1, 1.0, k0=[[0.0, 0.0, -3.0]])
    with pytest.raises(ADPError, match="below the achievable level"):  # gamma* = 0.3638
        game_policy_iteration(F16_A, F16_B, F16_E, Q3, R1, 0.3)


# ------------------------------------------------------------------------------ AD-DHP
def test_ad_dhp_reaches_the_dare_from_data_with_fewer_transitions_than_q_learning():
    """The power plant at 0.1 s: AD-DHP (gradient critic, Jacobian fitted to the data) to
    the DARE to 1e-8, with (n + m) targets per transition instead of Q-learning's one."""
    ad, bd = zoh(POWER_PLANT_A, POWER_PLANT_B, 0.1)
    p = scipy.linalg.solve_discrete_are(ad, bd, Q4, R1)
    res = ad_dhp(linear_step(ad, bd), 4, 1, Q4, R1, seed=1)
    ql = q_learning(linear_step(ad, bd), 4, 1, Q4, R1, seed=1)
    assert res.converged and rel(res.p, p) < 1e-8
    np.testing.assert_allclose(res.k, np.linalg.solve(R1 + bd.T @ p @ bd, bd.T @ p @ ad),
                               rtol=1e-7)
    assert res.samples < ql.samples
    with pytest.raises(ADPError, match="probing"):
        ad_dhp(linear_step(ad, bd), 4, 1, Q4, R1, probing=0.0)


def test_adp_games_experiment(tmp_path):
    """`plantlab run adp-games --quick`: every method within its tolerance of its exact
    reference, the figure and the docs' table written."""
    import json

    from plantlab.cli import main

    out = tmp_path / "games"
    assert main(["run", "adp-games", "--quick", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())["metrics"]
    assert m["ct_game"]["hji_rel_err"] < 1e-8
    assert m["ct_game"]["nonlinear_value_max_abs_err"] < 1e-10
    ct = m["ct_game"]
    assert ct["riccati_minimum_gamma"] < ct["hji_minimum_gamma_reached"] < 1.25 * ct[
        "riccati_minimum_gamma"]
    assert all(m["dt_game"][f"{name}_rel_err"] < 1e-8
               for name in ("value_iteration", "policy_iteration", "dhp", "q_learning"))
    assert m["ad_dhp"]["ad_dhp_rel_err"] < 1e-8
    assert m["finite_horizon"]["riccati_max_rel_err"] < 1e-6
    assert m["others"]["sof_closed_loop_hinf_norm"] < m["others"]["sof_gamma"]
    assert m["others"]["model_free_hdp_cost_ratio_max"] < 1.005
    assert (out / "convergence.png").stat().st_size > 0
    assert "| DT game policy iteration, F-16, gamma = 1 |" in (out / "tables.md").read_text()


# ------------------------------------------------------- fixed-final-time HJB (item 2)
def test_finite_horizon_weights_are_the_riccati_differential_equation():
    """Linear plant, quadratic basis: w(t) is the RDE's P(t) (scipy solve_ivp backwards
    from P(T) = S) to 1e-6 relative over [0, T], and the closed loop's cost from x0 is
    V(x0, 0)."""

    from plantlab.controllers.adp.finite_horizon import finite_horizon_hjb

    s_mat, horizon = 2.0 * Q4, 5.0
    res = finite_horizon_hjb(PLANT, Q4, R1, polynomial_basis(4, 2), 1.0, horizon,
                             terminal=s_mat, samples=60)

    ref = riccati_differential(horizon, s_mat)
    for t in np.linspace(0.0, horizon, 11):
        p_t = ref(t).reshape(4, 4)
        assert rel(symmetric_from_weights(res.weights(t), 4), p_t) < 1e-6
    x0 = np.array([1.0, 0.5, -0.5, 0.2])
    assert res.closed_loop_cost(x0, Q4, s_mat) == pytest.approx(
        x0 @ ref(0.0).reshape(4, 4) @ x0, rel=1e-8)
    with pytest.raises(ADPError, match="outside the horizon"):
        res.weights(horizon + 1.0)
    with pytest.raises(ADPError, match="horizon"):
        finite_horizon_hjb(PLANT, Q4, R1, polynomial_basis(4, 2), 1.0, 0.0)
    with pytest.raises(ADPError, match="rank-deficient"):
        finite_horizon_hjb(PLANT, Q4, R1, polynomial_basis(4, 2), 1.0, 1.0, samples=5)


def test_finite_horizon_closed_loop_meets_the_collocation_optimum_on_a_nonlinear_plant():
    """The Nevistić-Primbs plant on [0, 3] s with terminal cost 2 |x(T)|^2: the closed loop
    under the time-varying weights (degree 4) costs within 0.05 % of CasADi / IPOPT's direct
    collocation optimum of the same problem (200 trapezoidal intervals)."""
    from plantlab.controllers.adp.finite_horizon import finite_horizon_hjb
    from plantlab.studies.adp import FINITE_HORIZON, collocation_optimum, hjb_example

    case = FINITE_HORIZON
    s_mat = case["terminal"] * np.eye(2)
    model = hjb_example()
    res = finite_horizon_hjb(model, np.eye(2), 1.0, polynomial_basis(2, 4), case["region"],
                             case["horizon"], terminal=s_mat, samples=600)
    ours = res.closed_loop_cost(case["x0"], np.eye(2), s_mat)
    optimum = collocation_optimum(model, np.eye(2), np.eye(1), s_mat, case["horizon"],
                                  case["x0"], intervals=200)
    assert abs(ours - optimum) < 5e-4 * optimum


# -------------------------------------------------- H-infinity static output feedback
def test_hinf_static_output_feedback_meets_the_theorem_and_the_gain_bound():
    """The power plant measured at x2 and x3 only (generator output, governor), gamma = 20:
    the iteration's fixed point satisfies the theorem's KC = R^-1 (B'P + L) and its Riccati
    equation, and the closed loop's H-infinity norm from the load is below gamma."""
    from plantlab.controllers.adp.output_feedback import hinf_static_output_feedback

    c = POWER_PLANT_MEASURED
    res = hinf_static_output_feedback(POWER_PLANT_A, POWER_PLANT_B, c, POWER_PLANT_E, Q4, R1,
                                      20.0)
    a, b, e, p, l = POWER_PLANT_A, POWER_PLANT_B, POWER_PLANT_E, res.p, res.l
    np.testing.assert_allclose(res.k @ c, b.T @ p + l, atol=1e-8)
    riccati = p @ a + a.T @ p + Q4 + p @ e @ e.T @ p / 400.0 - p @ b @ b.T @ p + l.T @ l
    assert np.abs(riccati).max() < 1e-8 * np.abs(p).max()
    gain = res.k @ c
    assert hinf_norm(a - b @ gain, e, np.vstack([Q4, -gain])) < 20.0
    with pytest.raises(ADPError, match="full row rank"):
        hinf_static_output_feedback(a, b, np.vstack([c, c]), e, Q4, R1, 20.0)
    with pytest.raises(ADPError, match="no stabilising solution"):
        hinf_static_output_feedback(a, b, c, e, Q4, R1, 5.0)


def test_helicopter_output_feedback_bounds_the_gain_and_needs_every_state():
    """The helicopter's hover at the trim: H-infinity norm from the attitude accelerations
    to the index's output below gamma; leaving out any one state, no static gain can
    stabilise the integrator chains, and the design says so."""
    from plantlab import plants
    from plantlab.controllers.adp.output_feedback import hinf_static_output_feedback
    from plantlab.studies import helicopter_hinf as study

    des = study.output_feedback_design(plants.make("helicopter-nominal"))
    gain = des["result"].k @ des["c"]
    cz = np.vstack([np.diag(np.sqrt(np.diag(des["q"]))),
                    -np.diag(np.sqrt(np.diag(des["r"]))) @ gain])  # both weights diagonal
    assert hinf_norm(des["a"] - des["b"] @ gain, des["d"], cz) < des["gamma"]
    for left_out in range(8):
        c = np.delete(np.eye(8), left_out, axis=0)
        with pytest.raises(ADPError):
            hinf_static_output_feedback(des["a"], des["b"], c, des["d"], des["q"], des["r"],
                                        10 * des["gamma"], max_iter=300)


def test_hinf_norm_is_the_peak_of_the_frequency_response():
    """The bounded-real-lemma bisection against a dense frequency sweep of the largest
    singular value (which can only miss the peak from below)."""
    a, e = POWER_PLANT_A - POWER_PLANT_B @ lqr_gain(), POWER_PLANT_E
    c = np.vstack([Q4, -lqr_gain()])
    omega = np.logspace(-3, 3, 20001)
    sweep = max(np.linalg.svd(c @ np.linalg.solve(1j * w * np.eye(4) - a, e),
                              compute_uv=False)[0] for w in omega)
    norm = hinf_norm(a, e, c)
    assert sweep <= norm * (1 + 1e-9) and norm < sweep * (1 + 1e-4)
    assert 3.75 < norm < 3.77  # the LQR's L2 gain from the load (docs/adp.md)
    with pytest.raises(ADPError, match="Hurwitz"):
        hinf_norm(POWER_PLANT_A + 20 * np.eye(4), e, c)


# ------------------------------------------------------ model-free nonlinear HDP (item 5)
def test_model_free_hdp_reaches_the_known_value_of_the_nevistic_primbs_plant():
    """Only measured transitions (RK4 of the plant at 0.02 s, f never called by the
    algorithm) and g for the actor: the critic is within 2 % of V* = x1^2/2 + x2^2 (the
    sampled problem's O(dt) bias) and the actor's closed loop costs within 0.5 % of u*'s."""
    from plantlab.controllers.adp.nonlinear import (
        closed_loop_cost,
        hdp_model_free,
        odd_polynomial_basis,
    )
    from plantlab.studies.adp import hjb_example, sampled

    model, dt = hjb_example(), 0.02
    measured = sampled(model, dt)
    res = hdp_model_free(measured, model.g, np.eye(2), 1.0, polynomial_basis(2, 2),
                         odd_polynomial_basis(2, 3), 1.0, dt, seed=0)
    assert res.converged
    np.testing.assert_allclose(res.weights, [0.5, 0.0, 1.0], atol=0.02)
    x0 = np.array([[0.8, -0.6], [-0.5, 0.9]])
    optimal = closed_loop_cost(model, lambda x: -(np.cos(2 * x[:, 0]) + 2)[:, None]
                               * x[:, 1:2], x0, np.eye(2), 1.0)
    ours = closed_loop_cost(model, res.policy, x0, np.eye(2), 1.0)
    assert np.all(ours >= optimal * (1 - 1e-6)) and np.all(ours < 1.005 * optimal)
    with pytest.raises(ADPError, match="input_matrix"):
        hdp_model_free(measured, lambda x: np.ones((len(x), 3, 1)), np.eye(2), 1.0,
                       polynomial_basis(2, 2), odd_polynomial_basis(2, 3), 1.0, dt)
    with pytest.raises(ADPError, match="odd degree"):
        odd_polynomial_basis(2, 2)
