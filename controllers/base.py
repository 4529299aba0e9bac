"""The controller interface every control law implements.

The loop is plain (as in do-mpc): ``u = controller.compute(t, y, r)`` then
``y = plant.step(u)``. A controller sees only the measurement ``y`` (the plant's
outputs), the reference ``r`` (same shape as ``y``) and what it was given at
construction (gains, the plant's declared model or a linearisation); it never reads
``MjData``. After each :meth:`Controller.compute` the scalar statistics of that step
(solve time, iterations, ...) are in :attr:`Controller.stats`.

A controller is built for a plant by :meth:`Controller.from_plant` (what
``make_controller`` and a ``--controller package.module:Class`` plugin spec call).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from plantlab.errors import PlantlabError


class ControllerError(PlantlabError):
    """Bad controller configuration (wrong shapes, bad gains, unknown name)."""


class Controller:
    """Base class: subclasses implement :meth:`_compute` (and :meth:`reset` if stateful)."""

    name: ClassVar[str] = "controller"

    def __init__(self) -> None:
        self.stats: dict[str, float] = {}

    @classmethod
    def from_plant(cls, plant: Any, reference: Any = None, **params: Any) -> Controller:
        """This law for ``plant`` (override; the default passes ``params`` to the
        constructor).

        Parameters
        ----------
        plant : SampledPlant
            The plant the controller will drive: sample time, signals, limits, model.
        reference : callable, optional
            The scenario's reference ``r(t)`` (a tracking law may need more of it than
            its values, e.g. a :class:`plantlab.plants.references.JointTrajectory`'s
            acceleration); laws that do not need it ignore it.
        **params
            The law's parameters (gains, weights, ...).
        """
        return cls(**params)

    def state_feedback(self) -> Callable[[np.ndarray], np.ndarray] | None:
        """The law as a function of the plant's measured outputs, for a plant that
        evaluates it continuously between samples; ``None`` (default) if there is none."""
        return None

    def reset(self) -> None:
        """Forget internal state (integrators, warm starts, adaptive weights)."""

    def compute(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Return the input for time ``t`` given measurement ``y`` and reference ``r``.

        Records ``solve_ms`` (wall time of this call) in :attr:`stats`.
        """
        start = time.perf_counter()
        self.stats = {}
        u = np.asarray(self._compute(t, np.asarray(y, float), np.asarray(r, float)), float)
        self.stats["solve_ms"] = 1e3 * (time.perf_counter() - start)
        return u.reshape(-1)

    def _compute(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """Name and parameters (JSON-serialisable) for trajectory metadata."""
        return {"controller": self.name}


def as_matrix(value: Any, shape: tuple[int, int], what: str) -> np.ndarray:
    """``value`` as a float matrix of ``shape`` (a scalar or vector becomes a diagonal)."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0 and shape[0] == shape[1]:
        arr = np.full(shape[0], float(arr))
    if arr.ndim == 1 and shape[0] == shape[1] and arr.size == shape[0]:
        arr = np.diag(arr)
    if arr.shape != shape:
        raise ControllerError(f"{what} must have shape {shape}, got {np.shape(value)}")
    if not np.all(np.isfinite(arr)):
        raise ControllerError(f"{what} must be finite")
    return arr


def as_vector(value: Any, n: int, what: str) -> np.ndarray:
    """``value`` as a finite float vector of length ``n`` (a scalar is broadcast)."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ControllerError(f"{what} must have length {n}, got shape {np.shape(value)}")
    if not np.all(np.isfinite(arr)):
        raise ControllerError(f"{what} must be finite")
    return arr
