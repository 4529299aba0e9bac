"""A learned policy as a controller: ``u = policy(observation)``.

:class:`PolicyController` turns any ``predict(observation) -> action`` (a trained
stable-baselines3 agent's deterministic policy, a torch network, ...) into a
:class:`plantlab.controllers.base.Controller`, so that a learned controller runs through
the same :func:`plantlab.plants.rollout.rollout` as the classical ones. Its observation is
the environments' (:mod:`plantlab.envs`): the measured outputs, then the reference for a
tracking task, extended by :class:`ObservationHistory` when the policy was trained on past
observations and actions.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from plantlab.controllers.base import Controller, ControllerError


class ObservationHistory:
    """The latest ``observations`` observations and ``actions`` actions, newest first, as
    one vector ``[o_k, o_(k-1), .., a_(k-1), a_(k-2), ..]`` (before the first sample: the
    first observation repeated and zero actions), like an NNARX regressor.

    Parameters
    ----------
    size, nu : int
        Observation and action lengths.
    observations, actions : int
        How many of each the vector holds (``observations >= 1``).
    """

    def __init__(self, size: int, nu: int, observations: int = 1, actions: int = 0) -> None:
        if observations < 1 or actions < 0:
            raise ControllerError("a history needs observations >= 1 and actions >= 0")
        self.size, self.nu = int(size), int(nu)
        self.observations, self.actions = int(observations), int(actions)
        self._obs = np.zeros((self.observations, self.size))
        self._act = np.zeros((self.actions, self.nu))

    @property
    def length(self) -> int:
        """Length of :meth:`vector`."""
        return self.observations * self.size + self.actions * self.nu

    def reset(self, observation: np.ndarray) -> np.ndarray:
        """Start from ``observation``; return the vector."""
        self._obs[:] = np.asarray(observation, float)
        self._act[:] = 0.0
        return self.vector()

    def update(self, observation: np.ndarray, action: np.ndarray) -> np.ndarray:
        """Append the action just applied and the observation it led to."""
        self._obs = np.roll(self._obs, 1, axis=0)
        self._obs[0] = observation
        if self.actions:
            self._act = np.roll(self._act, 1, axis=0)
            self._act[0] = action
        return self.vector()

    def vector(self) -> np.ndarray:
        return np.concatenate([self._obs.ravel(), self._act.ravel()])


class PolicyController(Controller):
    """``u = predict(history(observation))`` (module docstring).

    Parameters
    ----------
    predict : callable
        ``predict(vector) -> action`` (``nu`` values).
    tracking : bool
        Whether the observation holds the reference after the outputs.
    history : ObservationHistory, optional
        Past observations and actions the policy sees (default: the observation alone).
    name : str
        Name in trajectories.
    """

    name = "policy"

    def __init__(self, predict: Callable[[np.ndarray], Any], tracking: bool,
                 history: ObservationHistory | None = None, name: str = "policy") -> None:
        super().__init__()
        self.predict, self.tracking, self.history = predict, bool(tracking), history
        self.name = name
        self._action: np.ndarray | None = None

    def reset(self) -> None:
        self._action = None

    def _compute(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        obs = np.concatenate([y, r]) if self.tracking else y
        if self.history is not None:
            obs = (self.history.reset(obs) if self._action is None
                   else self.history.update(obs, self._action))
        self._action = np.asarray(self.predict(obs), float).reshape(-1)
        return self._action

    def describe(self) -> dict[str, Any]:
        hist = self.history
        return {"controller": self.name, "tracking": self.tracking,
                "history": None if hist is None else {"observations": hist.observations,
                                                      "actions": hist.actions}}
