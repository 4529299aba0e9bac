"""Rollouts, trajectory files, batches, controllers and references."""

from __future__ import annotations

import json

import numpy as np
import pytest

from plantlab import plants
from plantlab.controllers import ControllerError, make_controller
from plantlab.controllers.linear import LQR, PID
from plantlab.controllers.playback import Playback
from plantlab.plants.batch import closed_loop_batch, open_loop_batch
from plantlab.plants.errors import PlantError
from plantlab.plants.integrators import zoh
from plantlab.plants.references import smooth_moves, steps
from plantlab.plants.rollout import rollout
from plantlab.plants.trajectory import Trajectory
from plantlab.studies import scenario


class _NaNController(Playback):
    def _compute(self, t, y, r):
        return np.array([np.nan]) if t > 0.05 else np.zeros(1)


def _cartpole_lqr():
    """``closed_loop_batch`` set-up (module level, so it pickles): LQR on the cart-pole."""
    p = plants.make("cartpole")
    return p, make_controller("lqr", p), scenario(p)


def test_trajectory_shapes_and_round_trip(tmp_path):
    p = plants.make("cartpole", noise_std=1e-3, seed=3)
    traj = rollout(p, make_controller("lqr", p), None, 1.0, [0, 0.1, 0, 0])
    n = 100
    assert traj.state.shape == (n, 4) and traj.u_applied.shape == (n, 1)
    assert traj.stats["solve_ms"].shape == (n,)
    path = traj.save(tmp_path / "run.npz")
    back = Trajectory.load(path)
    for name in ("time", "state", "output", "u_applied", "saturated", "qpos", "final_state"):
        assert np.array_equal(getattr(back, name), getattr(traj, name))
    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["plant"]["plant"] == "cartpole" and meta["plant"]["seed"] == 3
    assert "mujoco" in meta["versions"]
    assert not list(tmp_path.glob(".*tmp"))  # no temporary files left


def test_saved_npz_readable_without_plantlab(tmp_path):
    p = plants.make("helicopter")
    traj = rollout(p, make_controller("lqr", p), None, 0.2, np.r_[0.1, np.zeros(7)])
    traj.save(tmp_path / "h.npz")
    with np.load(tmp_path / "h.npz", allow_pickle=False) as z:
        assert json.loads(str(z["metadata"]))["plant"]["plant"] == "helicopter"
        assert z["state"].shape == (10, 8)


def test_nan_from_controller_is_refused_at_its_time():
    p = plants.make("cartpole")
    # the first sample after 0.05 s (dt = 0.01 s) is the one refused
    with pytest.raises(PlantError, match=r"returned input \[nan\] at t=0\.0600 s"):
        rollout(p, _NaNController([0.0], [[0.0]]), None, 0.5)
    # the plant stopped at the refused sample (6 samples taken), with a finite state
    assert p.time == pytest.approx(0.06, abs=1e-9)
    x = p.state()
    assert x.shape == (4,) and np.all(np.isfinite(x))
    # zero input at the upright equilibrium: still there (the NaN never reached the plant)
    np.testing.assert_allclose(x, p.default_state(), atol=1e-9)


def test_saving_nan_refused(tmp_path):
    p = plants.make("cartpole")
    traj = rollout(p, make_controller("lqr", p), None, 0.1)
    traj.state[3, 1] = np.nan
    with pytest.raises(PlantError, match="NaN"):
        traj.save(tmp_path / "bad.npz")
    assert not list(tmp_path.iterdir())


def test_rollout_rejects_bad_reference_and_duration():
    p = plants.make("cartpole")
    c = make_controller("lqr", p)
    with pytest.raises(PlantError, match="length"):
        rollout(p, c, [0.0, 1.0], 1.0)
    with pytest.raises(PlantError, match="duration"):
        rollout(p, c, None, -1.0)


def test_open_loop_batch_equals_sequential_rollouts():
    p = plants.make("cartpole")
    rng = np.random.default_rng(0)
    x0 = rng.normal(0, 0.1, (6, 4))
    u = rng.normal(0, 20, (6, 30, 1))
    states = open_loop_batch(p, x0, u, nthread=2)
    for b in range(6):
        traj = rollout(p, Playback(np.arange(30) * p.dt, u[b]), None, 0.3, x0[b])
        np.testing.assert_array_equal(states[b], np.vstack([traj.state[1:], traj.final_state]))


def test_open_loop_batch_refuses_python_dynamics_and_bad_shapes():
    with pytest.raises(PlantError, match="Python"):
        open_loop_batch(plants.make("pneumatic"), np.zeros((1, 4)), np.zeros((1, 3, 1)))
    with pytest.raises(PlantError, match="need x0"):
        open_loop_batch(plants.make("cartpole"), np.zeros((2, 3)), np.zeros((2, 3, 1)))


def test_closed_loop_batch_matches_in_process_rollouts():
    x0s = [[0.0, 0.1, 0.0, 0.0], [0.0, -0.15, 0.0, 0.0], [0.2, 0.05, 0.0, 0.0]]
    batch = closed_loop_batch(_cartpole_lqr, x0s, 0.5, workers=2, progress=False)
    serial = closed_loop_batch(_cartpole_lqr, x0s, 0.5, workers=1, progress=False)
    for a, b, x0 in zip(batch, serial, x0s, strict=True):
        np.testing.assert_array_equal(a.state, b.state)
        np.testing.assert_array_equal(a.state[0], x0)


def test_lqr_gain_matches_scipy_riccati_definition():
    p = plants.make("cartpole")
    a, b = p.linearize(np.zeros(4), np.zeros(1))
    c = LQR(a, b, np.eye(4), np.eye(1))
    pm = c.p
    residual = a.T @ pm @ a - pm - a.T @ pm @ b @ c.k + np.eye(4)
    np.testing.assert_allclose(residual, 0.0, atol=1e-6 * np.abs(pm).max())
    assert np.abs(c.closed_loop_poles).max() < 1.0


def test_mujoco_linearisation_matches_exact_model_zoh():
    p = plants.make("cartpole")
    a, b = p.linearize(np.zeros(4), np.zeros(1))
    ac, bc = p.physical_model.linearize(np.zeros(4), np.zeros(1))
    ad, bd = zoh(ac, bc, p.dt)
    # semi-implicit Euler at 2 ms vs the exact ZOH: first-order agreement in the step
    np.testing.assert_allclose(a, ad, atol=5e-3)
    np.testing.assert_allclose(b, bd, atol=5e-4)


def test_controller_errors_are_clear():
    p = plants.make("cartpole")
    with pytest.raises(ControllerError, match="unknown controller"):
        make_controller("fuzzy", p)
    with pytest.raises(ControllerError, match="no PID gains"):
        make_controller("pid", p)
    with pytest.raises(ControllerError, match="shape"):
        make_controller("lqr", p, q=np.eye(3))
    with pytest.raises(ControllerError, match="positive definite"):
        make_controller("lqr", p, r=np.zeros((1, 1)))
    with pytest.raises(ControllerError, match=">= 0"):
        PID(0.1, kp=-1.0)
    with pytest.raises(PlantError, match="no model of the declared state"):
        plants.make("pneumatic").linearize(np.zeros(4), np.zeros(1))


def test_pid_anti_windup_freezes_integrator_at_the_limit():
    c = PID(0.1, kp=1.0, ki=10.0, u_min=-1.0, u_max=1.0)
    for _ in range(50):
        c.compute(0.0, np.zeros(1), np.array([5.0]))
    assert c._integral[0] < 1.0  # would be 25 without anti-windup


def test_references():
    r = steps([0, 1, 2], [0.0, 0.1, -0.2])
    assert r(0.5)[0] == 0.0 and r(1.0)[0] == 0.1 and r(5.0)[0] == -0.2
    smooth = smooth_moves([0, 1], [0.0, 0.2], 0.5, 2.0, 20.0, with_rate=True)
    ts = np.linspace(0, 3, 3001)
    pos = np.array([smooth(t)[0] for t in ts])
    vel = np.array([smooth(t)[1] for t in ts])
    assert pos[0] == 0.0 and pos[-1] == pytest.approx(0.2, abs=1e-9)
    assert np.abs(vel).max() <= 0.5 + 1e-9
    np.testing.assert_allclose(np.gradient(pos, ts), vel, atol=5e-3)
    with pytest.raises(PlantError):
        steps([1, 2], [0.0, 1.0])
