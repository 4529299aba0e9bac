"""Rehabilitation arm: Pinocchio terms vs MuJoCo, and vs the study's closed forms."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from plantlab import plants
from plantlab.plants.arm import study_terms


@pytest.mark.parametrize("overrides", [{}, {"link2_mass": 1.105, "link1_length": 0.4}])
def test_pinocchio_matches_mujoco(overrides):
    p = plants.make("arm", **overrides)
    rb = p.rigid_body
    rng = np.random.default_rng(0)
    full = np.zeros((2, 2))
    for _ in range(25):
        q, v = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3, 3, 2)
        p.set_state(np.r_[q, v])
        mujoco.mj_fullM(p.model, p.data, full)
        np.testing.assert_allclose(rb.mass_matrix(q), full, atol=1e-9)
        np.testing.assert_allclose(rb.coriolis(q, v) @ v + rb.gravity(q), p.data.qfrc_bias,
                                   atol=1e-9)
        np.testing.assert_allclose(rb.jacobian(q), p.end_effector_jacobian(), atol=1e-9)


def test_pinocchio_matches_study_closed_forms():
    p = plants.make("arm")
    rb = p.rigid_body
    rng = np.random.default_rng(1)
    for _ in range(25):
        q, v = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3, 3, 2)
        mass, cor, grav, jac = study_terms(p.params, q, v)
        np.testing.assert_allclose(rb.mass_matrix(q), mass, atol=1e-9)
        np.testing.assert_allclose(rb.coriolis(q, v) @ v, cor @ v, atol=1e-9)
        np.testing.assert_allclose(rb.gravity(q), grav, atol=1e-9)
        np.testing.assert_allclose(rb.jacobian(q), jac, atol=1e-9)


def test_interaction_force_enters_as_minus_j_transpose_f():
    p = plants.make("arm", substeps=1, dt=0.001)
    x = np.array([0.3, 1.2, 0.0, 0.0])
    f = np.array([2.0, -1.5])
    tau = np.array([1.0, 0.5])
    p.reset(x)
    p.step(tau, f)
    rb = p.rigid_body
    q = x[:2]
    qacc = np.linalg.solve(rb.mass_matrix(q), tau - rb.jacobian(q).T @ f - rb.bias(q, x[2:]))
    np.testing.assert_allclose(p.state()[2:], qacc * 0.001, rtol=1e-6)


def test_pd_tracks_study_reference():
    from plantlab.controllers import make_controller
    from plantlab.studies import scenario

    p = plants.make("arm")
    task = scenario(p)
    traj = task.run(p, make_controller("pd", p, task.reference), duration=10.0)
    err = np.abs(traj.output[:, :2] - traj.reference[:, :2])
    assert err.max() < 0.1  # plain PD without gravity compensation: bounded, not exact


def test_nominal_arm_matches_mujoco_arm():
    """Paper mode (closed forms) and physics mode: same accelerations, same short swing."""
    a, b = plants.make("arm", joint_damping=0.1), plants.make("arm-nominal", joint_damping=0.1)
    rng = np.random.default_rng(2)
    f = np.array([0.5, -0.3])
    for _ in range(20):
        x, tau = rng.uniform(-2, 2, 4), rng.uniform(-5, 5, 2)
        a.set_state(x)
        a.data.ctrl[:] = tau
        a.data.qfrc_applied[:] = -a.end_effector_jacobian().T @ f
        mujoco.mj_forward(a.model, a.data)
        np.testing.assert_allclose(b._acceleration(x, tau, f)[2:], a.data.qacc, atol=1e-9)
    x0 = [0.3, 1.5, 0.5, 0.0]
    a.reset(x0)
    b.reset(x0)
    for _ in range(40):  # 0.2 s of a (chaotic) double-pendulum swing
        a.step([1.0, -0.5], f)
        b.step([1.0, -0.5], f)
    np.testing.assert_allclose(a.state(), b.state(), atol=2e-3)
    assert b.time == pytest.approx(0.2)
