"""What the ADP algorithms share: quadratic bases, least squares, RLS, iterate histories."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from plantlab.controllers.base import ControllerError, as_matrix


class ADPError(ControllerError):
    """Bad ADP input: non-stabilising initial gain, rank-deficient data, infeasible gamma."""


def as_adp_matrix(value: Any, shape: tuple[int, int], what: str) -> np.ndarray:
    """:func:`controllers.base.as_matrix`, raising :class:`ADPError`."""
    try:
        return as_matrix(value, shape, what)
    except ADPError:
        raise
    except ControllerError as exc:
        raise ADPError(str(exc)) from exc


def cost_weights(q: Any, r: Any, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Validated ``Q`` (n x n, symmetric PSD) and ``R`` (m x m, symmetric PD)."""
    q, r = as_adp_matrix(q, (n, n), "Q"), as_adp_matrix(r, (m, m), "R")
    if not (np.allclose(q, q.T) and np.allclose(r, r.T)):
        raise ADPError("Q and R must be symmetric")
    if np.linalg.eigvalsh(q).min() < -1e-12 * max(1.0, np.abs(q).max()):
        raise ADPError("Q must be positive semi-definite")
    if np.linalg.eigvalsh(r).min() <= 0:
        raise ADPError("R must be positive definite")
    return q, r


def symmetrise(p: np.ndarray) -> np.ndarray:
    """``(P + P') / 2``."""
    return 0.5 * (p + p.T)


def spectral_radius(a: np.ndarray) -> float:
    """Largest eigenvalue modulus."""
    return float(np.abs(np.linalg.eigvals(a)).max())


def quadratic_basis(x: np.ndarray) -> np.ndarray:
    """``phi(x) = [x_i x_j for i <= j]`` along the last axis, so ``x'Px = phi(x) . vech_w(P)``.

    ``x`` has shape ``(..., n)``; the result ``(..., n (n + 1) / 2)``.
    """
    x = np.asarray(x, dtype=float)
    i, j = np.triu_indices(x.shape[-1])
    return x[..., i] * x[..., j]


def weights_from_symmetric(p: np.ndarray) -> np.ndarray:
    """``w`` with ``phi(x) . w = x'Px``: diagonal entries once, off-diagonal ones doubled."""
    p = np.asarray(p, dtype=float)
    i, j = np.triu_indices(p.shape[0])
    return np.where(i == j, 1.0, 2.0) * p[i, j]


def symmetric_from_weights(w: np.ndarray, n: int) -> np.ndarray:
    """The symmetric ``P`` of :func:`weights_from_symmetric`'s ``w``."""
    w = np.asarray(w, dtype=float)
    i, j = np.triu_indices(n)
    if w.shape != (i.size,):
        raise ADPError(f"need {i.size} weights for a {n} x {n} symmetric matrix, got {w.shape}")
    p = np.zeros((n, n))
    p[i, j] = np.where(i == j, 1.0, 0.5) * w
    return p + np.triu(p, 1).T


def least_squares(phi: np.ndarray, target: np.ndarray, what: str = "least squares",
                  rcond: float = 1e-10) -> np.ndarray:
    """Solve ``phi w = target`` in the least-squares sense; refuse rank-deficient data.

    Raises
    ------
    ADPError
        If ``phi`` has fewer rows than columns or is numerically rank deficient (no
        persistence of excitation: add probing noise or more samples).
    """
    phi = np.atleast_2d(np.asarray(phi, dtype=float))
    rows, cols = phi.shape
    if rows < cols:
        raise ADPError(f"{what}: {rows} samples for {cols} unknowns; collect at least {cols}")
    sv = np.linalg.svd(phi, compute_uv=False)
    if sv[-1] <= rcond * sv[0]:
        raise ADPError(f"{what}: regression matrix is rank deficient (condition "
                       f"{sv[0] / max(sv[-1], 1e-300):.3g}); the data are not persistently "
                       "exciting: add probing noise")
    return np.linalg.lstsq(phi, np.asarray(target, dtype=float), rcond=None)[0]


class RecursiveLeastSquares:
    """Recursive least squares for ``phi . w = y`` with forgetting factor ``forgetting``."""

    def __init__(self, n: int, initial_covariance: float = 1e6, forgetting: float = 1.0,
                 w0: np.ndarray | None = None) -> None:
        if not 0 < forgetting <= 1:
            raise ADPError("forgetting factor must lie in (0, 1]")
        self.w = np.zeros(n) if w0 is None else np.asarray(w0, float).copy()
        self.p = initial_covariance * np.eye(n)
        self.forgetting = forgetting

    def update(self, phi: np.ndarray, y: float) -> np.ndarray:
        """One measurement; returns the new weights."""
        phi = np.asarray(phi, dtype=float)
        p_phi = self.p @ phi
        gain = p_phi / (self.forgetting + phi @ p_phi)
        self.w = self.w + gain * (y - phi @ self.w)
        self.p = (self.p - np.outer(gain, p_phi)) / self.forgetting
        return self.w


def costate_critic(x: np.ndarray, x_next: np.ndarray, q: np.ndarray, a: np.ndarray,
                   w: np.ndarray, what: str = "DHP critic") -> np.ndarray:
    """One DHP critic fit: ``W_{j+1}`` of ``lambda(x) = W x`` by least squares over the
    states ``x`` (rows) to the back-propagated costates ``2 Q x_k + A' W_j x_{k+1}``, with
    ``x_{k+1}`` (rows of ``x_next``) under the greedy (or saddle-point) actions, where the
    terms through the actions' derivatives vanish."""
    return least_squares(x, 2 * x @ q + x_next @ w.T @ a, what).T


def bisect_gamma(feasible: Callable[[float], bool], rtol: float, gamma_max: float) -> float:
    """Smallest feasible attenuation level: doubling from 1 until ``feasible``, then
    bisection to a bracket of relative width ``rtol``; returns its upper (feasible) end.

    Raises
    ------
    ADPError
        If no gamma up to ``gamma_max`` is feasible.
    """
    lo, hi = 0.0, 1.0
    while not feasible(hi):
        lo, hi = hi, 2.0 * hi
        if hi > gamma_max:
            raise ADPError(f"no gamma up to {gamma_max:g} is feasible (gives a saddle point)")
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if feasible(mid) else (mid, hi)
    return hi


def value_kernel(h: np.ndarray, n: int) -> np.ndarray:
    """``P = H_xx - H_xu H_uu^-1 H_ux`` of a Q-function kernel ``H`` on ``z = [x; u]``.

    NaN where ``H_uu`` is not positive definite (an early Q-learning iterate).
    """
    h = np.asarray(h, dtype=float)
    hxx, hxu, huu = h[:n, :n], h[:n, n:], h[n:, n:]
    if np.linalg.eigvalsh(huu).min() <= 0:
        return np.full((n, n), np.nan)
    return hxx - hxu @ np.linalg.solve(huu, hxu.T)


@dataclasses.dataclass
class IterateHistory:
    """Iterates of an ADP algorithm: ``P`` (or weights) per iteration, residuals, times."""

    iterates: list[np.ndarray] = dataclasses.field(default_factory=list)
    residuals: list[float] = dataclasses.field(default_factory=list)
    times: list[float] = dataclasses.field(default_factory=list)

    def append(self, iterate: np.ndarray, residual: float, time: float = np.nan) -> None:
        self.iterates.append(np.array(iterate, dtype=float))
        self.residuals.append(float(residual))
        self.times.append(float(time))

    def __len__(self) -> int:
        return len(self.iterates)

    def relative_errors(self, reference: np.ndarray,
                        transform: Callable[[np.ndarray], np.ndarray] | None = None
                        ) -> np.ndarray:
        """``||T(X_k) - reference||_F / ||reference||_F`` per iterate (``T``: ``transform``,
        e.g. :func:`value_kernel` for Q-learning kernels; identity by default)."""
        ref = np.asarray(reference, float)
        t = transform or (lambda x: x)
        return np.array([np.linalg.norm(t(x) - ref) / np.linalg.norm(ref)
                         for x in self.iterates])

    def mapped(self, transform: Callable[[np.ndarray], np.ndarray]) -> IterateHistory:
        """A copy with every iterate transformed (residuals and times kept)."""
        return IterateHistory([transform(x) for x in self.iterates], list(self.residuals),
                              list(self.times))
