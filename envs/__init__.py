"""Gymnasium and dm_control environments over plantlab's plants and their studies' tasks.

- :class:`plantlab.envs.gym_env.PlantEnv`: a ``gymnasium.Env`` (ids
  ``plantlab/<Name>-v0``, :mod:`plantlab.envs.registration`);
- :func:`plantlab.envs.dm_control_env.environment`: a dm_control
  ``control.Environment``;

both over one :class:`plantlab.envs.episode.Episode` (the plant, its task from
:mod:`plantlab.studies.tasks`, the disturbance channels and constraints of ``rollout``).
"""
