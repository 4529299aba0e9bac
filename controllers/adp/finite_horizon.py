"""Fixed-final-time optimal control with time-varying NN weights (Cheng, Lewis &
Abu-Khalaf; the seeds' "Finite Horizon Control").

For ``x' = f(x) + g(x) u`` on ``[0, T]`` with cost ``phi(x(T)) + integral q(x) + u'Ru dt``,
the value ``V(x, t)`` solves the time-varying HJB equation

``-V_t = q + V_x' f - 1/4 V_x' g R^-1 g' V_x``,  ``V(x, T) = phi(x)``.

With ``V = w(t)' sigma(x)`` on an even polynomial basis the equation becomes an ODE for the
weights: its residual is projected on the basis by least squares over states drawn in a box
(``Phi`` the basis at the states, ``Phi^+`` its pseudo-inverse),

``w' = -Phi^+ [q + (dsigma f) w - 1/4 |R^-1/2 g' dsigma' w|^2]``,  ``w(T) = Phi^+ phi``,

integrated backwards from ``T`` by scipy's ``solve_ivp``. The control is
``u(x, t) = -1/2 R^-1 g' dsigma' w(t)``. On a linear plant with a quadratic basis the
projection is exact and ``w(t)`` is the Riccati differential equation's ``P(t)``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.integrate

from plantlab.controllers.adp.basis import ADPError
from plantlab.controllers.adp.nonlinear import (
    PolynomialBasis,
    StateCost,
    _check_model,
    _gradient_policy,
    _input_weight,
    _model_at,
    _samples,
    _state_cost,
)
from plantlab.plants.nominal import ControlAffineModel


@dataclasses.dataclass
class FiniteHorizonResult:
    """Outcome of :func:`finite_horizon_hjb`: the weights ``w(t)`` on ``[0, T]``.

    Attributes
    ----------
    solution : scipy.integrate.OdeSolution
        Dense output of the backward integration, ``w(t)``.
    horizon : float
        ``T`` (s).
    basis : PolynomialBasis
    model : ControlAffineModel
    r : ndarray, shape (m, m)
    evaluations : int
        Right-hand side evaluations of the integration.
    """

    solution: Any
    horizon: float
    basis: PolynomialBasis
    model: ControlAffineModel
    r: np.ndarray
    evaluations: int

    def weights(self, t: float) -> np.ndarray:
        """``w(t)``, shape ``(N,)``, for ``0 <= t <= T``."""
        if not 0.0 <= t <= self.horizon * (1 + 1e-12):
            raise ADPError(f"t = {t} is outside the horizon [0, {self.horizon}]")
        return np.asarray(self.solution(min(t, self.horizon)), dtype=float)

    def value(self, x: np.ndarray, t: float) -> np.ndarray:
        """``V(x, t)`` for ``x`` of shape ``(..., n)``."""
        return self.basis(x) @ self.weights(t)

    def closed_loop_cost(self, x0: Any, q: StateCost | Any,
                         terminal: Callable[[np.ndarray], np.ndarray] | Any = 0.0,
                         rtol: float = 1e-10, atol: float = 1e-12) -> float:
        """The cost ``phi(x(T)) + integral q + u'Ru dt`` of the closed loop under
        :meth:`policy` from ``x0`` on ``[0, T]`` (``solve_ivp`` on the state and the
        running cost)."""
        n = self.basis.n
        cost = _state_cost(q, n)

        def rhs(t: float, z: np.ndarray) -> np.ndarray:
            x = z[None, :n]
            u = self.policy(x, t)
            fx, gx = _model_at(self.model, x)
            xdot = fx[0] + gx[0] @ u[0]
            return np.append(xdot, cost(x)[0] + u[0] @ self.r @ u[0])

        z0 = np.append(np.asarray(x0, dtype=float), 0.0)
        sol = scipy.integrate.solve_ivp(rhs, (0.0, self.horizon), z0, method="DOP853",
                                        rtol=rtol, atol=atol)
        if not sol.success:
            raise ADPError(f"the closed-loop integration failed: {sol.message}")
        x_end = sol.y[:n, -1][None]
        return float(sol.y[n, -1] + _terminal_cost(terminal, n)(x_end)[0])

    def policy(self, x: np.ndarray, t: float) -> np.ndarray:
        """``u(x, t) = -1/2 R^-1 g' dsigma' w(t)``; shape ``(m,)`` or ``(K, m)``."""
        xs = np.atleast_2d(np.asarray(x, dtype=float))
        _, gx = _model_at(self.model, xs)
        u = _gradient_policy(self.basis, self.weights(t), gx, self.basis.gradient(xs),
                             np.linalg.inv(self.r))
        return u[0] if np.ndim(x) == 1 else u


def _terminal_cost(terminal: Callable[[np.ndarray], np.ndarray] | Any, n: int) -> StateCost:
    """``phi(x)`` on ``(K, n)`` states: a callable, ``x'Sx`` for a matrix, or a constant."""
    if callable(terminal) or np.ndim(terminal):
        return _state_cost(terminal, n)
    value = float(terminal)
    return lambda x: np.full(np.shape(x)[0], value)


def finite_horizon_hjb(
    model: ControlAffineModel,
    q: StateCost | Any,
    r: Any,
    basis: PolynomialBasis,
    region: Any,
    horizon: float,
    terminal: Callable[[np.ndarray], np.ndarray] | Any = 0.0,
    samples: int | np.ndarray = 400,
    seed: int = 0,
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> FiniteHorizonResult:
    """Time-varying NN weights of the fixed-final-time HJB (module docstring), integrated
    backwards from ``T`` with ``solve_ivp`` (DOP853).

    Parameters
    ----------
    model : ControlAffineModel
        ``x' = f(x) + g(x) u`` (batch-first).
    q : callable or array_like
        State cost ``q(x)`` on ``(K, n)`` states, or a PSD matrix ``Q``.
    r : array_like
        Input weight ``R``, symmetric positive definite.
    basis : PolynomialBasis
    region : float or array_like
        The box of the projection states: half-width(s) or ``(low, high)`` bounds.
    horizon : float
        Final time ``T`` > 0 (s).
    terminal : callable or array_like
        Terminal cost ``phi(x)`` on ``(K, n)`` states, or a PSD matrix ``S`` for ``x'Sx``
        (default 0).
    samples : int or ndarray
        Number of uniform states in the region, or the states ``(K, n)``.
    seed : int
        Seed of the sampling.
    rtol, atol : float
        Tolerances of the integration.

    Raises
    ------
    ADPError
        On wrong shapes, a non-positive horizon, too few samples for the basis (a
        rank-deficient projection) or a failed integration.
    """
    n = _check_model(model, basis)
    if not (np.isfinite(horizon) and horizon > 0):
        raise ADPError(f"horizon must be a positive time, got {horizon}")
    xs = _samples(samples, region, n, seed)
    fx, gx = _model_at(model, xs)
    rm, qx = _input_weight(r, gx.shape[2]), _state_cost(q, n)(xs)
    phi, dphi = basis(xs), basis.gradient(xs)
    if np.linalg.matrix_rank(phi) < basis.size:
        raise ADPError(f"{xs.shape[0]} samples do not determine the {basis.size} weights "
                       "(rank-deficient basis matrix): draw more samples")
    projection = np.linalg.pinv(phi)
    drift = np.einsum("kin,kn->ki", dphi, fx)                       # (K, N)
    coupling = np.einsum("kin,knm,ml,kjl->kij", dphi, gx, np.linalg.inv(rm), gx)
    gram = np.einsum("kij,kpj->kip", coupling, dphi)                # (K, N, N)
    phi_t = _terminal_cost(terminal, n)(xs)

    def rhs(_t: float, w: np.ndarray) -> np.ndarray:
        quad = np.einsum("i,kij,j->k", w, gram, w)
        return -projection @ (qx + drift @ w - 0.25 * quad)

    sol = scipy.integrate.solve_ivp(rhs, (float(horizon), 0.0), projection @ phi_t,
                                    method="DOP853", rtol=rtol, atol=atol, dense_output=True)
    if not sol.success:
        raise ADPError(f"the backward integration of the weights failed: {sol.message}")
    return FiniteHorizonResult(sol.sol, float(horizon), basis, model, rm, int(sol.nfev))
