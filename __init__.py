"""plantlab: physically modelled MuJoCo plants with plug-in controllers.

Subpackages (layers, lowest first; the contract is in ``pyproject.toml``):
``plantlab.mjcf`` (model files), ``plantlab.plants`` (plants, rollouts, trajectories,
video), ``plantlab.identification`` and ``plantlab.controllers``, ``plantlab.studies``
(what belongs to one study), ``plantlab.experiments``, ``plantlab.bench`` and
``plantlab.envs`` (Gymnasium and dm_control environments), ``plantlab.cli`` on top.
"""

from __future__ import annotations

import os

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"  # off-screen rendering without a display

from plantlab.envs.registration import register_environments  # noqa: E402
from plantlab.errors import PlantlabError  # noqa: E402

register_environments()  # gymnasium.make("plantlab/CartPole-v0") after `import plantlab`

__all__ = ["PlantlabError", "make", "plant_names"]


def __getattr__(name: str):
    """Lazy top-level shortcuts: ``plantlab.make`` and ``plantlab.plant_names``."""
    if name in ("make", "plant_names"):
        from plantlab import plants

        return getattr(plants, name)
    raise AttributeError(f"module 'plantlab' has no attribute {name!r}")
