"""Cart-pole physics against independent references."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from plantlab import plants
from plantlab.plants.cartpole import pendulum_model


def _mujoco_qacc(p, x, u):
    p.set_state(x)
    p.data.ctrl[:] = u
    mujoco.mj_forward(p.model, p.data)
    return p.data.qacc.copy()


def test_accelerations_match_exact_model():
    p = plants.make("cartpole")
    model = p.physical_model
    rng = np.random.default_rng(0)
    for _ in range(50):
        x = rng.uniform([-2, -np.pi, -3, -5], [2, np.pi, 3, 5])
        u = rng.uniform(-100, 100, 1)
        np.testing.assert_allclose(_mujoco_qacc(p, x, u), model(x, u)[2:], rtol=1e-9, atol=1e-9)


def test_exact_model_with_damping_and_overrides():
    p = plants.make("cartpole", cart_damping=0.7, pole_damping=0.05, pole_mass=1.3,
                    half_length=0.4)
    x, u = np.array([0.1, 0.4, -0.5, 1.2]), np.array([12.0])
    np.testing.assert_allclose(_mujoco_qacc(p, x, u), p.physical_model(x, u)[2:], rtol=1e-9)


def test_reduced_physical_model_matches_mujoco_pole_acceleration():
    p = plants.make("cartpole")
    reduced = pendulum_model(p.params, printed=False)
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = rng.uniform([-1, -1.5, -2, -4], [1, 1.5, 2, 4])
        u = rng.uniform(-50, 50, 1)
        qacc = _mujoco_qacc(p, x, u)
        assert reduced(x[[1, 3]], u)[1] == pytest.approx(qacc[1], rel=1e-9, abs=1e-9)


def test_printed_model_gap_is_the_velocity_term_only():
    """The printed 0.2 (not 0.1) only matters with pole rate: report the gap."""
    p = plants.make("cartpole")
    printed, physical = p.nominal, pendulum_model(p.params, printed=False)
    x_still = np.array([0.7, 0.0])
    assert printed(x_still, [5.0])[1] == pytest.approx(physical(x_still, [5.0])[1], rel=1e-12)
    x = np.array([0.7, 2.0])
    gap = printed(x, [0.0])[1] - physical(x, [0.0])[1]
    # (0.2 - 0.1) * x2^2 sin(2 x1) / (4/3 - 0.2 cos^2 x1)
    expected = -0.1 * 4.0 * np.sin(1.4) / (4 / 3 - 0.2 * np.cos(0.7) ** 2)
    assert gap == pytest.approx(expected, rel=1e-9)


def test_frictionless_energy_drift_small():
    p = plants.make("cartpole")
    p.reset([0.0, 2.5, 0.0, 0.0])  # large swing through the bottom
    e0 = p.energy()
    energies = []
    for _ in range(500):  # 5 s
        p.step([0.0])
        energies.append(p.energy())
    swing = p.params.pole_mass * p.params.gravity * p.params.half_length * 2  # J
    assert np.max(np.abs(np.array(energies) - e0)) < 1e-3 * swing


def test_lqr_balances_from_tilt():
    from plantlab.controllers import make_controller
    from plantlab.plants.rollout import rollout

    p = plants.make("cartpole")
    traj = rollout(p, make_controller("lqr", p), None, 8.0, [0.0, 0.2, 0.0, 0.0])
    assert abs(traj.final_state[1]) < 1e-3 and abs(traj.final_state[0]) < 1e-2


def test_rail_half_length_sets_the_slider_range():
    from plantlab.plants.errors import PlantError

    default, long = plants.make("cartpole"), plants.make("cartpole", rail_half_length=50.0)
    np.testing.assert_allclose(default.model.jnt_range[0], [-5.0, 5.0])
    np.testing.assert_allclose(long.model.jnt_range[0], [-50.0, 50.0])
    # the near clip plane keeps its distance (MuJoCo scales it with the model's extent)
    near = [p.model.vis.map.znear * p.model.stat.extent for p in (default, long)]
    assert near[1] == pytest.approx(near[0], rel=0.01)
    long.reset([20.0, 0.0, 0.0, 0.0])  # outside the default rail
    long.step([0.0])
    assert long.cart_position() == pytest.approx(20.0)
    with pytest.raises(PlantError, match="rail_half_length"):
        plants.make("cartpole", rail_half_length=0.0)
