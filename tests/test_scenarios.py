"""Scenario files: ``simulate --config``, the resolved ``scenario.toml`` that reproduces a
run bit for bit, and bad files refused with the key's path before anything is written."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from plantlab.cli import main
from plantlab.plants.disturbances import Step
from plantlab.plants.registry import plant_class
from plantlab.plants.rollout import Scenario
from plantlab.scenarios import ScenarioError, dumps, resolve

FILE = """
seed = 2
duration = 1.5
initial_state = [0.0, 0.15, 0.0, 0.0]

[plant]
name = "cartpole"
dt = 0.01
[plant.params]
pole_mass = 2.2

[controller]
name = "lqr"
[controller.params]
q = [1.0, 30.0, 0.5, 0.5]

[[disturbance]]
channel = "dynamics"
kind = "white"
std = [2.0, 0.0]
dt = 0.01

[[disturbance]]
channel = "observation"
kind = "sum"
terms = [{kind = "white", std = [0.001, 0.001, 0.0, 0.0], dt = 0.01},
         {kind = "step", magnitude = [0.0, 0.01, 0.0, 0.0], time = 1.0}]

[[disturbance]]
channel = "dynamics"
target = "body:pole"
kind = "impulse"
magnitude = [20.0, 0.0, 0.0, 0.0, 0.0, 0.0]
time = 0.5
duration = 0.05

[[constraint]]
name = "tilt"
signal = "state"
lower = [-1.0, -0.1, -2.0, -3.0]
upper = [1.0, 0.1, 2.0, 3.0]
"""


def _arrays(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files if k != "metadata"}


def _same_run(a, b):
    x, y = _arrays(a / "trajectory.npz"), _arrays(b / "trajectory.npz")
    assert x.keys() == y.keys()
    for key in (k for k in x if not k.endswith("_ms")):  # wall times are not results
        np.testing.assert_array_equal(x[key], y[key], err_msg=key)


def test_a_file_runs_and_its_resolved_copy_reproduces_it_bit_for_bit(tmp_path):
    (tmp_path / "run.toml").write_text(FILE)
    first, second = tmp_path / "a", tmp_path / "b"
    assert main(["simulate", "--config", str(tmp_path / "run.toml"), "--out", str(first)]) == 0
    resolved = tomllib.loads((first / "scenario.toml").read_text())
    assert resolved["plant"]["params"]["cart_mass"] == 8.0  # defaults filled in
    assert [d["seed"] for d in resolved["disturbance"][:1]] == [3]  # seed + 1
    assert resolved["controller"]["params"]["r"] == [1e-3]  # the plant's declared default
    assert main(["simulate", "--config", str(first / "scenario.toml"), "--out",
                 str(second)]) == 0
    _same_run(first, second)
    z = _arrays(first / "trajectory.npz")
    assert {"injected_observation", "injected_body_pole", "constraint_tilt"} <= z.keys()
    assert z["constraint_tilt"].max() > 0  # the push tips the pole past 0.1 rad


@pytest.mark.parametrize("argv", [
    ["cartpole", "--duration", "0.5"],
    ["pneumatic", "--duration", "2", "--set", "load_mass=12"],
    ["arm-nominal", "--duration", "0.2", "--controller", "computed-torque"],
])
def test_every_simulate_writes_a_scenario_that_reproduces_it(tmp_path, argv):
    first, second = tmp_path / "a", tmp_path / "b"
    assert main(["simulate", *argv, "--out", str(first)]) == 0
    assert main(["simulate", "--config", str(first / "scenario.toml"), "--out",
                 str(second)]) == 0
    _same_run(first, second)
    assert (second / "scenario.toml").read_text() == (first / "scenario.toml").read_text()


@pytest.mark.parametrize("text, where", [
    ("[plant]\nname = 'cartpole'\nsubsteps = 'five'", "plant.substeps: expected int"),
    ("duration = nan\n[plant]\nname = 'cartpole'", "duration: must be finite"),
    ("[plant]\nname = 'cartpole'\n[plant.params]\npole_mass = inf", "plant.params.pole_mass"),
    ("[plant]\nname = 'cartpole'\n[plant.params]\npole_mas = 1.0", "plant.params.pole_mas"),
    ("[plant]\nname = 'cartpol'", "plant.name"),
    ("[plant]\nname = 'cartpole'\n[controller]\nname = 'lqr'\n[controller.params]\nqq = 1",
     "controller.params"),
    ("colour = 'red'\n[plant]\nname = 'cartpole'", "colour: unknown key"),
    ("[plant]\nname = 'cartpole'\n[[disturbance]]\nchannel = 'dynamics'\nkind = 'white'\n"
     "std = [1.0, 0.0]\ndt = 0.01\nsigma = 2", r"disturbance\[0\].sigma"),
    ("[plant]\nname = 'cartpole'\n[[disturbance]]\nchannel = 'sensor'\nkind = 'step'\n"
     "magnitude = [1.0]", r"disturbance\[0\].channel"),
    ("[plant]\nname = 'cartpole'\n[[constraint]]\nsignal = 'state'\nupper = [1.0]",
     r"constraint\[0\]"),
    ("initial_state = [0.0]\n[plant]\nname = 'cartpole'", "initial_state: needs 4"),
    ("[reference]\nkind = 'ramp'\n[plant]\nname = 'cartpole'", "reference.kind"),
    ("seed = 1", "plant: expected a table"),
    ("[plant\nname = 'cartpole'", "not a readable TOML"),
    ("seed = -3\n[plant]\nname = 'cartpole'", "seed: must be >= 0"),
    ("[plant]\nname = 'cartpole'\n[plant.params]\npole_mass = 'heavy'", "plant"),
    ("[plant]\nname = 'cartpole'\n[plant.params]\npole_mass = true",
     "plant.params.pole_mass: expected a number"),
    ("initial_state = ['a', 0.2, 0.0, 0.0]\n[plant]\nname = 'cartpole'", "initial_state"),
    ("initial_state = [[0.0, 0.2], [0.0, 0.0]]\n[plant]\nname = 'cartpole'",
     "initial_state: needs 4"),
    ("duration = 1e300\n[plant]\nname = 'cartpole'", "duration: must be > 0 s and at most"),
    ("[plant]\nname = 'cartpole'\n[controller]\nname = 'lqr'\n[controller.params]\n"
     "q = 'abc'", "controller.params"),
    ("[plant]\nname = 'cartpole'\n[[disturbance]]\nchannel = 'dynamics'\nkind = 'white'\n"
     "std = [1.0, 0.0]\ndt = 'abc'", r"disturbance\[0\]"),
    ("[plant]\nname = 'cartpole'\n[[disturbance]]\nchannel = 'dynamics'\nkind = 'white'\n"
     "std = [1.0, 0.0]\ndt = 0.01\nseed = -1", r"disturbance\[0\].*seed"),
    ("[plant]\nname = 'cartpole'\n[[disturbance]]\nchannel = 'dynamics'\nkind = 'white'\n"
     "std = [1.0, 0.0]\ndt = 0.01\nseed = 1.5", r"disturbance\[0\].*seed"),
    ("[plant]\nname = 'cartpole'\n[[disturbance]]\nchannel = 'dynamics'\n"
     "kind = 'periodic'\nomega = 1.0\nsine = ['a', 'b']", r"disturbance\[0\]"),
    ("[plant]\nname = 'cartpole'\n[[disturbance]]\nchannel = 'dynamics'\n"
     "kind = 'state_dependent'\ngain = [[1.0], [1.0, 2.0]]", r"disturbance\[0\]"),
    ("[plant]\nname = 'cartpole'\n[[disturbance]]\nchannel = 'dynamics'\n"
     "kind = 'state_dependent'\ngain = [[1.0, 0, 0, 0], [0, 1.0, 0, 0]]\noffset = [1.0]",
     r"disturbance\[0\]"),
    ("[plant]\nname = 'cartpole'\n[[disturbance]]\nchannel = 'dynamics'\n"
     "kind = 'state_dependent'\ngain = [[1.0, 0], [0, 1.0]]", r"disturbance\[0\]"),
    ("[plant]\nname = 'cartpole'\n[[disturbance]]\nchannel = 'dynamics'\nkind = 'mapped'\n"
     "matrix = [['a'], ['b']]\nof = {kind = 'step', magnitude = [1.0]}", r"disturbance\[0\]"),
    ("[plant]\nname = 'cartpole'\n[[constraint]]\nname = 5\nsignal = 'state'\n"
     "upper = [1.0, 1.0, 1.0, 1.0]", r"constraint\[0\].name"),
    ("[plant]\nname = 'pneumatic'\n[reference]\nkind = 'smooth_moves'\ntimes = [0.0, 1.0]\n"
     "targets = [0.0, 0.1]\nmax_velocity = 1.0\nmax_acceleration = 1.0\nmax_jerk = 1.0\n"
     "with_rate = 'no'", "reference.*with_rate"),
    ("[plant]\nname = 'arm'\n[reference]\nkind = 'joint_trajectory'\namplitude = [1.0, 2.0]\n"
     "omega = 0.5\nphase = [0.0, 1.0]\noffset = [0.0, 0.0, 0.0]", "reference"),
])
def test_bad_files_exit_2_naming_the_key_and_write_nothing(tmp_path, capsys, text, where):
    (tmp_path / "bad.toml").write_text(text)
    out = tmp_path / "out"
    assert main(["simulate", "--config", str(tmp_path / "bad.toml"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert __import__("re").search(where, err), err
    assert not out.exists()


def test_config_and_plant_options_do_not_mix(tmp_path, capsys):
    (tmp_path / "run.toml").write_text(FILE)
    assert main(["simulate", "cartpole", "--config", str(tmp_path / "run.toml"), "--out",
                 str(tmp_path / "o")]) == 2
    assert "drop PLANT" in capsys.readouterr().err
    assert main(["simulate", "--out", str(tmp_path / "o")]) == 2
    assert main(["simulate", "--config", str(tmp_path / "missing.toml"), "--out",
                 str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()


def test_resolving_is_idempotent_and_dumps_round_trip():
    resolved = resolve(tomllib.loads(FILE))
    again = resolve(tomllib.loads(dumps(resolved)))
    assert again == resolved
    with pytest.raises(ScenarioError, match="duration: must be > 0"):
        resolve({"plant": {"name": "cartpole"}, "duration": -1.0})


class DisturbedCartPole(plant_class("cartpole")):
    """A plugin-style plant whose default scenario has a declarative disturbance and a plain
    function as its reference."""

    def default_scenario(self) -> Scenario:
        return Scenario(x0=[0.0, 0.1, 0.0, 0.0], reference=lambda t: np.zeros(4),
                        disturbance=Step([5.0, 0.0], time=0.5), duration=1.0)


def test_a_plants_default_disturbance_and_function_reference_reproduce(tmp_path):
    spec = f"{__name__}:DisturbedCartPole"
    first, second = tmp_path / "a", tmp_path / "b"
    assert main(["simulate", spec, "--out", str(first)]) == 0
    resolved = tomllib.loads((first / "scenario.toml").read_text())
    assert len(resolved["disturbance"]) == 1  # the default, once
    assert resolved["reference"] == {"kind": "plant_default"}
    assert main(["simulate", "--config", str(first / "scenario.toml"), "--out",
                 str(second)]) == 0
    _same_run(first, second)
    assert (second / "scenario.toml").read_text() == (first / "scenario.toml").read_text()
    # the file's disturbances replace the default scenario's
    assert resolve({"plant": {"name": spec}, "disturbance": []})["disturbance"] == []


def test_relative_files_are_written_as_absolute_paths(tmp_path, monkeypatch):
    import shutil

    from plantlab import mjcf

    shutil.copy(mjcf.path("cartpole.xml"), tmp_path / "my_cartpole.xml")
    shutil.copy(mjcf.path("common.xml"), tmp_path / "common.xml")
    monkeypatch.chdir(tmp_path)
    resolved = resolve({"plant": {"name": "cartpole", "mjcf_path": "my_cartpole.xml"}})
    assert resolved["plant"]["mjcf_path"] == str(tmp_path / "my_cartpole.xml")
    pid = resolve({"plant": {"name": "pneumatic"}, "controller": {"name": "pid"}})
    assert pid["controller"]["params"]["kp"] == 40.0  # the plant's declared default
    pd = resolve({"plant": {"name": "arm"}, "controller": {"name": "pd"}})
    assert pd["controller"]["params"]["gravity_compensation"] is False  # the law's own
