"""Physically modelled MuJoCo plants, rollouts, batches, video and plots.

The shortcuts below load lazily, so that ``plantlab.plants.registry`` (plant names) is
cheap to import.
"""

from __future__ import annotations

from typing import Any

__all__ = ["Plant", "PlantError", "Signal", "make", "plant_names"]


def __getattr__(name: str) -> Any:
    if name in ("Plant", "Signal"):
        from plantlab.plants import base

        return getattr(base, name)
    if name == "PlantError":
        from plantlab.plants.errors import PlantError

        return PlantError
    if name in ("make", "plant_names"):
        from plantlab.plants import registry

        return getattr(registry, name)
    raise AttributeError(f"module 'plantlab.plants' has no attribute {name!r}")
