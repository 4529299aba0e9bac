"""Experiments by name: ``run(out, quick, seed) -> metrics dict``."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from plantlab.experiments import (
    adp_mujoco,
    adp_power_plant,
    cartpole_lqr,
    helicopter_hinf,
    omni_enmpc,
    pendulum_enmpc,
    pneumatic_nngpc,
    rehab_arm,
)

EXPERIMENTS: dict[str, Callable[..., dict[str, Any]]] = {
    "pneumatic-nngpc": pneumatic_nngpc.run,
    "rehab-arm": rehab_arm.run,
    "adp-power-plant": adp_power_plant.run,
    "adp-mujoco": adp_mujoco.run,
    "pendulum-enmpc": pendulum_enmpc.run,
    "omni-enmpc": omni_enmpc.run,
    "helicopter-hinf": helicopter_hinf.run,
    "cartpole-lqr": cartpole_lqr.run,
}
#: experiments that take ``robustness=True`` (``plantlab run NAME --robustness``)
ROBUSTNESS = {"rehab-arm"}


def experiment_names() -> list[str]:
    return list(EXPERIMENTS)


def run_experiment(name: str, out: Path, quick: bool = False, seed: int = 0,
                   robustness: bool = False) -> dict[str, Any]:
    """Run experiment ``name`` writing into ``out``; return its metrics dict."""
    if name not in EXPERIMENTS:
        raise ValueError(f"unknown experiment {name!r}; known: {', '.join(EXPERIMENTS)}")
    if robustness and name not in ROBUSTNESS:
        raise ValueError(f"experiment {name} has no robustness study")
    options = {"robustness": True} if robustness else {}
    return EXPERIMENTS[name](out, quick=quick, seed=seed, **options)
