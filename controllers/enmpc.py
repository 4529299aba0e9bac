"""CLF-enhanced NMPC (GPMN-ENMPC) and its baselines (SPEC §2, He & Han 2010).

The applied law is always a generalised pointwise min-norm (GPMN) law,
``u(x) = argmin_{u in K_V(x)} |u - xi(x, theta)|``: whatever an optimiser returns, the
closed loop satisfies the CLF decrease ``V_x (f + g u) <= -sigma(x)`` (stability does not
depend on the optimiser). The optimiser only chooses ``theta`` every ``T_I``:

``theta* = argmin_theta  sum_{i=0}^{N-1} l(x(i), u(x(i), theta)) T_o
+ (theta - theta_last)' Z (theta - theta_last)``, ``N = T / T_o``,

with Euler predictions ``x(i+1) = x(i) + T_o (f + g u)`` (left Riemann sum, no terminal
cost), warm started from the previous ``theta`` and bounded by ``|theta_i| <= bound``.

The horizon cost is evaluated for a whole batch of candidates at once (the rollout is
vectorised over candidates), which is what makes the population optimisers of
:mod:`controllers.population` (the document's GA and our CMA-ES, under evaluation and
time budgets) cheap.

The model, CLF and guide are batch-first (one call for all candidates' states).

Baselines: :class:`PMNController` (``xi = 0``) and :class:`PrimbsRHC`, the CLF
receding-horizon controller of Primbs et al. (1999) with a piecewise-constant input
(see its docstring for the formulation). Every one of them is an :class:`IntervalPolicy`
with a state-feedback law, so paper mode (a
:class:`plantlab.plants.model_plant.ModelPlant` evaluating the law continuously) and
physics mode are the same :func:`plantlab.plants.rollout.rollout`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from plantlab.controllers.base import Controller, ControllerError, as_matrix, as_vector
from plantlab.controllers.clf import CLFProblem, project_rows
from plantlab.controllers.enmpc_kernel import horizon_kernel, unsupported
from plantlab.controllers.population import (
    Budget,
    CMAESOptimiser,
    GeneticOptimiser,
    Optimiser,
    finite_or_inf,
)
from plantlab.plants.arrays import is_symbolic
from plantlab.plants.errors import PlantError
from plantlab.plants.nominal import ControlAffineModel

StageCost = Callable[[np.ndarray, np.ndarray], np.ndarray]


class QuadraticStageCost:
    """Stage cost ``l(x, u) = x' Q x + u' R u`` for batches.

    Parameters
    ----------
    q : array_like
        ``(n, n)`` state weight (a vector is a diagonal).
    r : array_like
        ``(m, m)`` input weight.
    """

    def __init__(self, q: np.ndarray, r: np.ndarray) -> None:
        q, r = np.asarray(q, float), np.asarray(r, float)
        self.q = as_matrix(q, (q.shape[0],) * 2 if q.ndim else (1, 1), "Q")
        self.r = as_matrix(r, (r.shape[0],) * 2 if r.ndim else (1, 1), "R")

    def __call__(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``l`` for ``x (B, n), u (B, m)`` -> ``(B,)`` (or scalars for single vectors, or
        a CasADi expression for CasADi columns)."""
        if is_symbolic(x) or is_symbolic(u):
            import casadi

            return casadi.bilin(casadi.DM(self.q), x, x) + casadi.bilin(casadi.DM(self.r), u, u)
        return (np.einsum("...i,ij,...j->...", x, self.q, x)
                + np.einsum("...i,ij,...j->...", u, self.r, u))


class BatchGPMN:
    """The GPMN law of a :class:`plantlab.controllers.clf.CLFProblem` for a batch of
    states: ``K_V = {u: a.u <= b}`` row by row and the exact projection
    :func:`plantlab.controllers.clf.project_rows`."""

    def __init__(self, problem: CLFProblem) -> None:
        self.problem = problem
        self.model = problem.model
        #: whether the problem tightens the condition (the H-inf one), else skip the zeros
        self.tightened = type(problem).tightening is not CLFProblem.tightening

    def constraint(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(f, g, a, b)`` at ``x (B, n)``: dynamics and ``K_V = {u: a.u <= b}``."""
        f, g = self.model.f(x), self.model.g(x)
        clf = self.problem.clf
        vx = clf.gradient(x)
        a = np.einsum("bn,bnm->bm", vx, g)
        b = -clf.sigma(x) - np.einsum("bn,bn->b", vx, f)
        if self.tightened:
            b -= self.problem.tightening(x)
        return f, g, a, b

    def project(self, a: np.ndarray, b: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """Projection of ``xi (B, m)`` onto ``K_V(x) ∩ U`` for each row (in predictions an
        empty set gives the steepest-decrease point of ``U`` and is not counted)."""
        return project_rows(a, b, xi, self.problem.u_bound, self.problem.u_box)[0]


# ------------------------------------------------------------------------ controllers
class IntervalPolicy(Controller):
    """A law re-planned every ``interval`` and applied as state feedback in between.

    Subclasses implement :meth:`update` (at each re-planning instant) and :meth:`law`
    (the input at a model state, with the current plan). :meth:`_compute` takes the
    model's states from the plant's measurement (by name, when ``outputs`` names the
    plant's outputs; otherwise the measurement is the model state), re-plans when due and
    returns ``law(x)``; :meth:`state_feedback` gives the same law for a plant that
    evaluates it continuously. The last evaluation is remembered (the first integrator
    stage of a continuous plant asks for the state the sample started from again).
    """

    def __init__(self, problem, interval: float, dt: float,
                 outputs: Sequence[str] | None = None) -> None:
        super().__init__()
        if interval <= 0 or dt <= 0 or interval < dt - 1e-12:
            raise ControllerError("need 0 < dt <= interval")
        self.problem, self.interval, self.dt = problem, float(interval), float(dt)
        self.model: ControlAffineModel = problem.model
        self._select = None if outputs is None else self.model.output_index(outputs)
        self._next = -math.inf
        self.last: dict[str, float] = {}
        self._memo: tuple[bytes, np.ndarray] | None = None

    def model_state(self, y: np.ndarray) -> np.ndarray:
        """The model's states in the measurement ``y``."""
        y = np.asarray(y, float)
        return y if self._select is None else y[self._select]

    def reset(self) -> None:
        """Forget the plan; the next call re-plans."""
        self._next = -math.inf
        self.last = {}
        self._memo = None

    def _law_at(self, x: np.ndarray) -> np.ndarray:
        """:meth:`law` at ``x`` under the current plan, the last evaluation remembered."""
        key = x.tobytes()
        if self._memo is None or self._memo[0] != key:
            self._memo = (key, self.law(x))
        return self._memo[1].copy()

    def update(self, t: float, x: np.ndarray) -> None:
        """Re-plan at time ``t`` and state ``x`` (records :attr:`last`)."""

    def law(self, x: np.ndarray) -> np.ndarray:
        """Input at model state ``x`` under the current plan."""
        raise NotImplementedError

    def due(self, t: float) -> bool:
        """Whether a re-planning is due at time ``t`` (half a sample of tolerance)."""
        return t >= self._next - 0.5 * self.dt

    def advance(self, t: float, x: np.ndarray) -> None:
        """Re-plan at ``t`` and schedule the next one an ``interval`` later."""
        self.update(t, x)
        self._next = t + self.interval
        self._memo = None

    def _compute(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        x = self.model_state(y)
        replanned = self.due(t)
        if replanned:
            self.advance(t, x)
            self.stats.update(self.last)
        self.stats["replanned"] = float(replanned)
        return self._law_at(x)

    def state_feedback(self) -> Callable[[np.ndarray], np.ndarray]:
        """``y -> law(model_state(y))`` under the plan in force."""
        return lambda y: self._law_at(self.model_state(y))


class PMNController(IntervalPolicy):
    """Pointwise min-norm law (the GPMN law with ``xi = 0``)."""

    name = "pmn"

    def __init__(self, problem, dt: float = 0.01, outputs: Sequence[str] | None = None) -> None:
        super().__init__(problem, dt, dt, outputs)

    def law(self, x: np.ndarray) -> np.ndarray:
        """``problem.pmn(x)``."""
        return np.atleast_1d(self.problem.pmn(x))


class ENMPC(IntervalPolicy):
    """GPMN-ENMPC: a GPMN law whose guide parameters are re-optimised every ``T_I``.

    Parameters
    ----------
    problem : controllers.clf.CLFProblem
        Model, CLF and input constraints; the applied law is ``problem.gpmn``.
    guide : controllers.guides.BernsteinGuide
        Guide function ``xi(x, theta)``.
    stage_cost : callable
        ``l(X (B, n), U (B, m)) -> (B,)`` (e.g. :class:`QuadraticStageCost`).
    T : float
        Prediction horizon (s); ``N = round(T / T_o)`` Euler steps.
    T_o : float
        Prediction (and cost quadrature) step.
    T_I : float
        Time between optimisations.
    dt : float
        Control sample ``T_s`` (the law is evaluated at every call).
    Z : array_like
        Weight of ``theta - theta_last`` (scalar: ``Z I``).
    optimiser : Optimiser
        Any optimiser; the GPMN law keeps the loop stable whatever it returns.
    bound : float
        ``|theta_i| <= bound`` (intersected with ``guide.bounds``).
    budget : Budget, optional
        Per-optimisation limits passed to the optimiser.
    theta0 : array_like, optional
        Parameters before the first optimisation and after :meth:`reset` (default 0,
        the PMN law for a guide with ``xi(x, 0) = 0``), e.g. a baseline law's.
    outputs : sequence of str, optional
        The plant's output names (the model's states are read from the measurement by
        name; default: the measurement is the model state).
    kernel : {"auto", "numba", "numpy"}
        How :meth:`horizon_cost` runs: the compiled kernel of
        :mod:`plantlab.controllers.enmpc_kernel` (``"numba"``; an error if the problem has
        no compiled form), the numpy reference (``"numpy"``), or the kernel where it
        exists and numpy otherwise (``"auto"``, default; :attr:`kernel_reason` says why).
    """

    name = "enmpc"

    def __init__(
        self, problem, guide, stage_cost: StageCost,
        T: float, T_o: float = 0.1, T_I: float = 0.1, dt: float = 0.01, Z: float = 1e-4,
        optimiser: Optimiser | None = None, bound: float = 300.0,
        budget: Budget | None = None, theta0: np.ndarray | None = None,
        outputs: Sequence[str] | None = None, kernel: str = "auto",
    ) -> None:
        super().__init__(problem, T_I, dt, outputs)
        if kernel not in ("auto", "numba", "numpy"):
            raise ControllerError(f"kernel must be 'auto', 'numba' or 'numpy', got {kernel!r}")
        if not (np.isfinite(bound) and bound > 0):
            raise ControllerError(f"bound must be positive and finite, got {bound}")
        self.n = self.model.n
        self.guide, self.stage_cost = guide, stage_cost
        self.T, self.T_o = float(T), float(T_o)
        self.horizon = max(1, round(self.T / self.T_o))
        self.p = guide.n_params
        self.Z = as_matrix(Z, (self.p, self.p), "Z")
        self.optimiser = optimiser or CMAESOptimiser()
        self.bound, self.budget = float(bound), budget
        limits = np.asarray(guide.bounds, float)
        self.bounds = (np.maximum(limits[:, 0], -self.bound), np.minimum(limits[:, 1], self.bound))
        self.batch = BatchGPMN(problem)
        self.theta0 = np.clip(np.zeros(self.p) if theta0 is None
                              else as_vector(theta0, self.p, "theta0"), *self.bounds)
        self.theta = self.theta0.copy()
        self._kernel, self.kernel_reason = self._compile(kernel)

    def _compile(self, kernel: str) -> tuple[Callable | None, str]:
        """The compiled horizon cost (or ``None``) and what runs, with why."""
        if kernel == "numpy":
            return None, "numpy (asked for)"
        reason = unsupported(self)
        if reason is None:
            try:
                compiled = horizon_kernel(self)
                reason = self._disagreement(compiled)
                if reason is None:
                    return compiled, "numba"
            except PlantError as exc:
                reason = str(exc)
        if kernel == "numba":
            raise ControllerError(f"no compiled horizon cost: {reason}")
        return None, f"numpy ({reason})"

    def _disagreement(self, compiled: Callable) -> str | None:
        """Why ``compiled`` is not this criterion (``None``: it agrees with
        :meth:`reference_horizon_cost` to 1e-6 at four candidates around ``theta0`` from a
        small seeded state, where the prediction is well conditioned): a catch-all for
        parts whose CasADi trace means something else than their numpy code."""
        rng = np.random.default_rng(0)
        x0 = 0.05 * rng.standard_normal(self.n)
        thetas = np.clip(self.theta0 + rng.standard_normal((4, self.p)), *self.bounds)
        ours, ref = compiled(x0, thetas, self.theta0), self.reference_horizon_cost(x0, thetas)
        same = np.isclose(ours, ref, rtol=1e-6, atol=0.0) | (np.isinf(ours) & np.isinf(ref))
        if np.all(same):
            return None
        return (f"the compiled criterion disagrees with numpy ({ours.tolist()} against "
                f"{ref.tolist()})")

    def reset(self) -> None:
        """Forget the warm start (back to ``theta0``) and the schedule."""
        super().reset()
        self.theta = self.theta0.copy()

    def horizon_cost(self, x0: np.ndarray, thetas: np.ndarray) -> np.ndarray:
        """ENMPC criterion for candidates ``thetas (B, p)`` from ``x0`` -> ``(B,)``
        (compiled where :attr:`kernel_reason` says ``numba``)."""
        if self._kernel is not None:
            return self._kernel(x0, thetas, self.theta)
        return self.reference_horizon_cost(x0, thetas)

    def reference_horizon_cost(self, x0: np.ndarray, thetas: np.ndarray) -> np.ndarray:
        """The criterion in numpy (batched over candidates): the reference of the kernel."""
        thetas = np.atleast_2d(thetas)
        x = np.repeat(np.asarray(x0, float)[None], thetas.shape[0], 0)
        cost = np.zeros(thetas.shape[0])
        with np.errstate(all="ignore"):
            for _ in range(self.horizon):
                f, g, a, b = self.batch.constraint(x)
                u = self.batch.project(a, b, self.guide(x, thetas))
                cost += self.T_o * self.stage_cost(x, u)
                x = x + self.T_o * (f + np.einsum("bnm,bm->bn", g, u))
            d = thetas - self.theta
            cost += np.einsum("bi,ij,bj->b", d, self.Z, d)
        return finite_or_inf(cost)

    def update(self, t: float, x: np.ndarray) -> None:
        """Optimise ``theta`` from state ``x`` (warm start: the current ``theta``)."""
        res = self.optimiser.minimise(
            lambda th: self.horizon_cost(x, th), self.theta, self.bounds, self.budget
        )
        if np.isfinite(res.cost):
            self.theta = np.asarray(res.theta, float)
        self.last = {
            "opt_ms": res.ms, "evaluations": float(res.evaluations),
            "predicted_cost": float(res.cost),
        }

    def law(self, x: np.ndarray) -> np.ndarray:
        """``problem.gpmn(x, xi(x, theta))`` with the current ``theta``."""
        return np.atleast_1d(self.problem.gpmn(x, self.guide(x, self.theta)))

    def describe(self) -> dict:
        """Name and parameters."""
        return {
            "controller": self.name, "T": self.T, "T_o": self.T_o, "T_I": self.interval,
            "dt": self.dt, "n_params": self.p, "bound": self.bound,
            "optimiser": type(self.optimiser).__name__, "kernel": self.kernel_reason,
        }


class PrimbsRHC(IntervalPolicy):
    """CLF receding-horizon control of Primbs et al. (1999), piecewise-constant input.

    Formulation (ours, documented): the decision variable is a sequence
    ``v_0 .. v_{N-1}`` of ``N = round(T / T_I)`` input pieces, each held for ``T_I``.
    Piece ``i`` is applied as its projection ``u_i`` onto ``K_V(x_i) ∩ U`` at the predicted
    state ``x_i`` at the start of the piece (Primbs' CLF decrease constraint
    ``V_x (f + g u) <= -sigma``, imposed exactly, not by penalty); predictions by Euler
    with step ``T_I``; cost ``sum l(x_i, u_i) T_I``, no terminal cost or terminal
    constraint (as in the ENMPC criterion). The first projected piece is applied as a
    constant for ``T_I`` (zero-order hold), so the closed loop only satisfies the CLF
    decrease at the start of each slice; the warm start is the previous sequence shifted
    by one piece. Inputs are bounded by ``|v| <= bound``.
    """

    name = "primbs"

    def __init__(
        self, problem, stage_cost: StageCost, T: float,
        T_I: float = 0.1, dt: float = 0.01, optimiser: Optimiser | None = None,
        bound: float = 300.0, budget: Budget | None = None,
        outputs: Sequence[str] | None = None,
    ) -> None:
        super().__init__(problem, T_I, dt, outputs)
        self.n, self.m = self.model.n, self.model.m
        self.stage_cost, self.T = stage_cost, float(T)
        self.horizon = max(1, round(self.T / self.interval))
        self.optimiser = optimiser or GeneticOptimiser()
        self.bound, self.budget = float(bound), budget
        p = self.horizon * self.m
        self.bounds = (np.full(p, -self.bound), np.full(p, self.bound))
        self.batch = BatchGPMN(problem)
        self.sequence = np.zeros(p)
        self.u = np.zeros(self.m)

    def reset(self) -> None:
        """Forget the warm start and the held input."""
        super().reset()
        self.sequence = np.zeros_like(self.sequence)
        self.u = np.zeros(self.m)

    def horizon_cost(self, x0: np.ndarray, seqs: np.ndarray, first: bool = False):
        """Criterion for sequences ``seqs (B, N m)`` (and the first projected pieces)."""
        seqs = np.atleast_2d(seqs).reshape(-1, self.horizon, self.m)
        x = np.repeat(np.asarray(x0, float)[None], seqs.shape[0], 0)
        cost = np.zeros(seqs.shape[0])
        u0 = None
        with np.errstate(all="ignore"):
            for i in range(self.horizon):
                f, g, a, b = self.batch.constraint(x)
                u = self.batch.project(a, b, seqs[:, i])
                u0 = u if i == 0 else u0
                cost += self.interval * self.stage_cost(x, u)
                x = x + self.interval * (f + np.einsum("bnm,bm->bn", g, u))
        return (finite_or_inf(cost), u0) if first else finite_or_inf(cost)

    def update(self, t: float, x: np.ndarray) -> None:
        """Optimise the sequence from ``x`` and hold its first projected piece."""
        warm = np.concatenate([self.sequence[self.m:], self.sequence[-self.m:]])
        res = self.optimiser.minimise(
            lambda s: self.horizon_cost(x, s), warm, self.bounds, self.budget
        )
        self.sequence = np.asarray(res.theta, float)
        self.u = self.horizon_cost(x, self.sequence, first=True)[1][0]
        self.last = {
            "opt_ms": res.ms, "evaluations": float(res.evaluations),
            "predicted_cost": float(res.cost),
        }

    def law(self, x: np.ndarray) -> np.ndarray:
        """The held piece (independent of ``x`` within the slice)."""
        return self.u.copy()
