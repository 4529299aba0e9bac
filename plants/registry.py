"""Plants by name."""

from __future__ import annotations

import importlib
from typing import Any

from plants.base import Plant
from plants.errors import PlantError

_PLANTS = {
    "pneumatic": "plants.pneumatic:PneumaticServo",
    "cartpole": "plants.cartpole:CartPole",
    "omni": "plants.omni:OmniRobot",
    "helicopter": "plants.helicopter:PlanarHelicopter",
    "helicopter-nominal": "plants.helicopter:NominalHelicopter",
    "arm": "plants.arm:RehabArm",
    "arm-nominal": "plants.arm:NominalRehabArm",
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
