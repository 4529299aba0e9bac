"""Tests of the pneumatic servo plant (SPEC §1) and its valve flow law."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from plantlab.plants import PlantError, make
from plantlab.plants.pneumatic import (
    C1,
    C2,
    CRITICAL_RATIO,
    K_AIR,
    PneumaticParams,
    PneumaticServo,
    valve_mass_flow,
)

P_S, P_A = 6.0e5, 1.0e5


def balance_residual(plant: PneumaticServo) -> float:
    """``p1 A1 - p2 A2 - p_a A_r - m g`` (N)."""
    return plant.piston_force() - plant.total_mass * plant.params.gravity


def run(plant: PneumaticServo, inputs, w=None) -> np.ndarray:
    """Step through ``inputs``; return the states after each sample, shape (n, 4)."""
    out = []
    for u in inputs:
        plant.step([u], w)
        out.append(plant.state())
    return np.array(out)


# ----------------------------------------------------------------- valve flow law
def test_valve_flow_continuous_at_choked_boundary():
    r = CRITICAL_RATIO
    choked = C1
    unchoked = C2 * r ** (1 / K_AIR) * math.sqrt(1 - r ** ((K_AIR - 1) / K_AIR))
    # the published constants give 0.040418 vs 0.0404185: 1.2e-5 relative
    assert abs(unchoked - choked) / choked < 1e-4
    lo = valve_mass_flow(P_S, P_S * r, 1e-6)
    hi = valve_mass_flow(P_S, P_S * r * (1 + 1e-12), 1e-6)
    assert abs(hi - lo) / lo < 1e-4
    assert lo == pytest.approx(C1 * 1e-6 * P_S / math.sqrt(293.0), rel=1e-12)


def test_valve_flow_zero_cases_and_reverse_flow():
    assert valve_mass_flow(3e5, 3e5, 1e-6) == 0.0
    assert valve_mass_flow(3e5, 3e5, 1e-6, linear_ratio=1.0) == 0.0
    assert valve_mass_flow(6e5, 1e5, 0.0) == 0.0
    for pu, pd in ((6e5, 1e5), (6e5, 4e5), (2e5, 1.99e5), (1.2e5, 1e5)):
        forward = valve_mass_flow(pu, pd, 1e-6)
        assert forward > 0
        assert valve_mass_flow(pd, pu, 1e-6) == -forward
    # flow scales with area and discharge coefficient
    assert valve_mass_flow(6e5, 3e5, 2e-6) == pytest.approx(2 * valve_mass_flow(6e5, 3e5, 1e-6))
    assert valve_mass_flow(6e5, 3e5, 1e-6, 0.5) == pytest.approx(
        0.5 * valve_mass_flow(6e5, 3e5, 1e-6)
    )


def test_valve_flow_monotone_in_pressure_ratio():
    ratios = np.linspace(0.0, 1.0, 20001)
    for rlin in (0.995, 1.0):
        flows = np.array([valve_mass_flow(P_S, P_S * r, 1e-6, linear_ratio=rlin) for r in ratios])
        steps = np.diff(flows)
        # non-increasing except the tiny step where the unchoked branch meets the choked
        # value (critical ratio 0.5283 vs the published 0.528: +1.2e-5 relative)
        assert steps.max() <= 2e-5 * flows[0]
        assert flows[-1] == 0.0 and np.all(flows[:-1] > 0)


def test_valve_flow_linearised_region_is_continuous():
    rlin = 0.995
    at = valve_mass_flow(P_S, P_S * rlin, 1e-6)
    assert valve_mass_flow(P_S, P_S * rlin * (1 + 1e-12), 1e-6) == pytest.approx(at, rel=1e-8)
    assert valve_mass_flow(P_S, P_S * rlin, 1e-6, linear_ratio=1.0) == pytest.approx(at)
    # halfway to equal pressures the linear law gives half the flow at the joint
    mid = valve_mass_flow(P_S, P_S * (1 + rlin) / 2, 1e-6)
    assert mid == pytest.approx(at / 2, rel=1e-9)


# ---------------------------------------------------------------------- the plant
def test_plant_loads_and_declares_its_signals():
    plant = make("pneumatic")
    assert isinstance(plant, PneumaticServo)
    assert plant.python_dynamics
    assert plant.state_signal.names == ("position", "velocity", "p1", "p2")
    assert plant.state_signal.units == ("m", "m/s", "Pa", "Pa")
    assert plant.input_signal.names == ("valve",)
    assert plant.output_signal.names == ("position",)
    assert plant.disturbance_signal.names == ("load_force",)
    assert plant.dt == 0.1 and plant.model.opt.timestep == pytest.approx(1e-3)
    np.testing.assert_array_equal(plant.u_min, [-5.0])
    np.testing.assert_array_equal(plant.u_max, [5.0])
    assert plant.total_mass == pytest.approx(10.5)
    assert mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_CAMERA, "main") >= 0
    np.testing.assert_array_equal(plant.model.jnt_range[0], [-0.25, 0.25])
    assert plant.describe()["u_max"] == [5.0]
    np.testing.assert_array_equal(plant.output(), [0.0])


def test_steps_deterministically():
    inputs = np.random.default_rng(1).uniform(-5, 5, 40)
    a = run(make("pneumatic"), inputs)
    b = run(make("pneumatic"), inputs)
    np.testing.assert_array_equal(a, b)


def test_compiled_substeps_equal_the_python_loop(monkeypatch):
    """The chamber loop compiled with MuJoCo's C mj_step gives bit-identical samples to the
    same function run as Python with the bindings' mj_step (valves open both ways, load
    pulses)."""
    from plantlab.plants import native

    assert native.MJ_STEP is not None, native.MJ_STEP_SOURCE
    rng = np.random.default_rng(3)
    inputs = rng.uniform(-6, 6, 60)
    pulses = [[rng.normal(0, 30)] if k % 5 == 0 else None for k in range(60)]

    def states() -> np.ndarray:
        plant = make("pneumatic")
        return np.array([np.r_[plant.step([u], w)[0], plant.state(), plant.data.qfrc_applied]
                         for u, w in zip(inputs, pulses, strict=True)])

    compiled = states()
    monkeypatch.setattr(native, "MJ_STEP", None)
    np.testing.assert_array_equal(compiled, states())


@pytest.mark.parametrize(
    ("u", "w"), [([np.nan], None), ([np.inf], None), ([1.0], [np.nan]), ([1.0], [-np.inf])]
)
def test_nonfinite_input_raises_and_leaves_state(u, w):
    plant = make("pneumatic")
    plant.step([2.0])
    before, t = plant.state(), plant.time
    with pytest.raises(PlantError):
        plant.step(u, w)
    np.testing.assert_array_equal(plant.state(), before)
    assert plant.time == t


def test_closed_valves_hold_the_load():
    plant = make("pneumatic")
    x0 = plant.state()
    np.testing.assert_array_equal(x0, plant.default_state())
    assert abs(balance_residual(plant)) < 1e-9 * plant.total_mass * 9.81
    assert P_A < x0[3] < x0[2] < P_S
    states = run(plant, [0.0] * 50)  # 5 s
    assert np.abs(states[:, 0]).max() < 1e-6
    assert np.abs(states[:, 1]).max() < 1e-6
    np.testing.assert_allclose(states[:, 2:], np.tile(x0[2:], (50, 1)), rtol=1e-9)


def test_stroke_limits_hold_under_full_input():
    plant = make("pneumatic", dt=0.01, substeps=10)  # fine sampling sees the impacts
    for u, sign in ((5.0, 1.0), (-5.0, -1.0)):
        plant.reset()
        states = run(plant, [u] * 400)  # 4 s
        x = states[:, 0] * sign
        assert x.max() <= 0.25 + 2e-3
        assert x[-1] > 0.245
        # at the stop the chambers settle at supply and exhaust pressure
        p_fill, p_vent = (states[-1, 2], states[-1, 3]) if sign > 0 else states[-1, 3:1:-1]
        assert p_fill == pytest.approx(P_S, rel=1e-6)
        assert p_vent == pytest.approx(P_A, rel=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pressures_stay_physical_under_random_inputs(seed):
    plant = make("pneumatic")
    states = run(plant, np.random.default_rng(seed).uniform(-5, 5, 300))
    p = states[:, 2:]
    assert np.all(np.isfinite(states))
    assert p.min() >= P_A - 1.0
    # A chamber may exceed the supply pressure while the falling load compresses it faster
    # than its valve vents (air cushion near the stops); about 6% at worst over these runs.
    assert p.max() <= 1.15 * P_S
    assert np.abs(states[:, 0]).max() <= 0.252


def test_valve_direction_moves_the_load():
    up = run(make("pneumatic"), [5.0] * 3)
    down = run(make("pneumatic"), [-5.0] * 3)
    assert up[-1, 0] > 0.05 and up[-1, 1] > 0
    assert down[-1, 0] < -0.05 and down[-1, 1] < 0
    small = run(make("pneumatic"), [0.5] * 3)
    assert 0 < small[-1, 0] < up[-1, 0]


def test_load_force_disturbance_pushes_the_load():
    plant = make("pneumatic")
    states = run(plant, [0.0] * 5, w=[20.0])
    assert states[-1, 0] > 1e-3  # sealed air springs give way to the extra upward force
    assert plant.piston_force() < plant.total_mass * 9.81  # pressures moved to compensate


def test_load_mass_override_changes_balance_pressures():
    light, heavy = make("pneumatic"), make("pneumatic", load_mass=20.0)
    assert heavy.total_mass == pytest.approx(20.5)
    assert heavy.state()[2] > light.state()[2] and heavy.state()[3] < light.state()[3]
    assert abs(balance_residual(heavy)) < 1e-9 * heavy.total_mass * 9.81
    assert np.abs(run(heavy, [0.0] * 20)[:, 0]).max() < 1e-6
    with pytest.raises(PlantError, match="cannot be held"):
        make("pneumatic", load_mass=60.0)


_PERTURBED = {"linear_ratio": 0.99, "heat_ratio_out": 1.1}


@pytest.mark.parametrize("field", [f.name for f in dataclasses.fields(PneumaticParams)])
def test_every_parameter_changes_the_simulation(field):
    value = _PERTURBED.get(field, 1.1 * getattr(PneumaticParams(), field))
    inputs = [3.0] * 4 + [-4.0] * 4 + [5.0] * 15 + [-1.0] * 3 + [0.0] * 2
    base = run(make("pneumatic"), inputs)
    other = run(make("pneumatic", **{field: value}), inputs)
    assert not np.array_equal(base, other)


@pytest.mark.parametrize(
    "bad",
    [{"rod_diameter": 0.04}, {"supply_pressure": 0.9e5}, {"dead_volume_1": -1e-5},
     {"load_mass": 0.0}, {"linear_ratio": 0.3}, {"friction": -1.0}, {"bore": np.nan},
     {"no_such": 1.0}],
)
def test_bad_parameters_are_refused(bad):
    with pytest.raises(PlantError):
        make("pneumatic", **bad)


def test_set_state_refuses_nonpositive_pressure():
    plant = make("pneumatic")
    with pytest.raises(PlantError):
        plant.set_state([0.0, 0.0, 3e5, 0.0])


def test_pneumatic_resonance_with_sealed_chambers():
    plant = make("pneumatic", dt=0.005, substeps=5)
    x0 = plant.default_state()
    x0[1] = 0.05
    plant.reset(x0)
    x = run(plant, [0.0] * 400)[:, 0]
    x = x - x[-100:].mean()
    t = 0.005 * np.arange(1, 401)
    crossings = t[np.flatnonzero(np.diff(np.sign(x)) != 0)]
    freq = 1.0 / (2 * np.mean(np.diff(crossings[:6])))
    pairs = zip(crossings[:-1], crossings[1:], strict=True)
    peaks = [np.abs(x[(t > a) & (t < b)]).max() for a, b in pairs]
    delta = math.log(peaks[0] / peaks[2])  # two half-periods = one period
    zeta = delta / math.sqrt(4 * math.pi**2 + delta**2)
    assert 2.0 < freq < 3.0  # measured 2.2 Hz
    assert 0.2 < zeta < 0.4  # measured 0.31


def test_dynamics_matches_the_simulated_plant():
    # RK4 at 0.1 ms on plant.dynamics (no stops reached) vs the plant's first-order substep
    # scheme: 0.3 s at u = 2 from rest; error about 0.6% at 1 ms, 0.06% at 0.1 ms
    plant = make("pneumatic")
    x = plant.default_state()
    h = 1e-4
    for _ in range(3000):
        k1 = plant.dynamics(x, 2.0)
        k2 = plant.dynamics(x + h / 2 * k1, 2.0)
        k3 = plant.dynamics(x + h / 2 * k2, 2.0)
        k4 = plant.dynamics(x + h * k3, 2.0)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    for substeps, tol in ((100, 1e-2), (1000, 1e-3)):
        sim = run(make("pneumatic", substeps=substeps), [2.0] * 3)[-1]
        assert abs(sim[0] - x[0]) < tol * abs(x[0])
        assert abs(sim[1] - x[1]) < tol * abs(x[1])
        np.testing.assert_allclose(sim[2:], x[2:], rtol=tol / 5)


@pytest.mark.parametrize("ref", [0.1, -0.1])
def test_pd_loop_settles_a_step(ref):
    # u = clip(kp (r - x) - kd x', -5, 5), kp = 40 V/m, kd = 2 V s/m: measured 2% settling
    # 1.5-1.6 s, no overshoot, for both directions
    plant = make("pneumatic")
    xs = []
    for _ in range(50):
        u = float(np.clip(40.0 * (ref - plant.position()) - 2.0 * plant.velocity(), -5, 5))
        plant.step([u])
        xs.append(plant.position())
    xs = np.array(xs)
    t = 0.1 * np.arange(1, 51)
    assert np.max(xs * np.sign(ref)) < 1.02 * abs(ref)
    assert np.all(np.abs(xs[t >= 2.5] - ref) < 0.02 * abs(ref))
    assert abs(xs[-1] - ref) < 1e-3
