"""Linear plants ``x' = A x + B u + E w`` (continuous) or ``x+ = A x + B u + E w`` (discrete).

A :class:`LinearPlant` runs under :func:`plants.rollout.rollout` like the MuJoCo plants
(same ``reset``/``step``/``state`` interface, saturation reporting, seeded noise), for the
adaptive-dynamic-programming studies of SPEC §4 (their examples are in
:mod:`plantlab.studies.adp`). Continuous plants are sampled with an exact zero-order hold
(matrix exponential) at ``dt``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from plantlab.plants.base import SampledPlant, Signal
from plantlab.plants.errors import PlantError, check_finite
from plantlab.plants.integrators import zoh


class LinearPlant(SampledPlant):
    """A linear time-invariant plant with full-state output.

    Parameters
    ----------
    a, b : array_like
        System matrices, shapes (n, n) and (n, m).
    e : array_like, optional
        Disturbance matrix (n, q); none by default.
    dt : float
        Sample time (s); for ``continuous=False`` the matrices already are discrete.
    continuous : bool
        Whether ``(A, B, E)`` describe ``x'`` (sampled exactly with a zero-order hold).
    name : str
    u_limit : float, optional
        Symmetric input limit (default none).
    noise_std, seed :
        Measurement noise as for :class:`plantlab.plants.base.SampledPlant`.
    x0 : array_like, optional
        Default initial state (zeros).
    """

    def __init__(self, a: Any, b: Any, e: Any = None, dt: float = 0.1, continuous: bool = True,
                 name: str = "linear", u_limit: float = np.inf, noise_std: float = 0.0,
                 seed: int | None = None, x0: Sequence[float] | None = None) -> None:
        self.name = name
        self.a, self.b = np.atleast_2d(np.asarray(a, float)), np.asarray(b, float)
        if self.b.ndim == 1:
            self.b = self.b[:, None]
        n = self.a.shape[0]
        self.e = np.zeros((n, 0)) if e is None else np.asarray(e, float).reshape(n, -1)
        if self.a.shape != (n, n) or self.b.shape[0] != n:
            raise PlantError(f"{name}: A must be square and B have {n} rows")
        for what, mat in (("A", self.a), ("B", self.b), ("E", self.e)):
            check_finite(mat, f"{name}: {what}")
        m, q = self.b.shape[1], self.e.shape[1]
        self.state_signal = Signal(tuple(f"x{i + 1}" for i in range(n)), ("",) * n)
        self.output_signal = self.state_signal
        self.input_signal = Signal(tuple(f"u{i + 1}" for i in range(m)), ("",) * m)
        self.disturbance_signal = Signal(tuple(f"w{i + 1}" for i in range(q)), ("",) * q)
        super().__init__(dt, noise_std, seed)
        self.continuous = continuous
        if continuous:
            self.ad, bd = zoh(self.a, np.hstack([self.b, self.e]), self.dt)
            self.bd, self.ed = bd[:, :m], bd[:, m:]
        else:
            self.ad, self.bd, self.ed = self.a, self.b, self.e
        self.u_limit = float(u_limit)
        self._limits = (np.full(m, -self.u_limit), np.full(m, self.u_limit))
        self._x0 = np.zeros(n) if x0 is None else self._check_vector(x0, n, "x0")
        self._x, self._u, self._k = self._x0.copy(), np.zeros(m), 0

    @property
    def time(self) -> float:
        return self._k * self.dt

    def _input_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return self._limits

    def default_state(self) -> np.ndarray:
        return self._x0.copy()

    def _restart(self) -> None:
        self._k = 0

    def state(self) -> np.ndarray:
        return self._x.copy()

    def _write_state(self, x: np.ndarray) -> None:
        self._x = x.copy()

    def output(self) -> np.ndarray:
        return self._x.copy()

    def _apply_input(self, u: np.ndarray) -> None:
        self._u = u

    def _advance(self) -> None:
        self._x = self.ad @ self._x + self.bd @ self._u + self.ed @ self._w
        self._k += 1

    def linearize(self, x_eq: Sequence[float], u_eq: Sequence[float]
                  ) -> tuple[np.ndarray, np.ndarray]:
        """The sampled matrices ``(A_d, B_d)`` (exact: the plant is linear)."""
        return self.ad.copy(), self.bd.copy()

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "continuous": self.continuous, "A": self.a.tolist(),
                "B": self.b.tolist(), "E": self.e.tolist()}
