"""Experiments by name: ``run(out, quick, seed) -> metrics dict``."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from experiments import cartpole_lqr, pneumatic_nngpc

EXPERIMENTS: dict[str, Callable[..., dict[str, Any]]] = {
    "pneumatic-nngpc": pneumatic_nngpc.run,
    "cartpole-lqr": cartpole_lqr.run,
}


def experiment_names() -> list[str]:
    return list(EXPERIMENTS)


def run_experiment(name: str, out: Path, quick: bool = False, seed: int = 0) -> dict[str, Any]:
    if name not in EXPERIMENTS:
        raise ValueError(f"unknown experiment {name!r}; known: {', '.join(EXPERIMENTS)}")
    return EXPERIMENTS[name](out, quick=quick, seed=seed)
