"""Collecting identification data from a plant.

An integrating plant (the pneumatic servo drifts to a stop within 20-120 s under any
zero-mean open-loop input) cannot be excited open loop for 300 s. Data are therefore
collected under a weak stabilising proportional feedback towards random set-point levels
with the excitation added to its output (SPEC §1; the same idea as the study's Fig. 2):

``u(t) = sat(kp (level(t) - y(t)) + e(t))``

The recorded input is the input actually applied, so the data describe the plant, not the
loop; the feedback only keeps the output inside the operating range. The loop is a
:func:`plantlab.plants.rollout.rollout` of the plant under :class:`ExcitedLoop`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from plantlab.identification.dataset import Dataset
from plantlab.identification.errors import IdentificationError
from plantlab.identification.excitation import BurstExcitation, burst_excitation
from plantlab.identification.nnarx import NNARXModel
from plantlab.plants.base import Plant
from plantlab.plants.rollout import rollout
from plantlab.plants.trajectory import package_versions


@dataclasses.dataclass(frozen=True)
class CollectionSettings:
    """How :func:`collect` excites the plant (output units of the plant's first output).

    ``level_range`` should cover the operating range (the pneumatic stroke -0.245..0.245 m
    minus a margin), ``kp`` is the stabilising gain (input units per output unit),
    ``amplitude`` the peak excitation added to the input.
    """

    level_range: tuple[float, float] = (-0.2, 0.2)
    kp: float = 15.0
    amplitude: float = 2.5
    burst_s: tuple[float, float] = (3.0, 9.0)
    settle_s: tuple[float, float] = (1.5, 5.0)
    switch_s: tuple[float, float] = (0.1, 0.6)


def collect(
    plant: Plant,
    samples: int,
    settings: CollectionSettings | None = None,
    seed: int = 0,
    progress: bool = False,
) -> Dataset:
    """Excite ``plant`` for ``samples`` samples and return the input-output dataset.

    Raises
    ------
    IdentificationError
        If the plant is not single-input or ``samples`` is too small to be useful (< 10).
    """
    settings = settings or CollectionSettings()
    if plant.nu != 1:
        raise IdentificationError(f"{plant.name} has {plant.nu} inputs; collect is SISO")
    if samples < 10:
        raise IdentificationError(f"collect needs at least 10 samples, got {samples}")
    signal = _signal(samples, plant.dt, settings, seed)
    loop = ExcitedLoop(settings.kp, signal, plant.dt)
    traj = rollout(plant, loop, duration=samples * plant.dt, progress=progress)
    u, y = traj.u_applied[:, 0], traj.output[:, 0]
    meta: dict[str, Any] = {
        "plant": plant.name,
        "plant_description": plant.describe(),
        "seed": seed,
        "excitation": {"kind": "burst", **dataclasses.asdict(settings)},
        "u_limits": [float(plant.u_min[0]), float(plant.u_max[0])],
        "input": plant.input_signal.names[0],
        "output": plant.output_signal.names[0],
        "versions": package_versions(),
    }
    return Dataset(u, y, plant.dt, meta)


class ExcitedLoop:
    """``u_k = kp (level_k - y_k) + e_k``: the collection loop as a rollout controller.

    Parameters
    ----------
    kp : float
        Stabilising proportional gain (input units per output unit).
    signal : BurstExcitation
        Set-point levels and the excitation, one value per sample.
    dt : float
        Sample time (s): sample ``k`` is the call at ``t = k dt``.
    """

    def __init__(self, kp: float, signal: BurstExcitation, dt: float) -> None:
        self.kp, self.signal, self.dt = float(kp), signal, float(dt)
        self.stats: dict[str, float] = {}

    def reset(self) -> None:
        """Stateless."""

    def compute(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        """The loop's command at sample ``round(t / dt)``."""
        k = int(round(t / self.dt))
        return np.array([self.kp * (self.signal.levels[k] - y[0]) + self.signal.excitation[k]])

    def state_feedback(self) -> None:
        """None: the command is held over each sample."""

    def describe(self) -> dict[str, Any]:
        return {"controller": "excited-p-loop", "kp": self.kp}


def _signal(samples: int, dt: float, settings: CollectionSettings, seed: int) -> BurstExcitation:
    return burst_excitation(samples, dt, settings.level_range, settings.amplitude,
                            settings.burst_s, settings.settle_s, settings.switch_s, seed)


def loop_simulation(model: NNARXModel, data: Dataset) -> np.ndarray:
    """Simulate ``model`` inside the feedback loop that collected ``data``.

    Free-run simulation of an integrating plant's model drifts whatever its accuracy
    (SPEC §1); run inside the same stabilising loop (same levels, excitation, gain and
    input limits, regenerated from the dataset's metadata) the model's output is comparable
    with the measured one. Returns the simulated output for every sample.
    """
    try:
        exc = dict(data.metadata["excitation"])
        seed, (u_lo, u_hi) = data.metadata["seed"], data.metadata["u_limits"]
    except KeyError as exc_err:
        raise IdentificationError(f"dataset was not recorded by collect(): {exc_err}") from exc_err
    exc.pop("kind", None)
    settings = CollectionSettings(**{k: tuple(v) if isinstance(v, list) else v
                                     for k, v in exc.items()})
    signal = _signal(len(data), data.dt, settings, seed)
    lags = model.lags
    y = data.y.copy()
    u = data.u.copy()
    k0 = lags.max_lag
    u_slots = lags.d + np.arange(lags.m)
    for t in range(k0, len(data)):
        y[t] = model.predict(np.r_[y[t - lags.n:t][::-1], u[t - u_slots]])
        u[t] = np.clip(settings.kp * (signal.levels[t] - y[t]) + signal.excitation[t], u_lo, u_hi)
    return y
