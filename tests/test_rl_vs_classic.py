"""The learned-policy controller against the environment it was trained in, and the
rl-vs-classic experiment's wiring (a tiny budget: it checks the plumbing, not learning)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from plantlab import plants
from plantlab.cli import main
from plantlab.controllers.policy import ObservationHistory, PolicyController
from plantlab.envs.gym_env import PlantEnv
from plantlab.envs.wrappers import HistoryObservation
from plantlab.experiments.rl_vs_classic import task_cost
from plantlab.plants.registry import plant_class
from plantlab.plants.rollout import rollout
from plantlab.studies.tasks import task


def _policy(obs: np.ndarray) -> np.ndarray:
    """A fixed nonlinear policy of the whole regressor (any function will do)."""
    w = np.sin(np.arange(obs.size) + 1.0)
    return np.array([4.0 * np.tanh(w @ obs * 3.0)])


def test_the_policy_controller_in_a_rollout_is_the_policy_in_its_environment():
    """Same regressor, same actions, same plant: the rollout of the policy controller is the
    wrapped environment's episode, and its task cost is minus the episode's return."""
    env = HistoryObservation(PlantEnv("pneumatic"), observations=4, actions=4)
    obs, _ = env.reset(seed=0)
    actions, ret = [], 0.0
    for _ in range(80):
        a = _policy(obs)
        actions.append(a)
        obs, reward, terminated, truncated, _ = env.step(a)
        ret += reward
        assert not (terminated or truncated)
    the_task = task(plant_class("pneumatic"))
    plant = plants.make("pneumatic", **the_task.plant_options)
    ctrl = PolicyController(_policy, True, ObservationHistory(2, 1, 4, 4))
    traj = rollout(plant, ctrl, the_task.reference, 8.0)
    np.testing.assert_array_equal(traj.u_commanded, np.array(actions))
    assert task_cost(traj, the_task, plant) == pytest.approx(-ret, rel=1e-12)


def test_history_holds_the_latest_observations_and_actions_newest_first():
    hist = ObservationHistory(2, 1, observations=3, actions=2)
    assert hist.reset(np.array([1.0, 2.0])).tolist() == [1, 2, 1, 2, 1, 2, 0, 0]
    assert hist.update(np.array([3.0, 4.0]), np.array([9.0])).tolist() == \
        [3, 4, 1, 2, 1, 2, 9, 0]
    assert hist.update(np.array([5.0, 6.0]), np.array([8.0])).tolist() == \
        [5, 6, 3, 4, 1, 2, 8, 9]


def test_rl_vs_classic_quick_runs_end_to_end(tmp_path):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "rl"
    assert main(["run", "rl-vs-classic", "--quick", "--out", str(out)]) == 0
    record = json.loads((out / "metrics.json").read_text())
    metrics = record["metrics"]
    assert set(metrics) == {"pneumatic", "cartpole"}
    for name, classic in (("pneumatic", "nngpc"), ("cartpole", "lqr")):
        for ctrl in (classic, "sac"):
            m = metrics[name][ctrl]
            assert {"rmse", "failure_rate", "constraint_violation_steps", "task_cost",
                    "input_rms"} <= m.keys()
        assert metrics[name]["learning"]["steps"] == record["settings"][f"{name}_steps"]
    assert metrics["cartpole"]["sac"]["runs"] == record["settings"]["eval_runs"] == 2
    assert (out / "rl_vs_classic.png").stat().st_size > 0
    assert (out / "sac_cartpole.zip").is_file()
