"""Physically modelled MuJoCo plants, rollouts, batches, video and plots."""

from __future__ import annotations

from plantlab.plants.base import Plant, Signal
from plantlab.plants.errors import PlantError
from plantlab.plants.registry import make, plant_names

__all__ = ["Plant", "PlantError", "Signal", "make", "plant_names"]
