"""Every plant as a dm_control environment: :func:`environment`.

A ``dm_control.rl.control.Environment`` of :class:`PlantPhysics` (a ``control.Physics``
over the episode's plant) and :class:`PlantTask` (a ``control.Task``: the study's task,
reward and termination), returning ``dm_env.TimeStep`` s. ``random=`` (an int or a
``numpy.random.RandomState``) seeds the initial state's spread and the disturbances, as
in dm_control's suite. Observations: ``{"output": y}`` and, for a tracking task,
``"reference": r``. The last step of an episode has discount 0 after a divergence or a
violation with ``done_on_violation``, and 1 at the time limit.
"""

from __future__ import annotations

import collections
from typing import Any

import numpy as np
from dm_control.rl import control
from dm_env import specs

from plantlab.envs.episode import Episode, StepResult
from plantlab.plants.disturbances import Channels
from plantlab.studies.tasks import Task


class PlantPhysics(control.Physics):
    """dm_control's ``Physics`` over an :class:`Episode`: one ``step`` is one sample."""

    def __init__(self, episode: Episode) -> None:
        self.episode = episode
        self._action = np.zeros(episode.plant.nu)
        self.last: StepResult | None = None
        self._renderer: Any = None
        self._renderer_size = (0, 0)

    def set_control(self, control_: np.ndarray) -> None:
        self._action = np.asarray(control_, float)

    def step(self, n_sub_steps: int = 1) -> None:
        for _ in range(n_sub_steps):
            self.last = self.episode.step(self._action)
            if self.last.terminated:
                break

    def time(self) -> float:
        harness = self.episode.harness
        return 0.0 if harness is None else harness.time

    def timestep(self) -> float:
        return self.episode.plant.dt

    def reset(self) -> None:
        self.last = None

    def after_reset(self) -> None:
        pass

    def render(self, height: int = 240, width: int = 320, **_: Any) -> np.ndarray:
        """The current frame (plantlab's off-screen renderer)."""
        from plantlab.plants.video import FrameRenderer

        if self._renderer is None or self._renderer_size != (width, height):
            self._renderer = FrameRenderer(self.episode.plant, width, height)
            self._renderer_size = (width, height)
        return self._renderer.render()


class PlantTask(control.Task):
    """The study's task as a dm_control ``Task`` (reward and termination from
    :class:`Episode`)."""

    def __init__(self, random: int | np.random.RandomState | None = None) -> None:
        if not isinstance(random, np.random.RandomState):
            random = np.random.RandomState(random)
        self.random = random

    def initialize_episode(self, physics: PlantPhysics) -> None:
        rng = np.random.default_rng(self.random.randint(2**31 - 1))
        physics.episode.reset(rng)

    def before_step(self, action: np.ndarray, physics: PlantPhysics) -> None:
        physics.set_control(action)

    def action_spec(self, physics: PlantPhysics) -> specs.BoundedArray:
        p = physics.episode.plant
        return specs.BoundedArray((p.nu,), np.float64, p.u_min, p.u_max,
                                  name=",".join(p.input_signal.names))

    def observation_spec(self, physics: PlantPhysics) -> collections.OrderedDict:
        ny = physics.episode.plant.ny
        out = collections.OrderedDict(output=specs.Array((ny,), np.float64, "output"))
        if physics.episode.task.tracking:
            out["reference"] = specs.Array((ny,), np.float64, "reference")
        return out

    def get_observation(self, physics: PlantPhysics) -> collections.OrderedDict:
        obs = physics.episode.observation
        ny = physics.episode.plant.ny
        out = collections.OrderedDict(output=obs[:ny].copy())
        if physics.episode.task.tracking:
            out["reference"] = obs[ny:].copy()
        return out

    def get_reward(self, physics: PlantPhysics) -> float:
        return 0.0 if physics.last is None else float(physics.last.reward)

    def get_termination(self, physics: PlantPhysics) -> float | None:
        last = physics.last
        if last is None:
            return None
        if last.terminated:
            return 0.0
        return 1.0 if last.truncated else None


def environment(plant: str = "cartpole", task: Task | None = None,
                done_on_violation: bool = False, disturbance: Channels | None = None,
                random: int | np.random.RandomState | None = None,
                **plant_options: Any) -> control.Environment:
    """The dm_control environment of ``plant`` (arguments as for
    :class:`plantlab.envs.episode.Episode`; ``random`` seeds it)."""
    episode = Episode(plant, task, done_on_violation, disturbance, **plant_options)
    return control.Environment(PlantPhysics(episode), PlantTask(random),
                               time_limit=float("inf"), n_sub_steps=1)
