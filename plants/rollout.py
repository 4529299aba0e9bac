"""Closed-loop simulation of a plant with a controller: :func:`rollout`, the one loop.

Every mode of every study is a :func:`rollout` with a different plant: the MuJoCo plant
(physics mode), a :class:`plantlab.plants.model_plant.ModelPlant` integrating the study's
ODE by RK4 (paper mode) or by the predictor's own Euler step (Euler-plant mode). A
:class:`Scenario` bundles what a run starts from and is driven by.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from plantlab.plants.constraints import Constraint, unique_names
from plantlab.plants.disturbances import Sample, as_channels
from plantlab.plants.errors import PlantError, check_finite, finite
from plantlab.plants.progress import progress as progress_bar
from plantlab.plants.trajectory import Trajectory, package_versions

Signal = Callable[[float], Sequence[float]]


class PlantLike(Protocol):
    """What :func:`rollout` needs of a plant (:class:`plants.base.Plant`, ``LinearPlant``)."""

    name: str
    dt: float
    nx: int
    ny: int
    nu: int
    nw: int

    def reset(self, x0: Sequence[float] | None = None) -> np.ndarray: ...

    def state(self) -> np.ndarray: ...

    def positions(self) -> np.ndarray: ...

    def step(self, u: Sequence[float], w: Sequence[float] | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...

    def describe(self) -> dict[str, Any]: ...


class ControllerLike(Protocol):
    """What :func:`rollout` needs of a controller (see ``controllers.base.Controller``)."""

    stats: dict[str, float]

    def reset(self) -> None: ...

    def compute(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray: ...

    def state_feedback(self) -> Callable[[np.ndarray], np.ndarray] | None: ...

    def describe(self) -> dict[str, Any]: ...


@dataclasses.dataclass(frozen=True)
class Scenario:
    """What a closed-loop run starts from and is driven by (arguments of :func:`rollout`).

    Attributes
    ----------
    x0 : array_like, optional
        Initial declared state (``None``: the plant's default state).
    reference : callable or array_like, optional
        ``r(t)`` with the shape of the plant's outputs, or a constant (default zeros).
    disturbance : optional
        What :func:`rollout` takes as its disturbance.
    duration : float
        Simulated time (s).
    """

    x0: Sequence[float] | None = None
    reference: Signal | Sequence[float] | None = None
    disturbance: Any = None
    duration: float = 10.0

    def run(self, plant: PlantLike, controller: ControllerLike, **options: Any) -> Trajectory:
        """:func:`rollout` of this scenario (``options``: its keyword arguments)."""
        options.setdefault("duration", self.duration)
        return rollout(plant, controller, self.reference, x0=self.x0,
                       disturbance=self.disturbance, **options)


def as_signal(value: Signal | Sequence[float] | None, n: int, what: str) -> Signal:
    """``value`` as a function of time: ``None`` is zeros, a constant is checked for its
    length ``n`` and finiteness, a callable is returned as it is."""
    if value is None:
        zeros = np.zeros(n)
        return lambda t: zeros
    if callable(value):
        return value
    const = np.asarray(value, dtype=float).reshape(-1)
    if const.shape != (n,):
        raise PlantError(f"constant {what} must have length {n}, got {const.size}")
    check_finite(const, what)
    return lambda t: const


class Harness:
    """A plant with its disturbance channels and constraints, one sample at a time: the
    mechanism :func:`rollout` and the environments share.

    Sample ``k`` (time ``k dt``): :meth:`observe` samples every channel in the state at the
    sample's start and returns the measurement the controller sees (with the observation
    disturbance); :meth:`apply` adds the action disturbance to the commanded input, holds
    the body wrenches and the plant's disturbance vector, steps the plant and evaluates the
    constraints on that sample's state, applied input and noise-free output.

    Parameters
    ----------
    plant : PlantLike
    disturbance : optional
        Anything :func:`plantlab.plants.disturbances.as_channels` takes.
    constraints : sequence of Constraint, optional
    """

    def __init__(self, plant: PlantLike, disturbance: Any = None,
                 constraints: Sequence[Constraint] = ()) -> None:
        self.plant = plant
        self.channels = as_channels(disturbance, plant)
        self.constraints = tuple(c.bind(plant) for c in unique_names(constraints))
        self._plain = not self.channels.injections
        self._outputs = any(c.signal == "output" for c in self.constraints)
        self.k = 0
        self.x = np.zeros(plant.nx)
        self.sample: Sample | None = None

    @property
    def time(self) -> float:
        """Time of the coming sample (s)."""
        return self.k * self.plant.dt

    def reset(self, x0: Sequence[float] | None = None, seed: int | None = None) -> None:
        """Reset the plant to ``x0`` and restart the disturbances (from ``seed`` if given)."""
        self._y = self.plant.reset(x0)
        self.channels.reset(seed)
        self.k = 0
        self.sample = None

    def observe(self) -> np.ndarray:
        """Sample the channels at the coming sample; the measurement the controller sees."""
        self.x = self.plant.state()
        self.sample = self.channels.sample(self.time, self.x)
        if self._outputs:
            self._y_true = self.plant.output()
        return self._y if self._plain else self._y + self.sample.observation

    def apply(self, u: np.ndarray, step: Callable[..., tuple] | None = None
              ) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
        """Step the plant with ``u`` over the observed sample (``step``: the plant's step
        function to use); return the applied input, the saturation flags and each
        constraint's excess over the sample."""
        s = self.sample
        if s is None:
            raise PlantError("observe the sample before applying an input")
        for body, wrench in s.wrenches.items():
            self.plant.hold_body_wrench(body, wrench)
        u_in = u if self._plain else u + s.action
        self._y, applied, saturated = (step or self.plant.step)(u_in, s.dynamics)
        values = {"state": self.x, "input": applied}
        if self._outputs:
            values["output"] = self._y_true
        excess = {c.name: c.excess(values[c.signal]) for c in self.constraints}
        self.k += 1
        self.sample = None
        return applied, saturated, excess


def rollout(
    plant: PlantLike,
    controller: ControllerLike,
    reference: Signal | Sequence[float] | None = None,
    duration: float = 10.0,
    x0: Sequence[float] | None = None,
    disturbance: Any = None,
    progress: bool = False,
    metadata: dict[str, Any] | None = None,
    stop: Callable[[float, np.ndarray], bool] | None = None,
    constraints: Sequence[Constraint] = (),
) -> Trajectory:
    """Simulate ``plant`` under ``controller`` for ``duration`` seconds.

    Parameters
    ----------
    plant : Plant
        The plant; it is reset to ``x0`` (or its default state) first.
    controller : Controller
        Called once per sample as ``u = controller.compute(t, y, r)``.
    reference : callable or array_like, optional
        ``r(t)`` with the shape of the plant's outputs, or a constant (default zeros).
    duration : float
        Simulated time in seconds; ``round(duration / plant.dt)`` samples are taken.
    x0 : array_like, optional
        Initial declared state.
    disturbance : optional
        ``w(t)`` or a constant with the shape of the plant's disturbance vector, a
        :class:`plantlab.plants.disturbances.Disturbance` on it, or
        :class:`plantlab.plants.disturbances.Channels` (observation, action and dynamics
        channels); held per sample. The values are recorded: the plant's vector as
        ``disturbance``, the other channels in ``injected``.
    progress : bool
        Show a progress bar.
    metadata : dict, optional
        Extra entries merged into the trajectory metadata.
    stop : callable, optional
        ``stop(t, x)`` on the state at the start of each sample; the run ends (without
        that sample) the first time it is true, e.g. on convergence.
    constraints : sequence of Constraint, optional
        Evaluated every sample; each one's excess is recorded in ``constraints``.

    A plant that evaluates the law continuously (``plant.continuous_law``, a
    :class:`plantlab.plants.model_plant.ModelPlant` so configured) receives the
    controller's :meth:`state_feedback` law for the sample, besides its input. Scalar
    statistics of the plant's last step (``plant.stats``, e.g. a running cost it
    integrates) are recorded beside the controller's, as ``plant_<name>``.

    Raises
    ------
    PlantError
        On a bad reference, disturbance or initial state, or when the controller returns
        a non-finite input (nothing is recorded past that point).
    """
    if not (np.isfinite(duration) and duration > 0):
        raise PlantError(f"duration must be a positive number of seconds, got {duration!r}")
    n = max(1, int(round(duration / plant.dt)))
    ref = as_signal(reference, plant.ny, "reference")
    harness = Harness(plant, disturbance, constraints)
    nq = len(plant.positions())
    rec = {
        "time": np.arange(n) * plant.dt,
        "state": np.empty((n, plant.nx)),
        "output": np.empty((n, plant.ny)),
        "reference": np.empty((n, plant.ny)),
        "u_commanded": np.empty((n, plant.nu)),
        "u_applied": np.empty((n, plant.nu)),
        "saturated": np.zeros((n, plant.nu), dtype=bool),
        "disturbance": np.empty((n, plant.nw)),
        "qpos": np.empty((n, nq)),
    }
    sizes = {"observation": plant.ny, "action": plant.nu}
    injected = {key: np.empty((n, sizes.get(key, 6))) for key in harness.channels.keys()}
    limits = {c.name: np.empty(n) for c in harness.constraints}
    stats: dict[str, np.ndarray] = {}
    harness.reset(x0)
    controller.reset()
    step = _step_function(plant, controller)
    done = n
    times, states, qpos, outputs, references, disturbances, commanded, applied, saturated = (
        rec[key] for key in ("time", "state", "qpos", "output", "reference", "disturbance",
                             "u_commanded", "u_applied", "saturated"))
    for k in progress_bar(range(n), enabled=progress, desc=f"rollout {plant.name}",
                          unit="step"):
        t = times[k]
        y = harness.observe()
        x, sample = harness.x, harness.sample
        if stop is not None and stop(t, x):
            done = k
            break
        r = np.asarray(ref(t), dtype=float)
        states[k] = x
        qpos[k] = plant.positions()
        outputs[k] = y
        references[k] = r
        disturbances[k] = sample.dynamics
        for key, values in injected.items():
            values[k] = (sample.wrenches[key[5:]] if key.startswith("body_")
                         else getattr(sample, key))
        u = controller.compute(t, y, r)
        if u.shape != (plant.nu,) or not finite(u):
            raise PlantError(
                f"controller {controller.describe().get('controller')} returned input "
                f"{u.tolist()} at t={t:.4f} s (need {plant.nu} finite values)"
            )
        commanded[k] = u
        applied[k], saturated[k], excess = harness.apply(u, step)
        for name, value in excess.items():
            limits[name][k] = value
        _record(stats, controller.stats, k, n)
        _record(stats, getattr(plant, "stats", {}), k, n, "plant_")
    rec = {key: value[:done] for key, value in rec.items()}
    stats = {key: value[:done] for key, value in stats.items()}
    meta = {
        "plant": plant.describe(),
        "controller": controller.describe(),
        "duration": done * plant.dt,
        "x0": (rec["state"][0] if done else plant.state()).tolist(),
        "versions": package_versions(),
    }
    meta.update(metadata or {})
    return Trajectory(**rec, final_state=plant.state(), stats=stats, metadata=meta,
                      injected={k: v[:done] for k, v in injected.items()},
                      constraints={k: v[:done] for k, v in limits.items()})


def _record(stats: dict[str, np.ndarray], values: dict[str, float], k: int, n: int,
            prefix: str = "") -> None:
    """Store sample ``k`` of each statistic (an array of ``n`` NaNs on first sight)."""
    for key, value in values.items():
        column = stats.get(prefix + key)
        if column is None:
            column = stats[prefix + key] = np.full(n, np.nan)
        column[k] = value


def _step_function(plant: PlantLike, controller: ControllerLike
                   ) -> Callable[[np.ndarray, np.ndarray], tuple]:
    """``plant.step``, given the controller's state-feedback law where the plant
    evaluates the law continuously."""
    if not getattr(plant, "continuous_law", False):
        return plant.step
    law = controller.state_feedback()
    if law is None:
        raise PlantError(f"{plant.name} evaluates the control law continuously, but controller "
                         f"{controller.describe().get('controller')} has no state-feedback law")
    return lambda u, w: plant.step(u, w, law=law)
