"""Plants by name."""

from __future__ import annotations

import importlib
from typing import Any

from plantlab.plants.base import Plant
from plantlab.plants.errors import PlantError

_PLANTS = {
    "pneumatic": "plantlab.plants.pneumatic:PneumaticServo",
    "cartpole": "plantlab.plants.cartpole:CartPole",
    "omni": "plantlab.plants.omni:OmniRobot",
    "helicopter": "plantlab.plants.helicopter:PlanarHelicopter",
    "helicopter-nominal": "plantlab.plants.helicopter:NominalHelicopter",
    "arm": "plantlab.plants.arm:RehabArm",
    "arm-nominal": "plantlab.plants.arm:NominalRehabArm",
}


def plant_names() -> list[str]:
    """Names of all registered plants."""
    return list(_PLANTS)


def plant_class(name: str) -> type[Plant]:
    """The :class:`Plant` subclass registered as ``name``."""
    if name not in _PLANTS:
        raise PlantError(f"unknown plant {name!r}; known: {', '.join(_PLANTS)}")
    module, cls = _PLANTS[name].split(":")
    return getattr(importlib.import_module(module), cls)


def make(name: str, **kwargs: Any) -> Plant:
    """Build the plant ``name`` with constructor arguments and parameter overrides."""
    return plant_class(name)(**kwargs)
