"""Every plant as a Gymnasium environment: :class:`PlantEnv`.

``gymnasium.make("plantlab/CartPole-v0")`` after ``import plantlab`` (the ids:
:mod:`plantlab.envs.registration`), or ``PlantEnv("cartpole")``. Spaces come from the
plant's declared signals and limits: the action space is the input box ``[u_min, u_max]``
(a plant's input beyond it is saturated by the plant and reported in ``info``, never
clipped here), the observation space is unbounded (outputs, then the reference when the
task tracks one). Seeding follows Gymnasium: ``reset(seed=...)`` seeds ``np_random``,
which draws the initial state's spread and the disturbances' seeds. ``render()``
(``render_mode="rgb_array"``, for plants with a MuJoCo model) uses plantlab's off-screen
renderer.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces

from plantlab.envs.episode import Episode
from plantlab.plants.disturbances import Channels
from plantlab.plants.errors import PlantError
from plantlab.studies.tasks import Task


class PlantEnv(gymnasium.Env):
    """A plant under its task (:class:`plantlab.envs.episode.Episode`).

    Parameters
    ----------
    plant : str
        Registered plant name.
    task : Task, optional
        Default: the plant's study task.
    done_on_violation : bool
        End an episode at a constraint violation.
    disturbance : Channels, optional
        Extra disturbances on the observation, action or dynamics channel.
    render_mode : {None, "rgb_array"}
    width, height : int
        Rendered frame size (pixels).
    **plant_options
        Plant constructor arguments over the task's.

    ``info`` of each step: ``time``, ``u_applied``, ``saturated`` (per input),
    ``constraint_excess`` (per constraint, ``> 0`` violated), ``violated``; ``diverged``
    (the reason) when the simulation diverged, which ends the episode.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, plant: str = "cartpole", task: Task | None = None,
                 done_on_violation: bool = False, disturbance: Channels | None = None,
                 render_mode: str | None = None, width: int = 320, height: int = 240,
                 **plant_options: Any) -> None:
        if render_mode not in (None, "rgb_array"):
            raise PlantError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.episode = Episode(plant, task, done_on_violation, disturbance, **plant_options)
        p = self.episode.plant
        self.action_space = spaces.Box(p.u_min, p.u_max, dtype=np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf,
                                            (self.episode.observation_size,), np.float64)
        renderable = isinstance(getattr(p, "model", None), mujoco.MjModel)
        if render_mode is not None and not renderable:
            raise PlantError(f"{p.name} has no MuJoCo model to render")
        self.metadata = {"render_modes": ["rgb_array"] if renderable else [],
                         "render_fps": max(1, round(1.0 / p.dt))}
        self.render_mode = render_mode
        self._size = (width, height)
        self._renderer: Any = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``options={"x0": [...]}`` sets the initial state."""
        super().reset(seed=seed)
        x0 = (options or {}).get("x0")
        obs = self.episode.reset(self.np_random, x0)
        return obs, {"time": 0.0}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        out = self.episode.step(action)
        return out.observation, out.reward, out.terminated, out.truncated, out.info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        if self._renderer is None:
            from plantlab.plants.video import FrameRenderer

            self._renderer = FrameRenderer(self.episode.plant, *self._size)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
