"""Rehabilitation arm: Pinocchio terms vs MuJoCo, and vs the study's closed forms."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import plants


def _study_terms(p, q, v):
    """SPEC §5's printed M, C, G, J for the plant's parameters."""
    a = p.params
    m1, m2, l1, l2 = a.link1_mass, a.link2_mass, a.link1_length, a.link2_length
    lc1, lc2, i1, i2, g = l1 / 2, l2 / 2, a.link1_inertia, a.link2_inertia, a.gravity
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    m11 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + i1 + i2
    m12 = m2 * (lc2**2 + l1 * lc2 * c2) + i2
    mass = np.array([[m11, m12], [m12, m2 * lc2**2 + i2]])
    h = m2 * l1 * lc2 * s2
    cor = np.array([[-h * v[1], -h * (v[0] + v[1])], [h * v[0], 0.0]])
    grav = np.array([(m1 * lc1 + m2 * l1) * g * np.cos(q[0]) + m2 * lc2 * g * np.cos(q[0] + q[1]),
                     m2 * lc2 * g * np.cos(q[0] + q[1])])
    s1, c1 = np.sin(q[0]), np.cos(q[0])
    s12, c12 = np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
    jac = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])
    return mass, cor, grav, jac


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
        mass, cor, grav, jac = _study_terms(p, q, v)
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
    from controllers import make_controller
    from controllers.registry import scenario
    from plants.rollout import rollout

    p = plants.make("arm")
    ref, x0 = scenario(p)
    traj = rollout(p, make_controller("pd", p), ref, 10.0, x0)
    err = np.abs(traj.output[:, :2] - traj.reference[:, :2])
    assert err.max() < 0.1  # plain PD without gravity compensation: bounded, not exact
