"""GPMN-ENMPC on the pendulum of SPEC §2 Example 1 (paper mode, fast checks)."""

from __future__ import annotations

import numpy as np
import pytest

from plantlab.controllers import population
from plantlab.controllers.base import ControllerError
from plantlab.controllers.enmpc import ENMPC, PMNController, PrimbsRHC
from plantlab.controllers.population import Budget, CMAESOptimiser, GeneticOptimiser
from plantlab.plants.rollout import rollout
from plantlab.studies import pendulum_enmpc as study
from plantlab.studies.pendulum_enmpc import enmpc as pendulum_enmpc

X0 = np.array([-1.0, 2.0])


def closed_loop(policy, t_final: float, tol: float = study.TOL):
    """Paper mode (RK4 at 0.01 s, law continuous, cost integrated): trajectory and ``J``."""
    traj = rollout(study.paper_plant(), policy, None, t_final, X0,
                   stop=(lambda t, x: bool(np.linalg.norm(x) < tol)) if tol else None)
    return traj, study.cost(traj)


def replans(traj, key: str) -> np.ndarray:
    """Per-optimisation values of a statistic (recorded only where it re-planned)."""
    values = traj.stats[key]
    return values[np.isfinite(values)]


def _decrease_margin(problem, x, u):
    """``b - a.u`` (>= 0 where the CLF decrease condition holds)."""
    a, b = problem.constraint(x)
    return b - float(a @ u)


def test_batched_dynamics_guide_and_law_match_single_states():
    """The batch-first model, guide and GPMN projection of a batch equal those of each row."""
    rng = np.random.default_rng(1)
    x = rng.uniform(-2.0, 2.0, (9, 2))
    problem = study.problem()
    model = problem.model
    f, g = model.f(x), model.g(x)
    np.testing.assert_allclose(f, [model.f(r) for r in x], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(g, [model.g(r) for r in x], rtol=1e-12, atol=1e-12)
    ctrl = pendulum_enmpc(0.8, order=2)
    thetas = rng.uniform(-300, 300, (9, ctrl.p))
    xi = ctrl.guide(x, thetas)
    np.testing.assert_allclose(
        xi, [ctrl.guide(r, t) for r, t in zip(x, thetas, strict=True)], rtol=1e-10
    )
    _, _, a, b = ctrl.batch.constraint(x)
    u = ctrl.batch.project(a, b, xi)
    ref = [problem.gpmn(r, v) for r, v in zip(x, xi, strict=True)]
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


def test_time_budget_is_kept_by_prediction(monkeypatch):
    """No batch is started unless the elapsed time plus the last batch's duration fits:
    with batches of exactly 5 ms (a simulated clock the cost advances, so machine load
    cannot change the count) and 22 ms allowed, exactly four batches run."""
    ctrl = pendulum_enmpc(0.8, order=1)
    clock = [0.0]
    monkeypatch.setattr(population.time, "perf_counter", lambda: clock[0])

    def slow(th):
        clock[0] += 0.005
        return ctrl.horizon_cost(X0, th)

    for opt, first, size in ((GeneticOptimiser(), 50, 48), (CMAESOptimiser(), 128, 48)):
        res = opt.minimise(slow, np.zeros(3), ctrl.bounds, Budget(evaluations=10**6, ms=22.0))
        assert res.evaluations == first + 3 * size
        assert res.ms == pytest.approx(20.0)


def test_cmaes_beats_ga_50x50_in_closed_loop_within_its_budget():
    # deterministic evaluation budget (the real-time one is cma_budget(ms=4.8))
    budget = Budget(evaluations=128 + 10 * 48)
    cma, cma_cost = closed_loop(pendulum_enmpc(1.0, 1, CMAESOptimiser(), budget=budget), 8.0)
    ga, ga_cost = closed_loop(pendulum_enmpc(1.0, 1, GeneticOptimiser(50, 50)), 8.0)
    assert np.all(replans(cma, "evaluations") <= budget.evaluations)
    assert np.all(replans(ga, "evaluations") == 2402)
    assert cma_cost <= ga_cost
    assert np.median(replans(cma, "evaluations")) < 0.3 * 2402


def test_applied_input_satisfies_the_clf_decrease():
    # a crippled optimiser (one scouting batch) still yields a stabilising GPMN law
    outputs = study.physics_plant().output_signal.names  # the cart-pole's measurement
    ctrl = pendulum_enmpc(0.8, order=1, optimiser=CMAESOptimiser(scouts=8, generations=0),
                          outputs=outputs)
    problem = study.problem()
    x = X0.copy()
    for k in range(60):
        u = ctrl.compute(k * 0.01, np.array([0.0, x[0], 0.0, x[1]]), np.zeros(4))
        assert _decrease_margin(problem, x, u) >= -1e-9 * (1 + abs(u[0]))
        x = problem.model.step(x, u, 0.01)
    assert ctrl.stats["replanned"] == 0.0
    ctrl.reset()
    ctrl.compute(0.0, np.array([0.0, X0[0], 0.0, X0[1]]), np.zeros(4))
    assert {"opt_ms", "evaluations", "predicted_cost"} <= ctrl.stats.keys()


def test_enmpc_reoptimises_every_interval():
    ctrl = pendulum_enmpc(0.6, order=1, optimiser=CMAESOptimiser(scouts=8, generations=0))
    flags = []
    for k in range(31):
        ctrl.compute(k * 0.01, np.zeros(2), np.zeros(2))
        flags.append(ctrl.stats["replanned"])
    assert np.flatnonzero(flags).tolist() == [0, 10, 20, 30]


def test_closed_loop_converges_near_the_table():
    ctrl = pendulum_enmpc(0.8, order=1, budget=Budget(evaluations=128 + 10 * 48))
    traj, cost = closed_loop(ctrl, 8.0)
    assert np.linalg.norm(traj.final_state) < 1e-2
    # the document's Table 1: 23.97; SPEC's closest setting came within +/-2.2 %
    assert 23.97 * 0.9 < cost < 23.97 * 1.1
    assert replans(traj, "opt_ms").size == 80


def test_pmn_cost_grows_with_the_horizon():
    pmn = PMNController(study.problem())
    j10 = closed_loop(pmn, 10.0)[1]
    j20 = closed_loop(pmn, 20.0)[1]
    # SPEC's prototype: J(10 s) = 303, J(20 s) = 596 (the table's "infinite")
    assert 250 < j10 < 350 and 500 < j20 < 700
    assert j20 > 1.8 * j10


def test_primbs_baseline_runs_and_respects_the_decrease_at_slice_starts():
    problem = study.problem()
    ctrl = PrimbsRHC(problem, study.stage_cost(), T=0.6, T_I=0.1,
                     optimiser=GeneticOptimiser(20, 10))
    cost = closed_loop(ctrl, 3.0)[1]
    assert np.isfinite(cost) and cost < closed_loop(PMNController(problem), 3.0)[1]
    ctrl.reset()
    ctrl.advance(0.0, X0)
    assert _decrease_margin(problem, X0, ctrl.law(X0)) >= -1e-9


def test_paper_mode_rollout_is_the_continuous_law_integrated_by_rk4():
    """The paper-mode plant integrates the GPMN law at every RK4 stage (plan held) and the
    cost with it: the same numbers as an RK4 written out here, step for step."""
    ctrl = pendulum_enmpc(0.8, order=1, optimiser=GeneticOptimiser(10, 3))
    traj, cost = closed_loop(ctrl, 0.5, tol=0.0)
    model, stage = study.model(), study.stage_cost()
    ref = pendulum_enmpc(0.8, order=1, optimiser=GeneticOptimiser(10, 3))
    z, h = np.append(X0, 0.0), 0.01

    def rhs(z):
        u = ref.law(z[:2])
        return np.append(model(z[:2], u), stage(z[:2], u))

    for k in range(50):
        np.testing.assert_allclose(traj.state[k], z[:2], rtol=1e-12, atol=1e-12)
        if ref.due(k * h):
            ref.advance(k * h, z[:2])
        k1 = rhs(z)
        k2 = rhs(z + 0.5 * h * k1)
        k3 = rhs(z + 0.5 * h * k2)
        k4 = rhs(z + h * k3)
        z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert cost == pytest.approx(z[2], rel=1e-12)


def test_euler_plant_is_the_predictor():
    """In Euler-plant mode the closed loop follows the controller's own Euler predictions:
    with one optimisation per sample, the first predicted step is the plant's step."""
    case = study.Case(0.6, optimiser="ga", G=5, PS=10)
    traj = study.simulate(case, "euler_plant", seed=0, duration=0.5)
    model = study.model()
    for k in range(len(traj) - 1):
        x, u = traj.state[k], traj.u_applied[k]
        np.testing.assert_allclose(traj.state[k + 1], x + 0.1 * model(x, u), rtol=1e-12)


def test_generic_enmpc_equals_the_study_construction():
    problem, guide = study.problem(), study.guide(1)
    ctrl = ENMPC(problem, guide, study.stage_cost(), T=0.3,
                 optimiser=CMAESOptimiser(scouts=8, generations=1, population=8))
    fast = pendulum_enmpc(0.3, order=1)
    th = np.random.default_rng(2).uniform(-50, 50, (5, 3))
    np.testing.assert_allclose(ctrl.horizon_cost(X0, th), fast.horizon_cost(X0, th), rtol=1e-12)
