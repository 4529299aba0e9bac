"""Errors raised for bad input to plants, controllers and rollouts."""

from __future__ import annotations

import numpy as np


class PlantError(ValueError):
    """Bad input to a plant: unknown name or parameter, wrong shape, NaN or inf."""


def check_finite(values: np.ndarray, what: str) -> None:
    """Raise :class:`PlantError` naming ``what`` if ``values`` holds NaN or inf."""
    if not np.all(np.isfinite(values)):
        raise PlantError(f"{what} must be finite, got {np.asarray(values).tolist()}")
