"""Gymnasium and dm_control environments: their ecosystems' checkers for every plant, the
same physics as rollout, seeding, saturation and constraints, vectorised workers."""

from __future__ import annotations

import subprocess
import sys
import unittest

import gymnasium
import numpy as np
import pytest
from dm_env import test_utils
from gymnasium.utils.env_checker import check_env

import plantlab  # noqa: F401  (registers the environments)
from plantlab import plants
from plantlab.controllers import make_controller
from plantlab.envs.dm_control_env import environment
from plantlab.envs.gym_env import PlantEnv
from plantlab.envs.registration import env_id
from plantlab.plants import disturbances as dist
from plantlab.plants.errors import PlantError
from plantlab.plants.rollout import rollout
from plantlab.studies.tasks import task

PLANTS = plants.plant_names()


@pytest.mark.filterwarnings("ignore::UserWarning")  # unbounded observations, unnormalised actions
@pytest.mark.parametrize("name", PLANTS)
def test_every_plant_passes_gymnasiums_checker(name):
    env = gymnasium.make(env_id(name), render_mode="rgb_array")
    check_env(env.unwrapped)
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.std() > 0  # a picture, not a blank
    env.close()


def _dm_case(name: str) -> type:
    class Case(test_utils.EnvironmentTestMixin, unittest.TestCase):
        def make_object_under_test(self):
            return environment(name, random=0)

    Case.__name__ = f"DmEnv_{name}"
    return Case


@pytest.mark.parametrize("name", PLANTS)
def test_every_plant_passes_dm_envs_test_mixin(name):
    result = unittest.TextTestRunner(stream=open("/dev/null", "w"), verbosity=0).run(
        unittest.defaultTestLoader.loadTestsFromTestCase(_dm_case(name)))
    assert result.testsRun >= 4 and result.wasSuccessful(), result.failures + result.errors


def test_ids_are_registered_by_importing_plantlab():
    code = ("import gymnasium, plantlab; env = gymnasium.make('plantlab/CartPole-v0'); "
            "print(env.unwrapped.episode.plant.name)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert done.stdout.strip() == "cartpole"
    assert {env_id(n) for n in PLANTS} <= set(gymnasium.registry)
    assert env_id("helicopter-nominal") == "plantlab/HelicopterNominal-v0"


def test_episode_is_the_rollout_and_its_return_is_minus_the_study_cost():
    """Driving the env with the plant's LQR gives rollout's trajectory sample for sample,
    and the episode return is minus the robust-MPC study's sampled cost of that run."""
    env = PlantEnv("cartpole")
    plant = env.episode.plant
    x0 = [0.1, 0.2, 0.0, -0.3]
    lqr = make_controller("lqr", plant)  # (linearising moves the plant: build it first)
    lqr.reset()
    obs, _ = env.reset(seed=1, options={"x0": x0})
    states, ret, done, k = [], 0.0, False, 0
    while not done:
        states.append(plant.state())
        obs, reward, terminated, truncated, info = env.step(
            lqr.compute(k * plant.dt, obs, np.zeros(4)))
        ret += reward
        done, k = terminated or truncated, k + 1
    ref_plant = plants.make("cartpole", **task(type(plant)).plant_options)
    traj = rollout(ref_plant, make_controller("lqr", ref_plant), None, task(
        type(plant)).duration, x0)
    np.testing.assert_array_equal(np.array(states), traj.state)
    q, r = np.diag([10.0, 10.0, 1.0, 1.0]), 1e-3
    cost = np.einsum("ki,ij,kj->k", traj.state, q, traj.state) + r * traj.u_applied[:, 0] ** 2
    assert ret == pytest.approx(-cost.sum(), rel=1e-12)
    assert k == 250  # 5 s at 0.02 s


def test_seeding_reproduces_episodes_and_different_seeds_differ():
    def run(seed):
        env = PlantEnv("cartpole", disturbance=dist.Channels(
            [dist.Injection("dynamics", dist.White([2.0, 0.0], 0.02))]))
        obs = [env.reset(seed=seed)[0]]
        for _ in range(20):
            obs.append(env.step([1.0])[0])
        return np.array(obs)

    np.testing.assert_array_equal(run(3), run(3))
    assert not np.allclose(run(3), run(4))
    a = environment("cartpole", random=7).reset().observation["output"]
    b = environment("cartpole", random=7).reset().observation["output"]
    c = environment("cartpole", random=8).reset().observation["output"]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_saturation_is_reported_and_violations_can_end_the_episode():
    env = PlantEnv("cartpole", done_on_violation=True)
    env.reset(seed=0, options={"x0": [0.0, 0.45, 0.0, 0.0]})
    _, _, terminated, _, info = env.step([100.0])  # beyond the 60 N limit
    assert info["saturated"].tolist() == [True] and info["u_applied"].tolist() == [60.0]
    while not terminated:
        x = env.episode.plant.state()
        _, reward, terminated, truncated, info = env.step([0.0])  # the pole falls
        assert not truncated
    assert info["violated"] and info["constraint_excess"]["state_box"] > 0
    # the last sample's cost, and the samples left at the task's failure cost (the stage
    # cost at the box's corner: 10 + 10 * 0.25 + 4 + 9)
    left = env.episode.n_steps - env.episode.harness.k
    stage = x @ np.diag([10.0, 10.0, 1.0, 1.0]) @ x
    assert env.episode.task.failure_cost == pytest.approx(25.5)
    assert reward == pytest.approx(-stage - 25.5 * left, rel=1e-12)
    free = PlantEnv("cartpole")
    free.reset(seed=0, options={"x0": [0.0, 0.45, 0.0, 0.0]})
    steps = 0
    while True:
        *_, terminated, truncated, _ = free.step([0.0])
        steps += 1
        if terminated or truncated:
            break
    assert truncated and steps == free.episode.n_steps


def test_bad_actions_are_refused_and_leave_the_plant_untouched():
    env = PlantEnv("cartpole")
    env.reset(seed=0)
    before = env.episode.plant.state()
    for action in ([np.nan], [1.0, 2.0], "push"):
        with pytest.raises((PlantError, ValueError)):
            env.step(action)
    np.testing.assert_array_equal(env.episode.plant.state(), before)
    with pytest.raises(PlantError, match="reset"):
        PlantEnv("cartpole").step([0.0])


def test_async_vector_env_on_two_workers_matches_single_envs():
    vec = gymnasium.vector.AsyncVectorEnv([lambda: gymnasium.make("plantlab/CartPole-v0")] * 2)
    try:
        obs, _ = vec.reset(seed=[11, 12])
        actions = np.array([[5.0], [-5.0]])
        for _ in range(5):
            obs, reward, *_ = vec.step(actions)
    finally:
        vec.close()
    for i, seed in enumerate((11, 12)):
        env = gymnasium.make("plantlab/CartPole-v0")
        single, _ = env.reset(seed=seed)
        for _ in range(5):
            single, r, *_ = env.step(actions[i])
        np.testing.assert_array_equal(obs[i], single)
        assert reward[i] == r


def test_tracking_tasks_observe_the_reference():
    env = PlantEnv("pneumatic")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (2,) and env.episode.task.tracking
    for _ in range(41):  # 4.1 s: the study's first step (to 0.01 m) starts at 5 s
        obs, *_ = env.step([0.0])
    assert obs[1] == 0.0
    for _ in range(10):
        obs, *_ = env.step([0.0])
    assert obs[1] == pytest.approx(0.01)


def test_measurement_noise_follows_the_environment_seed():
    def run(env, seed):
        obs = [env.reset(seed=seed)[0]]
        for _ in range(10):
            obs.append(env.step([0.0])[0])
        return np.array(obs)

    env = PlantEnv("cartpole", noise_std=0.1)
    first = run(env, 0)
    np.testing.assert_array_equal(run(env, 0), first)  # the same env, reset again
    np.testing.assert_array_equal(run(PlantEnv("cartpole", noise_std=0.1), 0), first)
    assert not np.allclose(run(env, 1), first)
