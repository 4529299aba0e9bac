"""MJCF models of the plantlab plants (one XML per plant, shared visual defaults)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from plantlab.errors import PlantlabError


def path(name: str) -> Path:
    """Return the path of the shipped MJCF file ``name`` (e.g. ``"cartpole.xml"``).

    Raises
    ------
    PlantlabError
        If no such file ships with the package.
    """
    p = Path(str(resources.files(__name__).joinpath(name)))
    if not p.is_file():
        raise PlantlabError(f"no MJCF model named {name!r} in {p.parent}")
    return p
