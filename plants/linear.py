"""Linear plants ``x' = A x + B u + E w`` (continuous) or ``x+ = A x + B u + E w`` (discrete).

A :class:`LinearPlant` runs under :func:`plants.rollout.rollout` like the MuJoCo plants
(same ``reset``/``step``/``state`` interface, saturation reporting, seeded noise), for the
adaptive-dynamic-programming studies of SPEC §4. Continuous plants are sampled with an exact
zero-order hold (matrix exponential) at ``dt``. Named examples: :func:`power_plant` (Wang,
Zhou & Wen 1993, SPEC §4) and :func:`f16_short_period` (Al-Tamimi, Lewis & Abu-Khalaf 2007,
discrete, T = 0.1 s).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.linalg
from plantlab.plants.errors import PlantError, check_finite


def zoh(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation of ``(A, B)`` at ``dt`` (matrix exponential)."""
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a, b
    e = scipy.linalg.expm(block * dt)
    return e[:n, :n], e[:n, n:]


class LinearPlant:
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
        Measurement noise as for :class:`plants.base.Plant`.
    """

    def __init__(self, a: Any, b: Any, e: Any = None, dt: float = 0.1, continuous: bool = True,
                 name: str = "linear", u_limit: float = np.inf, noise_std: float = 0.0,
                 seed: int | None = None, x0: Sequence[float] | None = None) -> None:
        self.a, self.b = np.atleast_2d(np.asarray(a, float)), np.asarray(b, float)
        if self.b.ndim == 1:
            self.b = self.b[:, None]
        n = self.a.shape[0]
        self.e = np.zeros((n, 0)) if e is None else np.asarray(e, float).reshape(n, -1)
        if self.a.shape != (n, n) or self.b.shape[0] != n:
            raise PlantError(f"{name}: A must be square and B have {n} rows")
        for what, mat in (("A", self.a), ("B", self.b), ("E", self.e)):
            check_finite(mat, f"{name}: {what}")
        if not (np.isfinite(dt) and dt > 0):
            raise PlantError(f"{name}: dt must be > 0")
        self.name, self.dt, self.continuous = name, float(dt), continuous
        if continuous:
            self.ad, bd = zoh(self.a, np.hstack([self.b, self.e]), self.dt)
            self.bd, self.ed = bd[:, : self.b.shape[1]], bd[:, self.b.shape[1]:]
        else:
            self.ad, self.bd, self.ed = self.a, self.b, self.e
        self.u_limit = float(u_limit)
        self.noise_std = float(noise_std)
        self.seed = seed
        self._x0 = np.zeros(n) if x0 is None else np.asarray(x0, float)
        self.reset()

    @property
    def nx(self) -> int:
        return self.a.shape[0]

    @property
    def nu(self) -> int:
        return self.b.shape[1]

    @property
    def ny(self) -> int:
        return self.nx

    @property
    def nw(self) -> int:
        return self.e.shape[1]

    @property
    def time(self) -> float:
        return self._k * self.dt

    def _vector(self, v: Any, n: int, what: str) -> np.ndarray:
        arr = np.asarray(v, dtype=float).reshape(-1)
        if arr.shape != (n,):
            raise PlantError(f"{self.name}: {what} must have shape ({n},), got {np.shape(v)}")
        check_finite(arr, f"{self.name}: {what}")
        return arr

    def reset(self, x0: Sequence[float] | None = None) -> np.ndarray:
        self._x = self._vector(self._x0 if x0 is None else x0, self.nx, "state")
        self._k = 0
        self._rng = np.random.default_rng(self.seed)
        return self.measure()

    def state(self) -> np.ndarray:
        return self._x.copy()

    def set_state(self, x: Sequence[float]) -> None:
        self._x = self._vector(x, self.nx, "state")

    def positions(self) -> np.ndarray:
        return np.zeros(0)  # nothing to render

    def measure(self) -> np.ndarray:
        if self.noise_std > 0:
            return self._x + self.noise_std * self._rng.standard_normal(self.nx)
        return self._x.copy()

    def saturate(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        applied = np.clip(u, -self.u_limit, self.u_limit)
        return applied, applied != u

    def step(self, u: Sequence[float], w: Sequence[float] | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Hold ``u`` (and ``w``) over one sample; return measurement, applied u, flags."""
        u = self._vector(u, self.nu, "input")
        w = np.zeros(self.nw) if w is None else self._vector(w, self.nw, "disturbance")
        applied, saturated = self.saturate(u)
        self._x = self.ad @ self._x + self.bd @ applied + self.ed @ w
        self._k += 1
        return self.measure(), applied, saturated

    def describe(self) -> dict[str, Any]:
        return {"plant": self.name, "dt": self.dt, "continuous": self.continuous,
                "A": self.a.tolist(), "B": self.b.tolist(), "E": self.e.tolist(),
                "noise_std": self.noise_std, "seed": self.seed,
                "states": [f"x{i + 1}" for i in range(self.nx)],
                "inputs": [f"u{i + 1}" for i in range(self.nu)],
                "outputs": [f"x{i + 1}" for i in range(self.nx)], "disturbances": [],
                "u_min": [-self.u_limit] * self.nu, "u_max": [self.u_limit] * self.nu}


#: power-plant model of SPEC §4 (Wang, Zhou & Wen 1993), Q = I, R = 1
POWER_PLANT_A = np.array([[-0.0665, 8.0, 0.0, 0.0], [0.0, -3.663, 3.663, 0.0],
                          [-6.86, 0.0, -13.736, -13.736], [0.6, 0.0, 0.0, 0.0]])
POWER_PLANT_B = np.array([[0.0], [0.0], [13.736], [0.0]])

#: discrete F-16 short-period model used by Al-Tamimi et al. (2007), T = 0.1 s (SPEC §4)
F16_A = np.array([[0.906488, 0.0816012, -0.0005], [0.0741349, 0.90121, -0.000708383],
                  [0.0, 0.0, 0.132655]])
F16_B = np.array([[-0.00150808], [-0.0096], [0.867345]])
F16_E = np.array([[0.00951892], [0.00038373], [0.0]])


def power_plant(dt: float = 0.1, **kwargs: Any) -> LinearPlant:
    """The continuous power-plant model of SPEC §4, sampled at ``dt``."""
    return LinearPlant(POWER_PLANT_A, POWER_PLANT_B, dt=dt, name="power-plant", **kwargs)


def f16_short_period(**kwargs: Any) -> LinearPlant:
    """The discrete F-16 short-period game example (T = 0.1 s), disturbance through E."""
    return LinearPlant(F16_A, F16_B, F16_E, dt=0.1, continuous=False, name="f16", **kwargs)
