"""Feedback-linearisation baselines: exact linear error dynamics on the nominal models."""

from __future__ import annotations

import numpy as np
import pytest

from plantlab import plants
from plantlab.controllers.base import ControllerError
from plantlab.controllers.feedback_linearization import (
    HelicopterChains,
    HelicopterFL,
    OmniFL,
    PendulumFL,
)
from plantlab.plants.cartpole import CartPoleParams, pendulum_model
from plantlab.plants.rollout import rollout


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


def _helicopter_fl(plant, **kwargs) -> HelicopterFL:
    p = plant.params
    chains = HelicopterChains(p.thrust / p.mass, kwargs.pop("known", (0.0, 0.0)))
    return HelicopterFL(chains, (p.pitch_inertia, p.roll_inertia), **kwargs)


def test_helicopter_chains_invert_and_linearise():
    plant = plants.make("helicopter")
    model = plant.nominal
    fl = _helicopter_fl(plant, known=(3.0, -2.0))
    chains = fl.chains
    rng = np.random.default_rng(0)
    s = rng.uniform(-0.5, 0.5, (20, 8))
    np.testing.assert_allclose(chains.state(chains.z(s)), s, atol=1e-12)
    x = np.array([0.5, 0.1, -0.3, 0.2, 0.1, -0.2, -0.15, 0.3])
    u = fl.compute(0.0, x, np.zeros(8))
    # finite differences: z moves as the chain model says, with the commanded snap
    # (the plant's translational accelerations include the known 3 and -2 m/s^2)
    known = np.zeros(8)
    known[[1, 3]] = chains.known

    def rhs(x, u):
        return model(x, u) + known

    h = 1e-6
    z, z_next = chains.z(x), chains.z(x + h * rhs(x, u))
    v = -np.array([fl.gains @ z[:4], fl.gains @ z[4:]])
    np.testing.assert_allclose((z_next - z) / h, chains.model()(z, v), rtol=1e-4, atol=1e-4)
    # the disturbance matrix: an attitude-acceleration w moves the snaps by D w
    w = np.array([0.7, -0.4])
    acc = np.zeros(8)
    acc[[5, 7]] = w
    dz = (chains.z(x + h * (rhs(x, u) + acc)) - z_next) / h
    np.testing.assert_allclose(dz, chains.disturbance_matrix(z) @ w, rtol=1e-4, atol=1e-4)


def test_time_delay_estimate_is_exact_one_sample_late_on_the_nominal_plant():
    """Also while the torques saturate: the estimate uses the applied acceleration."""
    plant = plants.make("helicopter-nominal")
    fast = np.poly(np.full(4, -10.0))[1:][::-1]
    fl = _helicopter_fl(plant, estimate_dt=plant.dt, gains=fast, torque_limit=plant.u_max)
    p = plant.params

    def dist(t):
        return [0.0, 0.0, p.pitch_inertia * np.sin(t), -p.roll_inertia * np.cos(t)]

    traj = rollout(plant, fl, None, 2.0, [0.3, 0, -0.3, 0, 0, 0, 0, 0], disturbance=dist)
    assert np.any(np.abs(traj.u_applied) >= plant.u_max - 1e-9)  # it did saturate
    true = traj.disturbance[:-1, 2:] / [p.pitch_inertia, p.roll_inertia]
    est = np.stack([traj.stats["d_hat_pitch"], traj.stats["d_hat_roll"]], axis=1)[1:]
    np.testing.assert_allclose(est, true, atol=1e-9)


def test_fl_regulates_the_mujoco_helicopter_and_refuses_bad_gains():
    plant = plants.make("helicopter")
    fl = _helicopter_fl(plant)
    traj = rollout(plant, fl, None, 12.0, [1.0, 0, -1.0, 0, 0, 0, 0, 0])
    assert np.abs(traj.final_state[[0, 2]]).max() < 0.02
    with pytest.raises(ControllerError):
        PendulumFL(pendulum_model(CartPoleParams()), gains=(-1.0, 2.0))
