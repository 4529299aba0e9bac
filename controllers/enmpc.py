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

Baselines: :class:`PMNController` (``xi = 0``) and :class:`PrimbsRHC`, the CLF
receding-horizon controller of Primbs et al. (1999) with a piecewise-constant input
(see its docstring for the formulation). :func:`closed_loop_cost` runs any of them in
paper mode (RK4 at 0.01 s, the law as continuous state feedback, parameters held for each
optimisation interval) and integrates ``J = int l dt``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
from plantlab.controllers.base import Controller, ControllerError, as_matrix, as_vector
from plantlab.controllers.clf import CLFProblem, QuadraticCLF, project_rows
from plantlab.controllers.guides import BernsteinGuide
from plantlab.controllers.population import (
    Budget,
    CMAESOptimiser,
    GeneticOptimiser,
    Optimiser,
    finite_or_inf,
)
from plantlab.plants.cartpole import CartPoleParams, pendulum_model
from plantlab.plants.nominal import ControlAffineModel

BatchDynamics = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]

PENDULUM_P = np.array([[151.57, 42.36], [42.36, 12.96]])
"""The CLF matrix of SPEC §2 Example 1 (used as given)."""
PENDULUM_X0 = ((-1.0, 2.0), (0.5, -1.0))
"""Table 1 initial states (the second corrected from the extracted (0.5, 1), SPEC §2)."""
PENDULUM_TABLE1 = {
    (0.6, 0, 1): 29.39, (0.6, 0, 2): 28.87, (0.6, 1, 1): 6.54, (0.6, 1, 2): 6.26,
    (0.8, 0, 1): 23.97, (0.8, 0, 2): 23.83, (0.8, 1, 1): 5.02, (0.8, 1, 2): 4.96,
    (1.0, 0, 1): 24.08, (1.0, 0, 2): 24.07, (1.0, 1, 1): 4.96, (1.0, 1, 2): 4.90,
    (1.5, 0, 1): 26.31, (1.5, 0, 2): 24.79, (1.5, 1, 1): 5.11, (1.5, 1, 2): 5.28,
}
"""Document's Table 1: ``(T, index of x0 in PENDULUM_X0, k) -> J``."""
PENDULUM_BUDGET_MS = 4.8
"""Default time budget of the pendulum's CMA-ES per optimisation (target: 5 ms median)."""


# --------------------------------------------------------------------------- batching
def vectorise(fn: Callable[[np.ndarray], np.ndarray], n: int) -> Callable[[np.ndarray], np.ndarray]:
    """Return ``fn`` applied row-wise to a batch ``X`` of shape ``(B, n)``.

    ``fn`` maps one state ``(n,)`` to an array. Code written with ``x[0], x[1], ...``
    usually also accepts ``x`` of shape ``(n, B)`` (each entry a batch); that form, then
    the row form ``(B, n)``, is tried on a probe batch and kept only if it reproduces the
    loop exactly; otherwise the loop is used.

    Parameters
    ----------
    fn : callable
        Single-state function.
    n : int
        State dimension.

    Returns
    -------
    callable
        ``X (B, n) -> (B, ...)``.
    """
    probe = np.random.default_rng(12345).uniform(-1.0, 1.0, (n + 3, n))
    ref = np.stack([np.asarray(fn(x), float) for x in probe])

    def columns(x: np.ndarray) -> np.ndarray:
        return np.moveaxis(np.asarray(fn(x.T), float), -1, 0)

    def rows(x: np.ndarray) -> np.ndarray:
        return np.asarray(fn(x), float)

    for form in (columns, rows):
        try:
            with np.errstate(all="ignore"):
                out = form(probe)
        except (ValueError, TypeError, IndexError):
            continue
        if out.shape == ref.shape and np.allclose(out, ref, rtol=1e-12, atol=1e-12):
            return form

    def loop(x: np.ndarray) -> np.ndarray:
        return np.stack([np.asarray(fn(xi), float) for xi in x])

    return loop


def model_batch_dynamics(model: ControlAffineModel, n: int) -> BatchDynamics:
    """Batched ``X -> (f (B, n), g (B, n, m))`` from a model (see :func:`vectorise`)."""
    f, g = vectorise(model.f, n), vectorise(model.g, n)
    return lambda x: (f(x), g(x))


def pendulum_batch_dynamics(params: CartPoleParams, printed: bool = False) -> BatchDynamics:
    """Vectorised :func:`plants.cartpole.pendulum_model` (same equations, batch of states).

    Parameters
    ----------
    params : CartPoleParams
        Cart-pole parameters.
    printed : bool
        Coefficient ``m a`` (printed, 0.2) instead of ``m a / 2`` (rigid body, 0.1).

    Returns
    -------
    callable
        ``X (B, 2) -> (f (B, 2), g (B, 2, 1))``.
    """
    m, big_m, l, grav = params.pole_mass, params.cart_mass, params.half_length, params.gravity
    a = 1.0 / (m + big_m)
    c = m * a if printed else m * a / 2.0

    def dyn(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s, co = np.sin(x[:, 0]), np.cos(x[:, 0])
        den = 4.0 / 3.0 - m * a * co**2
        f = np.stack([x[:, 1], ((grav / l) * s - 2.0 * c * x[:, 1] ** 2 * s * co) / den], 1)
        g = np.zeros((x.shape[0], 2, 1))
        g[:, 1, 0] = -(a / l) * co / den
        return f, g

    return dyn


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
        """``l`` for ``x (B, n), u (B, m)`` -> ``(B,)`` (or scalars for single vectors)."""
        return (np.einsum("...i,ij,...j->...", x, self.q, x)
                + np.einsum("...i,ij,...j->...", u, self.r, u))


class BatchGPMN:
    """The GPMN law of a :class:`controllers.clf.CLFProblem` for a batch of states.

    ``K_V = {u: a.u <= b}`` row by row and the exact projection
    :meth:`controllers.clf.CLFProblem.project_rows`.
    """

    def __init__(self, problem: CLFProblem, dynamics: BatchDynamics, n: int) -> None:
        self.problem = problem
        self.dynamics = dynamics
        clf = problem.clf
        if (isinstance(clf, QuadraticCLF) and type(clf).gradient is QuadraticCLF.gradient
                and type(clf).sigma is QuadraticCLF.sigma):  # V_x = 2 P x inlined (hot path)
            two_p, scale = 2.0 * clf.p, clf.sigma_scale
            self.grad = lambda x: x @ two_p
            self.sigma = lambda x: scale * np.einsum("bn,bn->b", x, x)
        else:
            grad, sigma = vectorise(clf.gradient, n), vectorise(clf.sigma, n)
            self.grad = grad
            self.sigma = lambda x: sigma(x).reshape(-1)
        self.tightened = type(problem).tightening is not CLFProblem.tightening

    def constraint(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(f, g, a, b)`` at ``x (B, n)``: dynamics and ``K_V = {u: a.u <= b}``."""
        f, g = self.dynamics(x)
        vx = self.grad(x)
        a = np.einsum("bn,bnm->bm", vx, g)
        b = -self.sigma(x) - np.einsum("bn,bn->b", vx, f)
        if self.tightened:
            b -= self.problem.tightening(x)
        return f, g, a, b

    def project(self, a: np.ndarray, b: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """Projection of ``xi (B, m)`` onto ``K_V(x) ∩ U`` for each row (in predictions an
        empty set gives the steepest-decrease point of ``U`` and is not counted)."""
        return project_rows(a, b, xi, self.problem.u_bound, self.problem.u_box)[0]


def pair_guide(guide, n: int) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """``(X (B, n), Theta (B, p)) -> xi (B, m)``: the guide at row-paired states/parameters.

    For a :class:`controllers.guides.BernsteinGuide` the basis is rebuilt from tables of
    powers (a few multiplications, much cheaper than general ``**``); otherwise
    ``guide.basis`` is batched (see :func:`vectorise`). Either is used only where ``xi``
    is linear in the basis with ``theta`` laid out input by input (checked against
    ``guide(x, theta)``); otherwise a row loop.
    """
    basis = _bernstein_basis(guide) if isinstance(guide, BernsteinGuide) else None
    basis = basis or vectorise(guide.basis, n)
    rng = np.random.default_rng(54321)
    xs = rng.uniform(-1.0, 1.0, (4, n))
    ths = rng.uniform(-1.0, 1.0, (4, guide.n_params))

    def linear(x: np.ndarray, th: np.ndarray) -> np.ndarray:
        phi = basis(x)
        return np.einsum("bk,bmk->bm", phi, th.reshape(th.shape[0], -1, phi.shape[1]))

    def loop(x: np.ndarray, th: np.ndarray) -> np.ndarray:
        return np.stack([np.atleast_1d(guide(xr, tr)) for xr, tr in zip(x, th, strict=True)])

    try:
        if np.allclose(linear(xs, ths), loop(xs, ths), rtol=1e-10, atol=1e-10):
            return linear
    except ValueError:
        pass
    return loop


def _bernstein_basis(guide: BernsteinGuide) -> Callable[[np.ndarray], np.ndarray]:
    """Batched Bernstein basis ``(B, n) -> (B, n_terms)`` from tables of powers."""
    exps = guide.exponents
    rest = guide.order - exps.sum(axis=1)
    cols = np.arange(exps.shape[1])
    if guide.order == 1:  # each term is one coordinate of z = [x, 1 - sum(x)]
        index = np.where(rest == 1, exps.shape[1], np.argmax(exps, axis=1))

        def linear_basis(x: np.ndarray) -> np.ndarray:
            z = np.concatenate([x, 1.0 - x.sum(axis=1, keepdims=True)], axis=1)
            return guide.coefficients * z[:, index]

        return linear_basis

    def basis(x: np.ndarray) -> np.ndarray:
        z = np.concatenate([x, 1.0 - x.sum(axis=1, keepdims=True)], axis=1)
        powers = np.ones((guide.order + 1,) + z.shape)
        for j in range(1, guide.order + 1):
            powers[j] = powers[j - 1] * z
        terms = powers[exps, :, cols].prod(axis=1) * powers[rest, :, -1]
        return guide.coefficients * terms.T

    return basis


# ------------------------------------------------------------------------ controllers
class IntervalPolicy(Controller):
    """A law re-planned every ``interval`` and applied as state feedback in between.

    Subclasses implement :meth:`update` (at each re-planning instant) and :meth:`law`
    (the input at a state, with the current plan). :meth:`_compute` maps the plant's
    measurement to the model state, re-plans when due and returns ``law(x)``.
    """

    def __init__(self, problem, interval: float, dt: float) -> None:
        super().__init__()
        if interval <= 0 or dt <= 0 or interval < dt - 1e-12:
            raise ControllerError("need 0 < dt <= interval")
        self.problem, self.interval, self.dt = problem, float(interval), float(dt)
        self.model: ControlAffineModel = problem.model
        self._next = -math.inf
        self.last: dict[str, float] = {}

    def reset(self) -> None:
        """Forget the plan; the next call re-plans."""
        self._next = -math.inf
        self.last = {}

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

    def _compute(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        x = np.asarray(self.model.from_plant_state(y), float)
        replanned = self.due(t)
        if replanned:
            self.advance(t, x)
            self.stats.update(self.last)
        self.stats["replanned"] = float(replanned)
        return self.law(x)


class PMNController(IntervalPolicy):
    """Pointwise min-norm law (the GPMN law with ``xi = 0``)."""

    name = "pmn"

    def __init__(self, problem, dt: float = 0.01) -> None:
        super().__init__(problem, dt, dt)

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
    dynamics : callable, optional
        Batched ``X -> (f, g)``; by default the model's, vectorised when possible.
    theta0 : array_like, optional
        Parameters before the first optimisation and after :meth:`reset` (default 0,
        the PMN law for a guide with ``xi(x, 0) = 0``), e.g. a baseline law's.
    """

    name = "enmpc"

    def __init__(
        self, problem, guide, stage_cost: Callable[[np.ndarray, np.ndarray], np.ndarray],
        T: float, T_o: float = 0.1, T_I: float = 0.1, dt: float = 0.01, Z: float = 1e-4,
        optimiser: Optimiser | None = None, bound: float = 300.0,
        budget: Budget | None = None, dynamics: BatchDynamics | None = None,
        theta0: np.ndarray | None = None,
    ) -> None:
        super().__init__(problem, T_I, dt)
        if not (np.isfinite(bound) and bound > 0):
            raise ControllerError(f"bound must be positive and finite, got {bound}")
        self.n = len(self.model.state_names)
        self.guide, self.stage_cost = guide, stage_cost
        self.T, self.T_o = float(T), float(T_o)
        self.horizon = max(1, round(self.T / self.T_o))
        self.p = guide.n_params
        self.Z = as_matrix(Z, (self.p, self.p), "Z")
        self.optimiser = optimiser or CMAESOptimiser()
        self.bound, self.budget = float(bound), budget
        limits = np.asarray(guide.bounds, float)
        self.bounds = (np.maximum(limits[:, 0], -self.bound), np.minimum(limits[:, 1], self.bound))
        dynamics = dynamics or model_batch_dynamics(self.model, self.n)
        self.batch = BatchGPMN(problem, dynamics, self.n)
        self.xi = pair_guide(guide, self.n)
        self.theta0 = np.clip(np.zeros(self.p) if theta0 is None
                              else as_vector(theta0, self.p, "theta0"), *self.bounds)
        self.theta = self.theta0.copy()

    def reset(self) -> None:
        """Forget the warm start (back to ``theta0``) and the schedule."""
        super().reset()
        self.theta = self.theta0.copy()

    def horizon_cost(self, x0: np.ndarray, thetas: np.ndarray) -> np.ndarray:
        """ENMPC criterion for candidates ``thetas (B, p)`` from ``x0`` -> ``(B,)``."""
        thetas = np.atleast_2d(thetas)
        x = np.repeat(np.asarray(x0, float)[None], thetas.shape[0], 0)
        cost = np.zeros(thetas.shape[0])
        with np.errstate(all="ignore"):
            for _ in range(self.horizon):
                f, g, a, b = self.batch.constraint(x)
                u = self.batch.project(a, b, self.xi(x, thetas))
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
            "optimiser": type(self.optimiser).__name__,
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
        self, problem, stage_cost: Callable[[np.ndarray, np.ndarray], np.ndarray], T: float,
        T_I: float = 0.1, dt: float = 0.01, optimiser: Optimiser | None = None,
        bound: float = 300.0, budget: Budget | None = None,
        dynamics: BatchDynamics | None = None,
    ) -> None:
        super().__init__(problem, T_I, dt)
        self.n = len(self.model.state_names)
        self.m = len(self.model.input_names)
        self.stage_cost, self.T = stage_cost, float(T)
        self.horizon = max(1, round(self.T / self.interval))
        self.optimiser = optimiser or GeneticOptimiser()
        self.bound, self.budget = float(bound), budget
        p = self.horizon * self.m
        self.bounds = (np.full(p, -self.bound), np.full(p, self.bound))
        dynamics = dynamics or model_batch_dynamics(self.model, self.n)
        self.batch = BatchGPMN(problem, dynamics, self.n)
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


# ---------------------------------------------------------------------- closed loop
@dataclasses.dataclass
class ClosedLoopResult:
    """Outcome of :func:`closed_loop_cost`.

    Attributes
    ----------
    cost : float
        ``J = int l dt`` up to :attr:`t_end`.
    t_end : float
        Time the run stopped.
    converged : bool
        Whether ``|x| < tol`` was reached.
    times, states : np.ndarray
        Sample times and model states.
    inputs : np.ndarray
        The law's input at each sample time (row ``k`` applies from ``times[k]``; the
        last row repeats the one before, as no step follows the final state).
    opt_ms, evaluations : np.ndarray
        Per-optimisation wall time and cost evaluations (empty for PMN).
    """

    cost: float
    t_end: float
    converged: bool
    times: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    opt_ms: np.ndarray
    evaluations: np.ndarray


def closed_loop_cost(
    policy: IntervalPolicy, x0: np.ndarray,
    stage_cost: Callable[[np.ndarray, np.ndarray], np.ndarray],
    t_final: float = 20.0, h: float = 0.01, tol: float = 1e-4,
) -> ClosedLoopResult:
    """Paper-mode closed loop: RK4 at ``h`` on the policy's model, ``J = int l dt``.

    The policy re-plans every ``policy.interval`` and its :meth:`IntervalPolicy.law` is
    evaluated as continuous state feedback at every RK4 stage (the plan held in between);
    the cost is integrated as an extra RK4 state. Stops when ``|x| < tol`` or at
    ``t_final``.

    Parameters
    ----------
    policy : IntervalPolicy
        :class:`ENMPC`, :class:`PMNController` or :class:`PrimbsRHC` (reset first).
    x0 : array_like
        Initial model state.
    stage_cost : callable
        ``l(x, u)`` for single vectors.
    t_final, h, tol : float
        Horizon, RK4 step and convergence threshold.

    Returns
    -------
    ClosedLoopResult
    """
    policy.reset()
    model = policy.model
    x = np.asarray(x0, float).copy()

    def rhs(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u = policy.law(z[:-1])
        return np.append(model(z[:-1], u), stage_cost(z[:-1], u)), u

    z, t = np.append(x, 0.0), 0.0
    times, states, inputs, opt_ms, evals = [0.0], [x.copy()], [], [], []
    steps = round(t_final / h)
    converged = False
    for k in range(steps):
        if np.linalg.norm(z[:-1]) < tol:
            converged = True
            break
        if policy.due(t):
            policy.advance(t, z[:-1])
            if "opt_ms" in policy.last:
                opt_ms.append(policy.last["opt_ms"])
                evals.append(policy.last["evaluations"])
        k1, u = rhs(z)
        inputs.append(u)
        k2 = rhs(z + 0.5 * h * k1)[0]
        k3 = rhs(z + 0.5 * h * k2)[0]
        k4 = rhs(z + h * k3)[0]
        z = z + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        t = (k + 1) * h
        times.append(t)
        states.append(z[:-1].copy())
    else:
        converged = bool(np.linalg.norm(z[:-1]) < tol)
    inputs.append(inputs[-1] if inputs else policy.law(z[:-1]))
    return ClosedLoopResult(
        float(z[-1]), t, converged, np.array(times), np.array(states), np.array(inputs),
        np.array(opt_ms), np.array(evals),
    )


def trajectory_cost(
    traj, model: ControlAffineModel,
    stage_cost: Callable[[np.ndarray, np.ndarray], np.ndarray],
    input_scale: np.ndarray | float = 1.0,
) -> float:
    """Physics-mode ``J = sum_k l(x_k, u_k) dt`` of a :class:`plants.trajectory.Trajectory`.

    The plant states are mapped to the model's coordinates with
    ``model.from_plant_state`` and the applied inputs multiplied by ``input_scale`` (e.g.
    ``1 / inertia`` to express torques as the model's accelerations); left Riemann sum
    with the trajectory's sample time, the same quadrature as a ZOH loop.
    """
    x = np.stack([np.asarray(model.from_plant_state(s), float) for s in traj.state])
    u = np.asarray(traj.u_applied, float) * input_scale
    return float(np.sum(stage_cost(x, u)) * traj.dt)


# ---------------------------------------------------------------- pendulum (SPEC Ex. 1)
@dataclasses.dataclass(frozen=True)
class PendulumSetting:
    """SPEC §2 Example 1: problem, guide, stage cost and batched dynamics."""

    problem: CLFProblem
    guide: BernsteinGuide
    stage_cost: QuadraticStageCost
    dynamics: BatchDynamics


def pendulum_setting(order: int = 1, printed: bool = False) -> PendulumSetting:
    """The pendulum study: ``P`` as given, ``sigma = 0.1 |x|^2``, ``l = x' diag(20, 1) x
    + 0.01 u^2``, Bernstein guide of ``order`` with ``|theta_i| <= 300``.

    ``printed=False`` (coefficient 0.1, the rigid-body value) reproduces Table 1 best.
    """
    params = CartPoleParams()
    model = pendulum_model(params, printed=printed)
    return PendulumSetting(
        CLFProblem(model, QuadraticCLF(PENDULUM_P, 0.1)),
        BernsteinGuide(2, order, 1, bound=300.0),
        QuadraticStageCost(np.diag([20.0, 1.0]), np.array([[0.01]])),
        pendulum_batch_dynamics(params, printed),
    )


def pendulum_enmpc(
    T: float, order: int = 1, optimiser: Optimiser | None = None, printed: bool = False,
    T_I: float = 0.1, budget: Budget | None = None,
) -> ENMPC:
    """:class:`ENMPC` in the closest setting of SPEC §2 (``T_o = 0.1``, ``Z = 1e-4 I``).

    Without an ``optimiser`` the default :class:`CMAESOptimiser` runs under a
    ``Budget(ms=4.8)`` unless ``budget`` is given (as many generations as fit: about
    ten at ``T = 0.6``, four at ``T = 1.5``).
    """
    s = pendulum_setting(order, printed)
    if optimiser is None and budget is None:
        budget = Budget(evaluations=10**6, ms=PENDULUM_BUDGET_MS)
    return ENMPC(
        s.problem, s.guide, s.stage_cost, T, T_o=0.1, T_I=T_I, dt=0.01, Z=1e-4,
        optimiser=optimiser, bound=300.0, budget=budget, dynamics=s.dynamics,
    )
