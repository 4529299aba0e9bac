"""GPMN-ENMPC on the pendulum of SPEC §2 Example 1 (paper mode, fast checks)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from plantlab.controllers.base import ControllerError
from plantlab.controllers.enmpc import (
    ENMPC,
    PMNController,
    PrimbsRHC,
    closed_loop_cost,
    model_batch_dynamics,
    pendulum_enmpc,
    pendulum_setting,
)
from plantlab.controllers.population import Budget, CMAESOptimiser, GeneticOptimiser

X0 = np.array([-1.0, 2.0])


@pytest.fixture(scope="module")
def setting():
    return pendulum_setting(order=1, printed=False)


def _decrease_margin(problem, x, u):
    """``b - a.u`` (>= 0 where the CLF decrease condition holds)."""
    a, b = problem.constraint(x)
    return b - float(a @ u)


def test_batched_dynamics_and_law_match_the_model(setting):
    rng = np.random.default_rng(1)
    x = rng.uniform(-2.0, 2.0, (9, 2))
    model = setting.problem.model
    f, g = setting.dynamics(x)
    np.testing.assert_allclose(f, [model.f(r) for r in x], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(g, [model.g(r) for r in x], rtol=1e-12, atol=1e-12)
    f2, g2 = model_batch_dynamics(model, 2)(x)  # the generic (vectorised or looped) path
    np.testing.assert_allclose(f2, f, rtol=1e-12)
    np.testing.assert_allclose(g2, g, rtol=1e-12)
    ctrl = pendulum_enmpc(0.8, order=2)
    thetas = rng.uniform(-300, 300, (9, ctrl.p))
    xi = ctrl.xi(x, thetas)
    np.testing.assert_allclose(
        xi, [ctrl.guide(r, t) for r, t in zip(x, thetas, strict=True)], rtol=1e-10
    )
    _, _, a, b = ctrl.batch.constraint(x)
    u = ctrl.batch.project(a, b, xi)
    ref = [setting.problem.gpmn(r, v) for r, v in zip(x, xi, strict=True)]
    np.testing.assert_allclose(u, ref, rtol=1e-9, atol=1e-9)


def test_ga_is_deterministic_under_a_seed():
    ctrl = pendulum_enmpc(0.8, order=1)
    cost = lambda th: ctrl.horizon_cost(X0, th)  # noqa: E731
    runs = [GeneticOptimiser(20, 10, seed=3).minimise(cost, np.zeros(3), ctrl.bounds)
            for _ in range(2)]
    np.testing.assert_array_equal(runs[0].theta, runs[1].theta)
    assert runs[0].cost == runs[1].cost
    assert runs[0].evaluations == 20 + 9 * 18
    other = GeneticOptimiser(20, 10, seed=4).minimise(cost, np.zeros(3), ctrl.bounds)
    assert not np.array_equal(other.theta, runs[0].theta)


def test_budget_is_hard():
    ctrl = pendulum_enmpc(0.8, order=1)
    cost = lambda th: ctrl.horizon_cost(X0, th)  # noqa: E731
    for opt in (GeneticOptimiser(), CMAESOptimiser()):
        res = opt.minimise(cost, np.zeros(3), ctrl.bounds, Budget(evaluations=300))
        assert res.evaluations <= 300
        assert np.all(np.abs(res.theta) <= 300.0)


def test_optimisers_refuse_mismatched_bounds():
    for opt in (GeneticOptimiser(), CMAESOptimiser()):
        with pytest.raises(ControllerError, match="bounds"):
            opt.minimise(lambda th: th.sum(axis=1), np.zeros(3), (-np.ones(2), np.ones(2)))
        with pytest.raises(ControllerError, match="bounds"):
            opt.minimise(lambda th: th.sum(axis=1), np.zeros(2), (np.ones(2), -np.ones(2)))


def test_evaluation_budget_below_the_first_batch_is_refused():
    ctrl = pendulum_enmpc(0.8, order=1)
    for opt in (GeneticOptimiser(), CMAESOptimiser()):
        with pytest.raises(ControllerError, match="first batch"):
            opt.minimise(lambda th: ctrl.horizon_cost(X0, th), np.zeros(3), ctrl.bounds,
                         Budget(evaluations=40))


def test_time_budget_is_kept_by_prediction():
    """No batch is started unless the elapsed time plus the last batch's duration fits:
    with batches of at least 5 ms and 22 ms allowed, at most four batches run."""
    ctrl = pendulum_enmpc(0.8, order=1)

    def slow(th):
        time.sleep(0.005)
        return ctrl.horizon_cost(X0, th)

    for opt, first, size in ((GeneticOptimiser(), 50, 48), (CMAESOptimiser(), 128, 48)):
        res = opt.minimise(slow, np.zeros(3), ctrl.bounds, Budget(evaluations=10**6, ms=22.0))
        assert res.evaluations <= first + 3 * size


def test_cmaes_beats_ga_50x50_in_closed_loop_within_its_budget(setting):
    # deterministic evaluation budget (the real-time default is Budget(ms=4.8))
    budget = Budget(evaluations=128 + 10 * 48)
    cma = closed_loop_cost(pendulum_enmpc(1.0, 1, CMAESOptimiser(), budget=budget), X0,
                           setting.stage_cost, t_final=8.0)
    ga = closed_loop_cost(pendulum_enmpc(1.0, 1, GeneticOptimiser(50, 50)), X0,
                          setting.stage_cost, t_final=8.0)
    assert np.all(cma.evaluations <= budget.evaluations)
    assert np.all(ga.evaluations == 2402)
    assert cma.cost <= ga.cost
    assert np.median(cma.evaluations) < 0.3 * 2402


def test_applied_input_satisfies_the_clf_decrease(setting):
    # a crippled optimiser (one scouting batch) still yields a stabilising GPMN law
    ctrl = pendulum_enmpc(0.8, order=1, optimiser=CMAESOptimiser(scouts=8, generations=0))
    x = X0.copy()
    for k in range(60):
        u = ctrl.compute(k * 0.01, np.array([0.0, x[0], 0.0, x[1]]), np.zeros(4))
        assert _decrease_margin(setting.problem, x, u) >= -1e-9 * (1 + abs(u[0]))
        x = setting.problem.model.rk4(x, u, 0.01)
    assert ctrl.stats["replanned"] == 0.0
    ctrl.reset()
    ctrl.compute(0.0, np.array([0.0, X0[0], 0.0, X0[1]]), np.zeros(4))
    assert {"opt_ms", "evaluations", "predicted_cost"} <= ctrl.stats.keys()


def test_enmpc_reoptimises_every_interval():
    ctrl = pendulum_enmpc(0.6, order=1, optimiser=CMAESOptimiser(scouts=8, generations=0))
    flags = []
    for k in range(31):
        ctrl.compute(k * 0.01, np.zeros(4), np.zeros(4))
        flags.append(ctrl.stats["replanned"])
    assert np.flatnonzero(flags).tolist() == [0, 10, 20, 30]


def test_closed_loop_converges_near_the_table(setting):
    ctrl = pendulum_enmpc(0.8, order=1, budget=Budget(evaluations=128 + 10 * 48))
    res = closed_loop_cost(ctrl, X0, setting.stage_cost, t_final=8.0)
    assert np.linalg.norm(res.states[-1]) < 1e-2
    # the document's Table 1: 23.97; SPEC's closest setting came within +/-2.2 %
    assert 23.97 * 0.9 < res.cost < 23.97 * 1.1
    assert res.opt_ms.size == 80


def test_pmn_cost_grows_with_the_horizon(setting):
    pmn = PMNController(setting.problem)
    j10 = closed_loop_cost(pmn, X0, setting.stage_cost, t_final=10.0).cost
    j20 = closed_loop_cost(pmn, X0, setting.stage_cost, t_final=20.0).cost
    # SPEC's prototype: J(10 s) = 303, J(20 s) = 596 (the table's "infinite")
    assert 250 < j10 < 350 and 500 < j20 < 700
    assert j20 > 1.8 * j10


def test_primbs_baseline_runs_and_respects_the_decrease_at_slice_starts(setting):
    ctrl = PrimbsRHC(
        setting.problem, setting.stage_cost, T=0.6, T_I=0.1,
        optimiser=GeneticOptimiser(20, 10), dynamics=setting.dynamics,
    )
    res = closed_loop_cost(ctrl, X0, setting.stage_cost, t_final=3.0)
    assert np.isfinite(res.cost) and res.cost < closed_loop_cost(
        PMNController(setting.problem), X0, setting.stage_cost, t_final=3.0
    ).cost
    ctrl.reset()
    ctrl.advance(0.0, X0)
    assert _decrease_margin(setting.problem, X0, ctrl.law(X0)) >= -1e-9


def test_generic_construction_without_batched_dynamics(setting):
    ctrl = ENMPC(setting.problem, setting.guide, setting.stage_cost, T=0.3,
                 optimiser=CMAESOptimiser(scouts=8, generations=1, population=8))
    fast = pendulum_enmpc(0.3, order=1)
    th = np.random.default_rng(2).uniform(-50, 50, (5, 3))
    np.testing.assert_allclose(ctrl.horizon_cost(X0, th), fast.horizon_cost(X0, th), rtol=1e-12)
