"""Continuous-time H-infinity control by policy iteration on the HJI equation (Abu-Khalaf &
Lewis; the seeds' "Successive solution - Algorithm 1").

Plant ``x' = f(x) + g(x) u + k(x) d``, game cost ``integral q(x) + u'Ru - gamma^2 d'd dt``:
the control ``u`` minimises, the disturbance ``d`` maximises. The value of the game solves
the Hamilton-Jacobi-Isaacs equation

``0 = q + V_x' f - 1/4 V_x' g R^-1 g' V_x + 1/(4 gamma^2) V_x' k k' V_x``,

whose saddle point is ``u = -1/2 R^-1 g' V_x``, ``d = 1/(2 gamma^2) k' V_x``. With
``V = w' phi(x)`` on an even polynomial basis (:func:`controllers.adp.nonlinear.polynomial_basis`)
:func:`hji_policy_iteration` runs two nested loops: the outer loop fixes the control
``u_j``, the inner loop improves the disturbance ``d_i`` and solves, for each pair, the
value (Lyapunov) equation ``w' dphi (f + g u_j + k d_i) + q + u_j'R u_j - gamma^2 d_i'd_i = 0``
by least squares over states drawn in a box (the same collocation as
:func:`controllers.adp.nonlinear.abu_khalaf_policy_iteration`). On a linear plant with a
quadratic basis the value equation is exact and the limit is the game algebraic Riccati
equation's solution. :func:`hji_minimum_gamma` lowers gamma by continuation while the
iteration succeeds.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from plantlab.controllers.adp.basis import ADPError, IterateHistory, least_squares
from plantlab.controllers.adp.nonlinear import (
    PolicyIterationResult,
    PolynomialBasis,
    StateCost,
    _check_model,
    _gradient_policy,
    _input_weight,
    _matrix_at,
    _model_at,
    _samples,
    _state_cost,
)
from plantlab.plants.nominal import ControlAffineModel

DisturbanceMatrix = Callable[[np.ndarray], np.ndarray]
"""``k(x)``: the disturbance input matrix, batch-first, ``(K, n) -> (K, n, q)``."""


@dataclasses.dataclass
class HJIResult(PolicyIterationResult):
    """Outcome of :func:`hji_policy_iteration`: a :class:`PolicyIterationResult` (its
    ``value`` and the control ``policy``) with the disturbance player.

    Attributes
    ----------
    history : IterateHistory
        The weights after every inner (disturbance) step, their value equation's RMS
        residual over the samples and the outer (control) iteration they belong to.
    converged : bool
        Whether successive outer iterations' weights agreed to ``tol``.
    disturbance : callable
        ``k(x)``.
    gamma : float
    """

    disturbance: DisturbanceMatrix
    gamma: float

    def worst_disturbance(self, x: np.ndarray) -> np.ndarray:
        """``d(x) = 1/(2 gamma^2) k(x)' dV/dx``; shape ``(q,)`` or ``(K, q)``."""
        xs = np.atleast_2d(np.asarray(x, dtype=float))
        grad_v = np.einsum("kin,i->kn", self.basis.gradient(xs), self.weights)
        d = np.einsum("knq,kn->kq", _matrix_at(self.disturbance, xs, "disturbance matrix k"),
                      grad_v) / (2.0 * self.gamma**2)
        return d[0] if np.ndim(x) == 1 else d


def hji_policy_iteration(
    model: ControlAffineModel,
    disturbance: DisturbanceMatrix,
    q: StateCost | Any,
    r: Any,
    gamma: float,
    basis: PolynomialBasis,
    region: Any,
    u0: Callable[[np.ndarray], np.ndarray],
    samples: int | np.ndarray = 400,
    outer: int = 30,
    inner: int = 50,
    tol: float = 1e-11,
    seed: int = 0,
) -> HJIResult:
    """Policy iteration on the HJI equation (module docstring): outer loop on the
    control, inner loop on the disturbance, a least-squares value equation per pair.

    Parameters
    ----------
    model : ControlAffineModel
        ``f`` and ``g`` (batch-first).
    disturbance : callable
        ``k(x)``, batch-first ``(K, n) -> (K, n, q)``.
    q : callable or array_like
        State cost ``q(x)`` on ``(K, n)`` states, or a PSD matrix ``Q`` for ``x'Qx``.
    r : array_like
        Control weight ``R``, symmetric positive definite.
    gamma : float
        Prescribed L2 gain from ``d`` to the cost output.
    basis : PolynomialBasis
    region : float or array_like
        The box of the collocation states: half-width(s) or ``(low, high)`` bounds.
    u0 : callable
        Initial control ``u0(x) -> (m,)`` of one state: stabilising on the region with an
        L2 gain below ``gamma`` (the inner loop diverges otherwise).
    samples : int or ndarray
        Number of uniform states in the region, or the states ``(K, n)``.
    outer, inner : int
        Most control and disturbance updates.
    tol : float
        Stop a loop when ``||w_new - w|| <= tol (1 + ||w||)``.
    seed : int
        Seed of the sampling.

    Raises
    ------
    ADPError
        On wrong shapes, ``gamma <= 0``, too few or degenerate samples, an evaluated value
        that is not positive on the samples (a pair that is not admissible: ``u0`` not
        stabilising, or ``gamma`` below the achievable level), or an inner loop that does
        not converge in ``inner`` steps.
    """
    n = _check_model(model, basis)
    if not (np.isfinite(gamma) and gamma > 0):
        raise ADPError(f"gamma must be a positive number, got {gamma}")
    if outer < 1 or inner < 1:
        raise ADPError("outer and inner must be >= 1")
    xs = _samples(samples, region, n, seed)
    fx, gx = _model_at(model, xs)
    kx = _matrix_at(disturbance, xs, "disturbance matrix k")
    m = gx.shape[2]
    rm, qx = _input_weight(r, m), _state_cost(q, n)(xs)
    r_inv = np.linalg.inv(rm)
    u = np.array([np.asarray(u0(xk), float).reshape(-1) for xk in xs])
    if u.shape != (xs.shape[0], m):
        raise ADPError(f"u0 must return {m} inputs per state, got shape {u.shape[1:]}")
    phi, dphi = basis(xs), basis.gradient(xs)
    history = IterateHistory()

    def close(new: np.ndarray, old: np.ndarray | None) -> bool:
        return old is not None and np.linalg.norm(new - old) <= tol * (1 + np.linalg.norm(old))

    w_outer: np.ndarray | None = None
    for j in range(int(outer)):
        d, w_inner = np.zeros((xs.shape[0], kx.shape[2])), None
        for i in range(int(inner)):
            xdot = fx + np.einsum("knm,km->kn", gx, u) + np.einsum("knq,kq->kn", kx, d)
            rows = np.einsum("kin,kn->ki", dphi, xdot)
            cost = qx + np.einsum("ki,ij,kj->k", u, rm, u) - gamma**2 * np.sum(d**2, axis=1)
            w = least_squares(rows, -cost, what=f"HJI value equation ({j}, {i})")
            history.append(w, float(np.sqrt(np.mean((rows @ w + cost) ** 2))), j)
            value = phi @ w
            if np.min(value) < -1e-6 * np.max(np.abs(value)):
                raise ADPError(f"gamma = {gamma:.6g}: the pair (u_{j}, d_{i}) is not admissible "
                               "on the region (its value is negative at sampled states): u0 not "
                               "stabilising, or gamma below the achievable level")
            if close(w, w_inner):
                break
            w_inner = w
            grad_v = np.einsum("kin,i->kn", dphi, w)
            d = np.einsum("knq,kn->kq", kx, grad_v) / (2.0 * gamma**2)
        else:
            raise ADPError(f"gamma = {gamma:.6g}: the disturbance loop of control iteration "
                           f"{j} did not converge in {inner} steps (gamma below the "
                           "achievable level?)")
        if close(w, w_outer):
            return HJIResult(w, basis, model, rm, history, True, disturbance, gamma)
        w_outer = w
        u = _gradient_policy(basis, w, gx, dphi, r_inv)
    return HJIResult(w, basis, model, rm, history, False, disturbance, gamma)


def hji_minimum_gamma(model: ControlAffineModel, disturbance: DisturbanceMatrix,
                      q: StateCost | Any, r: Any, basis: PolynomialBasis, region: Any,
                      u0: Callable[[np.ndarray], np.ndarray], rtol: float = 1e-3,
                      gamma_max: float = 1e6, **options: Any) -> tuple[float, HJIResult]:
    """Smallest gamma :func:`hji_policy_iteration` reaches, by continuation from above.

    A trial at ``gamma`` needs a starting control whose L2 gain is below ``gamma``, so a
    failed trial says nothing about the game (plain bisection would stop at ``u0``'s own
    gain). Starting at the first feasible ``gamma`` of ``1, 2, 4, ...`` (from ``u0``), each
    step tries ``gamma (1 - s)`` from the control of the last success (the suboptimal
    H-infinity control at a larger gamma, whose gain is below it); a success keeps it and
    widens ``s`` by 1.5, a failure halves ``s``, until ``s < rtol``. The result is an upper
    bound of the achievable level that approaches it (the reachable step shrinks as the
    controls' gains approach the level). ``options`` go to the iteration; a run that
    raises or does not converge is a failure.

    Returns
    -------
    gamma : float
        The smallest gamma solved.
    result : HJIResult
        Its solution.

    Raises
    ------
    ADPError
        If no gamma up to ``gamma_max`` is feasible from ``u0``.
    """
    def attempt(gamma: float, start: Callable[[np.ndarray], np.ndarray]) -> HJIResult | None:
        try:
            result = hji_policy_iteration(model, disturbance, q, r, gamma, basis, region,
                                          start, **options)
        except ADPError:
            return None
        return result if result.converged else None

    gamma = 1.0
    while (best := attempt(gamma, u0)) is None:
        gamma *= 2.0
        if gamma > gamma_max:
            raise ADPError(f"no gamma up to {gamma_max:g} is feasible from u0")
    step = 0.5
    while step >= rtol:
        trial = attempt(gamma * (1.0 - step), best.policy)
        if trial is None:
            step *= 0.5
        else:
            gamma, best, step = gamma * (1.0 - step), trial, min(0.5, 1.5 * step)
    return gamma, best
