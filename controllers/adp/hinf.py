"""Discrete-time H-infinity control as a zero-sum game (SPEC §4; Al-Tamimi, Lewis & Abu-Khalaf).

Plant ``x+ = A x + B u + E w``, game cost ``sum x'Qx + u'Ru - gamma^2 w'w``; the control
``u = -K x`` minimises, the disturbance ``w = -L x`` maximises. With ``z = [x; u; w]`` the
game Q-function of a value ``x'Px`` is ``z'Hz``,
``H(P) = diag(Q, R, -gamma^2 I) + [A B E]' P [A B E]``, and the saddle point of ``H`` (min
over ``u``, max over ``w``) gives the game Riccati update
``P+ = H_xx - H_xa H_aa^-1 H_ax`` (``a = [u; w]``) and the gains ``[K; L] = H_aa^-1 H_ax``.
The saddle point exists while ``H_ww`` (``E'PE - gamma^2 I``) is negative definite.

* :func:`game_value_iteration` -- game HDP from ``P0 = 0`` with the model (A, B, E).
* :func:`game_policy_iteration` -- the same game by policy iteration from a stabilising
  pair (a Lyapunov solve per step).
* :func:`game_dhp` -- game DHP: a costate critic ``lambda = W x`` instead of the value.
* :func:`minimum_gamma` -- bisection on whether the value iteration succeeds.
* :func:`hinf_q_learning` -- the model-free version: ``H`` itself is fitted by least squares
  on a quadratic basis of ``z`` from measured transitions with both players probing.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.linalg

from plantlab.controllers.adp.basis import (
    ADPError,
    IterateHistory,
    bisect_gamma,
    cost_weights,
    costate_critic,
    least_squares,
    quadratic_basis,
    spectral_radius,
    symmetric_from_weights,
    symmetrise,
)
from plantlab.controllers.base import as_matrix


@dataclasses.dataclass
class GameResult:
    """Outcome of an H-infinity game iteration.

    Attributes
    ----------
    p : numpy.ndarray
        Final value kernel ``P`` (n x n).
    k : numpy.ndarray
        Control gain (m x n), ``u = -K x``.
    l : numpy.ndarray
        Worst-case disturbance gain (q x n), ``w = -L x``.
    history : IterateHistory
        ``P`` after every update, its residual (see each function) and the update index.
    converged : bool
        Whether the relative change of ``P`` fell below the tolerance.
    h : numpy.ndarray, optional
        Learned Q-function kernel ``H`` (n + m + q square), Q-learning only.
    """

    p: np.ndarray
    k: np.ndarray
    l: np.ndarray
    history: IterateHistory
    converged: bool
    h: np.ndarray | None = None


def _weights(q: Any, r: Any, n: int, m: int, nw: int, gamma: float
             ) -> tuple[np.ndarray, np.ndarray]:
    """Validated ``Q`` and the indefinite input weight ``diag(R, -gamma^2 I)``."""
    q, r = cost_weights(q, r, n, m)
    if not (np.isfinite(gamma) and gamma > 0):
        raise ADPError(f"gamma must be a positive number, got {gamma}")
    rbar = np.zeros((m + nw, m + nw))
    rbar[:m, :m], rbar[m:, m:] = r, -gamma**2 * np.eye(nw)
    return q, rbar


def _game(a: Any, b: Any, e: Any, q: Any, r: Any, gamma: float) -> tuple[np.ndarray, ...]:
    """Validated ``(A, [B E], Q, diag(R, -gamma^2 I))`` and ``m``."""
    a = np.atleast_2d(np.asarray(a, dtype=float))
    n = a.shape[0]
    b = np.asarray(b, dtype=float).reshape(n, -1)
    e = np.asarray(e, dtype=float).reshape(n, -1)
    g = as_matrix(np.hstack([b, e]), (n, b.shape[1] + e.shape[1]), "[B E]")
    q, rbar = _weights(q, r, n, b.shape[1], e.shape[1], gamma)
    return as_matrix(a, (n, n), "A"), g, q, rbar, b.shape[1]


def saddle(h: np.ndarray, n: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Saddle point of ``z'Hz`` over ``u`` (min) and ``w`` (max), ``z = [x; u; w]``.

    Parameters
    ----------
    h : numpy.ndarray
        Symmetric kernel, blocks ordered ``x`` (n), ``u`` (m), ``w`` (rest).
    n, m : int
        State and control dimensions.

    Returns
    -------
    p, k, l : numpy.ndarray
        Value kernel ``H_xx - H_xa H_aa^-1 H_ax`` and gains with ``u = -K x``, ``w = -L x``.

    Raises
    ------
    ADPError
        If ``H_ww`` is not negative definite (``gamma^2 I - E'PE`` not positive definite:
        gamma below the achievable attenuation, or a diverging iteration) or the control
        block ``H_uu - H_uw H_ww^-1 H_wu`` is not positive definite.
    """
    h_ww = h[n + m:, n + m:]
    if np.linalg.eigvalsh(-h_ww)[0] <= 0:
        raise ADPError("no saddle point: gamma^2 I - E'PE (-H_ww) is not positive definite; "
                       "gamma is below the achievable attenuation level (see minimum_gamma)")
    h_uw = h[n:n + m, n + m:]
    if np.linalg.eigvalsh(h[n:n + m, n:n + m] - h_uw @ np.linalg.solve(h_ww, h_uw.T))[0] <= 0:
        raise ADPError("no saddle point: the control block of H is not positive definite")
    gains = np.linalg.solve(h[n:, n:], h[n:, :n])
    return symmetrise(h[:n, :n] - h[:n, n:] @ gains), gains[:m], gains[m:]


def game_kernel(a: np.ndarray, g: np.ndarray, q: np.ndarray, rbar: np.ndarray,
                p: np.ndarray) -> np.ndarray:
    """``H(P) = diag(Q, Rbar) + [A G]' P [A G]`` with ``G = [B E]``, ``Rbar = diag(R, -g^2 I)``."""
    ag = np.hstack([a, g])
    return symmetrise(scipy.linalg.block_diag(q, rbar) + ag.T @ p @ ag)


def _relative_change(p_new: np.ndarray, p_old: np.ndarray) -> float:
    return float(np.linalg.norm(p_new - p_old) / max(np.linalg.norm(p_new), 1e-300))


def game_value_iteration(a: Any, b: Any, e: Any, q: Any, r: Any, gamma: float,
                         p0: Any = None, tol: float = 1e-12,
                         max_iter: int = 100_000) -> GameResult:
    """Model-based DT game HDP: ``P_{j+1}`` = saddle value of ``H(P_j)``, from ``P0 = 0``.

    This is iteration on the game Riccati equation (Stoorvogel; Basar), with no stabilising
    initial policy needed. Its fixed point equals ``scipy.linalg.solve_discrete_are(A, [B E],
    Q, diag(R, -gamma^2 I))``.

    Parameters
    ----------
    a, b, e : array_like
        ``A`` (n x n), ``B`` (n x m), ``E`` (n x q).
    q, r : array_like
        State and control weights.
    gamma : float
        Prescribed L2 gain.
    p0 : array_like, optional
        Initial kernel (default zero).
    tol : float
        Stop when ``||P_{j+1} - P_j||_F <= tol ||P_{j+1}||_F``.
    max_iter : int
        Most iterations.

    Returns
    -------
    GameResult
        ``history`` holds ``P_j`` with the relative change as residual.

    Raises
    ------
    ADPError
        If gamma is below the achievable bound (no saddle point during the iteration), the
        iteration does not converge in ``max_iter``, or the limit is not stabilising.
    """
    a, g, q, rbar, m = _game(a, b, e, q, r, gamma)
    n = a.shape[0]
    p = np.zeros((n, n)) if p0 is None else symmetrise(as_matrix(p0, (n, n), "P0"))
    history = IterateHistory()
    for j in range(max_iter):
        try:
            p_new = saddle(game_kernel(a, g, q, rbar, p), n, m)[0]
        except ADPError as err:
            raise ADPError(f"gamma = {gamma:.6g}: game value iteration {j + 1}: {err}") from err
        change = _relative_change(p_new, p)
        history.append(p_new, change, j + 1)
        p = p_new
        if change <= tol:
            break
    else:
        raise ADPError(f"gamma = {gamma:.6g}: game value iteration did not converge in "
                       f"{max_iter} iterations (gamma at or below the achievable bound?)")
    _, k, l = saddle(game_kernel(a, g, q, rbar, p), n, m)
    if max(spectral_radius(a - g @ np.vstack([k, l])), spectral_radius(a - g[:, :m] @ k)) >= 1:
        raise ADPError(f"gamma = {gamma:.6g}: the game value iteration's limit is not "
                       "stabilising")
    return GameResult(p, k, l, history, True)


def game_policy_iteration(a: Any, b: Any, e: Any, q: Any, r: Any, gamma: float,
                          k0: Any = None, l0: Any = None, tol: float = 1e-13,
                          max_iter: int = 100) -> GameResult:
    """Model-based DT game policy iteration (Al-Tamimi, Lewis & Abu-Khalaf) from a
    stabilising pair: a Lyapunov solve per iteration, then both players' gains.

    Evaluation: ``P_j = A_j' P_j A_j + Q + K_j'R K_j - gamma^2 L_j'L_j`` with
    ``A_j = A - B K_j - E L_j`` (:func:`scipy.linalg.solve_discrete_lyapunov`);
    improvement: ``[K_{j+1}; L_{j+1}]``, the saddle-point gains of ``H(P_j)``
    (:func:`saddle`). Unlike :func:`game_value_iteration` (from ``P0 = 0``, no stabilising
    policy) it needs ``A - B K0 - E L0`` stable, and converges in a few iterations.

    Parameters
    ----------
    a, b, e, q, r, gamma :
        As for :func:`game_value_iteration`.
    k0, l0 : array_like, optional
        Initial gains (m x n, q x n), ``u = -K x``, ``w = -L x``; default zero.
    tol, max_iter :
        Stop when ``||P_{j+1} - P_j||_F <= tol ||P_{j+1}||_F``.

    Raises
    ------
    ADPError
        If a pair is not stabilising (``A - B K - E L`` has spectral radius >= 1), a
        kernel has no saddle point (gamma below the achievable level), or the iteration
        does not converge in ``max_iter``.
    """
    a, g, q, rbar, m = _game(a, b, e, q, r, gamma)
    n, nw = a.shape[0], g.shape[1] - m
    gains = np.vstack([np.zeros((m, n)) if k0 is None else as_matrix(k0, (m, n), "K0"),
                       np.zeros((nw, n)) if l0 is None else as_matrix(l0, (nw, n), "L0")])
    p, history = np.zeros((n, n)), IterateHistory()
    for j in range(max_iter):
        closed = a - g @ gains
        rho = spectral_radius(closed)
        if rho >= 1:
            why = ("game policy iteration needs a stabilising pair" if j == 0 else
                   "an improved pair destabilises when gamma is below the achievable level "
                   "(see minimum_gamma)")
            raise ADPError(f"gamma = {gamma:.6g}: {'(K0, L0)' if j == 0 else f'(K_{j}, L_{j})'} "
                           f"is not stabilising: spectral radius of A - B K - E L is "
                           f"{rho:.6g} >= 1; {why}")
        p_new = symmetrise(scipy.linalg.solve_discrete_lyapunov(
            closed.T, q + gains.T @ rbar @ gains))
        change = _relative_change(p_new, p)
        history.append(p_new, change, j + 1)
        try:
            _, k, l = saddle(game_kernel(a, g, q, rbar, p_new), n, m)
        except ADPError as err:
            raise ADPError(f"gamma = {gamma:.6g}: game policy iteration {j + 1}: {err}") from err
        p, gains = p_new, np.vstack([k, l])
        if change <= tol:
            return GameResult(p, k, l, history, True)
    raise ADPError(f"gamma = {gamma:.6g}: game policy iteration did not converge in "
                   f"{max_iter} iterations")


def game_dhp(a: Any, b: Any, e: Any, q: Any, r: Any, gamma: float, samples: int | None = None,
             x_scale: float = 1.0, seed: int | None = 0, tol: float = 1e-12,
             max_iter: int = 100_000) -> GameResult:
    """DT game DHP: a linear costate critic ``lambda(x) = W x`` (``W = 2P``) for the game.

    Each iteration takes both players' saddle-point actions of the current critic,
    ``[K; L]`` from ``H(W/2)`` (:func:`saddle`), and fits ``W_{j+1}`` by least squares
    over ``samples`` states to the back-propagated costates
    ``2 Q x_k + A' W_j x_{k+1}``, ``x_{k+1} = (A - B K - E L) x_k`` (the terms through
    ``du/dx`` and ``dw/dx`` vanish at the saddle point, where ``dQ/du = dQ/dw = 0``).
    Model-based (``A`` back-propagates the costate, ``B``, ``E`` give the actions); from
    ``W0 = 0``, equivalent to :func:`game_value_iteration`.

    Parameters
    ----------
    a, b, e, q, r, gamma :
        As for :func:`game_value_iteration`.
    samples : int, optional
        Critic training states (default ``2 n``; at least ``n``).
    x_scale : float
        Standard deviation of the training states.
    seed : int, optional
    tol, max_iter :
        Stop when ``||W_{j+1} - W_j||_F <= tol ||W_{j+1}||_F``.

    Returns
    -------
    GameResult
        ``p = W / 2``; ``history`` holds ``W_j``.
    """
    a, g, q, rbar, m = _game(a, b, e, q, r, gamma)
    n = a.shape[0]
    x = x_scale * np.random.default_rng(seed).standard_normal(
        (2 * n if samples is None else int(samples), n))
    w, history = np.zeros((n, n)), IterateHistory()
    for j in range(max_iter):
        try:
            _, k, l = saddle(game_kernel(a, g, q, rbar, 0.5 * w), n, m)
        except ADPError as err:
            raise ADPError(f"gamma = {gamma:.6g}: game DHP iteration {j + 1}: {err}") from err
        x_next = x @ (a - g @ np.vstack([k, l])).T
        w_new = costate_critic(x, x_next, q, a, w, "game DHP critic")
        change = _relative_change(w_new, w)
        history.append(w_new, change, j + 1)
        w = w_new
        if change <= tol:
            p = symmetrise(0.5 * w)
            _, k, l = saddle(game_kernel(a, g, q, rbar, p), n, m)
            return GameResult(p, k, l, history, True)
    raise ADPError(f"gamma = {gamma:.6g}: game DHP did not converge in {max_iter} iterations")


def minimum_gamma(a: Any, b: Any, e: Any, q: Any, r: Any, rtol: float = 1e-4,
                  gamma_max: float = 1e6, max_iter: int = 20_000) -> float:
    """Smallest gamma for which :func:`game_value_iteration` succeeds, by bisection.

    Parameters
    ----------
    a, b, e, q, r : array_like
        As for :func:`game_value_iteration`.
    rtol : float
        Relative width of the final bracket.
    gamma_max : float
        Give up above this.
    max_iter : int
        Iterations allowed per trial; near the bound convergence slows, so a trial that
        does not converge counts as infeasible (the estimate errs upwards by ``rtol``).

    Returns
    -------
    float
        The upper end of the final bracket (a feasible gamma).

    Raises
    ------
    ADPError
        If no gamma up to ``gamma_max`` is feasible (e.g. ``(A, B)`` not stabilisable).
    """
    def feasible(gamma: float) -> bool:
        try:
            game_value_iteration(a, b, e, q, r, gamma, tol=1e-10, max_iter=max_iter)
        except ADPError:
            return False
        return True

    return bisect_gamma(feasible, rtol, gamma_max)


def hinf_q_learning(step: Callable[[np.ndarray, np.ndarray], np.ndarray], x0: Any, m: int,
                    nw: int, q: Any, r: Any, gamma: float,
                    probing: float | tuple[float, float] = 0.1,
                    samples_per_update: int | None = None, max_updates: int = 5000,
                    tol: float = 1e-10, seed: int | None = None) -> GameResult:
    """Al-Tamimi's model-free H-infinity Q-learning (action-dependent game HDP).

    Along one trajectory, update ``i`` applies ``u = -K_i x + n_u``, ``w = -L_i x + n_w``
    (both players probe) and fits ``H_{i+1}`` by least squares on the quadratic basis of
    ``z = [x; u; w]``:
    ``z_k'H_{i+1}z_k = x_k'Qx_k + u_k'Ru_k - gamma^2 w_k'w_k + x_{k+1}'P_i x_{k+1}``,
    where ``P_i`` and the gains are the saddle point of ``H_i`` (:func:`saddle`; ``P_0 = 0``,
    ``K_0 = L_0 = 0``). ``A``, ``B`` and ``E`` are never used.

    Parameters
    ----------
    step : callable
        ``step(u, w) -> x_next``: apply ``u`` and ``w`` for one sample, return the measured
        state (e.g. ``lambda u, w: plant.step(u, w)[0]`` for a discrete
        :class:`plants.linear.LinearPlant`).
    x0 : array_like
        The plant's current state (n,).
    m, nw : int
        Control and disturbance dimensions.
    q, r : array_like
        State and control weights.
    gamma : float
        Prescribed L2 gain.
    probing : float or (float, float)
        Standard deviations of the probing noise on ``u`` and ``w``; one value sets both.
    samples_per_update : int, optional
        Transitions per least-squares fit (default twice the ``(n+m+q)(n+m+q+1)/2``
        unknowns).
    max_updates : int
        Most updates.
    tol : float
        Stop when ``||P_{i+1} - P_i||_F <= tol ||P_{i+1}||_F``.
    seed : int, optional
        Seed of the probing noise.

    Returns
    -------
    GameResult
        With the learned ``h``; ``history`` holds ``P_i`` and the RMS fit residual.

    Raises
    ------
    ADPError
        Rank-deficient data (no probing), or no saddle point in a learned ``H`` (gamma too
        small). Below the achievable gamma the learned worst-case disturbance usually
        destabilises the loop first, the state grows until the probing no longer excites
        the regression, and the refusal comes as rank deficiency (the message says so).
    """
    x = np.asarray(x0, dtype=float).reshape(-1)
    n = x.size
    nz = n + m + nw
    q, rbar = _weights(q, r, n, m, nw, gamma)
    std_u, std_w = np.broadcast_to(np.asarray(probing, dtype=float), (2,))
    samples = nz * (nz + 1) if samples_per_update is None else samples_per_update
    cost = scipy.linalg.block_diag(q, rbar)
    rng = np.random.default_rng(seed)
    p, k, l = np.zeros((n, n)), np.zeros((m, n)), np.zeros((nw, n))
    history = IterateHistory()
    converged = False
    z, x_next = np.empty((samples, nz)), np.empty((samples, n))
    for i in range(max_updates):
        for s in range(samples):
            u = -k @ x + std_u * rng.standard_normal(m)
            w = -l @ x + std_w * rng.standard_normal(nw)
            z[s] = np.concatenate([x, u, w])
            x = np.asarray(step(u, w), dtype=float).reshape(n)
            x_next[s] = x
        target = (np.einsum("ki,ij,kj->k", z, cost, z)
                  + np.einsum("ki,ij,kj->k", x_next, p, x_next))
        phi = quadratic_basis(z)
        try:
            weights = least_squares(phi, target, what=f"H-inf Q-learning update {i + 1}")
        except ADPError as err:
            raise ADPError(f"{err} (state norm now {np.linalg.norm(x):.3g}; if it has grown, "
                           "the learned worst-case disturbance destabilises the loop: gamma "
                           "is probably below the achievable bound, see minimum_gamma)"
                           ) from err
        h = symmetric_from_weights(weights, nz)
        try:
            p_new, k, l = saddle(h, n, m)
        except ADPError as err:
            raise ADPError(f"gamma = {gamma:.6g}: H-inf Q-learning update {i + 1}: {err}"
                           ) from err
        history.append(p_new, float(np.sqrt(np.mean((phi @ weights - target) ** 2))), i + 1)
        converged = _relative_change(p_new, p) <= tol
        p = p_new
        if converged:
            break
    return GameResult(p, k, l, history, converged, h)
