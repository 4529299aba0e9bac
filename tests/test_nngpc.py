"""NNGPC: criterion gradient, BFGS + soft line search, constraints, controller behaviour."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.optimize
import torch

from plantlab.bench.nngpc import pneumatic_like_model, simulate
from plantlab.controllers.base import ControllerError
from plantlab.controllers.nngpc import NNGPC, GPCCriterion
from plantlab.controllers.optim import LinearConstraints, minimize_bfgs, soft_line_search
from plantlab.identification.nnarx import Lags, NNARXModel, Scaling

CASES = [((4, 4, 1), (1, 10, 2)), ((2, 3, 2), (2, 7, 3)), ((3, 1, 1), (1, 5, 1)),
         ((1, 2, 3), (3, 6, 2)), ((0, 2, 1), (1, 4, 3)), ((2, 2, 1), (1, 1, 1))]


def random_model(lags: tuple[int, int, int], seed: int, gain: float = 3.0) -> NNARXModel:
    """Random weights large enough for tanh to be clearly nonlinear."""
    model = NNARXModel.initial(Lags(*lags), 7, Scaling(0.02, 0.1, 0.3, 2.0), seed=seed)
    return model.with_theta(gain * model.theta)


def load_random_problem(crit: GPCCriterion, rng: np.random.Generator) -> None:
    n = crit.model.lags.n
    crit.set_problem(rng.normal(0, 0.1, n), rng.normal(0, 2, crit.n_past_inputs),
                     rng.normal(0, 0.15, crit.N2), rng.normal(0, 2))


def torch_criterion(crit: GPCCriterion, u: torch.Tensor) -> torch.Tensor:
    """The criterion written directly from its definition (raw units, explicit regressors)."""
    model = crit.model
    n, m, d = model.lags.as_tuple()
    sc = model.scaling
    y_hist, u_hist, ref, u_prev = crit.problem
    def f64(value):
        return torch.tensor(value, dtype=torch.float64)

    w1, w2 = f64(model.w1), f64(model.w2)
    mean, std = (f64(a) for a in sc.regressor_scale(model.lags))
    ys = {-i: f64(y_hist[i]) for i in range(n)}  # y(t+offset)
    us = {-1 - q: f64(u_hist[q]) for q in range(len(u_hist))}
    for offset in range(0, crit.N2 + m + d):
        us[offset] = u[min(offset, crit.Nu - 1)]
    cost = f64(0.0)
    for k in range(1, crit.N2 + 1):
        phi = torch.stack([ys[k - i] for i in range(1, n + 1)]
                          + [us[k - d - j] for j in range(m)])
        hidden = torch.tanh(w1[:, :-1] @ ((phi - mean) / std) + w1[:, -1])
        ys[k] = sc.y_mean + sc.y_std * (hidden @ w2[:-1] + w2[-1])
        if k >= crit.N1:
            cost = cost + ((ref[k - 1] - ys[k]) / crit.output_scale) ** 2
    du = u - torch.cat([f64([u_prev]), u[:-1]])
    return cost + crit.rho * (du @ du)


@pytest.mark.parametrize(("lags", "horizons"), CASES)
@pytest.mark.parametrize("output_scale", [None, 0.5])
def test_gradient_matches_finite_differences_and_torch(lags, horizons, output_scale):
    rng = np.random.default_rng(sum(lags) + sum(horizons))
    for seed in range(3):
        crit = GPCCriterion(random_model(lags, seed), *horizons, rho=0.05,
                            output_scale=output_scale)
        load_random_problem(crit, rng)
        u = rng.normal(0, 2, crit.Nu)
        value, grad = crit.value_and_grad(u)
        eye = np.eye(crit.Nu) * 1e-6
        fd = np.array([(crit.value(u + e) - crit.value(u - e)) / 2e-6 for e in eye])
        np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-6)
        ut = torch.tensor(u, requires_grad=True)
        jt = torch_criterion(crit, ut)
        jt.backward()
        assert value == pytest.approx(jt.item(), rel=1e-12)
        np.testing.assert_allclose(grad, ut.grad.numpy(), rtol=1e-9, atol=1e-10)
        res, jac = crit.residuals(u)
        assert res @ res == pytest.approx(value, rel=1e-12)
        np.testing.assert_allclose(2 * jac.T @ res, grad, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(("lags", "horizons"), CASES)
def test_compiled_criterion_equals_the_numpy_recursion(lags, horizons):
    """The numba criterion (the definition run directly) against the preassembled numpy
    recursion and its BLAS band solve: 1e-12 on values and gradients (measured 7e-15)."""
    rng = np.random.default_rng(11 + sum(lags))
    for seed in range(3):
        crit = GPCCriterion(random_model(lags, seed), *horizons, rho=0.05)
        for _ in range(4):
            load_random_problem(crit, rng)
            u = rng.normal(0, 2, crit.Nu)
            value, grad = crit.value_and_grad(u)
            ref_value, ref_grad = crit.reference_value_and_grad(u)
            assert value == pytest.approx(ref_value, rel=1e-12)
            np.testing.assert_allclose(grad, ref_grad, rtol=1e-12,
                                       atol=1e-12 * np.abs(ref_grad).max())


def test_compiled_solver_equals_minimize_bfgs():
    """GPCCriterion.minimize (BFGS, line search and active set compiled with the criterion)
    against controllers.optim.minimize_bfgs on the compiled criterion: the same iterations,
    evaluations, statuses and working sets, x and B to 1e-12 (measured: equal), free, in a
    box and under rate limits, from B = I and from a warm B, loose and tight settings."""
    rng = np.random.default_rng(5)
    statuses, worked = set(), 0
    for trial in range(36):
        lags, horizons = CASES[trial % len(CASES)]
        ctl = NNGPC(random_model(lags, trial), 0.1, *horizons, rho=0.05,
                    u_min=-rng.uniform(0.3, 3), u_max=rng.uniform(0.3, 3),
                    du_max=rng.uniform(0.2, 1) if trial % 3 == 0 else None)
        crit = ctl.criterion
        load_random_problem(crit, rng)
        y_hist, u_hist, r, _ = crit.problem
        crit.set_problem(y_hist, u_hist, r, rng.uniform(ctl.u_min, ctl.u_max))  # feasible
        x0 = ctl.feasible(rng.normal(0, 2, crit.Nu))
        spd = rng.normal(size=(crit.Nu, crit.Nu))
        options = ({"step_tol": 1e-9, "max_iterations": 60, "max_evaluations": 200}
                   if trial % 2 else {"max_iterations": 3, "max_evaluations": 6})
        for limits in (None, ctl.limits()):
            for hessian in (None, spd @ spd.T + np.eye(crit.Nu)):
                ours = crit.minimize(x0, limits, hessian, **options)
                ref = minimize_bfgs(crit.value_and_grad, x0, constraints=limits,
                                    inverse_hessian=hessian, **options)
                assert (ours.iterations, ours.evaluations, ours.status, ours.active) == \
                    (ref.iterations, ref.evaluations, ref.status, ref.active)
                np.testing.assert_allclose(ours.x, ref.x, rtol=1e-12, atol=1e-12)
                np.testing.assert_allclose(ours.inverse_hessian, ref.inverse_hessian,
                                           rtol=1e-12, atol=1e-12)
                assert ours.value == pytest.approx(ref.value, rel=1e-12, abs=1e-300)
                statuses.add(ref.status)
                worked += bool(ref.active)
    assert {"converged_step", "max_evaluations"} <= statuses or \
        {"converged_grad", "max_iterations"} <= statuses
    assert worked >= 10  # constraints did bind


def test_compiled_solver_refuses_bad_shapes_and_options():
    """The compiled solver reads the criterion's Nu from its arguments: a start, B or
    constraint matrix of another size, or an unknown option, is a clear error (not a read
    past the gradient's end)."""
    crit = NNGPC(random_model((4, 4, 1), 0), 0.1, N1=1, N2=10, Nu=3).criterion
    load_random_problem(crit, np.random.default_rng(0))
    for bad in (dict(x0=np.zeros(5)), dict(x0=np.zeros(1)),
                dict(x0=np.zeros(3), inverse_hessian=np.eye(2)),
                dict(x0=np.zeros(3), constraints=LinearConstraints.box(-np.ones(2),
                                                                       np.ones(2)))):
        with pytest.raises(ControllerError, match="shape|must be"):
            crit.minimize(**bad)
    with pytest.raises(ControllerError, match="max_iter"):
        crit.minimize(np.zeros(3), max_iter=5)


def rosenbrock(x: np.ndarray) -> tuple[float, np.ndarray]:
    value = 100 * (x[1] - x[0] ** 2) ** 2 + (1 - x[0]) ** 2
    grad = np.array([-400 * x[0] * (x[1] - x[0] ** 2) - 2 * (1 - x[0]),
                     200 * (x[1] - x[0] ** 2)])
    return value, grad


def test_bfgs_reaches_known_minimisers():
    result = minimize_bfgs(rosenbrock, np.array([-1.2, 1.0]), step_tol=1e-10,
                           max_iterations=200, max_evaluations=400)
    np.testing.assert_allclose(result.x, [1.0, 1.0], atol=1e-6)
    assert not result.cap_hit
    rng = np.random.default_rng(0)
    for n in (1, 3, 6):
        m = rng.normal(size=(n, n))
        hess, x_star = m @ m.T + 0.1 * np.eye(n), rng.normal(size=n)
        quad = lambda x, h=hess, s=x_star: (0.5 * (x - s) @ h @ (x - s), h @ (x - s))  # noqa: E731
        result = minimize_bfgs(quad, np.zeros(n), step_tol=1e-12, max_iterations=100,
                               max_evaluations=300)
        np.testing.assert_allclose(result.x, x_star, atol=1e-6)


def test_line_search_satisfies_conditions_24_25():
    rng = np.random.default_rng(1)
    c1, beta, checked = 1e-4, 0.9, 0
    for _ in range(300):
        n = int(rng.integers(1, 5))
        a, b = rng.normal(size=(n, n)), rng.normal(size=n)
        scale = 10.0 ** rng.uniform(-2, 2)

        def fun(x, a=a, b=b, scale=scale):  # smooth, non-quadratic, bounded below
            z = a @ x - b
            return scale * float(np.sum(np.logaddexp(z, -z)) + 0.01 * x @ x), \
                scale * (a.T @ np.tanh(z) + 0.02 * x)

        x = rng.normal(size=n) * 3
        value, grad = fun(x)
        direction = -grad * 10.0 ** rng.uniform(-3, 2)
        ls = soft_line_search(fun, x, direction, value, grad, c1=c1, beta=beta,
                              max_evaluations=30)
        slope0 = direction @ grad
        if ls.status == "wolfe":
            checked += 1
            new_value, new_grad = fun(x + ls.step * direction)
            assert new_value <= value + c1 * ls.step * slope0
            assert direction @ new_grad >= beta * slope0
            assert new_value == ls.value
        if ls.status != "failed":
            assert ls.value <= value + c1 * ls.step * slope0
    assert checked > 250


def test_constrained_solve_matches_lbfgsb():
    rng = np.random.default_rng(2)
    worst, active = 0.0, 0
    for trial in range(40):
        lags, horizons = CASES[trial % len(CASES)]
        crit = GPCCriterion(random_model(lags, trial), *horizons, rho=0.05)
        load_random_problem(crit, rng)
        lo, hi = -rng.uniform(0.2, 2), rng.uniform(0.2, 2)
        x0 = rng.uniform(lo, hi, crit.Nu)
        box = LinearConstraints.box(np.full(crit.Nu, lo), np.full(crit.Nu, hi))
        ours = minimize_bfgs(crit.value_and_grad, x0, constraints=box, step_tol=1e-9,
                             max_iterations=100, max_evaluations=300)
        peer = scipy.optimize.minimize(crit.value_and_grad, x0, jac=True, method="L-BFGS-B",
                                       bounds=[(lo, hi)] * crit.Nu,
                                       options={"ftol": 1e-15, "gtol": 1e-12})
        assert box.violation(ours.x) <= 1e-12
        if np.allclose(ours.x, peer.x, atol=1e-3):  # the same local minimum
            worst = max(worst, (ours.value - peer.fun) / max(peer.fun, 1e-12))
            active += bool(ours.active)
    assert worst <= 1e-6
    assert active >= 5  # bounds did bind in a good share of the problems


def test_rate_limits_inside_match_slsqp_and_hold_in_closed_loop():
    model = pneumatic_like_model()
    ctl = NNGPC(model, 0.1, Nu=3, du_max=0.5)
    ref = np.repeat([0.1, -0.1], 40)
    _, u = simulate(model, ctl, ref)
    assert np.abs(np.diff(u[4:])).max() <= 0.5 + 1e-9
    inside = ctl.solve("inside")
    lim = ctl.limits()
    peer = scipy.optimize.minimize(
        ctl.criterion.value_and_grad, ctl.feasible(ctl.warm_start[0]), jac=True,
        method="SLSQP", constraints=[{"type": "ineq", "fun": lambda x: lim.b - lim.a @ x,
                                      "jac": lambda x: -lim.a}], options={"ftol": 1e-14})
    assert inside.value <= peer.fun * (1 + 1e-6) + 1e-12


def test_large_step_near_a_stop_moves_off_the_bound():
    """The SPEC pitfall: u at +5 against the stop, the reference far below."""
    model = pneumatic_like_model()
    for mode in ("inside", "clip"):
        ctl = NNGPC(model, 0.1, constraints=mode)
        for t in range(8):  # the piston sits on the top stop, the reference beyond it
            u = ctl.compute(0.1 * t, np.array([0.245]), np.array([1.0]))[0]
        assert u == 5.0
        u = ctl.compute(1.0, np.array([0.245]), np.array([-0.2]))[0]
        assert u < -4.0, mode  # drives down hard instead of sticking at the warm start
        assert -5.0 <= u <= 5.0
        assert ctl.stats["evaluations"] > 1
    costs = ctl.mode_costs()
    assert costs["inside"] <= costs["clip"] + 1e-12


def test_caps_respected_and_input_bounded():
    model = pneumatic_like_model()
    ctl = NNGPC(model, 0.1, max_iterations=1, max_evaluations=3, hessian_warm_start=False)
    ref = np.repeat([0.2, -0.2], 30)
    caps = 0.0
    for t, r in enumerate(ref):
        u = ctl.compute(0.1 * t, np.array([0.0]), np.array([r]))[0]
        assert ctl.stats["iterations"] <= 1 and ctl.stats["evaluations"] <= 3
        assert -5.0 <= u <= 5.0
        caps += ctl.stats["cap_hit"]
    assert caps > 0
    u = ctl.compute(10.0, np.array([np.nan]), np.array([0.1]))[0]  # a broken measurement
    assert -5.0 <= u <= 5.0


def test_warm_start_shifts_previous_solution():
    model = pneumatic_like_model()
    ctl = NNGPC(model, 0.1, Nu=3)
    ctl.compute(0.0, np.array([0.0]), np.array([0.1]))
    previous = ctl._solution.copy()
    ctl.compute(0.1, np.array([0.0]), np.array([0.1]))
    np.testing.assert_array_equal(ctl.warm_start[0], [previous[1], previous[2], previous[2]])


def test_preview_and_history_fill():
    model = pneumatic_like_model()
    ctl = NNGPC(model, 0.1, preview=lambda t: np.array([t]))
    ctl.compute(1.0, np.array([0.05]), np.array([0.0]))
    y_hist, u_hist, ref, u_prev = ctl.criterion.problem
    np.testing.assert_allclose(ref, 1.0 + 0.1 * np.arange(1, 11))
    np.testing.assert_array_equal(y_hist, [0.05] * 4)
    np.testing.assert_array_equal(u_hist, [0.0] * 3)
    assert u_prev == 0.0
    held = NNGPC(model, 0.1)
    held.compute(1.0, np.array([0.05]), np.array([0.07]))
    np.testing.assert_array_equal(held.criterion.problem[2], [0.07] * 10)
    json.dumps(held.describe())


@pytest.mark.parametrize(
    "kwargs",
    [{"N1": 3, "N2": 2}, {"Nu": 0}, {"rho": -1.0}, {"lags": (2, 2, 1)}, {"u_max": np.inf},
     {"u_min": 1.0, "u_max": 1.0}, {"du_max": 0.0}, {"constraints": "soft"},
     {"output_scale": 0.0}, {"dt": 0.2}, {"beta": 1e-5}],
)
def test_bad_configuration_raises(kwargs):
    kwargs = {"dt": 0.1, **kwargs}
    with pytest.raises(ControllerError):
        NNGPC(pneumatic_like_model(), **kwargs)


@pytest.mark.parametrize("delay_compensation", [False, True])
def test_tracks_a_step_on_its_own_network_plant(delay_compensation):
    model = pneumatic_like_model()
    ctl = NNGPC(model, 0.1, delay_compensation=delay_compensation)
    ref = np.r_[np.zeros(5), np.full(60, 0.15)]
    y, u = simulate(model, ctl, ref)
    assert np.abs(u).max() <= 5.0
    assert abs(y[-1] - 0.15) < 1e-3
    assert y.max() < 0.15 * 1.05  # little or no overshoot, as in the document
    assert ctl.stats["cap_hit"] == 0.0
