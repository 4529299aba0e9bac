"""Continuous-time ADP (Kleinman, CT HDP, integral RL) and DT H-infinity games (SPEC §4)."""

from __future__ import annotations

import inspect

import numpy as np
import pytest
import scipy.linalg

from plantlab.controllers.adp.basis import ADPError
from plantlab.controllers.adp.continuous import (
    ct_hdp_model,
    integral_rl,
    kleinman,
    linear_simulator,
)
from plantlab.controllers.adp.hinf import (
    game_kernel,
    game_value_iteration,
    hinf_q_learning,
    minimum_gamma,
)
from plantlab.studies.adp import (
    F16_A,
    F16_B,
    F16_E,
    POWER_PLANT_A,
    POWER_PLANT_B,
    f16_short_period,
)

Q4, R1 = np.eye(4), np.eye(1)
#: the power plant's CARE solution
P_STAR = scipy.linalg.solve_continuous_are(POWER_PLANT_A, POWER_PLANT_B, Q4, R1)
#: the matrix the document prints as "CARE" (P44 = 2.3370), lewis-adp-for-feedback-control
DOCUMENT_CARE = np.array([[0.4750, 0.4766, 0.0601, 0.4751], [0.4766, 0.7831, 0.1237, 0.3829],
                          [0.0601, 0.1237, 0.0513, 0.0298], [0.4751, 0.3829, 0.0298, 2.3370]])
#: SPEC §4: the F-16 game Riccati solution (gamma = 1)
SPEC_F16_P = np.array([[15.4382, 12.3342, -0.0074], [12.3342, 15.5259, -0.0066],
                       [-0.0074, -0.0066, 1.0101]])


def rel_err(p: np.ndarray, ref: np.ndarray) -> float:
    return float(np.linalg.norm(p - ref) / np.linalg.norm(ref))


def hurwitz(a: np.ndarray) -> bool:
    return bool(np.max(np.linalg.eigvals(a).real) < 0)


def random_system(seed: int, n: int = 4, m: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """A random (generically controllable, usually unstable) system."""
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, n)), rng.normal(size=(n, m))


def augmented_dare(gamma: float) -> np.ndarray:
    """Reference game Riccati solution: the DARE with inputs [B E], weight diag(R, -g^2)."""
    return scipy.linalg.solve_discrete_are(F16_A, np.hstack([F16_B, F16_E]), np.eye(3),
                                           np.diag([1.0, -gamma**2]))


# --- Kleinman ---------------------------------------------------------------------------

def test_spec_power_plant_care():
    np.testing.assert_allclose(P_STAR, [[0.4753, 0.4771, 0.0602, 0.4770],
                                        [0.4771, 0.7838, 0.1238, 0.3852],
                                        [0.0602, 0.1238, 0.0513, 0.0302],
                                        [0.4770, 0.3852, 0.0302, 2.3462]], atol=5e-5)


def test_kleinman_power_plant_matches_care_monotonically():
    res = kleinman(POWER_PLANT_A, POWER_PLANT_B, Q4, R1, np.zeros((1, 4)))  # A is Hurwitz
    assert res.converged and rel_err(res.p, P_STAR) < 1e-10
    errors = res.history.relative_errors(P_STAR)
    assert np.argmax(errors < 1e-9) == 6  # P_6: six Newton updates after evaluating K0
    assert res.history.residuals[-1] < 1e-10


@pytest.mark.parametrize("seed", range(5))
def test_kleinman_random_systems(seed):
    a, b = random_system(seed)
    q, r = np.eye(4), np.diag([1.0, 2.0])
    p_star = scipy.linalg.solve_continuous_are(a, b, q, r)
    k0 = b.T @ scipy.linalg.solve_continuous_are(a, b, 100 * q, np.eye(2))  # stabilising
    res = kleinman(a, b, q, r, k0)
    assert res.converged and rel_err(res.p, p_star) < 1e-10
    iterates = res.history.iterates
    for p_old, p_new in zip(iterates, iterates[1:], strict=False):
        assert np.linalg.eigvalsh(p_old - p_new)[0] >= -1e-9 * np.linalg.norm(p_old)
    for p in iterates:
        assert hurwitz(a - b @ np.linalg.solve(r, b.T @ p))


def test_kleinman_refuses_non_stabilising_k0():
    a, b = np.array([[0.0, 1.0], [1.0, 0.0]]), np.array([[0.0], [1.0]])  # eigenvalues +-1
    with pytest.raises(ADPError, match="stabilising K0"):
        kleinman(a, b, np.eye(2), 1.0, np.zeros((1, 2)))


# --- CT HDP (model-based) ------------------------------------------------------------------

def test_ct_hdp_model_converges_without_stabilising_gain():
    a, b = np.array([[0.0, 1.0], [1.0, 0.0]]), np.array([[0.0], [1.0]])  # unstable, K0 = 0
    res = ct_hdp_model(a, b, np.eye(2), 1.0, T=0.1, iterations=1000, tol=1e-13)
    assert res.converged
    assert rel_err(res.p, scipy.linalg.solve_continuous_are(a, b, np.eye(2), np.eye(1))) < 1e-10


@pytest.mark.parametrize("seed", range(3))
def test_ct_hdp_model_random_unstable_systems(seed):
    a, b = random_system(seed)
    assert not hurwitz(a)
    res = ct_hdp_model(a, b, np.eye(4), np.eye(2), T=0.05, iterations=3000, tol=1e-13)
    assert res.converged
    assert rel_err(res.p, scipy.linalg.solve_continuous_are(a, b, np.eye(4), np.eye(2))) < 1e-9


def test_ct_hdp_iterate_39_is_the_documents_care_matrix():
    """The document's "CARE" matrix is the 39th CT-HDP iterate (T = 0.1 s, P0 = 0).

    It agrees to 1.15e-4 (largest deviation, P14 and P44: 2.33689 vs 2.3370), i.e. within
    one unit of the printed fourth digit, not to the rounding of those digits; no other
    iterate comes closer. The converged P* differs from it by 9e-3 (P44 = 2.3462).
    """
    res = ct_hdp_model(POWER_PLANT_A, POWER_PLANT_B, Q4, R1, T=0.1, iterations=45)
    deviation = [np.max(np.abs(p - DOCUMENT_CARE)) for p in res.history.iterates]
    assert int(np.argmin(deviation)) + 1 == 39
    assert deviation[38] < 1.5e-4
    assert round(res.history.iterates[38][3, 3], 3) == 2.337
    converged = ct_hdp_model(POWER_PLANT_A, POWER_PLANT_B, Q4, R1, T=0.1, iterations=1000,
                             tol=1e-13)
    assert converged.converged  # measured: 179 updates
    far = np.abs(converged.p - DOCUMENT_CARE)
    assert 9e-3 < np.max(far) < 9.5e-3  # measured 9.166e-3
    assert np.unravel_index(np.argmax(far), far.shape) == (3, 3)  # P44: 2.3462 vs 2.3370


def test_ct_hdp_model_power_plant_converges():
    res = ct_hdp_model(POWER_PLANT_A, POWER_PLANT_B, Q4, R1, T=0.1, iterations=300)
    errors = res.history.relative_errors(P_STAR)
    assert errors[-1] < 1e-12
    assert np.argmax(errors < 1e-6) + 1 == 90


# --- integral RL (Vrabie) -------------------------------------------------------------

def test_integral_rl_never_sees_a():
    assert not {"a", "A"} & set(inspect.signature(integral_rl).parameters)


def test_integral_rl_power_plant_spec_run():
    """SPEC run: samples every 0.1 s, updates every 1.5 s (15 segments of T = 0.1 s), 60 s."""
    simulate = linear_simulator(POWER_PLANT_A, POWER_PLANT_B)  # the learner gets only this
    res = integral_rl(simulate, POWER_PLANT_B, Q4, R1, x0=np.ones(4), T=0.1, sample_dt=0.1,
                      segments_per_update=15, updates=40, probing=1.0, seed=0)
    assert len(res.history) == 40 and res.history.times[-1] == pytest.approx(60.0)
    model = ct_hdp_model(POWER_PLANT_A, POWER_PLANT_B, Q4, R1, T=0.1, iterations=40)
    assert rel_err(res.p, model.p) < 1e-8  # exact data: the same iterates as the model
    assert rel_err(res.p, P_STAR) == pytest.approx(3.19e-3, rel=1e-2)


def test_integral_rl_power_plant_converges():
    simulate = linear_simulator(POWER_PLANT_A, POWER_PLANT_B)
    res = integral_rl(simulate, POWER_PLANT_B, Q4, R1, x0=np.ones(4), updates=200,
                      probing=1.0, seed=0)
    errors = res.history.relative_errors(P_STAR)
    assert np.argmax(errors < 1e-6) + 1 == 90
    assert errors[-1] < 1e-8
    np.testing.assert_allclose(res.gain, POWER_PLANT_B.T @ P_STAR, atol=1e-7)


def test_integral_rl_without_excitation_is_refused():
    simulate = linear_simulator(POWER_PLANT_A, POWER_PLANT_B)
    with pytest.raises(ADPError, match="rank deficient"):
        integral_rl(simulate, POWER_PLANT_B, Q4, R1, x0=np.ones(4), updates=40, probing=0.0)


def test_integral_rl_argument_checks():
    simulate = linear_simulator(POWER_PLANT_A, POWER_PLANT_B)
    with pytest.raises(ADPError, match="multiple"):
        integral_rl(simulate, POWER_PLANT_B, Q4, R1, x0=np.ones(4), T=0.15, sample_dt=0.1)
    with pytest.raises(ADPError, match="at least 10 segments"):
        integral_rl(simulate, POWER_PLANT_B, Q4, R1, x0=np.ones(4), segments_per_update=9)


# --- H-infinity game ---------------------------------------------------------------------

def test_augmented_dare_reproduces_spec_f16_p():
    np.testing.assert_allclose(augmented_dare(1.0), SPEC_F16_P, atol=5e-5)


def test_game_value_iteration_f16():
    res = game_value_iteration(F16_A, F16_B, F16_E, np.eye(3), 1.0, gamma=1.0)
    p_ref = augmented_dare(1.0)
    assert rel_err(res.p, p_ref) < 1e-6
    np.testing.assert_allclose(res.p, SPEC_F16_P, atol=5e-5)
    g = np.hstack([F16_B, F16_E])
    gains = np.linalg.solve(np.diag([1.0, -1.0]) + g.T @ p_ref @ g, g.T @ p_ref @ F16_A)
    np.testing.assert_allclose(np.vstack([res.k, res.l]), gains, atol=1e-8)


def test_game_value_iteration_refuses_small_gamma():
    with pytest.raises(ADPError, match="below the achievable"):
        game_value_iteration(F16_A, F16_B, F16_E, np.eye(3), 1.0, gamma=0.3)


def test_minimum_gamma_f16():
    gamma = minimum_gamma(F16_A, F16_B, F16_E, np.eye(3), 1.0, rtol=1e-3)
    assert 0.36 < gamma < 0.37
    p = augmented_dare(1.01 * gamma)  # just above: a solution with gamma^2 > E'PE
    assert (1.01 * gamma) ** 2 - (F16_E.T @ p @ F16_E).item() > 0
    with pytest.raises(ADPError):
        game_value_iteration(F16_A, F16_B, F16_E, np.eye(3), 1.0, gamma=0.99 * gamma)
    with pytest.raises((np.linalg.LinAlgError, ValueError)):
        augmented_dare(0.99 * gamma)  # just below: scipy finds no stabilising solution


def f16_step(x0: np.ndarray):
    plant = f16_short_period()
    plant.reset(x0)
    return lambda u, w: plant.step(u, w)[0]


def test_hinf_q_learning_f16_matches_game_riccati():
    x0 = np.ones(3)
    res = hinf_q_learning(f16_step(x0), x0, m=1, nw=1, q=np.eye(3), r=1.0, gamma=1.0,
                          probing=0.1, seed=0)
    p_ref = augmented_dare(1.0)
    assert res.converged and rel_err(res.p, p_ref) < 1e-6
    h_ref = game_kernel(F16_A, np.hstack([F16_B, F16_E]), np.eye(3),
                        np.diag([1.0, -1.0]), p_ref)
    assert rel_err(res.h, h_ref) < 1e-6
    exact = game_value_iteration(F16_A, F16_B, F16_E, np.eye(3), 1.0, gamma=1.0)
    np.testing.assert_allclose(res.k, exact.k, atol=1e-6)
    np.testing.assert_allclose(res.l, exact.l, atol=1e-6)


def test_hinf_q_learning_without_probing_is_refused():
    x0 = np.ones(3)
    with pytest.raises(ADPError, match="rank deficient"):
        hinf_q_learning(f16_step(x0), x0, m=1, nw=1, q=np.eye(3), r=1.0, gamma=1.0,
                        probing=0.0)


def test_hinf_q_learning_refuses_small_gamma():
    """Below the bound the worst-case disturbance learned destabilises the loop; the growing
    state swamps the probing and the regression is refused, pointing at gamma."""
    x0 = np.ones(3)
    with pytest.raises(ADPError, match="below the achievable bound"):
        hinf_q_learning(f16_step(x0), x0, m=1, nw=1, q=np.eye(3), r=1.0, gamma=0.3,
                        probing=0.1, seed=0)
