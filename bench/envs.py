"""Environments: what the Gymnasium and dm_control wrappers cost, beside the bare plant and
dm_control's own suite.

Run ``python -m plantlab.bench.envs [--quick] [--json]``. On the cart-pole task
(``plantlab/CartPole-v0``: 0.02 s samples of 10 MuJoCo steps) with a constant action:

- steps per second of ``PlantEnv.step`` and of our dm_control environment's ``step``,
  each beside a bare ``Plant.step`` loop on the same plant (the wrappers' overhead: the
  harness, disturbance channels, constraints, reward, observation, ``TimeStep``);
- the real-time factor of our Gymnasium environment beside dm_control's suite
  ``cartpole``/``balance`` (its own MJCF, 0.01 s control step): simulated seconds per wall
  second, the figure a learner's data rate depends on;
- steps per second of ``gymnasium.vector.AsyncVectorEnv`` on 2 worker processes beside one
  environment (the speed-up on this machine's 2 cores).

``--quick``: 300 steps per measurement (default 3000).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from plantlab.bench.common import emit, row
from plantlab.bench.common import parser as bench_parser

STEPS, QUICK_STEPS = 3000, 300


def _rate(step: Any, reset: Any, steps: int, episode: int) -> float:
    """Steps per second of ``step()``, resetting every ``episode`` steps (resets not timed)."""
    reset()
    elapsed, done = 0.0, 0
    while done < steps:
        n = min(episode, steps - done)
        start = time.perf_counter()
        for _ in range(n):
            step()
        elapsed += time.perf_counter() - start
        done += n
        reset()
    return steps / elapsed


def run(quick: bool = False) -> list[dict[str, Any]]:
    import gymnasium
    from dm_control import suite

    import plantlab  # noqa: F401  (registers the ids)
    from plantlab.envs.dm_control_env import environment
    from plantlab.envs.gym_env import PlantEnv

    steps = QUICK_STEPS if quick else STEPS
    env = PlantEnv("cartpole")
    plant, episode = env.episode.plant, env.episode.n_steps
    u = np.array([1.0])
    bare = _rate(lambda: plant.step(u), lambda: plant.reset(), steps, episode)
    gym_rate = _rate(lambda: env.step(u), lambda: env.reset(seed=0), steps, episode)
    dm = environment("cartpole", random=0)
    dm_rate = _rate(lambda: dm.step(u), dm.reset, steps, episode)
    peer = suite.load("cartpole", "balance", task_kwargs={"random": 0})
    spec = peer.action_spec()
    a = np.full(spec.shape, 0.1)
    peer_rate = _rate(lambda: peer.step(a), peer.reset, steps, 1000)
    peer_dt = peer.control_timestep()
    vec = gymnasium.vector.AsyncVectorEnv([lambda: gymnasium.make("plantlab/CartPole-v0")] * 2)
    try:
        vec.reset(seed=[0, 1])
        actions = np.ones((2, 1))
        n = steps // 2
        start = time.perf_counter()
        for _ in range(n):
            vec.step(actions)  # autoreset at the episode's end
        vec_rate = 2 * n / (time.perf_counter() - start)
    finally:
        vec.close()
    base = "envs/cartpole"
    return [
        row(f"{base}/gymnasium_steps_per_s", gym_rate, "steps/s", "bare Plant.step loop", bare),
        row(f"{base}/dm_control_steps_per_s", dm_rate, "steps/s", "bare Plant.step loop", bare),
        row(f"{base}/gymnasium_realtime_factor", gym_rate * plant.dt, "x",
            f"dm_control suite cartpole-balance ({peer_dt:g} s steps)", peer_rate * peer_dt),
        row(f"{base}/async_vector_2_steps_per_s", vec_rate, "steps/s", "one environment",
            gym_rate),
    ]


def main() -> None:
    args = bench_parser(__doc__, f"{QUICK_STEPS} steps per measurement").parse_args()
    emit(run(args.quick), args.json)


if __name__ == "__main__":
    main()
