"""Gymnasium wrappers over :class:`plantlab.envs.gym_env.PlantEnv`."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from plantlab.controllers.policy import ObservationHistory


class HistoryObservation(gymnasium.Wrapper):
    """Observations extended by the past ones and the past actions
    (:class:`plantlab.controllers.policy.ObservationHistory`, the regressor a
    :class:`plantlab.controllers.policy.PolicyController` rebuilds in a rollout)."""

    def __init__(self, env: gymnasium.Env, observations: int = 4, actions: int = 4) -> None:
        super().__init__(env)
        size = env.observation_space.shape[0]
        nu = env.action_space.shape[0]
        self.history = ObservationHistory(size, nu, observations, actions)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.history.length,),
                                            np.float64)

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        return self.history.reset(obs), info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return (self.history.update(obs, np.asarray(action, float)), reward, terminated,
                truncated, info)
