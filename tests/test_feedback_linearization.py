"""Feedback-linearisation baselines: exact linear error dynamics on the nominal models."""

from __future__ import annotations

import numpy as np
import pytest

import plants
from controllers.base import ControllerError
from controllers.feedback_linearization import HelicopterFL, OmniFL, PendulumFL
from plants.cartpole import CartPoleParams, pendulum_model
from plants.rollout import rollout


def test_pendulum_fl_imposes_the_linear_dynamics():
    model = pendulum_model(CartPoleParams(), printed=True)
    fl = PendulumFL(model)
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = rng.uniform([-1.2, -3], [1.2, 3])
        u = fl.law(x, x)
        assert model(x, u)[1] == pytest.approx(-fl.gains @ x, rel=1e-9, abs=1e-9)


def test_omni_fl_imposes_pd_dynamics_per_axis():
    plant = plants.make("omni")
    model = plant.nominal
    fl = OmniFL(model)
    x = np.array([1.0, 0.5, -2.0, 0.3, 0.7, -0.2])
    acc = model(x, fl.law(x, x))[[1, 3, 5]]
    np.testing.assert_allclose(acc, -fl.kp * x[[0, 2, 4]] - fl.kd * x[[1, 3, 5]], atol=1e-9)


def test_helicopter_fl_chains_and_inversion():
    plant = plants.make("helicopter")
    model = plant.nominal
    p = plant.params
    fl = HelicopterFL(model, p.thrust / p.mass, (p.pitch_inertia, p.roll_inertia))
    x = np.array([0.5, 0.1, -0.3, 0.2, 0.1, -0.2, -0.15, 0.3])
    u = fl.law(x.copy(), x)
    # finite-difference check: the jerk of the chains changes at the commanded snap
    h = 1e-6
    x_next = x + h * model(x, u)
    cx, cy, _ = fl.chains(x)
    nx, ny, _ = fl.chains(x_next)
    snap = np.array([(nx[3] - cx[3]) / h, (ny[3] - cy[3]) / h])
    target = -np.array([fl.gains @ cx, fl.gains @ cy])
    np.testing.assert_allclose(snap, target, rtol=1e-4, atol=1e-4)


def test_fl_regulates_the_mujoco_helicopter_and_refuses_bad_gains():
    plant = plants.make("helicopter")
    p = plant.params
    fl = HelicopterFL(plant.nominal, p.thrust / p.mass, (p.pitch_inertia, p.roll_inertia))
    traj = rollout(plant, fl, None, 12.0, [1.0, 0, -1.0, 0, 0, 0, 0, 0])
    assert np.abs(traj.final_state[[0, 2]]).max() < 0.02
    with pytest.raises(ControllerError):
        PendulumFL(pendulum_model(CartPoleParams()), gains=(-1.0, 2.0))
