"""Open-loop signal playback."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from plantlab.controllers.base import Controller, ControllerError


class Playback(Controller):
    """Replay ``u(t)`` with a zero-order hold: ``values[i]`` from ``times[i]`` on."""

    name = "playback"

    def __init__(self, times: Sequence[float], values: Any) -> None:
        super().__init__()
        self.times = np.asarray(times, dtype=float).reshape(-1)
        self.values = np.asarray(values, dtype=float).reshape(self.times.size, -1)
        if self.times.size == 0 or np.any(np.diff(self.times) <= 0):
            raise ControllerError("playback times must be non-empty and increasing")
        if not np.all(np.isfinite(self.values)):
            raise ControllerError("playback values must be finite")

    def _compute(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        i = max(0, int(np.searchsorted(self.times, t + 1e-12, side="right")) - 1)
        return self.values[i]

    def describe(self) -> dict[str, Any]:
        return {"controller": self.name, "samples": int(self.times.size)}
