"""Spec conformance of every registered plant (parameterised over the registry)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from plantlab import plants
from plantlab.plants.errors import PlantError, finite

NAMES = plants.plant_names()


@pytest.fixture(params=NAMES)
def plant(request):
    return plants.make(request.param)


def test_signals_declared(plant):
    assert len(plant.state()) == plant.nx
    assert plant.output().shape == (plant.ny,)
    assert plant.u_min.shape == plant.u_max.shape == (plant.nu,)
    assert np.all(plant.u_min < plant.u_max)
    assert plant.dt > 0 and plant.substeps >= 1
    assert plant.model.opt.timestep == pytest.approx(plant.dt / plant.substeps)
    assert mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_CAMERA, plant.camera) >= 0
    meta = plant.describe()
    assert meta["plant"] == plant.name and len(meta["states"]) == plant.nx


@pytest.mark.parametrize("name", NAMES)
def test_deterministic_under_seed(name):
    runs = []
    for _ in range(2):
        p = plants.make(name, noise_std=0.01, seed=7)
        lo, hi = np.maximum(p.u_min, -5), np.minimum(p.u_max, 5)
        inputs = np.random.default_rng(3).uniform(lo, hi, (20, p.nu))
        ys = [p.step(u)[0] for u in inputs]
        runs.append((np.array(ys), p.state()))
    assert np.array_equal(runs[0][0], runs[1][0])
    assert np.array_equal(runs[0][1], runs[1][1])


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_refuses_non_finite_input(plant, bad):
    x = plant.state().copy()
    t = plant.time
    u = np.zeros(plant.nu)
    u[0] = bad
    with pytest.raises(PlantError, match="finite"):
        plant.step(u)
    assert np.array_equal(plant.state(), x) and plant.time == t
    with pytest.raises(PlantError, match="finite"):
        plant.step(np.zeros(plant.nu), np.full(plant.nw, bad))
    with pytest.raises(PlantError, match="finite"):
        plant.set_state(np.full(plant.nx, bad))


def test_finite_is_exact():
    assert finite(np.array([1.7e308, 1.7e308, -1.7e308]))
    assert finite(np.zeros(3)) and finite(np.zeros(0))
    for bad in (np.nan, np.inf, -np.inf):
        assert not finite(np.array([1.0, bad]))


def test_overflowing_input_sum_is_not_mistaken_for_nan():
    """The step's finiteness test sums the input first; a sum overflowing to inf falls back
    to the exact test, so huge finite inputs are saturated, not refused."""
    plant = plants.make("omni")
    y, applied, saturated = plant.step(np.array([1.7e308, 1.7e308, -1.0]))
    assert np.isfinite(applied).all() and saturated.all()
    # scaled onto the ball |u| = u_norm_max, not to zero (the norm itself overflows)
    np.testing.assert_allclose(applied, plant.u_norm_max * np.array([1, 1, 0]) / np.sqrt(2),
                               atol=1e-12)
    batch, _ = plant.saturate(np.array([[1e200, 0.0, 0.0], [1.0, 2.0, 2.0]]))
    np.testing.assert_allclose(batch, [[plant.u_norm_max, 0, 0], [1.0, 2.0, 2.0]])


def test_disturbance_force_is_released_after_a_pulse():
    """qfrc_applied carries the disturbance in the samples it is nonzero and is zeroed
    in the first sample after, as if written every sample."""
    plant = plants.make("cartpole")
    plant.step(np.zeros(plant.nu), np.ones(plant.nw))
    assert np.count_nonzero(plant.data.qfrc_applied)
    plant.step(np.zeros(plant.nu))
    assert not np.count_nonzero(plant.data.qfrc_applied)
    reference = plants.make("cartpole")
    reference.step(np.zeros(plant.nu), np.ones(plant.nw))
    reference.step(np.zeros(plant.nu), np.zeros(plant.nw))
    np.testing.assert_array_equal(plant.state(), reference.state())


def test_mujoco_instability_is_an_error_not_a_silent_reset():
    """MuJoCo resets the data on a huge acceleration; the plant reports it instead of
    carrying on from the reset state with a finite state and a restarted clock."""
    plant = plants.make("ur5")
    for _ in range(3):
        plant.step(np.zeros(plant.nu))
    with pytest.raises(PlantError, match="diverged in the sample from t=0.0030 s.*qacc"):
        plant.step(np.zeros(plant.nu), np.array([0, 0, 0, 0, 0, 1e300]))
    plant.set_state(plant.default_state())  # not a reset: the report itself was cleared
    plant.step(np.zeros(plant.nu))
    assert np.isfinite(plant.state()).all()


def test_refuses_wrong_shapes(plant):
    with pytest.raises(PlantError, match="shape"):
        plant.step(np.zeros(plant.nu + 1))
    with pytest.raises(PlantError, match="shape"):
        plant.set_state(np.zeros(plant.nx + 1))


def test_saturation_reported_not_silent(plant):
    u = plant.u_max * 3.0 + 1.0
    _, applied, saturated = plant.step(u)
    assert saturated.any()
    assert np.all(applied <= plant.u_max + 1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_unknown_parameter_refused(name):
    with pytest.raises(PlantError, match="unknown parameter"):
        plants.make(name, no_such_parameter=1.0)


def test_unknown_plant_refused():
    with pytest.raises(PlantError, match="unknown plant"):
        plants.make("teapot")


def test_malformed_mjcf_refused(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body><geom type='sphere'</body></mujoco>")
    with pytest.raises(PlantError, match="malformed MJCF"):
        plants.make("cartpole", mjcf_path=bad)
    missing = tmp_path / "other.xml"
    missing.write_text("<mujoco><worldbody><body name='cart'><joint name='slider' "
                       "type='slide'/><geom size='0.1'/></body></worldbody></mujoco>")
    with pytest.raises(PlantError):
        plants.make("cartpole", mjcf_path=missing)


def test_bad_sample_time_refused():
    with pytest.raises(PlantError, match="dt"):
        plants.make("cartpole", dt=-0.01)
    with pytest.raises(PlantError, match="substeps"):
        plants.make("cartpole", substeps=0)
    with pytest.raises(PlantError, match="substeps"):
        plants.make("cartpole", substeps=2.5)
    with pytest.raises(PlantError, match="noise_std"):
        plants.make("cartpole", noise_std=[0.1, 0.2])
    with pytest.raises(PlantError, match="noise_std"):
        plants.make("cartpole", noise_std=-1.0)
    with pytest.raises(PlantError, match="mass"):
        plants.make("cartpole", pole_mass=-1.0)
