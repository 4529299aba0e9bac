"""NN value-function ADP for nonlinear plants: Abu-Khalaf & Lewis PI, model-based HDP."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import torch

from plantlab.controllers.adp.basis import ADPError, quadratic_basis, symmetric_from_weights
from plantlab.controllers.adp.nonlinear import (
    abu_khalaf_policy_iteration,
    closed_loop_cost,
    hdp_actor_critic,
    policy_controller,
    polynomial_basis,
)
from plantlab.plants.nominal import linear_model
from plantlab.plants.rollout import rollout
from plantlab.studies.adp import POWER_PLANT_A, POWER_PLANT_B, hjb_example, power_plant

#: V* = 0.5 x1^2 + x2^2 on the basis [x1^2, x1 x2, x2^2]
V_STAR = np.array([0.5, 0.0, 1.0])


#: the classic example of Abu-Khalaf & Lewis / Vamvoudakis & Lewis, Q = I, R = 1
EXAMPLE = hjb_example()


def u_star(x: np.ndarray) -> np.ndarray:
    return -(np.cos(2 * x[:, 0]) + 2)[:, None] * x[:, 1:2]


def test_polynomial_basis_and_gradient():
    x = np.random.default_rng(1).normal(size=(6, 3))
    np.testing.assert_allclose(polynomial_basis(3, 2)(x), quadratic_basis(x))
    basis = polynomial_basis(3, 4)
    assert basis.size == 6 + 15                     # degree-2 and degree-4 monomials
    eps = 1e-6
    numeric = np.stack([(basis(x + eps * e) - basis(x - eps * e)) / (2 * eps)
                        for e in np.eye(3)], axis=-1)
    np.testing.assert_allclose(basis.gradient(x), numeric, atol=1e-8)


def test_policy_iteration_linear_matches_care_and_runs_in_rollout():
    a, b = POWER_PLANT_A, POWER_PLANT_B
    p_star = scipy.linalg.solve_continuous_are(a, b, np.eye(4), np.eye(1))
    res = abu_khalaf_policy_iteration(linear_model(a, b), np.eye(4), 1.0,
                                      polynomial_basis(4, 2), 1.0, lambda x: np.zeros(1))
    assert res.converged and len(res.history) < 12
    np.testing.assert_allclose(symmetric_from_weights(res.weights, 4), p_star, atol=1e-8)
    assert max(res.history.residuals) < 1e-10      # quadratic basis is exact for LQR
    k = b.T @ p_star
    traj = rollout(power_plant(dt=0.05), policy_controller(res), duration=5.0,
                   x0=[1.0, -1.0, 0.5, 1.0])
    np.testing.assert_allclose(traj.u_commanded, -traj.state @ k.T, atol=1e-10)
    assert np.linalg.norm(traj.state[-1]) < 0.05


def test_policy_iteration_recovers_known_nonlinear_value():
    res = abu_khalaf_policy_iteration(EXAMPLE, np.eye(2), 1.0, polynomial_basis(2, 2), 1.0,
                                      lambda x: np.array([-3.0 * x[1]]))
    assert res.converged
    np.testing.assert_allclose(res.weights, V_STAR, atol=1e-10)   # measured: ~1e-15
    x = np.random.default_rng(2).uniform(-1, 1, size=(50, 2))
    np.testing.assert_allclose(res.policy(x), u_star(x), atol=1e-9)
    # a degree-4 basis finds V* too: the quartic weights vanish
    res4 = abu_khalaf_policy_iteration(EXAMPLE, np.eye(2), 1.0, polynomial_basis(2, 4), 1.0,
                                       lambda x: np.array([-3.0 * x[1]]))
    np.testing.assert_allclose(res4.weights, np.r_[V_STAR, np.zeros(5)], atol=1e-9)


@pytest.fixture(scope="module")
def hdp_result():
    return hdp_actor_critic(EXAMPLE, np.eye(2), 1.0, polynomial_basis(2, 2), 1.0, dt=0.01)


def test_hdp_critic_and_actor_approach_optimum(hdp_result):
    res = hdp_result
    assert len(res.history) < 1000                  # stopped on tol (~450 iterations)
    # Euler at dt = 0.01 biases the discrete value by O(dt): measured w = [0.4944, -0.0043,
    # 1.0212], max |V - V*| / max V* = 0.0147 on the box
    np.testing.assert_allclose(res.weights, V_STAR, atol=0.03)
    g = np.stack(np.meshgrid(np.linspace(-1, 1, 21), np.linspace(-1, 1, 21)), -1).reshape(-1, 2)
    v_star = 0.5 * g[:, 0] ** 2 + g[:, 1] ** 2
    assert np.max(np.abs(res.value(g) - v_star)) < 0.02 * v_star.max()
    assert np.max(np.abs(res.policy(g) - u_star(g))) < 0.15   # measured 0.105
    x0 = np.array([[1.0, 1.0], [-1.0, 1.0], [0.5, -1.0], [1.0, 0.0]])
    cost = closed_loop_cost(EXAMPLE, res.policy, x0, np.eye(2), 1.0)
    optimal = closed_loop_cost(EXAMPLE, u_star, x0, np.eye(2), 1.0)
    # u* held over each 0.01 s step costs ~3e-4 more than V*
    np.testing.assert_allclose(optimal, 0.5 * x0[:, 0] ** 2 + x0[:, 1] ** 2, rtol=5e-4)
    assert np.all(cost / optimal - 1 < 1e-3)       # measured -2.4e-4 .. 8.7e-5 (u* is held too)
    assert res.actor_losses[-1] < 0.01 < res.actor_losses[0]


def test_hdp_is_deterministic_and_leaves_torch_state_alone():
    rng, threads = torch.get_rng_state(), torch.get_num_threads()
    runs = [hdp_actor_critic(EXAMPLE, np.eye(2), 1.0, polynomial_basis(2, 2), 1.0,
                             iterations=40, seed=s) for s in (3, 3, 4)]
    np.testing.assert_array_equal(runs[0].weights, runs[1].weights)
    assert runs[0].actor_losses == runs[1].actor_losses
    assert not np.array_equal(runs[0].weights, runs[2].weights)
    assert torch.equal(torch.get_rng_state(), rng) and torch.get_num_threads() == threads


def test_non_admissible_initial_policy_is_refused():
    with pytest.raises(ADPError, match="not admissible"):   # open loop is a saddle
        abu_khalaf_policy_iteration(EXAMPLE, np.eye(2), 1.0, polynomial_basis(2, 2), 1.0,
                                    lambda x: np.zeros(1))
    with pytest.raises(ADPError, match="diverges"):
        closed_loop_cost(linear_model(2 * np.eye(2), np.ones((2, 1))),
                         lambda x: np.zeros((len(x), 1)), [1.0, 1.0], np.eye(2), 1.0)


@pytest.mark.parametrize("kwargs, match", [
    ({"samples": 2}, "2 samples for 3 unknowns"),
    ({"samples": np.c_[np.linspace(-1, 1, 50), np.zeros(50)]}, "rank deficient"),
    ({"samples": np.zeros((10, 3))}, "samples must be"),
    ({"q": np.eye(3)}, "Q must have shape"),
    ({"r": np.eye(2)}, "R must have shape"),
    ({"r": -1.0}, "positive definite"),
    ({"region": np.ones((3, 2))}, "region"),
    ({"region": [[1, -1], [-1, 1]]}, "low < high"),
    ({"u0": lambda x: np.zeros(2)}, "u0 must return 1"),
    ({"basis": polynomial_basis(3, 2)}, "model f must return"),
])
def test_bad_policy_iteration_inputs(kwargs, match):
    args = {"model": EXAMPLE, "q": np.eye(2), "r": 1.0, "basis": polynomial_basis(2, 2),
            "region": 1.0, "u0": lambda x: np.array([-3.0 * x[1]])} | kwargs
    with pytest.raises(ADPError, match=match):
        abu_khalaf_policy_iteration(**args)


def test_bad_basis_hdp_and_controller_inputs():
    with pytest.raises(ADPError, match="even degree"):
        polynomial_basis(2, 3)
    with pytest.raises(ADPError, match="dt > 0"):
        hdp_actor_critic(EXAMPLE, np.eye(2), 1.0, polynomial_basis(2, 2), 1.0, dt=0.0)
    with pytest.raises(ADPError, match="samples for"):
        hdp_actor_critic(EXAMPLE, np.eye(2), 1.0, polynomial_basis(2, 4), 1.0, samples=5)
    with pytest.raises(ADPError, match="ControlAffineModel"):
        hdp_actor_critic(lambda x: x, np.eye(2), 1.0, polynomial_basis(2, 2), 1.0)
    with pytest.raises(ADPError, match="result"):
        policy_controller(np.eye(2))
