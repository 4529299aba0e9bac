"""Disturbance signals, their channels through rollout, constraints and run-set metrics."""

from __future__ import annotations

import numpy as np
import pytest

from plantlab import plants
from plantlab.controllers import make_controller
from plantlab.plants import disturbances as dist
from plantlab.plants.constraints import Constraint
from plantlab.plants.constraints import from_config as constraint_from_config
from plantlab.plants.errors import PlantError
from plantlab.plants.metrics import constraint_violation_steps, cvar, run_set_summary
from plantlab.plants.rollout import rollout
from plantlab.studies import helicopter_hinf, rehab_arm

TS = np.arange(0.0, 2.0, 0.01)


def values(d: dist.Disturbance, x: np.ndarray | None = None) -> np.ndarray:
    return np.array([d(t, x) for t in TS])


# --------------------------------------------------------------------------- signals
def test_deterministic_signals_follow_their_formulas():
    imp = values(dist.Impulse([2.0, -1.0], time=0.5, duration=0.2))
    inside = (TS >= 0.5) & (TS < 0.7)
    np.testing.assert_array_equal(imp[inside], np.tile([2.0, -1.0], (inside.sum(), 1)))
    assert not imp[~inside].any()
    step = values(dist.Step(3.0, time=1.0))
    np.testing.assert_array_equal(step[:, 0], np.where(TS >= 1.0, 3.0, 0.0))
    per = values(dist.Periodic(2.0, sine=[1.0, 0.0], cosine=[0.0, 3.0], offset=0.5))
    np.testing.assert_allclose(per, np.stack([np.sin(2 * TS) + 0.5, 3 * np.cos(2 * TS) + 0.5],
                                             axis=1), atol=1e-15)
    gain = dist.StateDependent(gain=[[0.0, -2.0]], offset=[1.0])
    assert gain(0.0, np.array([5.0, 3.0])).tolist() == [-5.0]


def test_random_signals_are_seeded_held_per_sample_and_restartable():
    white = dist.White([1.0, 2.0], dt=0.01, seed=4)
    a = values(white)
    np.testing.assert_array_equal(values(white), a)  # the same value at the same time
    assert white(0.004).tolist() == white(0.0).tolist()  # held over the sample
    white.reset(5)
    assert not np.array_equal(values(white), a)
    white.reset(4)
    np.testing.assert_array_equal(values(white), a)
    ts = np.arange(0, 20, 0.001)
    in_order = dist.White([1.0, 2.0], dt=0.001, seed=0)
    long = np.array([in_order(t) for t in ts])
    late_first = dist.White([1.0, 2.0], dt=0.001, seed=0)
    late_first(15.0)  # the stream is drawn in chunks: the order of calls does not matter
    np.testing.assert_array_equal(np.array([late_first(t) for t in ts]), long)
    assert abs(long.mean(axis=0)).max() < 0.05
    np.testing.assert_allclose(long.std(axis=0), [1.0, 2.0], rtol=0.03)
    uni = np.array([dist.Uniform([-1.0], [3.0], dt=0.001, seed=1)(t)
                    for t in np.arange(0, 20, 0.001)])
    assert uni.min() >= -1.0 and uni.max() <= 3.0
    assert uni.mean() == pytest.approx(1.0, abs=0.05)


def test_brownian_starts_at_zero_with_the_wiener_increment_variance():
    walk = dist.Brownian([0.5], dt=0.01, seed=2)
    late = walk(10.0)  # the cache grows in chunks: early values must not change after
    path = np.array([walk(t)[0] for t in np.arange(0, 30, 0.01)])
    assert path[0] == 0.0 and walk(10.0).tolist() == late.tolist()
    steps = np.diff(path)
    assert steps.var() == pytest.approx(0.5**2 * 0.01, rel=0.05)


def test_sums_and_maps_compose_and_config_round_trips_every_kind():
    parts = [dist.Impulse([1.0, 0.0], 0.3, 0.1), dist.Step([0.0, 2.0], 0.5),
             dist.Periodic(3.0, sine=[0.1, 0.2]), dist.White([0.3, 0.1], 0.01, seed=3),
             dist.Uniform([-1.0, 0.0], [1.0, 0.5], 0.02, seed=4),
             dist.Brownian([0.2, 0.2], 0.01, seed=5),
             dist.StateDependent(gain=[[1.0, 0.0], [0.0, -1.0]]),
             dist.Mapped([[1.0], [1.0]], dist.White([1.0], 0.01, seed=6))]
    total = parts[0] + parts[1]
    for p in parts[2:]:
        total = total + p
    x = np.array([0.3, -0.2])
    expected = sum(values(p, x) for p in parts)
    np.testing.assert_allclose(values(total, x), expected, atol=1e-14)
    rebuilt = dist.from_config(total.config())
    np.testing.assert_array_equal(values(rebuilt, x), values(total, x))


@pytest.mark.parametrize("make, match", [
    (lambda: dist.Impulse([np.nan]), "finite"),
    (lambda: dist.White([-1.0], 0.01), ">= 0"),
    (lambda: dist.White([1.0], 0.0), "positive"),
    (lambda: dist.Uniform([1.0], [0.0], 0.01), "low <= high"),
    (lambda: dist.Step([1.0]) + dist.Step([1.0, 2.0]), "one size"),
    (lambda: dist.Mapped([[1.0, 1.0]], dist.Step([1.0])), "columns"),
    (lambda: dist.StateDependent(), "gain matrix or a function"),
    (lambda: dist.from_config({"kind": "whit"}), "disturbance.kind"),
    (lambda: dist.from_config({"kind": "white", "std": 1.0, "dt": 0.1, "sigma": 1}),
     "disturbance.sigma"),
    (lambda: dist.Injection("sensor", dist.Step([1.0])), "channel"),
])
def test_bad_disturbances_are_refused(make, match):
    with pytest.raises(PlantError, match=match):
        make()


# -------------------------------------------------------------------------- channels
def _cartpole_run(disturbance=None, constraints=(), duration=1.0):
    plant = plants.make("cartpole")
    ctrl = make_controller("lqr", plant)
    return rollout(plant, ctrl, None, duration, [0.0, 0.1, 0.0, 0.0],
                   disturbance=disturbance, constraints=constraints)


def test_observation_and_action_channels_are_recorded_and_reach_their_signals():
    obs = dist.White([0.01, 0.02, 0.0, 0.0], 0.01, seed=1)
    act = dist.Step([500.0], time=0.5)
    traj = _cartpole_run(dist.Channels([dist.Injection("observation", obs),
                                        dist.Injection("action", act)]))
    # the cart-pole measures its full state: the output is the state plus the noise
    np.testing.assert_allclose(traj.output - traj.state, traj.injected["observation"],
                               rtol=0, atol=1e-15)
    np.testing.assert_array_equal(traj.injected["observation"],
                                  np.array([obs(t) for t in traj.time]))
    plant = plants.make("cartpole")
    expect = np.clip(traj.u_commanded + traj.injected["action"], plant.u_min, plant.u_max)
    np.testing.assert_array_equal(traj.u_applied, expect)
    assert traj.injected["action"][traj.time >= 0.5].min() == 500.0


def test_a_body_wrench_on_the_cart_is_the_slider_force():
    """MuJoCo maps a world force at the cart's centre of mass onto the slider joint alone:
    the same run as the plant's generalised-force channel."""
    force = dist.Periodic(7.0, sine=[30.0])
    as_wrench = dist.Mapped([[1.0], [0], [0], [0], [0], [0]], force)
    as_qfrc = dist.Mapped([[1.0], [0.0]], force)
    by_body = _cartpole_run(dist.Channels([dist.Injection("dynamics", as_wrench, "body:cart")]))
    by_joint = _cartpole_run(as_qfrc)
    np.testing.assert_allclose(by_body.state, by_joint.state, rtol=0, atol=1e-10)
    assert np.abs(by_body.state - _cartpole_run().state).max() > 1e-3  # it did act
    np.testing.assert_array_equal(by_body.injected["body_cart"][:, 0],
                                  [force(t)[0] for t in by_body.time])


def test_channel_errors_are_clear():
    with pytest.raises(PlantError, match=r"disturbance\[0\]: a observation .* needs 4"):
        _cartpole_run(dist.Channels([dist.Injection("observation", dist.Step([1.0]))]))
    with pytest.raises(PlantError, match="no body 'rotor'"):
        _cartpole_run(dist.Channels([dist.Injection("dynamics", dist.Step([0.0] * 6),
                                                    "body:rotor")]))
    paper = plants.make("arm-nominal")
    with pytest.raises(PlantError, match="body wrenches do not act"):
        paper.hold_body_wrench("link1", np.zeros(6))


def test_the_studies_disturbances_are_disturbance_objects():
    heli = helicopter_hinf.disturbance(plants.make("helicopter"))
    assert isinstance(heli, dist.Sum) and {t.kind for t in heli.terms} == {"step", "periodic"}
    force = rehab_arm.interaction_force(0.001, seed=2, pulse=(5.0, 0.0))
    assert [t.kind for t in force.terms] == ["periodic", "mapped", "impulse"]
    np.testing.assert_array_equal(dist.from_config(force.config())(10.05), force(10.05))


# ------------------------------------------------------------------------ constraints
def test_constraints_are_recorded_per_sample_against_the_state():
    box = Constraint.box("state", [-1.0, -0.05, -np.inf, -np.inf], [1.0, 0.05, np.inf, np.inf],
                         name="tilt")
    line = Constraint("input", [[1.0]], [20.0], name="push")
    traj = _cartpole_run(constraints=[box, line])
    tilt = np.maximum(np.abs(traj.state[:, 1]) - 0.05, np.abs(traj.state[:, 0]) - 1.0)
    np.testing.assert_allclose(traj.constraints["tilt"], tilt, atol=1e-15)
    np.testing.assert_allclose(traj.constraints["push"], traj.u_applied[:, 0] - 20.0)
    steps = constraint_violation_steps(traj)
    assert steps["tilt"] == int((tilt > 0).sum()) > 0
    assert steps["push"] == int((traj.u_applied[:, 0] > 20.0).sum())
    assert constraint_from_config(box.config()).config() == box.config()


@pytest.mark.parametrize("config, match", [
    ({"signal": "states", "upper": [1.0]}, "constraint.signal"),
    ({"signal": "state", "upper": [1.0], "a": [[1.0]]}, "a and b, or lower/upper"),
    ({"signal": "state", "lower": [1.0], "upper": [0.0]}, "lower <= upper"),
    ({"signal": "state", "upper": [1.0], "bound": 2}, "constraint.bound"),
    ({"signal": "input", "a": [[1.0, np.nan]], "b": [1.0]}, "finite"),
])
def test_bad_constraints_are_refused(config, match):
    with pytest.raises(PlantError, match=match):
        constraint_from_config(config)


def test_run_set_summary_against_hand_computed_statistics():
    runs = []
    for scale in (0.0, 0.5, 1.0, 2.0):
        traj = _cartpole_run(duration=0.3)
        traj.reference = traj.output - scale  # |y - r| = scale * sqrt(4) per sample
        traj.constraints = {"c": np.where(np.arange(len(traj)) < scale * 2, 1.0, -1.0)}
        runs.append(traj)
    summary = run_set_summary([*runs, "diverged at t = 0.2 s"])
    rmse = [0.0, 1.0, 2.0, 4.0]
    assert summary["runs"] == 5
    assert summary["failures"] == 4  # three violated the constraint, one raised
    assert summary["failure_rate"] == pytest.approx(0.8)
    assert summary["rmse"]["mean"] == pytest.approx(np.mean(rmse))
    assert summary["rmse"]["std"] == pytest.approx(np.std(rmse))
    assert summary["rmse"]["cvar"] == pytest.approx(4.0)  # the worst 10 % of 4: one run
    assert summary["constraint_violation_steps"] == {"total": 1 + 2 + 4, "c": 7}
    assert cvar([1.0, 2.0, 3.0, 4.0], 0.5) == pytest.approx(3.5)
