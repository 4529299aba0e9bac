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

    @classmethod
    def from_plant(cls, plant: Any, reference: Any = None, file: str | None = None,
                   u: Any = None) -> Playback:
        """Replay ``file`` (``.npz`` with arrays ``time`` and ``u`` or ``u_applied``, e.g. a
        saved trajectory) or hold the constant ``u``.

        Raises
        ------
        ControllerError
            Without a file or ``u``, or for a file that cannot be read.
        """
        if file is not None:
            try:
                with np.load(file, allow_pickle=False) as z:
                    return cls(z["time"], z["u"] if "u" in z.files else z["u_applied"])
            except (OSError, KeyError, ValueError) as exc:
                raise ControllerError(f"playback cannot read {file}: {exc}") from exc
        if u is None:
            raise ControllerError("playback needs file=PATH.npz (arrays time, u) or u=VALUES")
        return cls([0.0], np.broadcast_to(np.asarray(u, float), (1, plant.nu)))

    def _compute(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        i = max(0, int(np.searchsorted(self.times, t + 1e-12, side="right")) - 1)
        return self.values[i]

    def describe(self) -> dict[str, Any]:
        return {"controller": self.name, "samples": int(self.times.size)}
