"""Continuous-time LQR by ADP (SPEC §4): Kleinman's policy iteration, CT HDP, integral RL.

Plant ``x' = A x + B u``, cost ``integral_0^inf (x'Qx + u'Ru) dt``, policy ``u = -K x``.
The optimum solves the CARE ``A'P + PA - P B R^-1 B'P + Q = 0`` with ``K = R^-1 B'P``.

* :func:`kleinman` -- policy iteration (Kleinman 1968): Newton's method on the CARE, one
  Lyapunov equation per step; needs a stabilising ``K0``; needs ``A``.
* :func:`ct_hdp_model` -- the model-based CT HDP (value iteration) of Vrabie: the value of
  following ``K_k`` for ``T`` seconds and then ``P_k``; no stabilising ``K0`` needed.
* :func:`integral_rl` -- the same iteration from data (Vrabie's integral reinforcement
  learning): one trajectory of the plant, the cost integral measured over intervals ``T``,
  least squares for ``P_{k+1}``; ``A`` is never used, ``B`` only in ``K = R^-1 B'P``.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol

import numpy as np
import scipy.linalg

from plantlab.controllers.adp.basis import (
    ADPError,
    IterateHistory,
    cost_weights,
    least_squares,
    quadratic_basis,
    symmetric_from_weights,
    symmetrise,
)
from plantlab.controllers.base import as_matrix


@dataclasses.dataclass
class ContinuousADPResult:
    """Outcome of a continuous-time ADP run.

    Attributes
    ----------
    p : numpy.ndarray
        Final value kernel ``P`` (``V(x) = x'Px``).
    gain : numpy.ndarray
        Policy gain ``K = R^-1 B'P`` of the final ``P`` (``u = -K x``).
    history : IterateHistory
        ``P`` after every update with its residual (see each function) and time.
    converged : bool
        Whether the relative change of ``P`` fell below the tolerance.
    """

    p: np.ndarray
    gain: np.ndarray
    history: IterateHistory
    converged: bool


class Simulator(Protocol):
    """One stretch of the real plant under ``u = -gain x`` with a running cost integrator.

    Called as ``simulate(x0, gain, duration, sample_dt, q, r)``; returns ``states`` of shape
    ``(N + 1, n)`` sampled every ``sample_dt`` from ``x0`` (``N = duration / sample_dt``) and
    ``cost`` of shape ``(N + 1,)``: the reading of the integrator
    ``c' = x'Qx + u'Ru``, ``c = 0`` at ``x0``, at the same instants. The integrator runs in
    continuous time beside the plant (Vrabie's augmented cost state), so the learner sees
    only these samples, never the plant's matrices.
    """

    def __call__(self, x0: np.ndarray, gain: np.ndarray, duration: float, sample_dt: float,
                 q: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


def _lq(a: Any, b: Any, q: Any, r: Any) -> tuple[np.ndarray, ...]:
    """Validated ``(A, B, Q, R)``; a 1-d ``B`` is one input column."""
    a = np.atleast_2d(np.asarray(a, dtype=float))
    n = a.shape[0]
    b = np.asarray(b, dtype=float).reshape(n, -1)
    q, r = cost_weights(q, r, n, b.shape[1])
    return as_matrix(a, (n, n), "A"), as_matrix(b, b.shape, "B"), q, r


def _hurwitz(a: np.ndarray) -> bool:
    return bool(np.max(np.linalg.eigvals(a).real) < 0)


def care_residual(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray,
                  p: np.ndarray) -> float:
    """Frobenius norm of ``A'P + PA - P B R^-1 B'P + Q`` (zero at the CARE solution)."""
    pb = p @ b
    return float(np.linalg.norm(a.T @ p + p @ a - pb @ np.linalg.solve(r, pb.T) + q))


def interval_value(a_cl: np.ndarray, m: np.ndarray, t: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``e^{A t}`` and ``integral_0^t e^{A's} M e^{As} ds`` (Van Loan's block exponential).

    Parameters
    ----------
    a_cl : numpy.ndarray
        Closed-loop matrix ``A`` (n x n).
    m : numpy.ndarray
        Running-cost kernel ``M`` (n x n).
    t : float
        Interval length.

    Returns
    -------
    phi, w : numpy.ndarray
        Transition matrix and cost kernel: over ``[0, t]`` from ``x0`` the state ends at
        ``phi x0`` and ``integral x'Mx = x0' w x0``.
    """
    n = a_cl.shape[0]
    block = np.zeros((2 * n, 2 * n))
    block[:n, :n], block[:n, n:], block[n:, n:] = -a_cl.T, m, a_cl
    e = scipy.linalg.expm(block * t)
    phi = e[n:, n:]
    return phi, symmetrise(phi.T @ e[:n, n:])


def _converged(p_new: np.ndarray, p_old: np.ndarray, tol: float | None) -> bool:
    return tol is not None and np.linalg.norm(p_new - p_old) <= tol * np.linalg.norm(p_new)


def kleinman(a: Any, b: Any, q: Any, r: Any, k0: Any, tol: float = 1e-12,
             max_iter: int = 50) -> ContinuousADPResult:
    """Kleinman's policy iteration: Newton's method on the CARE.

    Policy evaluation ``A_k'P_k + P_k A_k + Q + K_k'RK_k = 0`` (``A_k = A - B K_k``, one
    Lyapunov equation), improvement ``K_{k+1} = R^-1 B'P_k``. From a stabilising ``K0``
    every ``K_k`` stabilises and ``P_0 >= P_1 >= ... -> P*`` quadratically.

    Parameters
    ----------
    a, b, q, r : array_like
        ``A`` (n x n), ``B`` (n x m), ``Q`` (n x n), ``R`` (m x m, positive definite).
    k0 : array_like
        Initial gain (m x n); ``A - B K0`` must be Hurwitz.
    tol : float
        Stop when ``||P_k - P_{k-1}||_F <= tol ||P_k||_F``.
    max_iter : int
        Most policy evaluations.

    Returns
    -------
    ContinuousADPResult
        ``history`` holds ``P_k`` (the value of ``K_k``, ``P_0`` that of ``K0``), the CARE
        residual of each and ``k`` as time.

    Raises
    ------
    ADPError
        If ``A - B K0`` is not Hurwitz (the value of ``K0`` is infinite).
    """
    a, b, q, r = _lq(a, b, q, r)
    k = as_matrix(k0, (b.shape[1], a.shape[0]), "K0")
    history = IterateHistory()
    for i in range(max_iter):
        a_k = a - b @ k
        if not _hurwitz(a_k):
            raise ADPError("Kleinman iteration needs a stabilising K0: A - B K0 has "
                           f"eigenvalues with real part >= 0 (max "
                           f"{np.max(np.linalg.eigvals(a_k).real):.4g})" if i == 0 else
                           f"Kleinman iterate {i} lost stability (ill-conditioned problem)")
        p = symmetrise(scipy.linalg.solve_continuous_lyapunov(a_k.T, -(q + k.T @ r @ k)))
        k = np.linalg.solve(r, b.T @ p)
        history.append(p, care_residual(a, b, q, r, p), i)
        if i > 0 and _converged(p, history.iterates[-2], tol):
            return ContinuousADPResult(p, k, history, True)
    return ContinuousADPResult(p, k, history, False)


def ct_hdp_model(a: Any, b: Any, q: Any, r: Any, T: float, p0: Any = None,
                 iterations: int = 500, tol: float | None = None) -> ContinuousADPResult:
    """Model-based CT HDP (Vrabie): value iteration with a fixed policy over ``T`` seconds.

    ``P_{k+1} = integral_0^T e^{A_k's} (Q + K_k'RK_k) e^{A_k s} ds + e^{A_k'T} P_k e^{A_k T}``
    with ``K_k = R^-1 B'P_k`` and ``A_k = A - B K_k``, the integral computed exactly
    (:func:`interval_value`). The terminal term ``P_k`` lets the iteration start from an
    arbitrary ``P0`` (default 0, i.e. ``K0 = 0``); no stabilising gain is needed.

    Parameters
    ----------
    a, b, q, r : array_like
        System and weights as in :func:`kleinman`.
    T : float
        Interval between policy updates (s).
    p0 : array_like, optional
        Initial kernel (default zero).
    iterations : int
        Most updates.
    tol : float, optional
        Stop early when ``||P_{k+1} - P_k||_F <= tol ||P_{k+1}||_F``.

    Returns
    -------
    ContinuousADPResult
        ``history`` holds ``P_1, P_2, ...``, their CARE residuals, times ``k T``.

    Raises
    ------
    ADPError
        If ``T <= 0`` or the iterates blow up (``T`` too long for this system).
    """
    a, b, q, r = _lq(a, b, q, r)
    n = a.shape[0]
    if not T > 0:
        raise ADPError("CT HDP needs an update interval T > 0")
    p = np.zeros((n, n)) if p0 is None else symmetrise(as_matrix(p0, (n, n), "P0"))
    history = IterateHistory()
    converged = False
    for i in range(iterations):
        k = np.linalg.solve(r, b.T @ p)
        phi, w = interval_value(a - b @ k, q + k.T @ r @ k, T)
        p_new = symmetrise(w + phi.T @ p @ phi)
        if not np.all(np.isfinite(p_new)):
            raise ADPError(f"CT HDP diverged at update {i + 1}; shorten T")
        history.append(p_new, care_residual(a, b, q, r, p_new), (i + 1) * T)
        converged, p = _converged(p_new, p, tol), p_new
        if converged:
            break
    return ContinuousADPResult(p, np.linalg.solve(r, b.T @ p), history, converged)


def linear_simulator(a: Any, b: Any) -> Simulator:
    """A :class:`Simulator` for the continuous plant ``x' = A x + B u``, exact.

    Under ``u = -K x`` the state and the cost integrator over each ``sample_dt`` follow from
    :func:`interval_value` (no discretisation error), so the learner's data are exact.
    """
    a = np.atleast_2d(np.asarray(a, dtype=float))
    b = np.asarray(b, dtype=float).reshape(a.shape[0], -1)

    def simulate(x0: np.ndarray, gain: np.ndarray, duration: float, sample_dt: float,
                 q: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        phi, w = interval_value(a - b @ gain, q + gain.T @ r @ gain, sample_dt)
        states = np.empty((round(duration / sample_dt) + 1, a.shape[0]))
        states[0] = x0
        for i in range(1, states.shape[0]):
            states[i] = phi @ states[i - 1]
        increments = np.einsum("ki,ij,kj->k", states[:-1], w, states[:-1])
        return states, np.concatenate([[0.0], np.cumsum(increments)])

    return simulate


def integral_rl(simulate: Simulator, b: Any, q: Any, r: Any, x0: Any, T: float = 0.1,
                sample_dt: float = 0.1, segments_per_update: int = 15, updates: int = 40,
                p0: Any = None, probing: float = 0.0, seed: int | None = None,
                tol: float | None = None) -> ContinuousADPResult:
    """Vrabie's CT HDP from data (integral reinforcement learning) along one trajectory.

    Update ``k`` runs the plant under ``u = -K_k x``, ``K_k = R^-1 B'P_k``, for
    ``segments_per_update`` intervals of ``T`` and solves, by least squares over those
    segments (at least ``n (n + 1) / 2``),
    ``x(t)'P_{k+1}x(t) = integral_t^{t+T} (x'Qx + u'Ru) + x(t+T)'P_k x(t+T)``.
    The integral is the difference of the cost integrator's readings (see
    :class:`Simulator`); ``A`` is never used, ``B`` only in the gain. With exact data the
    iterates equal :func:`ct_hdp_model`'s.

    Parameters
    ----------
    simulate : Simulator
        The plant with its cost integrator (e.g. :func:`linear_simulator`).
    b : array_like
        Input matrix (n x m), used only for ``K = R^-1 B'P``.
    q, r : array_like
        Cost weights, passed to the integrator and (``R``) the gain.
    x0 : array_like
        Initial state (n,).
    T : float
        Segment length (s), a multiple of ``sample_dt``.
    sample_dt : float
        State sample period (s).
    segments_per_update : int
        Segments per least-squares problem; one update lasts ``segments_per_update T``.
    updates : int
        Most policy updates (the SPEC run: 40 updates of 15 x 0.1 s = 60 s).
    p0 : array_like, optional
        Initial kernel (default zero, i.e. ``K0 = 0``).
    probing : float
        Standard deviation of a random kick added to the state at the start of every
        update (an impulsive disturbance re-exciting the plant once its state has decayed;
        it acts between updates, so each update's segments are clean). 0 disables it.
    seed : int, optional
        Seed of the kicks.
    tol : float, optional
        Stop early when ``||P_{k+1} - P_k||_F <= tol ||P_{k+1}||_F``.

    Returns
    -------
    ContinuousADPResult
        ``history`` holds ``P_{k+1}`` per update, the RMS least-squares residual and the
        time at the end of the update.

    Raises
    ------
    ADPError
        Bad timing arguments, too few segments, or rank-deficient data (the state has
        decayed: add ``probing``).
    """
    x = np.asarray(x0, dtype=float).reshape(-1)
    n = x.size
    b = np.asarray(b, dtype=float).reshape(n, -1)
    b = as_matrix(b, b.shape, "B")
    q, r = cost_weights(q, r, n, b.shape[1])
    stride = round(T / sample_dt)
    if not (sample_dt > 0 and stride >= 1 and np.isclose(stride * sample_dt, T)):
        raise ADPError(f"T = {T} must be a positive multiple of sample_dt = {sample_dt}")
    if segments_per_update < n * (n + 1) // 2:
        raise ADPError(f"need at least {n * (n + 1) // 2} segments per update for {n} "
                       f"states, got {segments_per_update}")
    rng = np.random.default_rng(seed)
    p = np.zeros((n, n)) if p0 is None else symmetrise(as_matrix(p0, (n, n), "P0"))
    history = IterateHistory()
    converged = False
    duration = segments_per_update * T
    for i in range(updates):
        gain = np.linalg.solve(r, b.T @ p)
        if probing > 0:
            x = x + probing * rng.standard_normal(n)
        states, cost = simulate(x, gain, duration, sample_dt, q, r)
        xs, cs = states[::stride], cost[::stride]
        if xs.shape != (segments_per_update + 1, n):
            raise ADPError(f"simulate returned {states.shape[0]} samples; expected "
                           f"{segments_per_update * stride + 1}")
        phi = quadratic_basis(xs[:-1])
        target = np.diff(cs) + np.einsum("ki,ij,kj->k", xs[1:], p, xs[1:])
        weights = least_squares(phi, target, what=f"integral RL update {i + 1}")
        p_new = symmetric_from_weights(weights, n)
        history.append(p_new, float(np.sqrt(np.mean((phi @ weights - target) ** 2))),
                       (i + 1) * duration)
        converged, p, x = _converged(p_new, p, tol), p_new, states[-1]
        if converged:
            break
    return ContinuousADPResult(p, np.linalg.solve(r, b.T @ p), history, converged)
