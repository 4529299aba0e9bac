"""Linear baseline controllers: PID and discrete LQR (on the plant's linearisation)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.linalg

from plantlab.controllers.base import Controller, ControllerError, as_matrix, as_vector
from plantlab.plants.base import SampledPlant


class PID(Controller):
    """Discrete PID per input, ``u_i = kp e + ki sum(e) dt + kd de/dt + u0``.

    ``e = r[error_index] - y[error_index]``. With ``rate_index`` given, the derivative
    term uses measured rates, ``de/dt = r[rate_index] - y[rate_index]`` (PD on a
    mechanical state); otherwise a backward difference of ``e``. The integrator is
    frozen while the output would exceed ``[u_min, u_max]`` (conditional anti-windup);
    the command itself is not clipped, the plant reports any saturation.
    """

    name = "pid"

    def __init__(
        self,
        dt: float,
        kp: Any,
        ki: Any = 0.0,
        kd: Any = 0.0,
        error_index: Sequence[int] = (0,),
        rate_index: Sequence[int] | None = None,
        u0: Any = 0.0,
        u_min: Any = -np.inf,
        u_max: Any = np.inf,
    ) -> None:
        super().__init__()
        n = len(error_index)
        if dt <= 0:
            raise ControllerError("dt must be > 0")
        self.dt = float(dt)
        self.kp, self.ki, self.kd = (as_vector(g, n, k) for g, k in ((kp, "kp"), (ki, "ki"),
                                                                      (kd, "kd")))
        if np.any(self.kp < 0) or np.any(self.ki < 0) or np.any(self.kd < 0):
            raise ControllerError("PID gains must be >= 0")
        self.error_index = np.asarray(error_index, dtype=int)
        self.rate_index = None if rate_index is None else np.asarray(rate_index, dtype=int)
        if self.rate_index is not None and self.rate_index.shape != self.error_index.shape:
            raise ControllerError("rate_index must have the length of error_index")
        self.u0 = as_vector(u0, n, "u0")
        self.u_min = np.broadcast_to(np.asarray(u_min, float), (n,))
        self.u_max = np.broadcast_to(np.asarray(u_max, float), (n,))
        self.reset()

    @classmethod
    def from_plant(cls, plant: SampledPlant, reference: Any = None, kp: Any = None,
                   error_index: Sequence[int] | None = None, **gains: Any) -> PID:
        """PID at the plant's sample time, anti-windup against its input limits; errors
        on ``error_index`` (default: the first ``nu`` outputs).

        Raises
        ------
        ControllerError
            Without ``kp`` (the plant declares no PID gains).
        """
        if kp is None:
            raise ControllerError(f"no PID gains for {plant.name}; pass kp (and ki, kd)")
        index = tuple(range(plant.nu)) if error_index is None else tuple(error_index)
        return cls(plant.dt, kp, error_index=index, u_min=plant.u_min, u_max=plant.u_max,
                   **gains)

    def reset(self) -> None:
        self._integral = np.zeros(len(self.error_index))
        self._last_error: np.ndarray | None = None

    def _compute(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        e = r[self.error_index] - y[self.error_index]
        if self.rate_index is not None:
            de = r[self.rate_index] - y[self.rate_index]
        elif self._last_error is None:
            de = np.zeros_like(e)
        else:
            de = (e - self._last_error) / self.dt
        self._last_error = e
        integral = self._integral + e * self.dt
        u = self.u0 + self.kp * e + self.ki * integral + self.kd * de
        inside = (u > self.u_min) & (u < self.u_max)
        self._integral = np.where(inside, integral, self._integral)
        return u

    def describe(self) -> dict[str, Any]:
        return {"controller": self.name, "kp": self.kp.tolist(), "ki": self.ki.tolist(),
                "kd": self.kd.tolist(), "error_index": self.error_index.tolist()}


class LQR(Controller):
    """Discrete LQR state feedback ``u = u_eq - K (y - r)`` for a full-state output.

    Built with :meth:`from_plant` on the plant's sampled linearisation (MuJoCo's finite
    differences, or the ZOH of the nominal model's); ``K`` comes from scipy's discrete
    Riccati solver.
    """

    name = "lqr"

    def __init__(self, a: np.ndarray, b: np.ndarray, q: Any, r: Any, u_eq: Any = 0.0) -> None:
        super().__init__()
        n, m = b.shape
        self.a, self.b = np.asarray(a, float), np.asarray(b, float)
        self.q = as_matrix(q, (n, n), "Q")
        self.r = as_matrix(r, (m, m), "R")
        if np.linalg.eigvalsh(self.q).min() < -1e-12:
            raise ControllerError("Q must be positive semi-definite")
        if np.linalg.eigvalsh(self.r).min() <= 0:
            raise ControllerError("R must be positive definite")
        try:
            self.p = scipy.linalg.solve_discrete_are(self.a, self.b, self.q, self.r)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise ControllerError(f"no stabilising LQR solution: {exc}") from exc
        self.k = np.linalg.solve(self.r + self.b.T @ self.p @ self.b, self.b.T @ self.p @ self.a)
        self.u_eq = as_vector(u_eq, m, "u_eq")

    @classmethod
    def from_plant(cls, plant: SampledPlant, reference: Any = None, q: Any = None,
                   r: Any = None, x_eq: Any = None, u_eq: Any = None) -> LQR:
        """LQR on ``plant.linearize(x_eq, u_eq)`` (default: the plant's default state and
        zero input; ``Q = I``, ``R = I`` unless given, a vector being a diagonal).

        Raises
        ------
        ControllerError
            If the plant does not measure its full state.
        """
        if tuple(plant.output_signal.names) != tuple(plant.state_signal.names):
            raise ControllerError(f"LQR needs the full state measured; {plant.name} measures "
                                  f"{', '.join(plant.output_signal.names)}")
        x_eq = plant.default_state() if x_eq is None else np.asarray(x_eq, float)
        u_eq = np.zeros(plant.nu) if u_eq is None else np.asarray(u_eq, float)
        a, b = plant.linearize(x_eq, u_eq)
        q = np.ones(plant.nx) if q is None else q
        r = np.ones(plant.nu) if r is None else r
        return cls(a, b, q, r, u_eq)

    @property
    def closed_loop_poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.a - self.b @ self.k)

    def _compute(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        return self.u_eq - self.k @ (y - r)

    def describe(self) -> dict[str, Any]:
        return {"controller": self.name, "K": self.k.tolist(), "u_eq": self.u_eq.tolist()}
