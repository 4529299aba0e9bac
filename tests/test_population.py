"""Population optimisers on cost functions with known optima.

Both optimisers of :mod:`plantlab.controllers.population` minimise a batched cost
``(B, p) -> (B,)`` inside box bounds from a warm start. The cases below have known
minimisers ``x*``: an off-centre sphere, Rosenbrock in 2 and 5 dimensions, a shifted
ill-conditioned quadratic in 20 dimensions (diagonal and randomly rotated Hessian, eigenvalues
1 .. 1e3) and a sphere whose centre lies outside the box (``x*`` is the clipped centre).

Every case runs seeds 0..9 and asserts, for each seed, the Euclidean distance ``|x - x*|``
and the cost gap ``f(x) - f(x*)`` against tolerances. The tolerances were set from runs over
seeds 0..29 (the worst of those is quoted in each case's comment) with a margin of at least
3x, and checked on seeds 30..99. Only evaluation-count budgets are used, so the results do
not depend on machine load.

The GA (the study's MATLAB-style GA) is far less accurate than CMA-ES; where it does not
reach the optimum within a reasonable budget (Rosenbrock 5-D, the rotated quadratic) the
test asserts the cost reduction it does reach and says so.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import numpy as np
import pytest

from plantlab.controllers.base import ControllerError
from plantlab.controllers.population import (
    Budget,
    CMAESOptimiser,
    GeneticOptimiser,
    OptimiseResult,
)

SEEDS = range(10)
Cost = Callable[[np.ndarray], np.ndarray]
Optimiser = GeneticOptimiser | CMAESOptimiser


# ---------------------------------------------------------------------------------------
# Test functions (batched: rows are candidates)
# ---------------------------------------------------------------------------------------


def sphere(centre: np.ndarray) -> Cost:
    """``sum((x - c)^2)`` per row."""
    return lambda x: np.sum((x - centre) ** 2, axis=1)


def rosenbrock(x: np.ndarray) -> np.ndarray:
    """The Rosenbrock function per row (minimum 0 at ones)."""
    return np.sum(100.0 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1.0 - x[:, :-1]) ** 2, axis=1)


def quadratic(centre: np.ndarray, hessian: np.ndarray) -> Cost:
    """``(x - c)' H (x - c)`` per row."""
    return lambda x: np.einsum("bi,ij,bj->b", x - centre, hessian, x - centre)


_RNG = np.random.default_rng(12345)  # fixed problem data, independent of the optimiser seeds
N20 = 20
C20 = _RNG.uniform(-3.0, 3.0, N20)
EIG20 = np.logspace(0.0, 3.0, N20)  # condition number 1e3
ROT20, _ = np.linalg.qr(_RNG.standard_normal((N20, N20)))
C8 = np.linspace(-2.0, 3.0, 8)  # off-centre in [-5, 5]^8
C_OUT = np.array([7.0, -6.0, 1.0, -2.0, 0.5, 9.0])  # three components outside [-4, 4]
LO_OUT, HI_OUT = np.full(6, -4.0), np.full(6, 4.0)


@dataclasses.dataclass(frozen=True)
class Problem:
    """A bound-constrained problem with its known minimiser."""

    cost: Cost
    theta0: np.ndarray
    bounds: tuple[np.ndarray | float, np.ndarray | float]
    optimum: np.ndarray

    @property
    def f_opt(self) -> float:
        return float(self.cost(self.optimum[None])[0])

    @property
    def f0(self) -> float:
        return float(self.cost(self.theta0[None])[0])


PROBLEMS = {
    "sphere8": Problem(sphere(C8), np.zeros(8), (-5.0, 5.0), C8),
    "rosenbrock2": Problem(rosenbrock, np.array([-1.2, 1.0]), (-2.0, 2.0), np.ones(2)),
    "rosenbrock5": Problem(rosenbrock, np.zeros(5), (-2.0, 2.0), np.ones(5)),
    "quad20_diag": Problem(quadratic(C20, np.diag(EIG20)), np.zeros(N20),
                           (np.full(N20, -5.0), np.full(N20, 5.0)), C20),
    "quad20_rot": Problem(quadratic(C20, ROT20 @ np.diag(EIG20) @ ROT20.T), np.zeros(N20),
                          (np.full(N20, -5.0), np.full(N20, 5.0)), C20),
    "bound6": Problem(sphere(C_OUT), np.zeros(6), (LO_OUT, HI_OUT),
                      np.clip(C_OUT, LO_OUT, HI_OUT)),
}


def cmaes(population: int, scouts: int, generations: int, sigma0: float, tol: float
          ) -> Callable[[int], tuple[Optimiser, Budget]]:
    """A seeded CMA-ES factory and a budget that allows all its generations."""
    return lambda seed: (
        CMAESOptimiser(population=population, generations=generations, scouts=scouts,
                       sigma0=sigma0, explore=0.25, seed=seed, tol=tol),
        Budget(evaluations=scouts + population * generations),
    )


def ga(population: int, generations: int) -> Callable[[int], tuple[Optimiser, Budget]]:
    """A seeded GA factory (two elites) and its exact budget ``PS + (G - 1)(PS - 2)``."""
    return lambda seed: (
        GeneticOptimiser(population, generations, seed=seed),
        Budget(evaluations=population + (generations - 1) * (population - 2)),
    )


# name -> (problem, optimiser factory)
SETUPS: dict[str, tuple[str, Callable[[int], tuple[Optimiser, Budget]]]] = {
    "cma_sphere8": ("sphere8", cmaes(16, 32, 150, 1.0, 1e-9)),
    "ga_sphere8": ("sphere8", ga(50, 100)),
    "cma_rosenbrock2": ("rosenbrock2", cmaes(12, 24, 300, 0.5, 1e-10)),
    "ga_rosenbrock2": ("rosenbrock2", ga(50, 200)),
    "cma_rosenbrock5": ("rosenbrock5", cmaes(16, 32, 600, 0.5, 1e-10)),
    "ga_rosenbrock5": ("rosenbrock5", ga(50, 200)),
    "cma_quad20_diag": ("quad20_diag", cmaes(16, 32, 600, 1.0, 1e-9)),
    "cma_quad20_rot": ("quad20_rot", cmaes(16, 32, 600, 1.0, 1e-9)),
    "ga_quad20_diag": ("quad20_diag", ga(50, 400)),
    "ga_quad20_rot": ("quad20_rot", ga(50, 200)),
    "cma_bound6": ("bound6", cmaes(12, 24, 400, 1.0, 1e-9)),
    "ga_bound6": ("bound6", ga(50, 100)),
}


@functools.cache
def runs(setup: str) -> tuple[tuple[OptimiseResult, Budget], ...]:
    """Results over :data:`SEEDS` (cached: several tests read the same runs)."""
    problem_name, factory = SETUPS[setup]
    problem = PROBLEMS[problem_name]
    out = []
    for seed in SEEDS:
        opt, budget = factory(seed)
        out.append((opt.minimise(problem.cost, problem.theta0, problem.bounds, budget), budget))
    return tuple(out)


def distances_and_gaps(setup: str) -> tuple[np.ndarray, np.ndarray]:
    """Per seed: ``|theta - x*|`` and ``cost - f(x*)``."""
    problem = PROBLEMS[SETUPS[setup][0]]
    res = [r for r, _ in runs(setup)]
    dist = np.array([np.linalg.norm(r.theta - problem.optimum) for r in res])
    gap = np.array([r.cost - problem.f_opt for r in res])
    return dist, gap


# ---------------------------------------------------------------------------------------
# Accuracy on known optima
# ---------------------------------------------------------------------------------------

# setup -> (distance tolerance, cost-gap tolerance). Comments: worst over seeds 0..29
# (evaluations used).
ACCURACY = {
    # 2432 evals: |x - x*| <= 6.5e-7, gap <= 4.2e-13
    "cma_sphere8": (1e-5, 1e-10),
    # 4802 evals: |x - x*| <= 2.9e-2, gap <= 8.1e-4
    "ga_sphere8": (0.1, 5e-3),
    # 1620..3324 evals (stops on sigma < tol): |x - x*| and gap are 0 to double precision
    "cma_rosenbrock2": (1e-6, 1e-12),
    # 9602 evals: |x - x*| <= 1.7e-2, gap <= 5.9e-5 (along the valley: distance >> gap)
    "ga_rosenbrock2": (0.1, 1e-3),
    # 4304..9280 evals: |x - x*| <= 1.5e-14, gap <= 1.3e-28
    "cma_rosenbrock5": (1e-6, 1e-12),
    # 9632 evals: |x - x*| <= 3.2e-6, gap <= 1.0e-10 (f(theta0) = 7961)
    "cma_quad20_diag": (1e-4, 1e-8),
    # 9632 evals: |x - x*| <= 1.3e-6, gap <= 1.2e-11 (f(theta0) = 6616)
    "cma_quad20_rot": (1e-4, 1e-8),
    # 19202 evals (the separable case suits scattered crossover): |x - x*| <= 7.3e-2,
    # gap <= 3.6e-2
    "ga_quad20_diag": (0.3, 0.2),
    # 4572..4824 evals: |x - x*| <= 1.0e-6, gap <= 1.0e-12
    "cma_bound6": (1e-4, 1e-9),
    # 4802 evals: |x - x*| <= 6.7e-3, gap <= 4.5e-5
    "ga_bound6": (0.05, 1e-3),
}


@pytest.mark.parametrize("setup", sorted(ACCURACY))
def test_reaches_the_known_optimum(setup: str) -> None:
    dist_tol, gap_tol = ACCURACY[setup]
    dist, gap = distances_and_gaps(setup)
    assert np.all(dist <= dist_tol), f"{setup}: |x - x*| per seed {dist}"
    assert np.all(gap <= gap_tol), f"{setup}: cost gap per seed {gap}"
    assert np.all(gap >= -1e-12), f"{setup}: below the known minimum {gap}"


def test_optimum_outside_the_box_is_returned_clipped() -> None:
    """The unconstrained minimiser ``C_OUT`` lies outside the box; both optimisers return
    the clipped point, inside the bounds, with the bound components on the bound."""
    outside = (C_OUT < LO_OUT) | (C_OUT > HI_OUT)
    for setup in ("cma_bound6", "ga_bound6"):
        for res, _ in runs(setup):
            assert np.all(res.theta >= LO_OUT) and np.all(res.theta <= HI_OUT)
            # worst over seeds 0..99: 1.8e-15 (CMA-ES), 0 (GA: clipped kids sit on the bound)
            np.testing.assert_allclose(res.theta[outside], np.clip(C_OUT, LO_OUT, HI_OUT)[outside],
                                       rtol=0, atol=1e-8)


def test_ga_on_problems_it_does_not_solve_still_reduces_the_cost() -> None:
    """The GA does not reach the minimiser of Rosenbrock 5-D or of the rotated quadratic
    within 9602 evaluations (nor 19202): over seeds 0..29 it ends 1.1..1.7 from ones on
    Rosenbrock 5-D (some seeds near the local minimum close to (-1, 1, 1, 1, 1)) and 2.3..9.0
    from ``x*`` on the rotated quadratic. The test asserts the reduction it does reach."""
    costs = np.array([r.cost for r, _ in runs("ga_rosenbrock5")])
    # f(theta0) = 4; worst over seeds 0..9: 1.47, over 0..29: 1.75, over 0..99: 2.23
    assert np.all(costs <= 3.0), costs
    quad = PROBLEMS["quad20_rot"]
    ratio = np.array([r.cost for r, _ in runs("ga_quad20_rot")]) / quad.f0
    # worst over seeds 0..29: 2.5e-2 of f(theta0) = 6616, over 0..99: 3.0e-2
    assert np.all(ratio <= 0.1), ratio


def test_cmaes_beats_the_ga_on_the_rotated_quadratic_at_equal_budget() -> None:
    """At about 9600 evaluations each, CMA-ES's worst seed beats the GA's best seed
    (measured over seeds 0..29: CMA-ES gap <= 1.2e-11, GA gap >= 20)."""
    (cma_dist, cma_gap), (ga_dist, ga_gap) = (distances_and_gaps("cma_quad20_rot"),
                                              distances_and_gaps("ga_quad20_rot"))
    assert abs(runs("cma_quad20_rot")[0][1].evaluations
               - runs("ga_quad20_rot")[0][1].evaluations) <= 50
    assert cma_gap.max() < 1e-3 * ga_gap.min()
    assert cma_dist.max() < 1e-3 * ga_dist.min()


@pytest.mark.parametrize("setup", sorted(SETUPS))
def test_result_is_consistent_in_bounds_within_budget_and_not_worse_than_theta0(
    setup: str,
) -> None:
    problem = PROBLEMS[SETUPS[setup][0]]
    lo, hi = (np.broadcast_to(b, problem.theta0.shape) for b in problem.bounds)
    for res, budget in runs(setup):
        assert res.evaluations <= budget.evaluations
        assert np.all(res.theta >= lo) and np.all(res.theta <= hi)
        # the reported cost is theta's (to rounding: einsum may sum in another order)
        np.testing.assert_allclose(res.cost, problem.cost(res.theta[None])[0],
                                   rtol=1e-12, atol=1e-300)
        assert res.cost <= problem.f0


# ---------------------------------------------------------------------------------------
# Warm start, determinism, budget accounting
# ---------------------------------------------------------------------------------------

OPTIMISERS: dict[str, Callable[[int], Optimiser]] = {
    "cma": lambda seed: CMAESOptimiser(population=12, generations=40, scouts=24, sigma0=0.5,
                                       explore=0.25, seed=seed, tol=1e-12),
    "ga": lambda seed: GeneticOptimiser(20, 30, seed=seed),
}


@pytest.mark.parametrize("name", sorted(OPTIMISERS))
def test_warm_start_is_evaluated_and_kept(name: str) -> None:
    """A needle: the cost is 0 exactly at the (clipped) warm start and >= 1 elsewhere, so
    only an optimiser that evaluates ``theta0`` and never drops its best returns it. The
    warm start sits on a bound, so half the samples around it fall outside the box: every
    evaluated candidate must have been clipped into it."""
    theta0 = np.array([2.0, -1.0, 0.5, 9.0])  # last component outside the box: clipped to 3
    lo, hi = -3.0, 3.0
    start = np.clip(theta0, lo, hi)
    seen: list[np.ndarray] = []

    def needle(x: np.ndarray) -> np.ndarray:
        seen.append(x.copy())
        return np.where(np.all(x == start, axis=1), 0.0, 1.0 + np.sum(x**2, axis=1))

    for seed in SEEDS:
        res = OPTIMISERS[name](seed).minimise(needle, theta0, (lo, hi), Budget(evaluations=700))
        np.testing.assert_array_equal(res.theta, start)
        assert res.cost == 0.0
    every = np.vstack(seen)
    assert np.all(every >= lo) and np.all(every <= hi)


@pytest.mark.parametrize("name", sorted(OPTIMISERS))
def test_same_seed_gives_identical_results(name: str) -> None:
    problem = PROBLEMS["rosenbrock2"]
    budget = Budget(evaluations=500)
    opt = OPTIMISERS[name](7)
    first = opt.minimise(problem.cost, problem.theta0, problem.bounds, budget)
    again = opt.minimise(problem.cost, problem.theta0, problem.bounds, budget)  # same object
    fresh = OPTIMISERS[name](7).minimise(problem.cost, problem.theta0, problem.bounds, budget)
    for res in (again, fresh):
        np.testing.assert_array_equal(res.theta, first.theta)
        assert res.cost == first.cost and res.evaluations == first.evaluations
    other = OPTIMISERS[name](8).minimise(problem.cost, problem.theta0, problem.bounds, budget)
    assert not np.array_equal(other.theta, first.theta)


class CountingCost:
    """A sphere that records every batch it is asked to evaluate."""

    def __init__(self, centre: np.ndarray) -> None:
        self.centre = centre
        self.batches: list[np.ndarray] = []

    def __call__(self, x: np.ndarray) -> np.ndarray:
        assert x.ndim == 2 and x.shape[1] == self.centre.size
        self.batches.append(x.copy())
        return np.sum((x - self.centre) ** 2, axis=1)

    @property
    def evaluations(self) -> int:
        return sum(len(b) for b in self.batches)


# optimiser -> (first batch, later batch) for the settings in OPTIMISERS
BATCHES = {"cma": (24, 12), "ga": (20, 18)}


@pytest.mark.parametrize("limit", [24, 100, 333, 1000])
@pytest.mark.parametrize("name", sorted(OPTIMISERS))
def test_evaluation_budget_is_never_exceeded_and_counted_exactly(name: str, limit: int) -> None:
    first, size = BATCHES[name]
    generations = 40 if name == "cma" else 30 - 1  # batches after the first
    lo, hi = np.full(3, -2.0), np.full(3, 2.0)
    cost = CountingCost(np.array([0.5, -0.5, 1.5]))
    res = OPTIMISERS[name](0).minimise(cost, np.zeros(3), (lo, hi), Budget(evaluations=limit))
    expected = first + size * min(generations, (limit - first) // size)
    assert res.evaluations == cost.evaluations == expected
    assert res.evaluations <= limit
    assert [len(b) for b in cost.batches] == [first] + [size] * (len(cost.batches) - 1)
    every = np.vstack(cost.batches)
    assert np.all(every >= lo) and np.all(every <= hi)  # only clipped candidates evaluated
    costs = np.sum((every - cost.centre) ** 2, axis=1)
    assert res.cost == costs.min()  # the best of everything evaluated is returned


@pytest.mark.parametrize("name", sorted(OPTIMISERS))
def test_budget_below_the_first_batch_is_refused(name: str) -> None:
    first = BATCHES[name][0]
    with pytest.raises(ControllerError, match="first batch"):
        OPTIMISERS[name](0).minimise(sphere(np.zeros(3)), np.zeros(3), (-1.0, 1.0),
                                     Budget(evaluations=first - 1))


# optimiser -> distance tolerance with NaN costs; worst over seeds 0..99: CMA-ES 1.2e-3,
# GA 0.30 (theta0 starts 2.2 away)
NAN_TOL = {"cma": 1e-2, "ga": 1.0}


@pytest.mark.parametrize("name", sorted(OPTIMISERS))
def test_non_finite_costs_are_treated_as_infinitely_bad(name: str) -> None:
    """NaN on half of the box (x0 < 0, where theta0 lies) must not stop the search for the
    minimiser (0.5, -0.5, 1.5) on the other half."""
    centre = np.array([0.5, -0.5, 1.5])

    def holey(x: np.ndarray) -> np.ndarray:
        return np.where(x[:, 0] < 0.0, np.nan, np.sum((x - centre) ** 2, axis=1))

    for seed in SEEDS:
        res = OPTIMISERS[name](seed).minimise(holey, np.array([-1.0, 0.0, 0.0]), (-2.0, 2.0),
                                              Budget(evaluations=700))
        assert np.isfinite(res.cost) and res.theta[0] >= 0.0
        assert np.linalg.norm(res.theta - centre) < NAN_TOL[name], (seed, res.theta)
