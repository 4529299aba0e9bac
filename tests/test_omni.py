"""Omni-wheel robot plant (SPEC §2 Example 2): geometry, saturation, rolling, nominal model."""

from __future__ import annotations

import numpy as np
import pytest

from plantlab.plants import PlantError, make
from plantlab.plants.omni import ALPHA, OmniRobot
from plantlab.studies.omni_enmpc import printed_model

SQ3 = np.sqrt(3.0)


@pytest.fixture(scope="module")
def plant() -> OmniRobot:
    return OmniRobot()


def run(plant: OmniRobot, x0, u, seconds: float) -> np.ndarray:
    plant.reset(x0)
    for _ in range(int(round(seconds / plant.dt))):
        plant.step(u)
    return plant.state()


def test_loads_with_declared_layout(plant):
    assert isinstance(make("omni"), OmniRobot)
    assert plant.model.opt.timestep == pytest.approx(0.001)
    assert plant.model.njnt - 4 == 3 * 13  # 3 wheels with 12 passive rollers each
    np.testing.assert_allclose(plant._kin.alpha, ALPHA, atol=1e-6)
    np.testing.assert_allclose(plant._kin.distance, 0.2, atol=1e-6)
    assert plant._kin.radius == pytest.approx(0.05)
    np.testing.assert_allclose(plant.u_max, 20.0)
    assert plant.u_norm_max == 20.0
    assert abs(plant.height()) < 3e-4  # rests on its wheels (static sinkage 0.12 mm)


def test_deterministic():
    a, b = OmniRobot(), OmniRobot()
    u = np.array([0.4, -0.3, 0.2])
    xa = run(a, [1, 0.5, -1, 0.2, 0.3, 0.1], u, 0.2)
    xb = run(b, [1, 0.5, -1, 0.2, 0.3, 0.1], u, 0.2)
    np.testing.assert_array_equal(xa, xb)


@pytest.mark.parametrize("bad", [[np.nan, 0, 0], [0, np.inf, 0], [0, 0]])
def test_bad_input_raises_and_leaves_state(plant, bad):
    plant.reset([1, 0.5, 2, 0, 0.3, 0])
    plant.step([0.1, 0.2, 0.3])
    before_q, before_v, t = plant.data.qpos.copy(), plant.data.qvel.copy(), plant.time
    with pytest.raises(PlantError):
        plant.step(bad)
    np.testing.assert_array_equal(plant.data.qpos, before_q)
    np.testing.assert_array_equal(plant.data.qvel, before_v)
    assert plant.time == t


def test_norm_saturation(plant):
    applied, flags = plant.saturate(np.array([30.0, 0.0, 0.0]))
    np.testing.assert_allclose(applied, [20.0, 0.0, 0.0])
    assert flags.all()
    applied, flags = plant.saturate(np.array([12.0, -12.0, 12.0]))  # norm 20.8, each in range
    assert np.linalg.norm(applied) == pytest.approx(20.0)
    np.testing.assert_allclose(applied / applied[0], [1, -1, 1])
    assert flags.all()
    u = np.array([10.0, -11.0, 5.0])
    applied, flags = plant.saturate(u)
    np.testing.assert_array_equal(applied, u)
    assert not flags.any()
    plant.reset()
    _, applied, flags = plant.step([0.0, 40.0, 0.0])
    np.testing.assert_allclose(applied, [0.0, 20.0, 0.0])
    assert flags.all()
    np.testing.assert_allclose(plant.data.ctrl, [0.0, 20.0, 0.0])
    batch = np.array([[30.0, 0.0, 0.0], [1.0, 2.0, 3.0]])[None]  # shape (1, 2, 3)
    applied, flags = plant.saturate(batch)
    np.testing.assert_allclose(applied, [[[20.0, 0.0, 0.0], [1.0, 2.0, 3.0]]])
    np.testing.assert_array_equal(flags, [[[True] * 3, [False] * 3]])
    assert OmniRobot(u_norm_max=5.0).saturate(np.array([3.0, 4.0, 3.0]))[0] == pytest.approx(
        np.array([3.0, 4.0, 3.0]) * 5.0 / np.sqrt(34.0)
    )


def test_equal_torques_rotate_clockwise(plant):
    x = run(plant, np.zeros(6), [0.4, 0.4, 0.4], 0.5)
    assert x[5] < -1.0 and x[4] < -0.2
    assert max(abs(x[0]), abs(x[2])) < 1e-3 * abs(x[4])
    assert max(abs(x[1]), abs(x[3])) < 1e-3 * abs(x[5])


@pytest.mark.parametrize(
    "phi, u, heading",
    [
        (0.0, [-0.5, 1.0, -0.5], 0.0),  # x2' row at phi = 0: +x
        (0.0, [SQ3 / 2, 0.0, -SQ3 / 2], np.pi / 2),  # x4' row at phi = 0: +y
        (0.0, [0.5, -1.0, 0.5], np.pi),
        # rows at phi = 0.7: the pattern proportional to the x2' (x4') row drives along +x (+y)
        (0.7, [-SQ3 * np.sin(0.7) - np.cos(0.7), 2 * np.cos(0.7), SQ3 * np.sin(0.7) - np.cos(0.7)],
         0.0),
        (0.7, [SQ3 * np.cos(0.7) - np.sin(0.7), 2 * np.sin(0.7), -SQ3 * np.cos(0.7) - np.sin(0.7)],
         np.pi / 2),
    ],
)
def test_wheel_patterns_drive_expected_direction(plant, phi, u, heading):
    u = 0.5 * np.asarray(u) / np.linalg.norm(u)
    x = run(plant, [0, 0, 0, 0, phi, 0], u, 0.5)
    speed = np.hypot(x[1], x[3])
    assert speed > 0.2
    direction = np.arctan2(x[3], x[1])
    assert abs(np.angle(np.exp(1j * (direction - heading)))) < np.radians(2.0)
    assert abs(x[4] - phi) < 0.02  # no appreciable rotation


def test_printed_input_matrix_matches_geometry(plant):
    """The derived g(x) has the printed rows' structure: 0.8772-like gain times the rows."""
    for phi in (0.0, 0.7, -2.0):
        x = np.array([0, 0, 0, 0, phi, 0])
        g_nom, g_doc = plant.nominal.g(x), printed_model().g(x)
        kt, kt_doc = plant.constants().translational_gain, 2 * 0.8772
        np.testing.assert_allclose(g_nom[[1, 3]] / kt, g_doc[[1, 3]] / kt_doc, atol=1e-6)
        np.testing.assert_allclose(np.sign(g_nom[5]), np.sign(g_doc[5]))


def test_derived_constants(plant):
    c = plant.constants()
    assert c.translational_gain == pytest.approx(1.7544, rel=2e-3)
    assert c.effective_mass > c.mass > 11.0
    assert c.effective_yaw_inertia > c.yaw_inertia
    assert c.translational_damping == pytest.approx(1.5 * 0.005 / (c.effective_mass * 0.05**2))
    heavy = OmniRobot(body_mass=20.0, body_yaw_inertia=0.6, wheel_damping=0.02)
    h = heavy.constants()
    assert h.mass == pytest.approx(c.mass + 20.0 - 10.2)
    assert h.yaw_inertia == pytest.approx(c.yaw_inertia + 0.6 - 0.32)
    assert h.wheel_damping == pytest.approx(0.02)
    slippery = OmniRobot(floor_friction=0.3)
    assert slippery.model.geom_friction[0, 0] == pytest.approx(0.3)
    assert slippery.traction_limit() == pytest.approx(0.3 * plant.traction_limit())
    with pytest.raises(PlantError):
        OmniRobot(body_mass=-1.0)


def test_printed_model_constants():
    m = printed_model()
    x = np.array([0.0, 1.0, 0.0, 2.0, 0.0, 3.0])
    dx = m(x, np.zeros(3))
    np.testing.assert_allclose(dx[[1, 3, 5]], [-2.3684 + 0.5921 * 6, -2.3684 * 2 - 0.5921 * 3,
                                               -0.2602 * 3])
    np.testing.assert_allclose(m.g(x)[5], -1.4113)
    np.testing.assert_allclose(m.g(x)[1], 0.8772 * np.array([-1, 2, -1]))
    assert OmniRobot().nominal(x, np.zeros(3))[1] == pytest.approx(-OmniRobot().constants()
                                                                    .translational_damping)


@pytest.mark.parametrize(
    "x0, u, seconds, tol",
    [
        # from rest, torques well inside the traction limit (1.8 N m per wheel)
        (np.zeros(6), [-0.5, 1.0, -0.5], 0.3, 0.02),
        (np.zeros(6), [0.6, -0.1, -0.5], 0.3, 0.02),
        (np.zeros(6), [0.3, 0.3, 0.3], 0.3, 0.02),
        # a Table 4 initial state (7 m/s) coasting, and with a turning torque
        ([10, 5, 10, 5, 1, 0], [0.0, 0.0, 0.0], 0.2, 0.03),
        ([10, 5, 10, 5, 1, 0], [0.3, 0.1, 0.2], 0.2, 0.04),
    ],
)
def test_nominal_matches_mujoco(plant, x0, u, seconds, tol):
    """Velocity change over a short horizon within a few % (soft-contact creep, roller ripple).

    The tolerance is relative to the largest velocity change; MuJoCo's soft friction lets a
    driven wheel creep by ~0.3 % and the first millisecond's creep build-up costs ~2 % of one
    step's impulse, so a 2-4 % bound leaves margin without hiding a wrong gain or sign
    (those are tens of % off).
    """
    x0 = np.asarray(x0, dtype=float)
    u = np.asarray(u, dtype=float)
    nominal = plant.nominal
    xs = x0.copy()
    for _ in range(int(round(seconds / plant.dt))):
        xs = nominal.step(xs, u, plant.dt, method="rk4")
    x = run(plant, x0, u, seconds)
    dv_sim, dv_nom = (x - x0)[[1, 3, 5]], (xs - x0)[[1, 3, 5]]
    scale = np.max(np.abs(dv_nom))
    assert scale > 0.1
    np.testing.assert_allclose(dv_sim, dv_nom, atol=tol * scale)
    np.testing.assert_allclose(x[[0, 2, 4]], xs[[0, 2, 4]], atol=tol * scale * seconds)


def test_write_state_rolls_without_slip(plant):
    """A Table 4-like state (7 m/s) starts rolling: wheels and rollers consistent at t = 0."""
    x0 = np.array([10.0, 5.0, 10.0, 5.0, 1.0, -0.5])
    plant.reset(x0)
    np.testing.assert_allclose(plant.state(), x0)
    np.testing.assert_allclose(plant.wheel_speeds(), plant.no_slip_wheel_speeds())
    assert abs(plant.height() - plant._kin.z_rest) < 1e-9
    qadr = plant.model.jnt_qposadr[plant.model.dof_jntid[plant._kin.wheel_dof]]
    start = plant.data.qpos[qadr].copy()
    predicted = np.zeros(3)
    xs = x0.copy()
    for _ in range(25):  # 50 ms coasting
        plant.step([0.0, 0.0, 0.0])
        xs = plant.nominal.step(xs, np.zeros(3), plant.dt, method="rk4")
        predicted += plant.no_slip_wheel_speeds() * plant.dt
    x = plant.state()
    # no slip transient: the body follows the nominal decay (|dv| ~ 0.1 m/s) to 3e-3 of v
    np.testing.assert_allclose(x[[1, 3]], xs[[1, 3]], atol=3e-3 * np.hypot(5, 5))
    assert abs(x[5] - xs[5]) < 0.02
    # wheels turned as far as rolling requires (2 % at 7 m/s: roller-passage chatter, see
    # the module docstring)
    turned = plant.data.qpos[qadr] - start
    np.testing.assert_allclose(turned, predicted, atol=0.02 * np.abs(predicted).max())


def test_rolling_without_slip_under_drive(plant):
    """Integrated wheel rotation matches the body motion (no-slip kinematics) within 1 %."""
    plant.reset([0, 0, 0, 0, 0.4, 0])
    qadr = plant.model.jnt_qposadr[plant.model.dof_jntid[plant._kin.wheel_dof]]
    start = plant.data.qpos[qadr].copy()
    predicted = np.zeros(3)
    for _ in range(300):
        plant.step([0.6, -0.3, 0.2])
        predicted += plant.no_slip_wheel_speeds() * plant.dt
    turned = plant.data.qpos[qadr] - start
    assert np.abs(turned).max() > 2.0
    np.testing.assert_allclose(turned, predicted, atol=0.01 * np.abs(predicted).max())


def test_disturbance_moves_the_base(plant):
    plant.reset()
    for _ in range(100):
        plant.step([0.0, 0.0, 0.0], w=[20.0, 0.0, 0.0])
    assert plant.state()[1] > 0.2 and abs(plant.state()[3]) < 0.02
    plant.reset()
    for _ in range(100):
        plant.step([0.0, 0.0, 0.0], w=[0.0, 0.0, 2.0])
    assert plant.yaw_rate() > 0.2


def test_accessors(plant):
    plant.reset([1.0, 0.5, -2.0, 0.25, 0.3, 0.1])
    np.testing.assert_allclose(plant.position(), [1.0, -2.0])
    np.testing.assert_allclose(plant.velocity(), [0.5, 0.25])
    assert plant.yaw() == pytest.approx(0.3) and plant.yaw_rate() == pytest.approx(0.1)
    np.testing.assert_allclose(plant.output(), plant.state())
    assert plant.describe()["inputs"] == ["wheel1", "wheel2", "wheel3"]
