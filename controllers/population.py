"""Population optimisers under evaluation and time budgets, batched over candidates (SPEC §2).

Both minimise a batched cost ``(B, p) -> (B,)`` within box bounds and a :class:`Budget`,
spending their evaluations in a few large batches (a batch of horizon rollouts costs about
as much for one candidate as for a hundred):

- :class:`GeneticOptimiser`: the document's MATLAB-style GA (population ``PS``,
  generations ``G``, two elites, crossover fraction 0.8, stochastic-uniform selection on
  rank scaling, scattered crossover, shrinking Gaussian mutation), seeded.
- :class:`CMAESOptimiser`: our faster choice, a scouted (mu/mu_w, lambda)-CMA-ES. It
  needs no gradient (the ENMPC criterion is flat in directions where the projection onto
  ``K_V`` is active, which stalls gradient methods) and adapts its step to the warm start.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import NamedTuple, Protocol

import numpy as np

from plantlab.controllers.base import ControllerError

CostBatch = Callable[[np.ndarray], np.ndarray]


@dataclasses.dataclass(frozen=True)
class Budget:
    """Limits of one optimisation: cost evaluations and wall time (ms).

    The evaluation limit is hard (an optimiser refuses a budget smaller than its first
    batch). The time limit is kept by prediction: a batch is started only if the elapsed
    time plus the duration of the previous batch (:meth:`allows`) stays within ``ms``, so a
    run overruns only when a batch takes longer than the one before it.
    """

    evaluations: int = 2500
    ms: float = math.inf

    def allows(self, evaluations: int, elapsed_ms: float, batch_ms: float) -> bool:
        """Whether a batch that brings the count to ``evaluations`` and is expected to
        take ``batch_ms`` fits after ``elapsed_ms``."""
        return evaluations <= self.evaluations and elapsed_ms + batch_ms <= self.ms


class OptimiseResult(NamedTuple):
    """Best parameters, their cost, the evaluations spent and the wall time (ms)."""

    theta: np.ndarray
    cost: float
    evaluations: int
    ms: float


class Optimiser(Protocol):
    """Bound-constrained minimiser of a batched cost ``(B, p) -> (B,)``."""

    def minimise(
        self, cost_batch: CostBatch, theta0: np.ndarray,
        bounds: tuple[np.ndarray, np.ndarray], budget: Budget | None = None,
    ) -> OptimiseResult:
        """Minimise within ``bounds = (lo, hi)`` from ``theta0`` within ``budget``."""
        ...


def finite_or_inf(cost: np.ndarray) -> np.ndarray:
    """``cost`` with every non-finite value replaced by ``+inf`` (a diverged candidate)."""
    cost = np.asarray(cost, float)
    return np.where(np.isfinite(cost), cost, np.inf)


class GeneticOptimiser:
    """The document's GA (MATLAB ``ga`` defaults), batched over the population.

    Generation 1 is the initial population: ``theta0`` (warm start) and ``PS - 1``
    individuals uniform over the bounds (MATLAB's uniform creation within finite bounds;
    a small range around ``theta0`` stalls in the flat region around ``theta = 0`` where
    the projection is active). Each later generation keeps ``elite`` individuals and
    breeds the rest: ``round(0.8 (PS - elite))`` by scattered crossover, the others by
    Gaussian mutation of standard deviation ``mutation_scale`` times the bounds' width,
    shrinking linearly to zero over the run; parents by stochastic-uniform selection on
    rank-scaled fitness (``1/sqrt(rank)``). ``PS + (G - 1)(PS - elite)`` evaluations
    (2402 for 50 x 50).

    Parameters
    ----------
    population, generations : int
        ``PS`` and ``G``.
    seed : int
        Seed of the generator (re-created per call, so equal problems give equal results).
    elite : int
        Elite count.
    crossover_fraction : float
        Share of the non-elite children made by crossover.
    mutation_scale : float
        Initial mutation standard deviation as a share of the bounds' width.
    """

    def __init__(
        self, population: int = 50, generations: int = 50, seed: int = 0, elite: int = 2,
        crossover_fraction: float = 0.8, mutation_scale: float = 0.05,
    ) -> None:
        if population < elite + 2 or generations < 1:
            raise ControllerError("GA needs population >= elite + 2 and generations >= 1")
        self.population, self.generations, self.seed = population, generations, seed
        self.elite, self.crossover_fraction = elite, crossover_fraction
        self.mutation_scale = mutation_scale

    def minimise(
        self, cost_batch: CostBatch, theta0: np.ndarray,
        bounds: tuple[np.ndarray, np.ndarray], budget: Budget | None = None,
    ) -> OptimiseResult:
        """See :class:`Optimiser`."""
        start = time.perf_counter()
        budget, rng, lo, hi, theta0 = _prepare(budget, self.seed, bounds, theta0,
                                               self.population)
        ps, p = self.population, theta0.size
        pop = rng.uniform(lo, hi, (ps, p))
        pop[0] = theta0
        cost = finite_or_inf(cost_batch(pop))
        evals, batch_ms = ps, _ms(start)
        n_kids = ps - self.elite
        n_cross = round(self.crossover_fraction * n_kids)
        n_mut = n_kids - n_cross
        weights = 1.0 / np.sqrt(np.arange(1, ps + 1))
        wheel = np.cumsum(weights / weights.sum())
        for gen in range(1, self.generations):
            gen_start = time.perf_counter()
            if not budget.allows(evals + n_kids, _ms(start), batch_ms):
                break
            order = np.argsort(cost, kind="stable")
            pop, cost = pop[order], cost[order]
            n_par = 2 * n_cross + n_mut
            pointers = (rng.uniform() + np.arange(n_par)) / n_par
            parents = pop[np.minimum(np.searchsorted(wheel, pointers), ps - 1)]
            parents = parents[rng.permutation(n_par)]
            mask = rng.uniform(size=(n_cross, p)) < 0.5
            cross = np.where(mask, parents[:n_cross], parents[n_cross:2 * n_cross])
            scale = self.mutation_scale * (hi - lo) * (1.0 - gen / self.generations)
            mut = parents[2 * n_cross:] + scale * rng.standard_normal((n_mut, p))
            kids = np.clip(np.vstack([cross, mut]), lo, hi)
            kid_cost = finite_or_inf(cost_batch(kids))
            evals += n_kids
            pop = np.vstack([pop[: self.elite], kids])
            cost = np.concatenate([cost[: self.elite], kid_cost])
            batch_ms = _ms(gen_start)
        best = int(np.argmin(cost))
        return OptimiseResult(pop[best].copy(), float(cost[best]), evals, _ms(start))


class CMAESOptimiser:
    """Scouted (mu/mu_w, lambda)-CMA-ES (Hansen 2016), few large batches.

    The horizon cost of a batch costs about as much for one candidate as for a hundred
    (the rollout's time is per-step overhead), so the search spends its evaluations in a
    few large batches. Batch 0 scouts: ``theta0`` itself (the result is never worse
    than the warm start), ``explore`` of the batch uniform over the bounds (the criterion
    is flat wherever the projection onto ``K_V`` is active, e.g. around ``theta = 0``,
    so a purely local search can stall there) and the rest ``N(theta0, sigma0^2 I)``.
    The CMA-ES then restarts from the best scout with step ``sigma0`` and runs standard
    generations. Candidates are clipped to the bounds before evaluation (the update uses
    the clipped points). A run stops on the budget, after ``generations`` batches or when
    the step size falls below ``tol``; up to ``restarts`` more runs then scout around the
    best point so far (the same mix of uniform and Gaussian scouts) while the budget allows.

    Parameters
    ----------
    population : int
        ``lambda`` (candidates per CMA-ES batch).
    generations : int
        Maximum number of CMA-ES batches after scouting.
    scouts : int
        Size of the scouting batch.
    sigma0 : float
        Initial step size (absolute, in units of ``theta``).
    explore : float
        Share of the scouting batch drawn uniformly over the bounds.
    seed : int
        Seed (re-created per call, so equal problems give equal results).
    tol : float
        Step-size tolerance.
    restarts : int
        Further runs after a run ends with budget left.
    """

    def __init__(
        self, population: int = 48, generations: int = 10, scouts: int = 128,
        sigma0: float = 10.0, explore: float = 0.5, seed: int = 0, tol: float = 1e-3,
        restarts: int = 0,
    ) -> None:
        if (min(population, scouts) < 4 or generations < 0 or not 0 <= explore < 1
                or restarts < 0):
            raise ControllerError("need population, scouts >= 4, generations >= 0, "
                                  "explore < 1, restarts >= 0")
        self.population, self.generations, self.scouts = population, generations, scouts
        self.sigma0, self.explore, self.seed, self.tol = sigma0, explore, seed, tol
        self.restarts = restarts

    def minimise(
        self, cost_batch: CostBatch, theta0: np.ndarray,
        bounds: tuple[np.ndarray, np.ndarray], budget: Budget | None = None,
    ) -> OptimiseResult:
        """See :class:`Optimiser`."""
        start = time.perf_counter()
        budget, rng, lo, hi, best_theta = _prepare(budget, self.seed, bounds, theta0,
                                                   self.scouts)
        best_cost, evals, batch_ms = math.inf, 0, 0.0
        for run in range(self.restarts + 1):
            if run and not budget.allows(evals + self.scouts, _ms(start), batch_ms):
                break
            best_theta, best_cost, evals, batch_ms = self._run(
                cost_batch, best_theta, best_cost, lo, hi, rng, budget, start, evals)
        return OptimiseResult(best_theta, best_cost, evals, _ms(start))

    def _run(self, cost_batch: CostBatch, centre: np.ndarray, best_cost: float,
             lo: np.ndarray, hi: np.ndarray, rng: np.random.Generator, budget: Budget,
             start: float, evals: int) -> tuple[np.ndarray, float, int, float]:
        """One scouting batch around ``centre`` and the CMA-ES from its best, until the step
        size falls below ``tol``, the generations or the budget end; the best point and
        cost so far (the incumbent kept), the evaluations and the last batch's ms."""
        batch_start = time.perf_counter()
        n, lam = centre.size, self.population
        n_far = int(self.explore * self.scouts)
        scouts = np.vstack([
            centre, rng.uniform(lo, hi, (n_far, n)),
            centre + self.sigma0 * rng.standard_normal((self.scouts - 1 - n_far, n)),
        ])
        scouts = np.clip(scouts, lo, hi)
        cost = finite_or_inf(cost_batch(scouts))
        evals, batch_ms = evals + self.scouts, _ms(batch_start)  # hardly depends on size
        best = int(np.argmin(cost))
        mean = scouts[best].copy()
        best_theta, best_cost = ((mean.copy(), float(cost[best])) if cost[best] < best_cost
                                 else (centre.copy(), best_cost))
        mu = lam // 2
        w = math.log(mu + 0.5) - np.log(np.arange(1, mu + 1))
        w /= w.sum()
        mueff = 1.0 / np.sum(w**2)
        cc = (4 + mueff / n) / (n + 4 + 2 * mueff / n)
        cs = (mueff + 2) / (n + mueff + 5)
        c1 = 2 / ((n + 1.3) ** 2 + mueff)
        cmu = min(1 - c1, 2 * (mueff - 2 + 1 / mueff) / ((n + 2) ** 2 + mueff))
        damps = 1 + 2 * max(0.0, math.sqrt((mueff - 1) / (n + 1)) - 1) + cs
        chin = math.sqrt(n) * (1 - 1 / (4 * n) + 1 / (21 * n * n))
        sigma, cov = self.sigma0, np.eye(n)
        pc, ps = np.zeros(n), np.zeros(n)
        for gen in range(self.generations):
            gen_start = time.perf_counter()
            if sigma < self.tol or not budget.allows(evals + lam, _ms(start), batch_ms):
                break
            eigval, basis = np.linalg.eigh(cov)
            sqrt_d = np.sqrt(np.maximum(eigval, 1e-20))
            cand = mean + sigma * (rng.standard_normal((lam, n)) * sqrt_d) @ basis.T
            cand = np.clip(cand, lo, hi)
            cost = finite_or_inf(cost_batch(cand))
            evals += lam
            order = np.argsort(cost, kind="stable")
            if cost[order[0]] < best_cost:
                best_cost, best_theta = float(cost[order[0]]), cand[order[0]].copy()
            steps = (cand[order[:mu]] - mean) / sigma
            y_w = w @ steps
            mean = mean + sigma * y_w
            inv_sqrt = (basis / sqrt_d) @ basis.T
            ps = (1 - cs) * ps + math.sqrt(cs * (2 - cs) * mueff) * inv_sqrt @ y_w
            hsig = np.linalg.norm(ps) / math.sqrt(1 - (1 - cs) ** (2 * gen + 2)) < (
                1.4 + 2 / (n + 1)
            ) * chin
            pc = (1 - cc) * pc + hsig * math.sqrt(cc * (2 - cc) * mueff) * y_w
            cov = (
                (1 - c1 - cmu) * cov
                + c1 * (np.outer(pc, pc) + (1 - hsig) * cc * (2 - cc) * cov)
                + cmu * (steps.T * w) @ steps
            )
            sigma *= math.exp((cs / damps) * (np.linalg.norm(ps) / chin - 1))
            batch_ms = _ms(gen_start)
        return best_theta, best_cost, evals, batch_ms


def _prepare(budget: Budget | None, seed: int, bounds: tuple[np.ndarray, np.ndarray],
             theta0: np.ndarray, first_batch: int
             ) -> tuple[Budget, np.random.Generator, np.ndarray, np.ndarray, np.ndarray]:
    """Default budget (refused if smaller than ``first_batch`` evaluations), the seeded
    generator, checked bounds and the clipped warm start."""
    theta0 = np.asarray(theta0, float).reshape(-1)
    try:
        lo, hi = (np.broadcast_to(np.asarray(b, float), theta0.shape).copy() for b in bounds)
    except ValueError:
        lo = hi = None
    if lo is None or np.any(lo > hi):
        raise ControllerError(f"bounds must be scalars or arrays of {theta0.size} values "
                              "with lo <= hi, like theta0")
    if not np.all(np.isfinite(theta0)):
        raise ControllerError("theta0 must be finite")
    budget = budget or Budget(evaluations=10**9)
    if budget.evaluations < first_batch:
        raise ControllerError(f"the evaluation budget {budget.evaluations} is smaller than "
                              f"the optimiser's first batch of {first_batch}")
    return budget, np.random.default_rng(seed), lo, hi, np.clip(theta0, lo, hi)


def _ms(start: float) -> float:
    return 1e3 * (time.perf_counter() - start)
