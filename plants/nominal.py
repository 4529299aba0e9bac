"""Nominal (study) models of the form ``x' = f(x) + g(x) u``, written batch-first."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from plantlab.plants.arrays import is_symbolic
from plantlab.plants.errors import PlantError
from plantlab.plants.integrators import integrator


@dataclasses.dataclass(frozen=True)
class ControlAffineModel:
    """A control-affine ODE ``x' = f(x) + g(x) u`` with named states and inputs.

    ``f`` and ``g`` are written batch-first: they take states of shape ``(..., n)`` (one
    state or any batch of them) and return ``(..., n)`` and ``(..., n, m)``; written with
    :mod:`plantlab.plants.arrays`, they also take a CasADi column and return CasADi
    expressions (what an NLP solver needs).

    Attributes
    ----------
    f : callable
        Drift ``f(x) -> (..., n)``.
    g : callable
        Input matrix ``g(x) -> (..., n, m)``.
    state_names, input_names : tuple of str
        Names of the model's states and inputs; a controller finds the model's states
        among a plant's outputs by these names (:meth:`output_index`).
    description : str
        Where the model comes from (printed in a study, derived from the MJCF, ...).
    """

    f: Callable[[np.ndarray], np.ndarray]
    g: Callable[[np.ndarray], np.ndarray]
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    description: str = ""

    @property
    def n(self) -> int:
        """Number of states."""
        return len(self.state_names)

    @property
    def m(self) -> int:
        """Number of inputs."""
        return len(self.input_names)

    def __call__(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``x' = f(x) + g(x) u`` for ``x (..., n)`` and ``u (..., m)`` (or CasADi columns)."""
        if is_symbolic(x) or is_symbolic(u):
            import casadi

            return self.f(x) + casadi.mtimes(self.g(x), u)
        u = np.asarray(u, dtype=float)
        return self.f(x) + np.einsum("...nm,...m->...n", self.g(x), u)

    def step(self, x: np.ndarray, u: np.ndarray, h: float, method: str = "rk4") -> np.ndarray:
        """One integrator step of length ``h`` with ``u`` held (``"rk4"`` or ``"euler"``)."""
        x = x if is_symbolic(x) else np.asarray(x, dtype=float)
        return integrator(method)(lambda z: self(z, u), x, h)

    def linearize(
        self, x: np.ndarray, u: np.ndarray, eps: float = 1e-6
    ) -> tuple[np.ndarray, np.ndarray]:
        """Continuous-time Jacobians ``(A, B)`` at ``(x, u)`` by central differences
        (all perturbed points in one batch)."""
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        n, m = x.size, u.size
        dx = np.vstack([eps * np.eye(n), -eps * np.eye(n), np.zeros((2 * m, n))])
        du = np.vstack([np.zeros((2 * n, m)), eps * np.eye(m), -eps * np.eye(m)])
        values = self(x + dx, u + du)
        a = (values[:n] - values[n:2 * n]).T / (2 * eps)
        b = (values[2 * n:2 * n + m] - values[2 * n + m:]).T / (2 * eps)
        return a, b

    def output_index(self, outputs: Sequence[str]) -> np.ndarray:
        """Positions of this model's states among ``outputs`` (a plant's output names).

        Raises
        ------
        PlantError
            If a state of the model is not among ``outputs``.
        """
        return output_positions(self.state_names, outputs)


def output_positions(states: Sequence[str], outputs: Sequence[str]) -> np.ndarray:
    """Positions of the named ``states`` among ``outputs`` (a plant's output names).

    Raises
    ------
    PlantError
        If a state is not among ``outputs``.
    """
    outputs = list(outputs)
    missing = [name for name in states if name not in outputs]
    if missing:
        raise PlantError(f"model states {', '.join(missing)} are not among the outputs "
                         f"{', '.join(outputs)}")
    return np.array([outputs.index(name) for name in states])


def linear_model(a: np.ndarray, b: np.ndarray, description: str = "linear",
                 state_names: Sequence[str] | None = None,
                 input_names: Sequence[str] | None = None) -> ControlAffineModel:
    """``x' = A x + B u`` as a batch-first :class:`ControlAffineModel` that also takes
    CasADi columns (states ``x1..`` and inputs ``u1..`` unless named)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)

    def f(x: np.ndarray) -> np.ndarray:
        if is_symbolic(x):
            import casadi

            return casadi.mtimes(casadi.DM(a), x)
        return x @ a.T

    def g(x: np.ndarray) -> np.ndarray:
        if is_symbolic(x):
            import casadi

            return casadi.DM(b)
        return np.broadcast_to(b, np.shape(x)[:-1] + b.shape)

    return ControlAffineModel(
        f, g, tuple(state_names or (f"x{i + 1}" for i in range(a.shape[0]))),
        tuple(input_names or (f"u{i + 1}" for i in range(b.shape[1]))), description)
