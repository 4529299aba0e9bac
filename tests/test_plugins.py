"""Plugins: the example package under tests/plugin_example, installed for real (pip
``--target``), registers a plant, a controller and an experiment through entry points; the
``plantlab`` command line finds and runs them. Also ``package.module:Name`` specs and the
registry's errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from plantlab import plants
from plantlab.controllers import ControllerError, make_controller
from plantlab.plants.errors import PlantError
from plantlab.plugins import Registry, load_spec

EXAMPLE = Path(__file__).parent / "plugin_example"


@pytest.fixture(scope="module")
def plugin_path(tmp_path_factory) -> Path:
    target = tmp_path_factory.mktemp("plugin") / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target",
                    str(target), str(EXAMPLE)], check=True, capture_output=True)
    return target


def _plantlab(plugin_path: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(plugin_path)}
    return subprocess.run([sys.executable, "-m", "plantlab.cli", *args], env=env,
                          capture_output=True, text=True, timeout=300)


def test_list_shows_the_plugins_entries(plugin_path):
    done = _plantlab(plugin_path, "list", "--json")
    assert done.returncode == 0, done.stderr
    listing = json.loads(done.stdout)
    assert "double-integrator" in listing["plants"] and "cartpole" in listing["plants"]
    assert "pole-placement" in listing["controllers"] and "lqr" in listing["controllers"]
    assert "pole-placement-demo" in listing["experiments"]


@pytest.mark.parametrize("controller", ["pole-placement",
                                        "plantlab_plugin_example:PolePlacement"])
def test_simulate_cartpole_with_the_plugin_controller(plugin_path, tmp_path, controller):
    out = tmp_path / "run"
    done = _plantlab(plugin_path, "simulate", "cartpole", "--controller", controller,
                     "--set", "ctrl.omega=5", "--duration", "3", "--out", str(out))
    assert done.returncode == 0, done.stderr
    with np.load(out / "trajectory.npz") as z:
        meta = json.loads(str(z["metadata"]))
        assert meta["controller"]["controller"] == "pole-placement"
        assert meta["controller"]["omega"] == 5.0
        # balanced from the cart-pole's default 0.2 rad tilt
        assert abs(z["state"][0, 1]) == pytest.approx(0.2)
        assert np.abs(z["final_state"]).max() < 0.05


def test_plugin_plant_with_its_declared_baseline_and_lqr(plugin_path, tmp_path):
    for controller in ("baseline", "lqr"):
        out = tmp_path / controller
        done = _plantlab(plugin_path, "simulate", "double-integrator", "--controller",
                         controller, "--out", str(out))
        assert done.returncode == 0, done.stderr
        with np.load(out / "trajectory.npz") as z:
            assert z["state"][0].tolist() == [1.0, 0.0]
            assert np.abs(z["final_state"]).max() < 0.02  # 5 s back to the origin


def test_plugin_experiment_runs_through_the_framework(plugin_path, tmp_path):
    out = tmp_path / "exp"
    done = _plantlab(plugin_path, "run", "pole-placement-demo", "--quick", "--out", str(out))
    assert done.returncode == 0, done.stderr
    record = json.loads((out / "metrics.json").read_text())
    assert record["experiment"] == "pole-placement-demo"
    assert record["settings"] == {"duration": 1.0, "tilt": 0.1, "omega": 4.0}
    assert record["metrics"]["final_abs_pole_angle_rad"] < 0.05
    assert (out / "response.png").stat().st_size > 0


def test_unknown_and_bad_plugin_names_are_bad_input(plugin_path):
    done = _plantlab(plugin_path, "simulate", "cartpole", "--controller", "nosuch",
                     "--out", "unused")
    assert done.returncode == 2
    assert "pole-placement" in done.stderr and "lqr" in done.stderr  # known names listed
    assert len(done.stderr.strip().splitlines()) == 1
    done = _plantlab(plugin_path, "simulate", "cartpole", "--controller",
                     "plantlab_plugin_example:NoSuchClass", "--out", "unused")
    assert done.returncode == 2 and "no attribute" in done.stderr


def test_spec_loading_and_registry_errors(monkeypatch):
    assert load_spec("plantlab.plants.cartpole:CartPole").name == "cartpole"
    for spec, match in (("no_colon", "unknown plant.*known: pneumatic"),
                        ("no_such_module_xyz:A", "cannot import"),
                        ("plantlab.plants:NoSuch", "no attribute"), (":A", "not a")):
        with pytest.raises(PlantError, match=match):
            plants.make(spec)
    with pytest.raises(PlantError, match="not a plant class"):
        plants.make("plantlab.plants.cartpole:pendulum_model")
    broken = metadata.EntryPoint("broken", "no_such_module_xyz:Law", "plantlab.controllers")
    clash = metadata.EntryPoint("lqr", "no_such_module_xyz:Law", "plantlab.controllers")

    def entry_points(group: str):
        return [broken, clash] if group == "plantlab.controllers" else []

    monkeypatch.setattr(metadata, "entry_points", entry_points)
    with pytest.warns(UserWarning, match="already uses"):
        registry = Registry("controller", "plantlab.controllers", {"lqr": "plantlab.x:Y"})
        assert registry.names() == ["lqr", "broken"]
    plant = plants.make("cartpole")
    with pytest.raises(ControllerError, match="plugin 'broken'.*failed to load"), \
            pytest.warns(UserWarning):
        make_controller("broken", plant)


def test_plugin_mujoco_plant_matches_its_model_and_is_balanced(plugin_path, monkeypatch,
                                                               tmp_path):
    """The plugin's own MJCF file and Params: MuJoCo's acceleration equals the plugin's
    batch-first nominal model at random states, and its declared baseline balances it."""
    import mujoco

    monkeypatch.syspath_prepend(str(plugin_path))
    assert "rod-pendulum" in plants.plant_names()
    plant = plants.make("rod-pendulum", mass=1.3, damping=0.02)
    model = plant.nominal
    rng = np.random.default_rng(0)
    x, u = rng.uniform(-1.5, 1.5, (20, 2)), rng.uniform(-4, 4, (20, 1))
    for xi, ui, expected in zip(x, u, model(x, u), strict=True):
        plant.set_state(xi)
        plant.data.ctrl[:] = ui
        mujoco.mj_forward(plant.model, plant.data)
        assert plant.data.qacc[0] == pytest.approx(expected[1], rel=1e-9, abs=1e-9)
    out = tmp_path / "rod"
    done = _plantlab(plugin_path, "simulate", "rod-pendulum", "--set", "mass=1.3",
                     "--out", str(out))
    assert done.returncode == 0, done.stderr
    with np.load(out / "trajectory.npz") as z:
        assert z["state"][0].tolist() == [0.3, 0.0]
        assert np.abs(z["final_state"]).max() < 1e-3


def test_plugin_controller_places_the_poles(plugin_path, monkeypatch):
    monkeypatch.syspath_prepend(str(plugin_path))
    from plantlab_plugin_example import PolePlacement

    plant = plants.make("cartpole")
    law = PolePlacement.from_plant(plant, omega=5.0)
    a, b = plant.linearize(plant.default_state(), np.zeros(1))
    placed = np.sort(np.exp(-5.0 * plant.dt * np.linspace(1.0, 1.1, 4)))
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(a - b @ law.k).real), placed,
                               rtol=1e-6)
    with pytest.raises(ControllerError, match="omega only"):
        make_controller("plantlab_plugin_example:PolePlacement", plant, gain=2.0)


ENV_CHECK = """
import unittest, warnings
import gymnasium, plantlab
from dm_env import test_utils
from gymnasium.utils.env_checker import check_env
from plantlab.envs.dm_control_env import environment

warnings.simplefilter("ignore")
for name, gid in (("rod-pendulum", "plantlab/RodPendulum-v0"),
                  ("double-integrator", "plantlab/DoubleIntegrator-v0")):
    env = gymnasium.make(gid)
    check_env(env.unwrapped)
    print(name, env.unwrapped.episode.task.name, env.observation_space.shape)

    class Case(test_utils.EnvironmentTestMixin, unittest.TestCase):
        def make_object_under_test(self, name=name):
            return environment(name, random=0)

    result = unittest.TextTestRunner(verbosity=0).run(
        unittest.defaultTestLoader.loadTestsFromTestCase(Case))
    assert result.wasSuccessful()
"""


def test_plugin_plants_are_environments_with_the_generic_task(plugin_path):
    """Installed plugin plants get their ids by importing plantlab, their default scenario as
    the task, and pass both checkers."""
    env = {**os.environ, "PYTHONPATH": str(plugin_path)}
    done = subprocess.run([sys.executable, "-c", ENV_CHECK], env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[:2] == ["rod-pendulum default-scenario (2,)",
                                           "double-integrator default-scenario (2,)"]
