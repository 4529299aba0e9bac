"""Planar (hovering) helicopter with disturbances (SPEC §2 Example 3).

State ``[x, x', y, y', theta, theta', phi, phi']`` (pitch ``theta``, roll ``phi``),
inputs the pitch and roll torques (N m). The rotor thrust is held at the parameter
``thrust`` (default ``m g``: hover), so the translational accelerations are
``x'' = (T/m) cos(phi) sin(theta)`` and ``y'' = -(T/m) sin(phi)``, the study's printed
form with ``T/m = 9.8``. Disturbances are forces on x, y and torques on pitch, roll.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from plantlab.plants.arrays import components, matrix, namespace, stack
from plantlab.plants.base import JointStatePlant, ModelKinematicsPlant, Signal
from plantlab.plants.errors import PlantError
from plantlab.plants.nominal import ControlAffineModel
from plantlab.plants.rollout import Scenario


@dataclasses.dataclass(frozen=True)
class HelicopterParams:
    """Physical parameters (SI). ``thrust`` NaN means hover thrust ``mass * gravity``."""

    mass: float = 2.0
    roll_inertia: float = 0.04
    pitch_inertia: float = 0.05
    yaw_inertia: float = 0.08
    thrust: float = float("nan")
    torque_limit: float = 5.0
    gravity: float = 9.8


class PlanarHelicopter(JointStatePlant):
    """Hovering helicopter free in x, y, pitch and roll; altitude held."""

    name = "helicopter"
    xml_file = "helicopter.xml"
    Params = HelicopterParams
    state_signal = Signal(
        ("x", "x_rate", "y", "y_rate", "pitch", "pitch_rate", "roll", "roll_rate"),
        ("m", "m/s", "m", "m/s", "rad", "rad/s", "rad", "rad/s"),
    )
    input_signal = Signal(("pitch_torque", "roll_torque"), ("N m", "N m"))
    readout = ("x", "y", "pitch_torque")
    output_signal = state_signal
    disturbance_signal = Signal(
        ("force_x", "force_y", "torque_pitch", "torque_roll"), ("N", "N", "N m", "N m")
    )
    disturbance_joints = ("x", "y", "pitch", "roll")
    state_order = (0, 4, 1, 5, 2, 6, 3, 7)  # [qpos x y pitch roll, qvel ...] interleaved
    default_dt = 0.02
    default_substeps = 10
    baseline = "lqr"
    #: LQR at the hover on [x, x', y, y', pitch, pitch', roll, roll'] and the two torques
    controller_defaults = {"lqr": {"q": (10.0, 1.0, 10.0, 1.0, 1.0, 0.1, 1.0, 0.1),
                                   "r": (1.0, 1.0)}}

    def default_scenario(self) -> Scenario:
        """Back to the hover at the origin from (1, -1) m."""
        return Scenario(x0=[1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0])

    @classmethod
    def _make_params(cls, overrides: dict[str, float]) -> HelicopterParams:
        thrust = overrides.pop("thrust", None)
        params = super()._make_params(overrides)
        if thrust is None:
            thrust = params.mass * params.gravity
        if not np.isfinite(thrust) or thrust < 0:
            raise PlantError(f"{cls.name}: thrust must be finite and >= 0")
        return dataclasses.replace(params, thrust=float(thrust))

    def _edit_spec(self, spec: mujoco.MjSpec) -> None:
        p = self.params
        spec.option.gravity = [0.0, 0.0, -p.gravity]
        body = spec.body("fuselage")
        body.mass = p.mass
        body.inertia = [p.roll_inertia, p.pitch_inertia, p.yaw_inertia]
        upper = max(60.0, 2 * p.thrust)
        spec.actuator("thrust").ctrlrange = [0.0, upper]
        for name in ("pitch_torque", "roll_torque"):
            spec.actuator(name).ctrlrange = [-p.torque_limit, p.torque_limit]

    def _apply_input(self, u: np.ndarray) -> None:
        super()._apply_input(u)
        self.data.ctrl[self._thrust_id] = self.params.thrust

    def _setup(self) -> None:
        self._thrust_id = self._ids(mujoco.mjtObj.mjOBJ_ACTUATOR, ["thrust"])[0]

    # named accessors
    def position(self) -> np.ndarray:
        return self.data.qpos[:2].copy()

    def attitude(self) -> np.ndarray:
        """``[pitch, roll]`` (rad)."""
        return self.data.qpos[2:].copy()

    def _write_state(self, x: np.ndarray) -> None:
        super()._write_state(x)
        self.data.ctrl[self._thrust_id] = self.params.thrust  # reset zeroed the controls

    @property
    def nominal(self) -> ControlAffineModel:
        """The study's form: ``x'' = (T/m) cos phi sin theta``, ``y'' = -(T/m) sin phi``,
        ``theta'' = u1 / I_pitch``, ``phi'' = u2 / I_roll``.

        The garbled small coupling terms of the printed attitude equations (0.05, 0.07)
        are not reproduced; the MuJoCo body adds the exact gyroscopic coupling of the
        pitch-roll gimbal (``I_pitch cos^2 phi + I_yaw sin^2 phi`` about the pitch axis).
        """
        p = self.params
        acc = p.thrust / p.mass

        def f(x: np.ndarray) -> np.ndarray:
            xp = namespace(x)
            _, vx, _, vy, pitch, pitch_rate, roll, roll_rate = components(x, 8)
            return stack([vx, acc * xp.cos(roll) * xp.sin(pitch), vy, -acc * xp.sin(roll),
                          pitch_rate, 0.0, roll_rate, 0.0], x)

        rows = [[0.0, 0.0] for _ in range(8)]
        rows[5][0], rows[7][1] = 1.0 / p.pitch_inertia, 1.0 / p.roll_inertia
        return ControlAffineModel(
            f, lambda x: matrix(rows, x), self.state_signal.names, self.input_signal.names,
            description="hover model of SPEC §2 Ex. 3 (no coupling terms)")


class NominalHelicopter(ModelKinematicsPlant, PlanarHelicopter):
    """Paper mode: the hover model :attr:`PlanarHelicopter.nominal` instead of MuJoCo.

    ``x' = f(x) + g(x) u + w_acc`` with the disturbance as accelerations (forces divided
    by the mass, torques by the pitch and roll inertias) is integrated by classical RK4,
    input and disturbance held over each sample (two RK4 steps per 0.02 s sample by
    default); MuJoCo only supplies kinematics for rendering. Signals, limits and
    parameters are those of :class:`PlanarHelicopter`.
    """

    name = "helicopter-nominal"
    default_substeps = 2

    def _setup(self) -> None:
        super()._setup()
        p = self.params
        self._model_ode = self.nominal
        self._w_to_acc = np.zeros((8, 4))
        self._w_to_acc[[1, 3, 5, 7], [0, 1, 2, 3]] = [1 / p.mass, 1 / p.mass,
                                                      1 / p.pitch_inertia, 1 / p.roll_inertia]

    def _advance(self) -> None:
        u = self.data.ctrl[self._actuator_ids].copy()
        extra = self._w_to_acc @ self._w
        self.integrate(lambda x: self._model_ode(x, u) + extra)
