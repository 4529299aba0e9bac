"""Robot tracking controllers on the rehabilitation arm (SPEC §4, §5).

Computed torque (Pinocchio model), joint PD and Lewis, Yesildirek & Liu's two-layer NN
controller track the study's ``qd = [sin 0.5t, 2 cos 0.5t]`` from ``x0 = [0, 2, 0.5, 0]``
under the study's interaction force ``f(t) = [sin t + 1 + d, 2 cos t + 0.5 + d]``,
``d ~ N(0, 1)`` drawn once per sample.
"""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

from plantlab import plants
from plantlab.controllers.base import ControllerError
from plantlab.controllers.computed_torque import ComputedTorque, JointPD
from plantlab.controllers.robot_nn import NNRobotController, hidden_layer, sigmoid, tuning_laws
from plantlab.plants.references import constant
from plantlab.plants.rollout import rollout
from plantlab.studies.rehab_arm import TASK

X0 = [0.0, 2.0, 0.5, 0.0]
STUDY = TASK


def study_force(dt: float, duration: float, seed: int = 0):
    """The study's interaction force, its noise ``d`` seeded and drawn per sample."""
    d = np.random.default_rng(seed).standard_normal(int(round(duration / dt)) + 1)

    def force(t: float) -> np.ndarray:
        dk = d[int(round(t / dt))]
        return np.array([np.sin(t) + 1.0 + dk, 2.0 * np.cos(t) + 0.5 + dk])

    return force


def joint_error(traj) -> np.ndarray:
    """``|q - qd|`` per sample and joint."""
    return np.abs(traj.state[:, :2] - traj.reference[:, :2])


def make(name: str, plant: plants.Plant, force=None, **kwargs):
    if name == "ct":
        return ComputedTorque.from_plant(plant, STUDY, force=force, **kwargs)
    if name == "pd":  # the arm's declared PD gains unless overridden
        return JointPD.from_plant(plant, STUDY, **{**plant.controller_defaults["pd"], **kwargs})
    return NNRobotController.from_plant(plant, STUDY, **kwargs)


@pytest.fixture(scope="module")
def study_runs():
    """The 30 s study task with the interaction force on the paper-mode arm."""
    runs = {}
    for name in ("nn", "ct", "pd"):
        plant = plants.make("arm-nominal")
        force = study_force(plant.dt, 30.0)
        runs[name] = rollout(plant, make(name, plant, force), STUDY, 30.0, X0, force)
    return runs


@pytest.mark.parametrize("plant_name, dt", [("arm-nominal", 0.005), ("arm", 0.005),
                                            ("arm-nominal", 0.001)])
def test_computed_torque_tracks_with_sample_hold_error_only(plant_name, dt):
    # The exact model leaves only the zero-order-hold error, first order in dt
    # (measured 0.18 dt rad on q2 over 5 s, on either plant).
    plant = plants.make(plant_name, dt=dt)
    force = study_force(dt, 5.0)
    traj = rollout(plant, make("ct", plant, force), STUDY, 5.0, X0, force)
    assert joint_error(traj)[traj.time >= 2.0].max() < 0.3 * dt


def test_computed_torque_model_matches_mujoco():
    plant = plants.make("arm")
    ct = make("ct", plant)
    rng = np.random.default_rng(3)
    full = np.zeros((2, 2))
    for _ in range(5):
        q, v = rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2)
        plant.set_state(np.r_[q, v])
        mujoco.mj_fullM(plant.model, plant.data, full)
        np.testing.assert_allclose(ct.model.mass_matrix(q), full, atol=1e-9)
        np.testing.assert_allclose(ct.model.coriolis(q, v) @ v + ct.model.gravity(q),
                                   plant.data.qfrc_bias, atol=1e-9)
        np.testing.assert_allclose(ct.model.jacobian(q), plant.end_effector_jacobian(),
                                   atol=1e-9)


def test_nn_learns_to_track(study_runs):
    # After the learning transient the NN's error is an order of magnitude below that of
    # its own PD part (Kv r = the PD baseline's gains): measured 0.0062 rad vs 0.056 rad.
    last = study_runs["nn"].time >= 20.0
    nn, pd = (joint_error(study_runs[k])[last].max() for k in ("nn", "pd"))
    assert nn < 0.02
    assert nn < pd / 5
    assert np.abs(study_runs["nn"].u_commanded).max() < 15.0


def test_efforts_comparable(study_runs):
    # RMS torques (N m) measured: CT [5.10, 0.96], PD [5.08, 0.91], NN [5.09, 0.92]
    rms = {k: np.sqrt((tr.u_commanded**2).mean(axis=0)) for k, tr in study_runs.items()}
    for name in ("nn", "pd"):
        np.testing.assert_allclose(rms[name], rms["ct"], rtol=0.1)


def test_nn_weights_stay_bounded():
    # e-modification: over 100 s the weight norms settle (|W| about 3.3, |V| shrinks from
    # its random start to about 1) instead of drifting under the noisy force.
    plant = plants.make("arm-nominal")
    force = study_force(plant.dt, 100.0, seed=1)
    traj = rollout(plant, make("nn", plant), STUDY, 100.0, X0, force)
    w, v = traj.stats["w_norm"], traj.stats["v_norm"]
    half = len(w) // 2
    assert w.max() < 5.0
    assert w[half:].max() < w[:half].max() + 0.2
    assert v[half:].max() <= v[0]
    assert joint_error(traj)[half:].max() < 0.02


def test_sigmoid_layer_jacobian_matches_finite_difference():
    rng = np.random.default_rng(4)
    v, x = rng.normal(size=(11, 10)), np.r_[1.0, rng.normal(size=10)]
    sigma, slope = hidden_layer(v, x)
    z, h = v.T @ x, 1e-6
    fd = (sigmoid(z + h) - sigmoid(z - h)) / (2 * h)
    np.testing.assert_allclose(slope, fd, rtol=1e-8)
    np.testing.assert_allclose(sigma, np.r_[1.0, sigmoid(z)])


def test_tuning_laws_are_backprop_plus_e_modification():
    rng = np.random.default_rng(5)
    n_in, hidden, n = 11, 10, 2
    w, v = rng.normal(size=(hidden + 1, n)), rng.normal(size=(n_in, hidden))
    x, r = np.r_[1.0, rng.normal(size=n_in - 1)], rng.normal(size=n)
    w_dot, v_dot = tuning_laws(w, v, x, r, np.eye(hidden + 1), np.eye(n_in), kappa=0.0)

    def output(vv: np.ndarray) -> float:  # r' W' sigma(V' x)
        return float(r @ w.T @ hidden_layer(vv, x)[0])

    grad = np.zeros_like(v)
    for idx in np.ndindex(v.shape):
        step = np.zeros_like(v)
        step[idx] = 1e-6
        grad[idx] = (output(v + step) - output(v - step)) / 2e-6
    np.testing.assert_allclose(v_dot, grad, rtol=1e-6, atol=1e-9)
    sigma, slope = hidden_layer(v, x)
    np.testing.assert_allclose(w_dot, np.outer(sigma - np.r_[0.0, slope * (v.T @ x)], r))
    f_gain, g_gain, kappa = 3.0 * np.eye(hidden + 1), 2.0 * np.eye(n_in), 0.5
    w_k, v_k = tuning_laws(w, v, x, r, f_gain, g_gain, kappa)
    leak = kappa * np.linalg.norm(r)
    np.testing.assert_allclose(w_k, f_gain @ (w_dot - leak * w))
    np.testing.assert_allclose(v_k, g_gain @ (v_dot - leak * v))


def test_nn_is_deterministic_and_resets():
    plant = plants.make("arm-nominal")
    runs = [rollout(plant, make("nn", plant, seed=s), STUDY, 1.0, X0).state for s in (7, 7, 8)]
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])
    nn = make("nn", plant, seed=7)
    _, v0 = nn.weights
    nn.compute(0.0, plant.reset([0.1, 1.9, 0, 0]), STUDY(0.0))
    assert nn.weights[0].any()
    nn.reset()
    assert not nn.weights[0].any()
    np.testing.assert_array_equal(nn.weights[1], v0)


def test_pd_gravity_compensation_holds_a_pose():
    plant = plants.make("arm")
    pose = [0.5, 1.0, 0.0, 0.0]
    gains = plant.controller_defaults["pd"]
    errors = [joint_error(rollout(plant, JointPD.from_plant(plant, constant(pose), **gains,
                                                            gravity_compensation=comp),
                                  constant(pose), 1.0, pose)).max() for comp in (True, False)]
    assert errors[0] < 1e-9  # PD + G: the pose is an equilibrium
    assert 0.01 < errors[1] < 0.5  # plain PD sags until Kp e balances G


def test_stats_and_describe():
    plant = plants.make("arm")
    for name in ("ct", "pd", "nn"):
        ctrl = make(name, plant)
        ctrl.compute(0.0, plant.reset(X0), STUDY(0.0))
        assert {"e_norm", "e_rate_norm", "solve_ms"} <= set(ctrl.stats)
        json.dumps(ctrl.describe())
    assert {"r_norm", "w_norm", "v_norm", "robust_gain"} <= set(ctrl.stats)


@pytest.mark.parametrize("name, kwargs", [
    ("nn", {"kv": -1.0}), ("nn", {"lam": [1.0, -1.0]}), ("nn", {"f_gain": np.ones((3, 3))}),
    ("nn", {"g_gain": 0.0}), ("nn", {"kappa": -0.1}), ("nn", {"kz": np.nan}),
    ("nn", {"z_max": -1.0}), ("nn", {"hidden": 0}), ("nn", {"hidden": 2.5}),
    ("ct", {"kp": -100.0}), ("ct", {"kd": [[1.0, 2.0], [0.0, 1.0]]}), ("ct", {"kp": [1, 2, 3]}),
    ("pd", {"kp": [-1.0, 1.0]}), ("pd", {"kd": [np.inf, 1.0]}),
])
def test_bad_gains_refused(name, kwargs):
    with pytest.raises(ControllerError):
        make(name, plants.make("arm"), **kwargs)


def test_bad_plant_and_signals_refused():
    with pytest.raises(ControllerError):
        NNRobotController.from_plant(plants.make("cartpole"))
    with pytest.raises(ControllerError):
        NNRobotController(2, dt=0.0)
    ct = make("ct", plants.make("arm"))
    with pytest.raises(ControllerError):
        ct.compute(0.0, np.zeros(3), np.zeros(4))
