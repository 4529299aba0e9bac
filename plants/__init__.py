"""Physically modelled MuJoCo plants, rollouts, batches, video and plots."""

from __future__ import annotations

import os

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"  # off-screen rendering without a display

from plants.base import Plant, Signal  # noqa: E402
from plants.errors import PlantError  # noqa: E402
from plants.registry import make, plant_names  # noqa: E402

__all__ = ["Plant", "PlantError", "Signal", "make", "plant_names"]
