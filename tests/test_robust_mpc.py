"""Robust NMPC by constraint tightening (SPEC §3): the machinery of controllers.robust_mpc
on a double integrator (where the theory's numbers are checkable by hand) and on the
cart-pole's exact model."""

from __future__ import annotations

import numpy as np
import pytest

from plantlab.controllers.base import ControllerError
from plantlab.controllers.robust_mpc import (
    Box,
    RobustMPC,
    admissible_gamma,
    decrease_margin,
    jacobians,
    lipschitz_constant,
    sampled_map,
    tightening_radii,
)
from plantlab.plants import make
from plantlab.plants.arrays import components, matrix, stack
from plantlab.plants.model_plant import ModelPlant
from plantlab.plants.nominal import ControlAffineModel
from plantlab.plants.rollout import rollout

DT, N = 0.1, 10
X_BOX, U_BOX = Box.symmetric([1.0, 1.0]), Box.symmetric([1.0])
Q, R = np.eye(2), np.array([[0.1]])
SOLVER_TOL = 1e-7  # IPOPT relaxes bounds by 1e-8 (bound_relax_factor)


def double_integrator() -> ControlAffineModel:
    def f(x):
        _, v = components(x, 2)
        return stack([v, 0.0], x)

    return ControlAffineModel(f, lambda x: matrix([[0.0], [1.0]], x), ("position", "velocity"),
                              ("force",), description="double integrator")


@pytest.fixture(scope="module")
def setup():
    model = double_integrator()
    F = sampled_map(model, DT)
    lip = lipschitz_constant(F, X_BOX, U_BOX, samples=500)
    design = admissible_gamma(F, Q, R, X_BOX, U_BOX, lip.value, N, samples=500)
    return model, F, lip, design.gamma, design.terminal


def controller(model, term, gamma, lip, steps=1):
    return RobustMPC(model, DT, N, Q, R, X_BOX, U_BOX, term,
                     tightening_radii(gamma, lip, N), steps=steps)


def test_tightening_radii_and_boxes_by_hand():
    np.testing.assert_allclose(tightening_radii(0.1, 2.0, 4), [0.0, 0.1, 0.3, 0.7])
    np.testing.assert_allclose(tightening_radii(0.1, 1.0, 4), [0.0, 0.1, 0.2, 0.3])
    box = Box.symmetric([1.0, 2.0]).shrink(0.3)
    np.testing.assert_allclose(box.upper, [0.7, 1.7])
    np.testing.assert_allclose(box.lower, [-0.7, -1.7])
    with pytest.raises(ControllerError, match="empty box"):
        Box.symmetric([1.0]).shrink(1.5)


def test_lipschitz_constant_of_a_linear_map_is_its_norm(setup):
    _, F, lip, _, _ = setup
    a = jacobians(F, np.zeros((1, 2)), np.zeros((1, 1)))[0][0]
    np.testing.assert_allclose(a, [[1.0, DT], [0.0, 1.0]], atol=1e-8)  # RK4: exact here
    assert lip.refined == pytest.approx(np.linalg.norm(a, 2), rel=1e-6)
    assert lip.value == pytest.approx(lip.safety * lip.refined)


def test_lemma1_prediction_error_bound_on_the_cartpole():
    """The nominal prediction from x(t) stays within r_j of every disturbed trajectory
    with |w| <= gamma (Lemma 1), here on the cart-pole's exact sampled model."""
    F = sampled_map(make("cartpole").physical_model, 0.02)
    x_box, u_box = Box.symmetric([1.0, 0.5, 2.0, 3.0]), Box.symmetric([60.0])
    lip = lipschitz_constant(F, x_box, u_box, samples=1000).value
    gamma, steps = 1e-3, 8
    radii = tightening_radii(gamma, lip, steps + 1)
    rng = np.random.default_rng(0)
    x = 0.3 * x_box.sample(200, rng)
    u = 0.3 * u_box.sample(200, rng)
    nominal, real, worst = x.copy(), x.copy(), np.zeros(steps + 1)
    for j in range(1, steps + 1):
        w = rng.normal(size=x.shape)
        w *= gamma / np.linalg.norm(w, axis=1, keepdims=True)
        nominal, real = F(nominal, u), F(real, u) + w
        worst[j] = np.linalg.norm(real - nominal, axis=1).max()
    assert np.all(worst <= radii * (1 + 1e-9))
    assert worst[-1] > 0.2 * radii[-1]  # the bound is not vacuous here


def test_terminal_conditions_hold_on_fresh_samples(setup):
    model, F, _, _, term = setup
    assert all(v <= 1e-9 for v in term.checks.values()), term.checks
    assert term.alpha_v < term.alpha
    rng = np.random.default_rng(5)
    z = rng.normal(size=(4000, 2))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    root = np.linalg.cholesky(np.linalg.inv(term.p))
    pts = np.sqrt(term.alpha) * np.sqrt(rng.uniform(size=(4000, 1))) * z @ root.T
    assert np.all(term.value(pts) <= term.alpha * (1 + 1e-12))
    assert np.max(decrease_margin(F, term.p, term.k, Q, R, pts)) <= 1e-12
    assert np.all(X_BOX.contains(pts)) and np.all(U_BOX.contains(-pts @ term.k.T))
    nxt = F(pts, -pts @ term.k.T)
    # X_f = {V <= alpha_v} receives all of Phi; Remark 5's analytic choice is valid too
    assert term.value(nxt).max() <= term.alpha_v
    assert term.value(nxt).max() <= term.alpha_v_remark5


def test_recursive_feasibility_under_bounded_disturbances(setup):
    """At gamma_max, from every initial state whose FHOCP is feasible, no later FHOCP is
    infeasible and no constraint is violated, over closed loops with uniform,
    outward-directed and constant-bias disturbances."""
    model, _, lip, gamma, term = setup
    assert 0 < gamma < 0.05
    rng = np.random.default_rng(1)
    plant = ModelPlant(model, DT, u_min=-1, u_max=1, additive_disturbance=True, name="di")
    kinds = {
        "uniform": lambda t, x: gamma * rng.uniform(0, 1) * _unit(rng.normal(size=2)),
        "outward": lambda t, x: gamma * _unit(np.sign(x) + 1e-12),
        "bias": lambda t, x: gamma * np.array([0.6, 0.8]),
    }
    loops = 0
    for x0 in X_BOX.sample(12, rng):
        probe = controller(model, term, gamma, lip.value)
        probe.compute(0.0, x0, np.zeros(2))
        if probe.infeasible:  # outside the feasible region: the theorem says nothing
            continue
        for name, draw in kinds.items():
            ctrl = controller(model, term, gamma, lip.value)
            traj = _disturbed_rollout(plant, ctrl, x0, draw, 2.0)
            assert ctrl.infeasible == 0, (name, x0)
            assert np.all(X_BOX.contains(traj.state, tol=SOLVER_TOL)), (name, x0)
            loops += 1
    assert loops >= 12  # at least four feasible initial states


def test_nominal_violates_a_constraint_where_algorithm1_does_not():
    """Constructed: a position error large enough that the optimal plan rides the velocity
    bound, and a constant bias of ``gamma_max`` along the velocity. The nominal NMPC plans
    every next state onto the bound and the bias carries it over by ``gamma``; Algorithm 1
    plans ``r_1 = gamma`` inside and stays in ``X`` (up to IPOPT's bound relaxation)."""
    model, horizon = double_integrator(), 20
    x_box, q = Box.symmetric([1.0, 0.3]), np.diag([10.0, 0.1])
    F = sampled_map(model, DT)
    lip = lipschitz_constant(F, x_box, U_BOX, samples=500).value
    design = admissible_gamma(F, q, R, x_box, U_BOX, lip, horizon, samples=500)
    gamma, term = design.gamma, design.terminal
    plant = ModelPlant(model, DT, u_min=-1, u_max=1, additive_disturbance=True, name="di")
    excess = {}
    for label, radius_gamma in (("nominal", 0.0), ("robust", gamma)):
        ctrl = RobustMPC(model, DT, horizon, q, R, x_box, U_BOX, term,
                         tightening_radii(radius_gamma, lip, horizon))
        traj = _disturbed_rollout(plant, ctrl, [-0.5, 0.0],
                                  lambda t, x: np.array([0.0, gamma]), 2.0)
        assert ctrl.infeasible == 0
        excess[label] = traj.state[:, 1].max() - x_box.upper[1]
    assert excess["nominal"] > 0.9 * gamma
    assert excess["robust"] <= SOLVER_TOL


def test_algorithm2_with_m1_is_algorithm1_and_keeps_its_invariants(setup):
    model, F, lip, gamma, term = setup
    plant = ModelPlant(model, DT, u_min=-1, u_max=1, name="di")
    one = rollout(plant, controller(model, term, gamma, lip.value, steps=1), None, 1.0,
                  [0.5, 0.2])
    same = rollout(plant, RobustMPC(model, DT, N, Q, R, X_BOX, U_BOX, term,
                                    tightening_radii(gamma, lip.value, N), steps=1),
                   None, 1.0, [0.5, 0.2])
    np.testing.assert_array_equal(one.u_applied, same.u_applied)
    ctrl = controller(model, term, gamma, lip.value, steps=3)
    traj = rollout(plant, ctrl, None, 1.0, [0.5, 0.2])
    assert traj.stats["since_reset"][:7].tolist() == [0, 1, 2, 0, 1, 2, 0]
    assert traj.stats["control_horizon"][:3].tolist() == [N, N - 1, N - 2]
    bounds = ctrl.bounds(2)  # two samples after a reset: stage k tightened by r_{2+k}
    radii = tightening_radii(gamma, lip.value, N)
    np.testing.assert_allclose(bounds["ubx"][2:4], X_BOX.upper - radii[3])
    # between resets the controller optimises from the nominal state, not the measurement
    ctrl.reset()
    ctrl.compute(0.0, np.array([0.5, 0.2]), np.zeros(2))
    u0 = ctrl._last_u
    nominal, j = ctrl.nominal_state(np.array([9.0, 9.0]))
    assert j == 1
    np.testing.assert_allclose(nominal, F(np.array([[0.5, 0.2]]), u0[None])[0])


def test_an_infeasible_fhocp_is_counted_not_fatal(setup):
    model, _, lip, gamma, term = setup
    plant = ModelPlant(model, DT, u_min=-1, u_max=1, name="di")
    ctrl = controller(model, term, gamma, lip.value)
    traj = rollout(plant, ctrl, None, 0.3, [0.99, 0.99])  # too fast to stop inside
    assert ctrl.infeasible > 0
    assert np.isnan(traj.stats["cost"]).any() and np.all(np.isfinite(traj.u_applied))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _disturbed_rollout(plant, ctrl, x0, draw, duration):
    """A rollout whose additive disturbance depends on the state (drawn per sample)."""
    state = {"x": np.asarray(x0, float)}

    def disturbance(t):
        return draw(t, plant.state())

    return rollout(plant, ctrl, None, duration, state["x"], disturbance=disturbance)
