"""NN value-function approximation for nonlinear control-affine plants (SPEC §4).

Two algorithms for ``x' = f(x) + g(x) u`` with cost ``integral q(x) + u'Ru dt``:

* :func:`abu_khalaf_policy_iteration`: continuous-time policy iteration (Saridis 1979;
  Abu-Khalaf & Lewis 2005) with the value ``V(x) = w' phi(x)`` on an even polynomial basis
  (:func:`polynomial_basis`). Each policy is evaluated by solving the Lyapunov (generalised
  HJB) equation ``w' dphi(x) (f + g u_j) + q(x) + u_j'Ru_j = 0`` in the least-squares sense
  over a box of the state space, and improved by ``u_{j+1} = -1/2 R^-1 g' dphi' w``.
* :func:`hdp_actor_critic`: model-based heuristic dynamic programming (value iteration,
  Werbos; Lewis's slides "NN for value - critic NN for control action") on the Euler
  discretisation at ``dt``: a linear-in-the-weights critic fitted by batch least squares to
  the Bellman target, and a torch MLP actor trained by gradient descent through the model.

:func:`policy_controller` turns any of the results into a :class:`controllers.base.Controller`.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from plantlab.controllers.adp.basis import (
    ADPError,
    IterateHistory,
    RecursiveLeastSquares,
    as_adp_matrix,
    least_squares,
)
from plantlab.controllers.base import Controller
from plantlab.plants.integrators import rk4
from plantlab.plants.nominal import ControlAffineModel, output_positions

StateCost = Callable[[np.ndarray], np.ndarray]


@dataclasses.dataclass(frozen=True)
class PolynomialBasis:
    """Monomials ``phi_i(x) = prod_j x_j^{E_ij}`` with their gradients.

    Attributes
    ----------
    exponents : ndarray of int, shape (N, n)
        One row of exponents per basis function.
    """

    exponents: np.ndarray

    @property
    def n(self) -> int:
        """State dimension."""
        return self.exponents.shape[1]

    @property
    def size(self) -> int:
        """Number of basis functions ``N``."""
        return self.exponents.shape[0]

    def _check(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape[-1:] != (self.n,):
            raise ADPError(f"basis on {self.n} states got x of shape {x.shape}")
        return x

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """``phi(x)``: shape ``(..., N)`` for ``x`` of shape ``(..., n)``."""
        x = self._check(x)
        return np.prod(x[..., None, :] ** self.exponents, axis=-1)

    def gradient(self, x: np.ndarray) -> np.ndarray:
        """``dphi/dx``: shape ``(..., N, n)`` (row ``i`` is the gradient of ``phi_i``)."""
        x = self._check(x)
        shifted = np.maximum(self.exponents[None] - np.eye(self.n, dtype=int)[:, None], 0)
        terms = np.prod(x[..., None, None, :] ** shifted, axis=-1)        # (..., n, N)
        return np.swapaxes(self.exponents.T * terms, -1, -2)

    def hessian(self, x: np.ndarray) -> np.ndarray:
        """``d^2 phi/dx^2``: shape ``(..., N, n, n)``."""
        x = self._check(x)
        e, eye = self.exponents, np.eye(self.n, dtype=int)
        shifted = e[:, None, None, :] - eye[None, :, None, :] - eye[None, None, :, :]
        factor = e[:, :, None] * (e[:, None, :] - eye[None])              # (N, n, n)
        powers = np.prod(x[..., None, None, None, :] ** np.maximum(shifted, 0), axis=-1)
        return np.where(np.all(shifted >= 0, axis=-1), factor * powers, 0.0)


def polynomial_basis(n: int, degree: int = 2) -> PolynomialBasis:
    """All monomials of ``n`` states with even total degree ``2, 4, ..., degree``.

    Degree 2 gives ``[x_i x_j for i <= j]`` in the order of
    :func:`controllers.adp.basis.quadratic_basis`, so its weights map to a symmetric ``P``
    with :func:`controllers.adp.basis.symmetric_from_weights`.

    Raises
    ------
    ADPError
        If ``n < 1`` or ``degree`` is not an even integer >= 2.
    """
    if int(n) != n or n < 1 or int(degree) != degree or degree < 2 or degree % 2:
        raise ADPError(f"need n >= 1 and an even degree >= 2, got n={n}, degree={degree}")
    rows = [np.bincount(combo, minlength=n)
            for d in range(2, int(degree) + 1, 2)
            for combo in itertools.combinations_with_replacement(range(int(n)), d)]
    return PolynomialBasis(np.array(rows, dtype=int))


# ------------------------------------------------------------------------------ helpers
def _state_cost(q: StateCost | Any, n: int) -> StateCost:
    """``q(x)`` for ``x`` of shape ``(K, n)``: a callable as given, or ``x'Qx``."""
    if callable(q):
        return q
    qm = as_adp_matrix(q, (n, n), "Q")
    if np.any(np.linalg.eigvalsh(0.5 * (qm + qm.T)) < 0):
        raise ADPError("Q must be positive semi-definite")
    return lambda x: np.einsum("ki,ij,kj->k", x, qm, x)


def _input_weight(r: Any, m: int) -> np.ndarray:
    rm = as_adp_matrix(r, (m, m), "R")
    if not np.allclose(rm, rm.T) or np.any(np.linalg.eigvalsh(rm) <= 0):
        raise ADPError("R must be symmetric positive definite")
    return rm


def _box(region: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` of the box: a half-width (scalar or per state) or a pair of bounds."""
    arr = np.asarray(region, dtype=float)
    if arr.ndim == 0 or arr.shape == (n,):
        low, high = -np.broadcast_to(arr, (n,)), np.broadcast_to(arr, (n,))
    elif arr.shape == (2, n):
        low, high = arr
    else:
        raise ADPError(f"region must be a half-width or (low, high) bounds of {n} states, "
                       f"got shape {arr.shape}")
    if not (np.all(np.isfinite(arr)) and np.all(low < high) and np.all(low <= 0)
            and np.all(high >= 0)):
        raise ADPError("region must be a finite box with low < high containing the origin")
    return low, high


def _samples(samples: int | np.ndarray, region: Any, n: int, seed: int) -> np.ndarray:
    """Uniform states in the region's box, or the given ``(K, n)`` states."""
    if np.ndim(samples) == 0:
        low, high = _box(region, n)
        return np.random.default_rng(seed).uniform(low, high, size=(int(samples), n))
    x = np.asarray(samples, dtype=float)
    if x.ndim != 2 or x.shape[1] != n or not np.all(np.isfinite(x)):
        raise ADPError(f"samples must be finite states of shape (K, {n}), got {x.shape}")
    return x


def _model_at(model: ControlAffineModel, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``f`` and ``g`` at the states ``x`` (K, n): shapes ``(K, n)`` and ``(K, n, m)``
    (the model is batch-first)."""
    k, n = x.shape
    what = f"model f must return (K, {n}) and g (K, {n}, m) for states (K, {n})"
    try:
        fx = np.asarray(model.f(x), float)
        gx = np.asarray(model.g(x), float)
    except (ValueError, IndexError) as exc:
        raise ADPError(f"{what}: {exc}") from exc
    if fx.shape != x.shape or gx.ndim != 3 or gx.shape[:2] != (k, n):
        raise ADPError(what)
    return fx, gx


def _matrix_at(matrix: Callable[[np.ndarray], np.ndarray], x: np.ndarray, what: str
               ) -> np.ndarray:
    """An input matrix ``matrix(x)`` (``g``, or a disturbance's ``k``) at the states ``x``
    (K, n), checked to be batch-first ``(K, n, m)``."""
    mx = np.asarray(matrix(x), dtype=float)
    if mx.ndim != 3 or mx.shape[:2] != x.shape:
        raise ADPError(f"{what} must return (K, {x.shape[1]}, m) for states (K, {x.shape[1]}), "
                       f"got {mx.shape}")
    return mx


def _gradient_policy(basis: PolynomialBasis, w: np.ndarray, gx: np.ndarray, dphi: np.ndarray,
                     r_inv: np.ndarray) -> np.ndarray:
    """``u = -1/2 R^-1 g(x)' dphi(x)' w`` for stacked ``g`` (K, n, m) and ``dphi`` (K, N, n)."""
    grad_v = np.einsum("kin,i->kn", dphi, w)
    return -0.5 * np.einsum("knm,kn->km", gx, grad_v) @ r_inv.T


def _check_model(model: ControlAffineModel, basis: PolynomialBasis) -> int:
    if not isinstance(model, ControlAffineModel):
        raise ADPError(f"model must be a ControlAffineModel, got {type(model).__name__}")
    if not isinstance(basis, PolynomialBasis):
        raise ADPError("basis must come from polynomial_basis")
    return basis.n


# ---------------------------------------------------------------- Abu-Khalaf & Lewis PI
@dataclasses.dataclass
class PolicyIterationResult:
    """Outcome of :func:`abu_khalaf_policy_iteration`.

    Attributes
    ----------
    weights : ndarray, shape (N,)
        Final value weights, ``V(x) = weights . basis(x)``.
    basis : PolynomialBasis
    model : ControlAffineModel
    r : ndarray, shape (m, m)
    history : IterateHistory
        Weights of each evaluated policy and the RMS residual of its Lyapunov equation
        over the samples.
    converged : bool
        Whether successive weights agreed to ``tol``.
    """

    weights: np.ndarray
    basis: PolynomialBasis
    model: ControlAffineModel
    r: np.ndarray
    history: IterateHistory
    converged: bool

    def value(self, x: np.ndarray) -> np.ndarray:
        """``V(x)`` for ``x`` of shape ``(..., n)``."""
        return self.basis(x) @ self.weights

    def policy(self, x: np.ndarray) -> np.ndarray:
        """``u(x) = -1/2 R^-1 g(x)' dV/dx``; shape ``(m,)`` or ``(K, m)`` for ``(K, n)``."""
        x = np.asarray(x, dtype=float)
        xs = np.atleast_2d(x)
        _, gx = _model_at(self.model, xs)
        u = _gradient_policy(self.basis, self.weights, gx, self.basis.gradient(xs),
                             np.linalg.inv(self.r))
        return u[0] if x.ndim == 1 else u


def abu_khalaf_policy_iteration(
    model: ControlAffineModel,
    q: StateCost | Any,
    r: Any,
    basis: PolynomialBasis,
    region: Any,
    u0: Callable[[np.ndarray], np.ndarray],
    samples: int | np.ndarray = 400,
    iterations: int = 30,
    tol: float = 1e-11,
    seed: int = 0,
) -> PolicyIterationResult:
    """Continuous-time policy iteration with a polynomial value function.

    Policy evaluation solves ``w' dphi(x_k) (f(x_k) + g(x_k) u_j(x_k)) = -(q(x_k) +
    u_j'R u_j)`` by least squares over states ``x_k`` drawn uniformly in the region. This
    is the least-squares method of Abu-Khalaf & Lewis: the normal equations are their
    Galerkin-type projection ``<residual, dphi (f + g u_j)>_Omega = 0`` with the integrals
    over ``Omega`` replaced by sample means (least-squares collocation). Policy improvement
    is ``u_{j+1}(x) = -1/2 R^-1 g(x)' dphi(x)' w_j``. ``V(0) = 0`` holds by construction
    (no constant term in the basis).

    Parameters
    ----------
    model : ControlAffineModel
        ``x' = f(x) + g(x) u``; ``f``, ``g`` take one state.
    q : callable or array_like
        State cost ``q(x)`` on states of shape ``(K, n)`` returning ``(K,)``, or a PSD
        matrix ``Q`` for ``x'Qx``.
    r : array_like
        Input weight ``R`` (scalar for one input), symmetric positive definite.
    basis : PolynomialBasis
        From :func:`polynomial_basis`.
    region : float or array_like
        The box ``Omega``: half-width(s) or ``(low, high)`` bounds.
    u0 : callable
        Initial admissible (stabilising on ``Omega``) policy ``u0(x) -> (m,)`` of one state.
    samples : int or ndarray
        Number of uniform samples in ``Omega``, or the states themselves ``(K, n)``.
    iterations : int
        Maximum number of policy evaluations.
    tol : float
        Stop when ``||w_{j+1} - w_j|| <= tol (1 + ||w_j||)``.
    seed : int
        Seed of the sampling.

    Raises
    ------
    ADPError
        On wrong shapes, too few or degenerate samples for the basis, or a policy whose
        evaluated value is not positive on the samples (not admissible on ``Omega``).
    """
    n = _check_model(model, basis)
    if iterations < 1:
        raise ADPError("iterations must be >= 1")
    xs = _samples(samples, region, n, seed)
    fx, gx = _model_at(model, xs)
    m = gx.shape[2]
    rm, qx = _input_weight(r, m), _state_cost(q, n)(xs)
    r_inv = np.linalg.inv(rm)
    u = np.array([np.asarray(u0(xk), float).reshape(-1) for xk in xs])
    if u.shape != (xs.shape[0], m):
        raise ADPError(f"u0 must return {m} inputs per state, got shape {u.shape[1:]}")
    phi, dphi = basis(xs), basis.gradient(xs)
    norm2 = np.sum(xs**2, axis=1)
    history = IterateHistory()
    w_old = None
    for j in range(int(iterations)):
        xdot = fx + np.einsum("knm,km->kn", gx, u)
        rows = np.einsum("kin,kn->ki", dphi, xdot)
        cost = qx + np.einsum("ki,ij,kj->k", u, rm, u)
        w = least_squares(rows, -cost, what=f"policy evaluation {j}")
        history.append(w, np.sqrt(np.mean((rows @ w + cost) ** 2)))
        if np.min(phi @ w / np.where(norm2 > 0, norm2, np.inf)) <= 0:
            raise ADPError(f"policy {j} is not admissible on the region: its evaluated value "
                           "is not positive definite (the closed loop is not stable); "
                           "start from a stabilising u0 or shrink the region")
        if w_old is not None and np.linalg.norm(w - w_old) <= tol * (1 + np.linalg.norm(w_old)):
            return PolicyIterationResult(w, basis, model, rm, history, True)
        w_old = w
        u = _gradient_policy(basis, w, gx, dphi, r_inv)
    return PolicyIterationResult(w, basis, model, rm, history, False)


# ------------------------------------------------------------------------- HDP (DT VI)
@dataclasses.dataclass
class HDPResult:
    """Outcome of :func:`hdp_actor_critic`.

    Attributes
    ----------
    weights : ndarray, shape (N,)
        Final critic weights, ``V(x) = weights . basis(x)``.
    basis : PolynomialBasis
    actor : torch.nn.Module
        The policy network (float64), ``u = actor(x)``.
    model : ControlAffineModel
    dt : float
    history : IterateHistory
        Critic weights per iteration and the RMS misfit of their Bellman targets.
    actor_losses : list of float
        Per iteration, the mean actor objective ``(dt u'Ru + V(x+) - V(x)) / dt + q(x)``
        (an approximate Hamiltonian; near 0 at the continuous-time optimum).
    """

    weights: np.ndarray
    basis: PolynomialBasis
    actor: torch.nn.Module
    model: ControlAffineModel
    dt: float
    history: IterateHistory
    actor_losses: list[float]

    def value(self, x: np.ndarray) -> np.ndarray:
        """Critic ``V(x)`` for ``x`` of shape ``(..., n)``."""
        return self.basis(x) @ self.weights

    def policy(self, x: np.ndarray) -> np.ndarray:
        """Actor ``u(x)``; shape ``(..., m)`` for ``x`` of shape ``(..., n)``."""
        with torch.no_grad():
            return self.actor(torch.as_tensor(np.asarray(x, float))).numpy()


def _torch_basis(basis: PolynomialBasis, x: torch.Tensor) -> torch.Tensor:
    return torch.prod(x[..., None, :] ** torch.as_tensor(basis.exponents), dim=-1)


def hdp_actor_critic(
    model: ControlAffineModel,
    q: StateCost | Any,
    r: Any,
    basis: PolynomialBasis,
    region: Any,
    dt: float = 0.01,
    samples: int | np.ndarray = 256,
    iterations: int = 1000,
    actor_hidden: Sequence[int] = (16,),
    actor_steps: int = 3,
    learning_rate: float = 0.02,
    tol: float = 1e-6,
    seed: int = 0,
) -> HDPResult:
    """Model-based HDP (value iteration) with a polynomial critic and an MLP actor.

    The plant is discretised by Euler, ``x+ = x + dt (f(x) + g(x) u)``, with stage cost
    ``dt (q(x) + u'Ru)``. Starting from ``V_0 = 0``, each iteration

    1. trains the actor (``actor_steps`` Adam steps, warm-started) to minimise
       ``mean_k dt u'Ru + V_i(x_k+)`` over the sampled states, the gradient flowing
       through the model (``dx+/du = dt g(x)``);
    2. fits the critic by batch least squares to the Bellman target
       ``V_{i+1}(x_k) = dt (q(x_k) + u_k'Ru_k) + V_i(x_k+)`` with ``u_k = actor(x_k)``.

    The discrete value approaches the continuous ``V*`` as ``O(dt)`` (Euler).

    Parameters
    ----------
    model, q, r, basis, region, samples, seed
        As for :func:`abu_khalaf_policy_iteration`; ``seed`` also seeds the actor.
    dt : float
        Discretisation step (s).
    iterations : int
        Maximum number of value-iteration steps (about ``horizon / dt`` are needed).
    actor_hidden : sequence of int
        Hidden-layer widths of the tanh actor MLP.
    actor_steps : int
        Adam steps on the actor per iteration.
    learning_rate : float
        Adam step size.
    tol : float
        Stop when ``||w_{i+1} - w_i|| <= tol (1 + ||w_i||)``; the actor's Adam
        steps keep the weights moving by about ``1e-6`` per iteration, so a much smaller
        ``tol`` runs all ``iterations``.

    Raises
    ------
    ADPError
        On wrong shapes, a non-positive ``dt`` or too few / degenerate samples.
    """
    n = _check_model(model, basis)
    if not (np.isfinite(dt) and dt > 0) or iterations < 1 or actor_steps < 1:
        raise ADPError("need dt > 0, iterations >= 1 and actor_steps >= 1")
    xs = _samples(samples, region, n, seed)
    fx, gx = _model_at(model, xs)
    m = gx.shape[2]
    rm, qx = _input_weight(r, m), _state_cost(q, n)(xs)
    phi = basis(xs)
    least_squares(phi, np.zeros(len(xs)), what="HDP critic")       # refuse bad samples early
    x_t, euler_t = torch.as_tensor(xs), torch.as_tensor(xs + dt * fx)
    g_t, r_t, q_t = torch.as_tensor(dt * gx), torch.as_tensor(rm), torch.as_tensor(qx)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            widths = [n, *actor_hidden]
            layers: list[torch.nn.Module] = []
            for a, b in zip(widths[:-1], widths[1:], strict=True):
                layers += [torch.nn.Linear(a, b), torch.nn.Tanh()]
            actor = torch.nn.Sequential(*layers, torch.nn.Linear(widths[-1], m)).double()
        optimiser = torch.optim.Adam(actor.parameters(), lr=learning_rate)
        w = np.zeros(basis.size)
        history, losses = IterateHistory(), []
        v_now = torch.as_tensor(phi @ w)
        for i in range(int(iterations)):
            w_t = torch.as_tensor(w)
            for _ in range(int(actor_steps)):
                u = actor(x_t)
                x_next = euler_t + torch.einsum("knm,km->kn", g_t, u)
                step_cost = dt * torch.einsum("ki,ij,kj->k", u, r_t, u)
                objective = step_cost + _torch_basis(basis, x_next) @ w_t
                loss = torch.mean((objective - v_now) / dt + q_t)
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
            losses.append(loss.item())
            with torch.no_grad():
                u = actor(x_t)
                x_next = euler_t + torch.einsum("knm,km->kn", g_t, u)
                target = (dt * (q_t + torch.einsum("ki,ij,kj->k", u, r_t, u))
                          + _torch_basis(basis, x_next) @ w_t).numpy()
            w_new = least_squares(phi, target, what=f"HDP critic {i}")
            history.append(w_new, np.sqrt(np.mean((phi @ w_new - target) ** 2)))
            done = np.linalg.norm(w_new - w) <= tol * (1 + np.linalg.norm(w))
            w, v_now = w_new, torch.as_tensor(phi @ w_new)
            if done:
                break
    finally:
        torch.set_num_threads(threads)
    return HDPResult(w, basis, actor, model, float(dt), history, losses)


# ------------------------------------------------------------- model-free HDP (DT VI)
#: ``step(x, u) -> x_next``: one sample of the plant for a batch ``x (K, n)``, ``u (K, m)``
BatchStep = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclasses.dataclass
class ModelFreeHDPResult:
    """Outcome of :func:`hdp_model_free`.

    Attributes
    ----------
    weights : ndarray, shape (N,)
        Critic weights, ``V(x) = weights . basis(x)``.
    actor_weights : ndarray, shape (M, m)
        Actor weights, ``u(x) = actor_basis(x) @ actor_weights``.
    basis, actor_basis : PolynomialBasis
    history : IterateHistory
        Critic weights per iteration and the RMS misfit of their Bellman targets.
    samples : int
        Transitions measured.
    converged : bool
    """

    weights: np.ndarray
    actor_weights: np.ndarray
    basis: PolynomialBasis
    actor_basis: PolynomialBasis
    history: IterateHistory
    samples: int
    converged: bool

    def value(self, x: np.ndarray) -> np.ndarray:
        """Critic ``V(x)`` for ``x`` of shape ``(..., n)``."""
        return self.basis(x) @ self.weights

    def policy(self, x: np.ndarray) -> np.ndarray:
        """Actor ``u(x)``; shape ``(..., m)`` for ``x`` of shape ``(..., n)``."""
        return self.actor_basis(x) @ self.actor_weights


def _greedy_action(basis: PolynomialBasis, w: np.ndarray, gx: np.ndarray, x_next: np.ndarray,
                   u: np.ndarray, rm: np.ndarray, dt: float) -> np.ndarray:
    """The action making ``dt u'Ru + V(x+)`` stationary, from a measured ``x+`` under
    ``u``: one Newton step on ``2 R u* + g' dV/dx (x+ + dt g (u* - u)) = 0`` with the
    critic's Hessian (exact for a quadratic ``V``; the plain substitution ``u* = -1/2
    R^-1 g' dV/dx (x+)`` diverges once ``dt g'V_xx g`` outgrows ``2 R``)."""
    grad = np.einsum("kin,i->kn", basis.gradient(x_next), w)
    hess = np.einsum("kinp,i->knp", basis.hessian(x_next), w)
    ghg = dt * np.einsum("knm,knp,kpl->kml", gx, hess, gx)           # (K, m, m)
    rhs = np.einsum("kml,kl->km", ghg, u) - np.einsum("knm,kn->km", gx, grad)
    return np.linalg.solve(2.0 * rm + ghg, rhs[..., None])[..., 0]


def odd_polynomial_basis(n: int, degree: int = 1) -> PolynomialBasis:
    """All monomials of ``n`` states with odd total degree ``1, 3, ..., degree`` (an actor
    basis: odd policies, ``u(0) = 0``)."""
    if int(n) != n or n < 1 or int(degree) != degree or degree < 1 or degree % 2 == 0:
        raise ADPError(f"need n >= 1 and an odd degree >= 1, got n={n}, degree={degree}")
    rows = [np.bincount(combo, minlength=n)
            for d in range(1, int(degree) + 1, 2)
            for combo in itertools.combinations_with_replacement(range(int(n)), d)]
    return PolynomialBasis(np.array(rows, dtype=int))


def hdp_model_free(
    step: BatchStep,
    input_matrix: Callable[[np.ndarray], np.ndarray],
    q: StateCost | Any,
    r: Any,
    basis: PolynomialBasis,
    actor_basis: PolynomialBasis,
    region: Any,
    dt: float,
    starts: int = 64,
    horizon: int = 4,
    iterations: int = 2000,
    rls_covariance: float = 1e6,
    tol: float = 5e-5,
    seed: int = 0,
) -> ModelFreeHDPResult:
    """Model-free HDP (value iteration) for a nonlinear plant sampled at ``dt``, as the seeds
    give it: the critic fitted by recursive least squares to measured transitions along
    trajectories, ``f`` never used, ``g`` only for the actor.

    From ``V_0 = 0`` and ``u = 0``, iteration ``j`` runs ``starts`` trajectories of
    ``horizon`` samples from states drawn in the region under the current actor
    (exploring starts: the actor's own actions, no probing noise, so that the target is
    the greedy one), measures ``x_{k+1} = step(x_k, u_k)``, and

    1. fits the critic by one RLS pass (warm-started at ``w_j``) to the Bellman targets
       ``V_{j+1}(x_k) = dt (q(x_k) + u_k'R u_k) + V_j(x_{k+1})``;
    2. fits the actor by least squares to the greedy action of the new critic, the
       stationary point of ``dt u'Ru + V_{j+1}(x + dt (f + g u))``: from the measured
       ``x_{k+1}`` under ``u_k``, one Newton step on
       ``2 R u* + g(x_k)' dV/dx (x_{k+1} + dt g (u* - u_k)) = 0`` with the critic's Hessian
       (the drift enters only through the measured ``x_{k+1}``).

    The discrete value approaches the continuous ``V*`` of ``q + u'Ru`` as ``dt -> 0``.

    Parameters
    ----------
    step : callable
        ``step(x, u) -> x_next`` for batches (the plant, measured).
    input_matrix : callable
        ``g(x)``, batch-first ``(K, n) -> (K, n, m)``: the one model term used (actor only).
    q, r :
        Stage cost ``q(x)`` (callable or PSD matrix) and input weight ``R``.
    basis, actor_basis : PolynomialBasis
        Critic (:func:`polynomial_basis`) and actor (:func:`odd_polynomial_basis`) bases.
    region : float or array_like
        Box of the trajectories' starting states.
    dt : float
        Sample time of ``step`` (s).
    starts, horizon : int
        Trajectories per iteration and their length in samples.
    iterations : int
        Most value-iteration steps (about ``settling time / dt`` are needed).
    rls_covariance : float
        Initial RLS covariance of each pass.
    tol : float
        Stop when ``||w_{j+1} - w_j|| <= tol (1 + ||w_j||)``. Fresh trajectories every
        iteration keep the weights moving by about 1e-5 once converged (the actor's
        non-polynomial greedy targets fitted on new states), so a much smaller ``tol`` runs
        all ``iterations``.
    seed : int

    Raises
    ------
    ADPError
        On wrong shapes, ``dt <= 0``, trajectories that do not excite the bases, a
        measured state that is not finite (the actor destabilised the plant) or a critic
        that is not (the value iteration diverged).
    """
    n = basis.n
    if actor_basis.n != n or not (np.isfinite(dt) and dt > 0) or min(starts, horizon,
                                                                     iterations) < 1:
        raise ADPError("need bases over the same states, dt > 0 and starts, horizon, "
                       "iterations >= 1")
    qfun = _state_cost(q, n)
    rng = np.random.default_rng(seed)

    m = _matrix_at(input_matrix, _samples(1, region, n, seed), "input_matrix").shape[2]
    rm = _input_weight(r, m)
    w, v = np.zeros(basis.size), np.zeros((actor_basis.size, m))
    history, samples = IterateHistory(), 0
    for j in range(int(iterations)):
        x = _samples(starts, region, n, int(rng.integers(2**31)))
        xs, us, nexts = [], [], []
        for _ in range(int(horizon)):
            u = actor_basis(x) @ v
            x_next = np.asarray(step(x, u), dtype=float)
            if x_next.shape != x.shape or not np.all(np.isfinite(x_next)):
                raise ADPError(f"HDP iteration {j}: the plant returned {x_next.shape} states "
                               "or non-finite ones (the actor destabilised it?)")
            xs.append(x)
            us.append(u)
            nexts.append(x_next)
            x = x_next
        x_k, u_k, x_n = np.vstack(xs), np.vstack(us), np.vstack(nexts)
        samples += len(x_k)
        target = dt * (qfun(x_k) + np.einsum("ki,ij,kj->k", u_k, rm, u_k)) + basis(x_n) @ w
        phi = basis(x_k)
        rls = RecursiveLeastSquares(basis.size, rls_covariance, w0=w)
        for phi_k, y_k in zip(phi, target, strict=True):
            rls.update(phi_k, y_k)
        greedy = _greedy_action(basis, rls.w, _matrix_at(input_matrix, x_k, "input_matrix"),
                                x_n, u_k, rm, dt)
        if not (np.all(np.isfinite(rls.w)) and np.all(np.isfinite(greedy))):
            raise ADPError(f"HDP iteration {j}: the critic or its greedy action is not finite "
                           "(the value iteration diverged: shrink the region or dt)")
        history.append(rls.w, float(np.sqrt(np.mean((phi @ rls.w - target) ** 2))))
        v = least_squares(actor_basis(x_k), greedy, what=f"HDP actor {j}")
        done = np.linalg.norm(rls.w - w) <= tol * (1 + np.linalg.norm(w))
        w = rls.w
        if done:
            return ModelFreeHDPResult(w, v, basis, actor_basis, history, samples, True)
    return ModelFreeHDPResult(w, v, basis, actor_basis, history, samples, False)


# -------------------------------------------------------------------------- evaluation
def closed_loop_cost(
    model: ControlAffineModel,
    policy: Callable[[np.ndarray], np.ndarray],
    x0: np.ndarray,
    q: StateCost | Any,
    r: Any,
    dt: float = 0.01,
    duration: float = 10.0,
    divergence: float = 1e6,
) -> np.ndarray:
    """Cost ``integral_0^duration q(x) + u'Ru dt`` of ``u = policy(x)`` from each ``x0``.

    RK4 on the state and the accumulated cost, with ``u`` held over each step of ``dt``.

    Parameters
    ----------
    model : ControlAffineModel
    policy : callable
        ``u(x)`` of states ``(K, n)`` returning ``(K, m)`` (e.g. a result's ``policy``).
    x0 : array_like, shape (n,) or (K, n)
        Initial states.
    q, r
        As for :func:`abu_khalaf_policy_iteration`.
    dt, duration : float
        Step and horizon (s).
    divergence : float
        A state norm past which the closed loop counts as diverging.

    Returns
    -------
    ndarray, shape (K,)

    Raises
    ------
    ADPError
        If the closed loop diverges (the policy does not stabilise ``x0``).
    """
    x = np.atleast_2d(np.asarray(x0, dtype=float))
    n = x.shape[1]
    qfun = _state_cost(q, n)
    u = np.asarray(policy(x), float).reshape(len(x), -1)
    rm = _input_weight(r, u.shape[1])
    z = np.hstack([x, np.zeros((len(x), 1))])  # state and accumulated cost

    def deriv(zk: np.ndarray) -> np.ndarray:
        xk = zk[:, :n]
        cost = qfun(xk) + np.einsum("ki,ij,kj->k", u, rm, u)
        return np.hstack([model(xk, u), cost[:, None]])

    for _ in range(max(1, int(round(duration / dt)))):
        z = rk4(deriv, z, dt)
        x = z[:, :n]
        if not np.all(np.isfinite(x)) or np.max(np.linalg.norm(x, axis=1)) > divergence:
            raise ADPError("closed loop diverges: the policy does not stabilise these states")
        u = np.asarray(policy(x), float).reshape(len(x), -1)
    return z[:, n]


class PolicyController(Controller):
    """``u = policy(x)`` for a learned ADP policy (or any state feedback), the policy's
    states ``x`` read from the measurement at positions ``select`` (``None``: the
    measurement is the policy's state)."""

    name = "adp-policy"

    def __init__(self, policy: Callable[[np.ndarray], np.ndarray], select: np.ndarray | None,
                 description: dict[str, Any]) -> None:
        super().__init__()
        self.policy, self._select, self._description = policy, select, description

    def _compute(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        y = np.asarray(y, float)
        return self.policy(y if self._select is None else y[self._select])

    def describe(self) -> dict[str, Any]:
        return {"controller": self.name, **self._description}


def policy_controller(result: PolicyIterationResult | HDPResult | ModelFreeHDPResult,
                      outputs: Sequence[str] | None = None,
                      states: Sequence[str] | None = None) -> PolicyController:
    """A :class:`controllers.base.Controller` applying ``result.policy`` to the output.

    Parameters
    ----------
    result
        A policy-iteration, HDP or model-free HDP result.
    outputs : sequence of str, optional
        The plant's output names; the policy's states are picked from them by name.
    states : sequence of str, optional
        The policy's state names (default: ``result.model``'s; a model-free result has
        no model, so it needs them with ``outputs``).

    Raises
    ------
    ADPError
        If ``result`` is none of these, or ``outputs`` come without ``states`` for a
        model-free result.
    """
    if not isinstance(result, PolicyIterationResult | HDPResult | ModelFreeHDPResult):
        raise ADPError(f"need a policy-iteration or HDP result, got {type(result).__name__}")
    if states is None and outputs is not None:
        if isinstance(result, ModelFreeHDPResult):
            raise ADPError("a model-free HDP result needs the names of its states")
        states = result.model.state_names
    select = None if outputs is None else output_positions(states, outputs)
    return PolicyController(result.policy, select, {"algorithm": type(result).__name__,
                                                    "weights": result.weights.tolist()})
