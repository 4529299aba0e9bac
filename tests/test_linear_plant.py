"""LinearPlant: exact zero-order hold, rollout like any plant, clear errors."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate

from plantlab.controllers.linear import LQR
from plantlab.plants.errors import PlantError
from plantlab.plants.linear import LinearPlant
from plantlab.plants.rollout import rollout
from plantlab.studies.adp import f16_short_period, power_plant


def test_zoh_matches_integrating_the_ode():
    p = power_plant(dt=0.1)
    x0, u = np.array([1.0, -0.5, 0.2, 0.3]), np.array([0.7])
    p.reset(x0)
    x1 = p.step(u)[0]
    sol = scipy.integrate.solve_ivp(lambda t, x: p.a @ x + p.b @ u, (0, 0.1), x0, rtol=1e-12,
                                    atol=1e-12)
    np.testing.assert_allclose(x1, sol.y[:, -1], atol=1e-9)


def test_rollout_of_a_linear_plant_with_dlqr():
    p = power_plant(dt=0.1)
    c = LQR(p.ad, p.bd, np.eye(4), np.eye(1))
    traj = rollout(p, c, None, 20.0, [1.0, 0.0, 0.0, 0.0])
    assert traj.qpos.shape == (200, 0) and np.abs(traj.final_state).max() < 1e-3
    # the summed closed-loop stage cost x'Qx + u'Ru along the rollout is the LQR value
    # x0' P x0 (the tail after 20 s is negligible; measured relative error 3e-15)
    x0 = traj.state[0]
    cost = np.sum(traj.state**2) + np.sum(traj.u_applied**2)
    assert cost == pytest.approx(x0 @ c.p @ x0, rel=1e-9)
    # and P solves the DARE (measured residual 1.4e-15 relative)
    a, b = p.ad, p.bd
    residual = (a.T @ c.p @ a - c.p + np.eye(4)
                - a.T @ c.p @ b @ np.linalg.solve(np.eye(1) + b.T @ c.p @ b, b.T @ c.p @ a))
    assert np.linalg.norm(residual) < 1e-10 * np.linalg.norm(c.p)


def test_discrete_game_plant_and_saturation():
    p = f16_short_period(u_limit=0.5)
    _, applied, saturated = p.step([2.0], [0.1])
    assert applied[0] == 0.5 and saturated[0]
    np.testing.assert_allclose(p.state(), p.bd[:, 0] * 0.5 + p.ed[:, 0] * 0.1)


def test_bad_input_refused():
    with pytest.raises(PlantError, match="square"):
        LinearPlant(np.zeros((2, 3)), np.zeros((2, 1)))
    p = power_plant()
    with pytest.raises(PlantError, match="finite"):
        p.step([np.nan])
    with pytest.raises(PlantError, match="shape"):
        p.step([1.0, 2.0])
    with pytest.raises(PlantError, match="dt"):
        power_plant(dt=0.0)
