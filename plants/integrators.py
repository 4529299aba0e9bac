"""The one-step ODE integrators every model-driven simulation uses (one RK4 in plantlab),
and the exact zero-order-hold discretisation of a linear system.

``rhs(x) -> x'`` takes states of any leading shape ``(..., n)`` (a batch, or a state
augmented with a running cost); inputs and disturbances are held over the step.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.linalg

from plantlab.plants.errors import PlantError

RightHandSide = Callable[[np.ndarray], np.ndarray]


def rk4(rhs: RightHandSide, x: np.ndarray, h: float) -> np.ndarray:
    """One classical Runge-Kutta step of length ``h``."""
    k1 = rhs(x)
    k2 = rhs(x + 0.5 * h * k1)
    k3 = rhs(x + 0.5 * h * k2)
    k4 = rhs(x + h * k3)
    return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def euler(rhs: RightHandSide, x: np.ndarray, h: float) -> np.ndarray:
    """One explicit Euler step of length ``h``."""
    return x + h * rhs(x)


INTEGRATORS: dict[str, Callable[[RightHandSide, np.ndarray, float], np.ndarray]] = {
    "rk4": rk4, "euler": euler,
}


def integrator(name: str) -> Callable[[RightHandSide, np.ndarray, float], np.ndarray]:
    """The step function called ``name`` (``"rk4"`` or ``"euler"``)."""
    if name not in INTEGRATORS:
        raise PlantError(f"unknown integrator {name!r}; known: {', '.join(INTEGRATORS)}")
    return INTEGRATORS[name]


def zoh(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ``x' = A x + B u`` at ``dt`` (matrix
    exponential)."""
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a, b
    e = scipy.linalg.expm(block * dt)
    return e[:n, :n], e[:n, n:]
