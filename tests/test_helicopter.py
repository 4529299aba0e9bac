"""Planar helicopter: hover equilibrium, thrust tilt, nominal model."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from plantlab import plants


def test_hover_equilibrium_holds_with_zero_attitude_input():
    p = plants.make("helicopter")
    for _ in range(250):  # 5 s
        p.step([0.0, 0.0])
    np.testing.assert_allclose(p.state(), 0.0, atol=1e-12)


def test_tilt_accelerates_like_the_study_model():
    p = plants.make("helicopter")
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = np.zeros(8)
        x[[4, 6]] = rng.uniform(-0.5, 0.5, 2)
        p.set_state(x)
        mujoco.mj_forward(p.model, p.data)
        acc = p.data.qacc[:2]
        expected = p.nominal(x, [0.0, 0.0])[[1, 3]]
        np.testing.assert_allclose(acc, expected, rtol=1e-5, atol=1e-6)


def test_attitude_inputs_at_level_attitude_match_inertias():
    p = plants.make("helicopter")
    p.set_state(np.zeros(8))
    p.data.ctrl[1:] = [0.2, -0.1]
    mujoco.mj_forward(p.model, p.data)
    assert p.data.qacc[2] == pytest.approx(0.2 / p.params.pitch_inertia, rel=1e-4)
    assert p.data.qacc[3] == pytest.approx(-0.1 / p.params.roll_inertia, rel=1e-4)


def test_disturbance_force_moves_the_body():
    p = plants.make("helicopter")
    w = np.array([3.0 * p.params.mass, 0.0, 0.0, 0.0])  # 3 m/s^2 as in the study
    for _ in range(50):
        p.step([0.0, 0.0], w)
    assert p.state()[0] == pytest.approx(0.5 * 3.0 * 1.0**2, rel=1e-2)


def test_lqr_regulates_to_the_origin():
    from plantlab.controllers import make_controller
    from plantlab.plants.rollout import rollout
    from plantlab.studies import scenario

    p = plants.make("helicopter")
    x0 = scenario(p).x0
    traj = rollout(p, make_controller("lqr", p), None, 15.0, x0)
    assert np.abs(traj.final_state).max() < 1e-2
