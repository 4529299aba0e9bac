"""Errors raised for bad input to plants, rollouts and their files."""

from __future__ import annotations

import numpy as np

from plantlab.errors import PlantlabError


class PlantError(PlantlabError):
    """Bad input to a plant: unknown name or parameter, wrong shape, NaN or inf, bad file."""


def check_finite(values: np.ndarray, what: str) -> None:
    """Raise :class:`PlantError` naming ``what`` if ``values`` holds NaN or inf."""
    if not np.all(np.isfinite(values)):
        raise PlantError(f"{what} must be finite, got {np.asarray(values).tolist()}")
