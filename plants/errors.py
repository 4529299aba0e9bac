"""Errors raised for bad input to plants, rollouts and their files."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np

from plantlab.errors import PlantlabError


class PlantError(PlantlabError):
    """Bad input to a plant: unknown name or parameter, wrong shape, NaN or inf, bad file."""


def finite(values: np.ndarray) -> bool:
    """Whether the float array ``values`` holds only finite numbers (for the short vectors
    of a control step, ``math.isfinite`` over the Python floats is 5x faster than numpy)."""
    if values.size <= 64:
        return all(map(math.isfinite, values.ravel().tolist()))
    return bool(np.isfinite(values).all())


def check_finite(values: np.ndarray, what: str) -> None:
    """Raise :class:`PlantError` naming ``what`` if ``values`` holds NaN or inf."""
    if not finite(np.asarray(values, dtype=float)):
        raise PlantError(f"{what} must be finite, got {np.asarray(values).tolist()}")


def kind_and_arguments(config: Any, kinds: Mapping[str, type], where: str, what: str,
                       known: Callable[[type], Iterable[str]]) -> tuple[type, dict[str, Any]]:
    """The class a declarative table ``{kind, ...}`` names among ``kinds`` and its other
    keys, refusing a non-table, an unknown kind or a key ``known(cls)`` does not list
    (errors name the key path ``where``; ``what`` names the thing, e.g. "disturbance")."""
    if not isinstance(config, dict):
        raise PlantError(f"{where}: expected a table with a kind, got {config!r}")
    kind = config.get("kind")
    if kind not in kinds:
        raise PlantError(f"{where}.kind: one of {', '.join(kinds)}, got {kind!r}")
    cls = kinds[kind]
    args = {k: v for k, v in config.items() if k != "kind"}
    accepted = sorted(known(cls))
    unknown = sorted(set(args) - set(accepted))
    if unknown:
        raise PlantError(f"{where}.{unknown[0]}: unknown key for a {kind} {what} (known: "
                         f"{', '.join(accepted)})")
    return cls, args
