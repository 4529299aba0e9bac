"""Gymnasium ids for every registered plant: ``plantlab/<Name>-v0``.

The name is the plant's registry name in CamelCase (``cartpole`` -> ``CartPole``,
``helicopter-nominal`` -> ``HelicopterNominal``); :data:`SPECIAL` spells the ones plain
capitalisation gets wrong. Plugins' plants are registered too.
"""

from __future__ import annotations

SPECIAL = {"cartpole": "CartPole"}
"""Plant names whose CamelCase is not their capitalised parts."""


def env_id(plant: str) -> str:
    """The Gymnasium id of ``plant``."""
    name = SPECIAL.get(plant) or "".join(part.capitalize() for part in
                                         plant.replace("_", "-").split("-"))
    return f"plantlab/{name}-v0"


def register_environments() -> list[str]:
    """Register every plant's environment with Gymnasium (idempotent); return the ids."""
    import gymnasium

    from plantlab.plants.registry import plant_names

    ids = []
    for plant in plant_names():
        gid = env_id(plant)
        if gid not in gymnasium.registry:
            gymnasium.register(gid, entry_point="plantlab.envs.gym_env:PlantEnv",
                               kwargs={"plant": plant}, disable_env_checker=False)
        ids.append(gid)
    return ids
