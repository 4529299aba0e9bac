"""Model-free Q-learning on MuJoCo physics data vs the LQR of mjd_transitionFD, and the
model-free HDP on the cart-pole's pole."""

from __future__ import annotations

import json

import numpy as np
import pytest

from plantlab.cli import main
from plantlab.controllers.adp.basis import ADPError
from plantlab.controllers.adp.nonlinear import (
    hdp_model_free,
    odd_polynomial_basis,
    policy_controller,
    polynomial_basis,
)
from plantlab.plants.cartpole import CartPole, pendulum_model
from plantlab.plants.errors import PlantError
from plantlab.studies.adp import pole_lqr, pole_step
from plantlab.studies.pendulum_enmpc import STAGE_Q, STAGE_R, physics_plant


def test_adp_mujoco_learns_the_lqr_gains_and_hdp_balances_beyond_the_lqr(tmp_path):
    out = tmp_path / "adp"
    assert main(["run", "adp-mujoco", "--quick", "--out", str(out)]) == 0
    result = json.loads((out / "metrics.json").read_text())["metrics"]
    for name in ("cartpole", "helicopter"):
        m = result[name]
        assert m["k_rel_err"] < 0.1 * m["k0_rel_err"]  # learning improved the rough K0 10x
        assert m["k_rel_err"] < 5e-3
        assert abs(m["cost_ratio"] - 1.0) < 1e-3  # same closed-loop cost as the model's LQR
    assert (out / "cartpole_q_learning.png").exists()
    hdp = result["cartpole_hdp"]
    tilt = hdp["largest_tilt_balanced"]
    assert tilt["model_free_hdp"] > tilt["lqr"]          # measured (quick): 1.35 vs 1.15 rad
    k = hdp["starts"].index([1.0, 0.0])
    assert hdp["costs"]["model_free_hdp"][k] < 0.95 * hdp["costs"]["lqr"][k]  # measured 0.905
    assert (out / "cartpole_hdp.png").exists()


def test_the_pole_step_is_the_physics_pole_wherever_the_cart_is():
    """Without cart damping the pole does not feel the cart's position or velocity: the
    pole step from the cart at rest equals the full plant's sample from a moving cart."""
    plant = physics_plant()
    x = np.array([[0.4, -1.0], [-0.9, 2.0]])
    u = np.array([[30.0], [-80.0]])
    for (angle, rate), force, ours in zip(x, u, pole_step(plant)(x, u), strict=True):
        plant.set_state([2.0, angle, 1.5, rate])
        full = plant.step(force)[0]
        np.testing.assert_allclose(ours, full[[1, 3]], rtol=1e-9, atol=1e-12)
    with pytest.raises(PlantError, match="cart damping"):
        pole_step(CartPole(cart_damping=0.5))


def test_model_free_hdp_on_the_physics_pole_reaches_the_lqr_near_upright():
    """In a small box the value is quadratic: the critic learnt from physics transitions
    (the reduced model's g only in the actor) is the DARE of mjd_transitionFD's pole
    linearisation within 0.5 % (measured: 0.15 %)."""
    plant = physics_plant()
    model = pendulum_model(plant.params, printed=False)
    res = hdp_model_free(pole_step(plant), model.g, STAGE_Q, STAGE_R, polynomial_basis(2, 2),
                         odd_polynomial_basis(2, 1), [0.05, 0.1], plant.dt, seed=0)
    assert res.converged
    p = pole_lqr(plant, STAGE_Q, STAGE_R).p            # scipy's DARE
    np.testing.assert_allclose(res.weights, [p[0, 0], 2 * p[0, 1], p[1, 1]], rtol=5e-3)
    with pytest.raises(ADPError, match="names of its states"):
        policy_controller(res, plant.output_signal.names)
