"""Nominal (study) models of the form ``x' = f(x) + g(x) u``."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np


@dataclasses.dataclass(frozen=True)
class ControlAffineModel:
    """A control-affine ODE ``x' = f(x) + g(x) u`` with named states and inputs.

    Attributes
    ----------
    f : callable
        ``f(x) -> (n,)`` drift.
    g : callable
        ``g(x) -> (n, m)`` input matrix.
    state_names, input_names : tuple of str
        Names of the model's states and inputs.
    from_plant_state : callable
        Maps the plant's declared state to this model's state (identity by default).
    description : str
        Where the model comes from (printed in a study, derived from the MJCF, ...).
    """

    f: Callable[[np.ndarray], np.ndarray]
    g: Callable[[np.ndarray], np.ndarray]
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    from_plant_state: Callable[[np.ndarray], np.ndarray] = np.asarray
    description: str = ""

    def __call__(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Return ``x' = f(x) + g(x) u``."""
        return self.f(x) + self.g(x) @ np.asarray(u, dtype=float)

    def rk4(self, x: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
        """One classical Runge-Kutta step of length ``h`` with ``u`` held."""
        k1 = self(x, u)
        k2 = self(x + 0.5 * h * k1, u)
        k3 = self(x + 0.5 * h * k2, u)
        k4 = self(x + h * k3, u)
        return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

    def linearize(
        self, x: np.ndarray, u: np.ndarray, eps: float = 1e-6
    ) -> tuple[np.ndarray, np.ndarray]:
        """Continuous-time Jacobians ``(A, B)`` at ``(x, u)`` by central differences."""
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        n, m = x.size, u.size
        a = np.empty((n, n))
        b = np.empty((n, m))
        for i in range(n):
            dx = np.zeros(n)
            dx[i] = eps
            a[:, i] = (self(x + dx, u) - self(x - dx, u)) / (2 * eps)
        for j in range(m):
            du = np.zeros(m)
            du[j] = eps
            b[:, j] = (self(x, u + du) - self(x, u - du)) / (2 * eps)
        return a, b
