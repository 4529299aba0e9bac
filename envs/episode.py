"""One episode of a plant under its task: what the Gymnasium and dm_control environments
share (:class:`Episode`).

The episode builds the plant the task's study runs (``plant_options``, overridden by the
caller), drives it through :class:`plantlab.plants.rollout.Harness` (the disturbance
channels and constraints of :func:`plantlab.plants.rollout.rollout`) and turns the task's
cost into the reward (:mod:`plantlab.studies.tasks`). Observation: the measured outputs,
followed by the reference at the same time when the task tracks one. The episode ends
(``terminated``) when the simulation diverges or, with ``done_on_violation``, when a
constraint is violated, and is truncated after the task's duration. Ending on a divergence
or a violation charges the samples left at the task's ``failure_cost`` each (so that
failing early never pays where every reward is a cost). Each reset reseeds the plant's
measurement noise from the episode's generator, so an episode's noise follows the
environment's seed.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from plantlab import plants
from plantlab.plants.base import SampledPlant
from plantlab.plants.disturbances import Channels, as_channels
from plantlab.plants.errors import PlantError
from plantlab.plants.registry import plant_class
from plantlab.plants.rollout import Harness, as_signal
from plantlab.studies.tasks import Task, cost_function
from plantlab.studies.tasks import task as study_task


@dataclasses.dataclass
class StepResult:
    """What one :meth:`Episode.step` returns."""

    observation: np.ndarray
    reward: float
    terminated: bool
    truncated: bool
    info: dict[str, Any]


class Episode:
    """A plant, its task and the running episode.

    Parameters
    ----------
    plant : str
        A registered plant name (or a ``module:Class`` spec).
    task : Task, optional
        Default: the plant's study task (:func:`plantlab.studies.tasks.task`).
    done_on_violation : bool
        End the episode at the first sample that violates a task constraint.
    disturbance : Channels, optional
        Disturbances added to the task's own (observation and action noise, pushes, ...).
    **plant_options
        Plant constructor arguments over the task's ``plant_options``.
    """

    def __init__(self, plant: str = "cartpole", task: Task | None = None,
                 done_on_violation: bool = False, disturbance: Channels | None = None,
                 **plant_options: Any) -> None:
        cls = plant_class(plant)
        self.task = task if task is not None else study_task(cls)
        self.plant: SampledPlant = plants.make(plant, **{**self.task.plant_options,
                                                         **plant_options})
        self.done_on_violation = bool(done_on_violation)
        if disturbance is not None and not isinstance(disturbance, Channels):
            raise PlantError("disturbance must be plantlab.plants.disturbances.Channels")
        self.extra = disturbance
        self.cost = cost_function(self.task, self.plant)
        self.n_steps = max(1, int(round(self.task.duration / self.plant.dt)))
        self._reference = as_signal(self.task.reference, self.plant.ny, "task reference")
        self.observation_size = self.plant.ny * (2 if self.task.tracking else 1)
        self.harness: Harness | None = None
        self._u_prev = np.zeros(self.plant.nu)
        self._obs = np.zeros(self.observation_size)

    # ------------------------------------------------------------------ episode
    def _channels(self, seed: int) -> Channels:
        injections = list(self.extra.injections) if self.extra is not None else []
        if self.task.disturbance is not None:
            own = as_channels(self.task.disturbance(self.plant, seed), self.plant)
            injections += own.injections
            if own.signal is not None:
                raise PlantError(f"task {self.task.name}: the disturbance must be a "
                                 "plantlab Disturbance, not a plain function")
        return Channels(injections)

    def initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """The task's ``x0`` (or the plant's default) plus its uniform spread."""
        x0 = (self.plant.default_state() if self.task.x0 is None
              else np.asarray(self.task.x0, float).copy())
        if self.task.x0_spread is not None:
            spread = np.asarray(self.task.x0_spread, float)
            x0 = x0 + rng.uniform(-spread, spread)
        return x0

    def reset(self, rng: np.random.Generator, x0: Any = None) -> np.ndarray:
        """Start an episode from ``x0`` (default: :meth:`initial_state`), the disturbances
        seeded from ``rng``; return the first observation."""
        start = self.initial_state(rng) if x0 is None else np.asarray(x0, float)
        seed = int(rng.integers(2**31 - 1))
        self.plant.seed = seed + 2**31  # its measurement noise, apart from the disturbances'
        # streams (seed + 1000 i + j)
        self.harness = Harness(self.plant, self._channels(seed), self.task.constraints)
        self.harness.reset(start, seed)
        self._u_prev = np.zeros(self.plant.nu)
        self._obs = self._observe()
        return self._obs.copy()

    def _observe(self) -> np.ndarray:
        y = self.harness.observe()
        if not self.task.tracking:
            return y
        return np.concatenate([y, self.reference()])

    @property
    def observation(self) -> np.ndarray:
        """The latest observation."""
        return self._obs.copy()

    def reference(self) -> np.ndarray:
        """``r`` at the coming sample."""
        return np.asarray(self._reference(self.harness.time), float).reshape(-1)

    def step(self, action: Any) -> StepResult:
        """Hold ``action`` over one sample.

        Raises
        ------
        PlantError
            Before any reset, or for an action of the wrong shape or not finite (the plant
            is untouched).
        """
        harness = self.harness
        if harness is None:
            raise PlantError("reset the environment before stepping it")
        u = np.asarray(action, dtype=float).reshape(-1)
        if u.shape != (self.plant.nu,) or not np.all(np.isfinite(u)):
            raise PlantError(f"{self.plant.name}: the action must be {self.plant.nu} finite "
                             f"values, got {np.asarray(action).tolist()}")
        t = harness.time
        error = self.plant.output() - self.reference()
        try:
            applied, saturated, excess = harness.apply(u)
        except PlantError as exc:  # the simulation diverged: end the episode, at a cost
            left = self.n_steps - harness.k
            self.harness = None
            return StepResult(self._obs.copy(), -self.task.failure_cost * left, True, False,
                              {"time": t, "diverged": str(exc)})
        reward = -self.cost(error, applied, applied - self._u_prev)
        self._u_prev = applied
        violated = any(v > 0 for v in excess.values())
        self._obs = self._observe()
        info = {"time": t, "u_applied": applied, "saturated": saturated,
                "constraint_excess": excess, "violated": violated}
        terminated = self.done_on_violation and violated
        if terminated:  # the episode's remaining samples at the task's failure cost
            reward -= self.task.failure_cost * (self.n_steps - harness.k)
        truncated = not terminated and harness.k >= self.n_steps
        return StepResult(self._obs.copy(), reward, terminated, truncated, info)

    def describe(self) -> dict[str, Any]:
        """Plant, task and options (JSON-serialisable)."""
        return {"plant": self.plant.describe(), "task": self.task.name,
                "task_description": self.task.description,
                "done_on_violation": self.done_on_violation, "steps": self.n_steps,
                "extra_disturbance": None if self.extra is None else self.extra.config()}

