"""Discrete-time ADP for the linear-quadratic regulator (SPEC §4, Lewis's DT methods).

Plant ``x+ = A x + B u``, cost ``sum_k x_k'Q x_k + u_k'R u_k``, optimal value ``x'P x``
with ``P`` the stabilising solution of the discrete algebraic Riccati equation (DARE) and
gain ``u = -K x``, ``K = (R + B'PB)^-1 B'PA``. Every algorithm below converges to that
``P`` without solving the DARE directly:

* :func:`value_iteration`: HDP / value iteration. Needs A, B; no stabilising K0.
* :func:`policy_iteration`: Hewer (1971), a Lyapunov solve per step. Needs A, B and a
  stabilising K0.
* :func:`dhp`: DHP, linear costate critic. Needs A, B (costate back-propagation); no K0.
* :func:`hdp_data`: HDP with least-squares critic and actor on transitions. Needs B
  only (the drift ``A x`` is read off the data); no K0.
* :func:`q_learning`: ADHDP = Q-learning. Needs no model, only ``step(x, u)``; no K0 for
  the value scheme, a stabilising K0 for the policy scheme.
* :func:`ad_dhp`: AD-DHP, a critic of the Q-function's gradients. Needs only ``step(x, u)``
  (the Jacobian it back-propagates through is fitted to the transitions); no K0.

The data-based methods draw states ``x_k ~ N(0, x_scale^2 I)`` (exploring starts: the
``step`` function may be started anywhere) and record one transition
``(x_k, u_k, x_{k+1})`` per state. All of them return an :class:`ADPResult`, whose
:meth:`ADPResult.controller` (or :func:`gain_controller`) applies ``u = -K (y - r)``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, Literal

import numpy as np
import scipy.linalg

from plantlab.controllers.adp.basis import (
    ADPError,
    IterateHistory,
    RecursiveLeastSquares,
    as_adp_matrix,
    cost_weights,
    costate_critic,
    least_squares,
    quadratic_basis,
    spectral_radius,
    symmetric_from_weights,
    weights_from_symmetric,
)
from plantlab.controllers.base import Controller

#: ``step(x, u) -> x_next``: one sample of the plant from state ``x`` under input ``u``
StepFunction = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclasses.dataclass
class ADPResult:
    """Outcome of a discrete-time ADP run.

    Attributes
    ----------
    p : ndarray, shape (n, n)
        Final value kernel, ``V(x) = x'P x``.
    k : ndarray, shape (m, n)
        Final gain, ``u = -K x`` (greedy for ``p``, or for ``h`` in Q-learning).
    history : IterateHistory
        ``P`` per iteration (``H`` for Q-learning, ``W = 2P`` for DHP) with residuals
        ``||X_{j+1} - X_j||_F``.
    iterations : int
        Number of updates performed.
    converged : bool
        Whether the last residual fell below ``tol * ||X_{j+1}||_F``.
    h : ndarray, shape (n + m, n + m), optional
        Q-function kernel, ``Q(x, u) = [x; u]' H [x; u]`` (Q-learning only).
    samples : int
        Transitions ``step`` was called for (0 for the model-based methods).
    """

    p: np.ndarray
    k: np.ndarray
    history: IterateHistory
    iterations: int
    converged: bool
    h: np.ndarray | None = None
    samples: int = 0

    def controller(self) -> Controller:
        """The state feedback ``u = -K (y - r)`` with the final gain."""
        return gain_controller(self.k)


class StateFeedback(Controller):
    """``u = -K (y - r)`` for a full-state measurement ``y`` (``u = -K y`` at ``r = 0``)."""

    name = "adp-state-feedback"

    def __init__(self, k: Any) -> None:
        super().__init__()
        self.k = np.atleast_2d(np.asarray(k, dtype=float))
        if not np.all(np.isfinite(self.k)):
            raise ADPError("gain K must be finite")

    def _compute(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        return -self.k @ (y - r)

    def describe(self) -> dict[str, Any]:
        return {"controller": self.name, "K": self.k.tolist()}


def gain_controller(k: Any) -> StateFeedback:
    """A :class:`controllers.base.Controller` computing ``u = -K (y - r)``."""
    return StateFeedback(k)


def plant_step(plant: Any) -> StepFunction:
    """``step(x, u)`` from a plant with ``set_state`` and ``step`` (e.g. ``LinearPlant``).

    Returns the plant's measurement after one sample, so measurement noise and input
    saturation of the plant enter the data.
    """
    def step(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        plant.set_state(x)
        return np.asarray(plant.step(u)[0], dtype=float)
    return step


def linear_step(a: Any, b: Any) -> StepFunction:
    """``step(x, u) = A x + B u``."""
    a, b = _system(a, b)
    return lambda x, u: a @ x + b @ u


def _input_matrix(b: Any) -> np.ndarray:
    """``B`` as a finite (n, m) matrix (a vector is one input)."""
    b = np.asarray(b, dtype=float)
    b = b[:, None] if b.ndim == 1 else b
    if b.ndim != 2 or not np.all(np.isfinite(b)):
        raise ADPError(f"B must be a finite (n, m) matrix, got shape {b.shape}")
    return b


def _system(a: Any, b: Any) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.atleast_2d(np.asarray(a, dtype=float)), _input_matrix(b)
    n = a.shape[0]
    if a.shape != (n, n) or b.shape[0] != n:
        raise ADPError(f"A must be square and B have {n} rows; got {a.shape} and {b.shape}")
    if not np.all(np.isfinite(a)):
        raise ADPError("A must be finite")
    return a, b


def _gain(k: Any, m: int, n: int, what: str = "K0") -> np.ndarray:
    k = np.zeros((m, n)) if k is None else np.atleast_2d(np.asarray(k, dtype=float))
    if k.shape != (m, n):
        raise ADPError(f"{what} must have shape {(m, n)}, got {k.shape}")
    return k


def _greedy_gain(a: np.ndarray, b: np.ndarray, p: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``K = (R + B'PB)^-1 B'PA``."""
    return np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)


def _quad(x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Row-wise ``x_k' P x_k``."""
    return np.einsum("ki,ij,kj->k", x, p, x)


def _done(history: IterateHistory, new: np.ndarray, old: np.ndarray, tol: float) -> bool:
    """Record ``new``; whether ``||new - old||_F <= tol ||new||_F``."""
    residual = float(np.linalg.norm(new - old))
    history.append(new, residual)
    return residual <= tol * np.linalg.norm(new)


def _check_iteration(tol: float, max_iter: int) -> None:
    if not tol > 0 or max_iter < 1:
        raise ADPError("need tol > 0 and max_iter >= 1")


def value_iteration(a: Any, b: Any, q: Any, r: Any, p0: Any = None, tol: float = 1e-13,
                    max_iter: int = 100_000) -> ADPResult:
    """Model-based HDP: ``P_{j+1} = Q + A'P_j A - A'P_j B (R + B'P_j B)^-1 B'P_j A``.

    From ``P_0 = 0`` (Lancaster & Rodman); no stabilising gain is needed. Converges
    linearly, at about the squared spectral radius of the optimal closed loop.

    Parameters
    ----------
    a, b : array_like
        ``A`` (n x n) and ``B`` (n x m).
    q, r : array_like
        State (PSD) and input (PD) weights; scalars and vectors become diagonals.
    p0 : array_like, optional
        Initial symmetric PSD ``P_0`` (default zero).
    tol : float
        Stop when ``||P_{j+1} - P_j||_F <= tol ||P_{j+1}||_F``.
    max_iter : int

    Returns
    -------
    ADPResult
    """
    a, b = _system(a, b)
    n, (q, r) = b.shape[0], cost_weights(q, r, *b.shape)
    _check_iteration(tol, max_iter)
    p = np.zeros((n, n)) if p0 is None else as_adp_matrix(p0, (n, n), "P0")
    history, converged, j = IterateHistory(), False, 0
    while not converged and j < max_iter:
        k = _greedy_gain(a, b, p, r)
        acl = a - b @ k
        p_new = q + k.T @ r @ k + acl.T @ p @ acl  # the Riccati map at the greedy gain
        p_new = 0.5 * (p_new + p_new.T)
        converged, p, j = _done(history, p_new, p, tol), p_new, j + 1
    return ADPResult(p, _greedy_gain(a, b, p, r), history, j, converged)


def policy_iteration(a: Any, b: Any, q: Any, r: Any, k0: Any = None, tol: float = 1e-13,
                     max_iter: int = 100) -> ADPResult:
    """Hewer's (1971) policy iteration: a Lyapunov solve per iteration, then the gain.

    ``P_j = (A - B K_j)' P_j (A - B K_j) + Q + K_j'R K_j`` (policy evaluation, by
    :func:`scipy.linalg.solve_discrete_lyapunov`), ``K_{j+1} = (R + B'P_j B)^-1 B'P_j A``
    (policy improvement). The iterates are monotone non-increasing, ``P_j >= P_{j+1}``,
    each ``K_j`` is stabilising, and the convergence is quadratic (Newton's method on the
    DARE).

    Parameters
    ----------
    a, b, q, r :
        As for :func:`value_iteration`.
    k0 : array_like, optional
        Stabilising initial gain (m x n); default zero (for a stable ``A``).
    tol, max_iter :
        Stop when ``||P_{j+1} - P_j||_F <= tol ||P_{j+1}||_F``.

    Raises
    ------
    ADPError
        If ``A - B K0`` has spectral radius >= 1, or an iterate stops being stabilising
        (numerical breakdown).
    """
    a, b = _system(a, b)
    (n, m), (q, r) = b.shape, cost_weights(q, r, *b.shape)
    _check_iteration(tol, max_iter)
    k = _gain(k0, m, n)
    history, converged, j, p = IterateHistory(), False, 0, np.zeros((n, n))
    while not converged and j < max_iter:
        rho = spectral_radius(a - b @ k)
        if rho >= 1:
            what = "K0" if j == 0 else f"K_{j}"
            raise ADPError(f"{what} is not stabilising: spectral radius of A - B K is "
                           f"{rho:.6g} >= 1; policy iteration needs a stabilising gain")
        acl = a - b @ k
        p_new = scipy.linalg.solve_discrete_lyapunov(acl.T, q + k.T @ r @ k)
        p_new = 0.5 * (p_new + p_new.T)
        converged = _done(history, p_new, p, tol)
        p, k, j = p_new, _greedy_gain(a, b, p_new, r), j + 1
    return ADPResult(p, k, history, j, converged)


def dhp(a: Any, b: Any, q: Any, r: Any, w0: Any = None, samples: int | None = None,
        x_scale: float = 1.0, seed: int | None = 0, tol: float = 1e-13,
        max_iter: int = 100_000) -> ADPResult:
    """Dual heuristic programming: a linear critic ``lambda(x) = W x`` of the costate.

    ``lambda = dV/dx = 2 P x``. Each iteration takes the greedy action of the current
    critic, ``2 R u + B' W (A x + B u) = 0``, i.e. ``u = -(2R + B'WB)^-1 B'W A x``, and
    fits ``W_{j+1}`` by least squares over ``samples`` states to the back-propagated
    costate targets ``2 Q x_k + A' W_j x_{k+1}`` (the ``du/dx`` terms vanish at the
    greedy action). Model-based: ``A`` enters through the costate back-propagation
    ``dx_{k+1}/dx_k``, ``B`` through the action. Equivalent to value iteration.

    Parameters
    ----------
    a, b, q, r :
        As for :func:`value_iteration`.
    w0 : array_like, optional
        Initial critic ``W_0`` (n x n); default zero.
    samples : int, optional
        Critic training states (default ``2 n``; at least ``n``).
    x_scale : float
        Standard deviation of the training states.
    seed : int, optional
    tol, max_iter :
        Stop when ``||W_{j+1} - W_j||_F <= tol ||W_{j+1}||_F``.

    Returns
    -------
    ADPResult
        ``p = W / 2`` (symmetrised); the history holds ``W``.
    """
    a, b = _system(a, b)
    n, (q, r) = b.shape[0], cost_weights(q, r, *b.shape)
    _check_iteration(tol, max_iter)
    w = np.zeros((n, n)) if w0 is None else as_adp_matrix(w0, (n, n), "W0")
    x = x_scale * np.random.default_rng(seed).standard_normal((2 * n if samples is None
                                                               else samples, n))
    history, converged, j = IterateHistory(), False, 0
    while not converged and j < max_iter:
        k = np.linalg.solve(2 * r + b.T @ w @ b, b.T @ w @ a)
        x_next = x @ (a - b @ k).T
        w_new = costate_critic(x, x_next, q, a, w)
        converged, w, j = _done(history, w_new, w, tol), w_new, j + 1
    p = 0.25 * (w + w.T)
    return ADPResult(p, _greedy_gain(a, b, p, r), history, j, converged)


def _transitions(step: StepFunction, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``x_{k+1} = step(x_k, u_k)`` row by row."""
    x_next = np.array([np.asarray(step(xk, uk), dtype=float).reshape(-1)
                       for xk, uk in zip(x, u, strict=True)])
    if x_next.shape != x.shape:
        raise ADPError(f"step returned states of shape {x_next.shape[1:]}, expected "
                       f"{x.shape[1:]}")
    return x_next


def _samples(samples_per_iteration: int | None, unknowns: int) -> int:
    count = 2 * unknowns if samples_per_iteration is None else int(samples_per_iteration)
    if count < 1:
        raise ADPError("samples_per_iteration must be >= 1")
    return count


def hdp_data(step: StepFunction, b: Any, q: Any, r: Any,
             samples_per_iteration: int | None = None, x_scale: float = 1.0,
             seed: int | None = 0, tol: float = 1e-12, max_iter: int = 100_000) -> ADPResult:
    """Data-based HDP: value iteration with a least-squares critic and actor.

    Iteration ``j`` draws states ``x_k``, applies the current policy ``u_k = -K_j x_k``
    and measures ``x_{k+1} = step(x_k, u_k)``. The critic ``P_{j+1}`` is the least-
    squares fit of ``x_k'P x_k = x_k'Q x_k + u_k'R u_k + x_{k+1}'P_j x_{k+1}`` in the
    quadratic basis; the actor ``K_{j+1}`` is the least-squares fit of
    ``K x_k = (R + B'P_{j+1}B)^-1 B'P_{j+1} (x_{k+1} - B u_k)``, where the drift
    ``A x_k = x_{k+1} - B u_k`` comes from the data. So ``A`` is never used; ``B`` is
    (for the greedy action, as in CT integral RL). No stabilising gain is needed.

    Parameters
    ----------
    step : callable
        ``step(x, u) -> x_next`` (:func:`plant_step`, :func:`linear_step`).
    b : array_like
        Input matrix ``B`` (n x m).
    q, r :
        Cost weights.
    samples_per_iteration : int, optional
        Transitions per iteration (default ``n (n + 1)``, twice the critic's unknowns).
    x_scale : float
        Standard deviation of the sampled states.
    seed : int, optional
    tol, max_iter :
        Stop when ``||P_{j+1} - P_j||_F <= tol ||P_{j+1}||_F``.

    Raises
    ------
    ADPError
        If the sampled states do not excite the quadratic basis (too few samples).
    """
    b = _input_matrix(b)
    (n, m), (q, r) = b.shape, cost_weights(q, r, *b.shape)
    _check_iteration(tol, max_iter)
    count = _samples(samples_per_iteration, n * (n + 1) // 2)
    p, k = np.zeros((n, n)), np.zeros((m, n))  # P_0 = 0 and its greedy gain
    rng = np.random.default_rng(seed)
    history, converged, j = IterateHistory(), False, 0
    while not converged and j < max_iter:
        x = x_scale * rng.standard_normal((count, n))
        u = -x @ k.T
        x_next = _transitions(step, x, u)
        target = _quad(x, q) + _quad(u, r) + _quad(x_next, p)
        p_new = symmetric_from_weights(least_squares(quadratic_basis(x), target, "HDP critic"),
                                       n)
        drift = x_next - u @ b.T  # rows (A x_k)'
        k = least_squares(x, drift @ p_new @ b @ np.linalg.inv(r + b.T @ p_new @ b),
                          "HDP actor").T
        converged, p, j = _done(history, p_new, p, tol), p_new, j + 1
    return ADPResult(p, k, history, j, converged, samples=count * j)


def _q_gain(h: np.ndarray, n: int) -> np.ndarray:
    """``K = H_uu^-1 H_ux``; refuses an ``H_uu`` that is not positive definite."""
    h_uu = h[n:, n:]
    if np.linalg.eigvalsh(h_uu).min() <= 0:
        raise ADPError("Q-function kernel H_uu is not positive definite (a non-stabilising "
                       "K0 for the policy scheme, or bad data)")
    return np.linalg.solve(h_uu, h[n:, :n])


def _rls_fit(phi: np.ndarray, target: np.ndarray, w0: np.ndarray,
             initial_covariance: float) -> np.ndarray:
    """RLS pass over one batch, warm-started at ``w0``; refuses unexcited directions."""
    rls = RecursiveLeastSquares(phi.shape[1], initial_covariance, w0=w0)
    for phi_k, y_k in zip(phi, target, strict=True):
        rls.update(phi_k, y_k)
    if np.linalg.eigvalsh(0.5 * (rls.p + rls.p.T)).max() > 0.1 * initial_covariance:
        raise ADPError("Q-learning RLS: some parameter directions were not excited (the "
                       "data are not persistently exciting): add probing noise")
    return rls.w


def q_learning(step: StepFunction, n: int, m: int, q: Any, r: Any, k0: Any = None,
               probing: float = 1.0, samples_per_iteration: int | None = None,
               max_iter: int = 100_000, seed: int | None = 0,
               method: Literal["batch", "rls"] = "batch",
               scheme: Literal["value", "policy"] = "value", x_scale: float = 1.0,
               tol: float = 1e-12, rls_covariance: float = 1e10) -> ADPResult:
    """Action-dependent HDP = Q-learning (Werbos; Bradtke, Ydstie & Barto 1994).

    ``Q(x, u) = z'H z`` with ``z = [x; u]`` in the quadratic basis of ``z``. Iteration
    ``j`` draws states ``x_k``, applies ``u_k = -K_j x_k + probing * e_k`` (``e_k`` standard
    normal: persistence of excitation) and measures ``x_{k+1} = step(x_k, u_k)``; with
    ``z_{k+1} = [x_{k+1}; -K_j x_{k+1}]`` (no probing in the next action) it solves

    * ``scheme="value"`` (greedy Q update, Al-Tamimi's ADHDP, no stabilising gain needed):
      ``z_k'H_{j+1} z_k = x_k'Q x_k + u_k'R u_k + z_{k+1}'H_j z_{k+1}``, from ``H_0 = 0``;
    * ``scheme="policy"`` (Bradtke et al.'s Q policy iteration, needs a stabilising K0):
      ``z_k'H_j z_k - z_{k+1}'H_j z_{k+1} = x_k'Q x_k + u_k'R u_k``;

    by batch least squares or RLS, then improves the policy, ``K = H_uu^-1 H_ux``. Only
    ``step`` is called: no model is used. Probing noise does not bias the fit.

    Parameters
    ----------
    step : callable
        ``step(x, u) -> x_next`` (:func:`plant_step`, :func:`linear_step`).
    n, m : int
        State and input dimensions.
    q, r :
        Cost weights.
    k0 : array_like, optional
        Initial gain (m x n), default zero. Must be stabilising for ``scheme="policy"``
        (it cannot be checked without a model).
    probing : float
        Standard deviation of the probing noise; 0 gives rank-deficient data.
    samples_per_iteration : int, optional
        Transitions per iteration (default twice the unknowns, ``(n + m)(n + m + 1)``).
    max_iter : int
    seed : int, optional
        Seeds states and probing noise (runs are deterministic under a seed).
    method : {"batch", "rls"}
        Batch least squares, or one RLS pass per iteration warm-started at ``H_j``.
    scheme : {"value", "policy"}
    x_scale : float
        Standard deviation of the sampled states.
    tol : float
        Stop when ``||H_{j+1} - H_j||_F <= tol ||H_{j+1}||_F``.
    rls_covariance : float
        Initial RLS covariance (``method="rls"``); the warm start biases each fit by about
        ``1 / rls_covariance`` relative to batch least squares.

    Returns
    -------
    ADPResult
        With ``h``; ``p = H_xx - H_xu H_uu^-1 H_ux`` (``min_u Q(x, u)``); the history
        holds ``H``.

    Raises
    ------
    ADPError
        Rank-deficient data (no or too little probing noise, too few samples), an
        ``H_uu`` that is not positive definite, bad shapes or weights.
    """
    if method not in ("batch", "rls") or scheme not in ("value", "policy"):
        raise ADPError(f"unknown method {method!r} or scheme {scheme!r}")
    q, r = cost_weights(q, r, n, m)
    _check_iteration(tol, max_iter)
    if probing < 0:
        raise ADPError("probing noise level must be >= 0")
    nz = n + m
    count = _samples(samples_per_iteration, nz * (nz + 1) // 2)
    k = _gain(k0, m, n)
    rng = np.random.default_rng(seed)
    h = np.zeros((nz, nz))
    history, converged, j = IterateHistory(), False, 0
    while not converged and j < max_iter:
        x = x_scale * rng.standard_normal((count, n))
        u = -x @ k.T + probing * rng.standard_normal((count, m))
        x_next = _transitions(step, x, u)
        z, z_next = np.hstack([x, u]), np.hstack([x_next, -x_next @ k.T])
        cost = _quad(x, q) + _quad(u, r)
        if scheme == "value":
            phi, target = quadratic_basis(z), cost + _quad(z_next, h)
        else:
            phi, target = quadratic_basis(z) - quadratic_basis(z_next), cost
        w = (least_squares(phi, target, "Q-learning") if method == "batch"
             else _rls_fit(phi, target, weights_from_symmetric(h), rls_covariance))
        h_new = symmetric_from_weights(w, nz)
        converged, h, j = _done(history, h_new, h, tol), h_new, j + 1
        k = _q_gain(h, n)
    p = h[:n, :n] - h[:n, n:] @ k
    return ADPResult(0.5 * (p + p.T), k, history, j, converged, h=h, samples=count * j)


def ad_dhp(step: StepFunction, n: int, m: int, q: Any, r: Any, probing: float = 1.0,
           samples_per_iteration: int | None = None, max_iter: int = 100_000,
           seed: int | None = 0, x_scale: float = 1.0, tol: float = 1e-12) -> ADPResult:
    """Action-dependent DHP (Werbos; Prokhorov & Wunsch): a critic of the gradients of
    the Q-function, ``lambda(z) = dQ/dz = W z`` with ``z = [x; u]`` (``W = 2H``).

    Iteration ``j`` draws states ``x_k`` and inputs ``u_k = -K_j x_k + probing * e_k``,
    measures ``x_{k+1} = step(x_k, u_k)`` and fits ``W_{j+1}`` by least squares to the
    back-propagated gradients
    ``dQ/dz_k = 2 diag(Q, R) z_k + [A B]' (W_j z_{k+1})_x``, ``z_{k+1} = [x_{k+1};
    -K_j x_{k+1}]`` (the term through ``du_{k+1}/dx_{k+1}`` vanishes at the greedy action,
    where ``dQ/du = 0``); the policy is ``K = W_uu^-1 W_ux``. The back-propagation needs
    the plant's Jacobian ``dx_{k+1}/dz_k = [A B]``: as in Werbos' scheme it comes from a
    model fitted to the same transitions (here by least squares, exact for a linear
    plant), never from the true ``A``, ``B``. From ``W_0 = 0`` it is value iteration on the
    Q-function, like :func:`q_learning`'s value scheme, with ``n + m`` targets per
    transition instead of one.

    Parameters
    ----------
    step : callable
        ``step(x, u) -> x_next`` (:func:`plant_step`, :func:`linear_step`).
    n, m : int
        State and input dimensions.
    q, r :
        Cost weights.
    probing : float
        Standard deviation of the probing noise (> 0: the model fit needs it).
    samples_per_iteration : int, optional
        Transitions per iteration (default ``2 (n + m)``).
    max_iter : int
    seed : int, optional
    x_scale : float
        Standard deviation of the sampled states.
    tol : float
        Stop when ``||W_{j+1} - W_j||_F <= tol ||W_{j+1}||_F``.

    Returns
    -------
    ADPResult
        ``h = W / 2`` (symmetrised), ``p = min_u`` of it, the greedy ``k``; the history
        holds ``W``.

    Raises
    ------
    ADPError
        Rank-deficient data (no probing, too few samples), an ``H_uu`` that is not
        positive definite, bad shapes or weights.
    """
    q, r = cost_weights(q, r, n, m)
    _check_iteration(tol, max_iter)
    if probing <= 0:
        raise ADPError("AD-DHP needs probing noise > 0 (the model fit and the critic's "
                       "u-gradient need inputs independent of the state)")
    nz = n + m
    count = _samples(samples_per_iteration, nz)
    weights = scipy.linalg.block_diag(q, r)
    rng = np.random.default_rng(seed)
    w, k = np.zeros((nz, nz)), np.zeros((m, n))
    history, converged, j = IterateHistory(), False, 0
    while not converged and j < max_iter:
        x = x_scale * rng.standard_normal((count, n))
        u = -x @ k.T + probing * rng.standard_normal((count, m))
        x_next = _transitions(step, x, u)
        z, z_next = np.hstack([x, u]), np.hstack([x_next, -x_next @ k.T])
        jacobian = least_squares(z, x_next, "AD-DHP model").T  # [A B], n x (n + m)
        target = 2 * z @ weights + (z_next @ w.T)[:, :n] @ jacobian
        w_new = least_squares(z, target, "AD-DHP critic").T
        converged, w, j = _done(history, w_new, w, tol), w_new, j + 1
        k = _q_gain(0.5 * w, n)
    h = 0.25 * (w + w.T)
    p = h[:n, :n] - h[:n, n:] @ k
    return ADPResult(0.5 * (p + p.T), k, history, j, converged, h=h, samples=count * j)
