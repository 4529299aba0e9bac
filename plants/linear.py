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

from plantlab.plants.base import Signal, VectorStatePlant
from plantlab.plants.errors import PlantError, check_finite
from plantlab.plants.integrators import zoh


class LinearPlant(VectorStatePlant):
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
        self.u_limit = float(u_limit)
        super().__init__(dt, -self.u_limit, self.u_limit, x0, noise_std, seed)
        self.continuous = continuous
        if continuous:
            self.ad, bd = zoh(self.a, np.hstack([self.b, self.e]), self.dt)
            self.bd, self.ed = bd[:, :m], bd[:, m:]
        else:
            self.ad, self.bd, self.ed = self.a, self.b, self.e

    def _advance(self) -> None:
        self._x = self.ad @ self._x + self.bd @ self._u + self.ed @ self._w
        self._steps += 1

    def linearize(self, x_eq: Sequence[float], u_eq: Sequence[float]
                  ) -> tuple[np.ndarray, np.ndarray]:
        """The sampled matrices ``(A_d, B_d)`` (exact: the plant is linear)."""
        return self.ad.copy(), self.bd.copy()

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "continuous": self.continuous, "A": self.a.tolist(),
                "B": self.b.tolist(), "E": self.e.tolist()}
