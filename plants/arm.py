"""Two-link knee-rehabilitation arm in the vertical plane (SPEC §5).

The link parameters are **assumed** (the study's Table I is missing from our copy):
``m1 = 2.00 kg, m2 = 0.85 kg, l1 = 0.35 m, l2 = 0.31 m, lc_i = l_i / 2,
I1 = 61.25e-3, I2 = 20.42e-3 kg m^2, g = 9.81``. The robot obeys
``M(q) q'' + C(q, q') q' + G(q) = tau - J(q)' f`` where ``f`` is the interaction force
the end effector exerts on the patient's leg; the plant's disturbance input is ``f``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import mujoco
import numpy as np

from plantlab.plants.base import JointStatePlant, ModelKinematicsPlant, Signal
from plantlab.plants.errors import PlantError
from plantlab.plants.rigid_body import RigidBodyModel


@dataclasses.dataclass(frozen=True)
class ArmParams:
    """Link parameters (SI, assumed) and joint friction (viscous, N m s/rad)."""

    link1_mass: float = 2.00
    link2_mass: float = 0.85
    link1_length: float = 0.35
    link2_length: float = 0.31
    link1_inertia: float = 61.25e-3
    link2_inertia: float = 20.42e-3
    joint_damping: float = 0.0
    torque_limit: float = 150.0
    gravity: float = 9.81


class RehabArm(JointStatePlant):
    """2-link arm: state ``[q1, q2, q1', q2']``, inputs joint torques (N m).

    Outputs are the full state (joint encoders and their rates). The disturbance is the
    interaction force ``f = [f_x, f_z]`` (N) at the ``end_effector`` site, applied as
    ``-J(q)' f`` every physics substep.
    """

    name = "arm"
    xml_file = "arm.xml"
    Params = ArmParams
    state_signal = Signal(("q1", "q2", "q1_rate", "q2_rate"), ("rad", "rad", "rad/s", "rad/s"))
    input_signal = Signal(("tau1", "tau2"), ("N m", "N m"))
    output_signal = state_signal
    disturbance_signal = Signal(("force_x", "force_z"), ("N", "N"))
    default_dt = 0.005
    default_substeps = 5
    baseline = "pd"
    #: joint PD (joint 1, joint 2; N m/rad, N m s/rad): on the rehabilitation task with the
    #: interaction force its RMS torque is within 5 % of computed torque's (the effort is
    #: mostly gravity) and ``Kd2 dt / min eig M`` stays well inside the 5 ms sample's limit;
    #: LQR at the hanging-down origin on [q1, q2, q1', q2'] and the two torques
    controller_defaults = {"pd": {"kp": (100.0, 30.0), "kd": (10.0, 2.0)},
                           "lqr": {"q": (100.0, 100.0, 1.0, 1.0), "r": (1e-3, 1e-3)}}

    @classmethod
    def _validate_params(cls, params: ArmParams) -> None:
        super()._validate_params(params)
        if min(params.link1_length, params.link2_length, params.torque_limit) <= 0:
            raise PlantError(f"{cls.name}: link lengths and torque_limit must be > 0")
        if params.joint_damping < 0:
            raise PlantError(f"{cls.name}: joint_damping must be >= 0")

    def _edit_spec(self, spec: mujoco.MjSpec) -> None:
        p = self.params
        spec.option.gravity = [0.0, 0.0, -p.gravity]
        for i, (mass, length, inertia) in enumerate(
            [(p.link1_mass, p.link1_length, p.link1_inertia),
             (p.link2_mass, p.link2_length, p.link2_inertia)], start=1
        ):
            body = spec.body(f"link{i}")
            body.mass = mass
            body.ipos = [length / 2.0, 0.0, 0.0]
            body.inertia = [1e-4, inertia, inertia]
            spec.geom(f"link{i}").fromto = [0, 0, 0, length, 0, 0]
            spec.joint(f"joint{i}").damping = [p.joint_damping, 0.0, 0.0]
            spec.actuator(f"tau{i}").ctrlrange = [-p.torque_limit, p.torque_limit]
        spec.body("link2").pos = [p.link1_length, 0.0, 0.0]
        spec.site("end_effector").pos = [p.link2_length, 0.0, 0.0]

    def _setup(self) -> None:
        self._site = self._ids(mujoco.mjtObj.mjOBJ_SITE, ["end_effector"])[0]
        self._jacp = np.zeros((3, self.model.nv))
        self._rigid_body: RigidBodyModel | None = None

    # named accessors
    def joint_angles(self) -> np.ndarray:
        return self.data.qpos.copy()

    def joint_rates(self) -> np.ndarray:
        return self.data.qvel.copy()

    def end_effector_position(self) -> np.ndarray:
        """End-effector position ``[x, z]`` (m) in the arm's plane."""
        return self.data.site_xpos[self._site][[0, 2]].copy()

    def end_effector_jacobian(self) -> np.ndarray:
        """MuJoCo's planar end-effector Jacobian ``J(q)`` (2 x 2) at the current state."""
        mujoco.mj_jacSite(self.model, self.data, self._jacp, None, self._site)
        return self._jacp[[0, 2]].copy()

    @property
    def rigid_body(self) -> RigidBodyModel:
        """Pinocchio model of this arm (built once from the same, edited MJCF)."""
        if self._rigid_body is None:
            self._rigid_body = RigidBodyModel.from_spec(self.spec, "end_effector", plane=(0, 2))
        return self._rigid_body

    def _advance(self) -> None:
        if not self._hold_disturbance():  # no interaction force: one call for all substeps
            mujoco.mj_step(self.model, self.data, nstep=self.substeps)
            return
        for i in range(self.substeps):  # J(q)' f follows q through the sample
            if i:
                self.data.qfrc_applied[:] = self._disturbance_qfrc(self._w)
            mujoco.mj_step(self.model, self.data)

    def _disturbance_qfrc(self, w: np.ndarray) -> np.ndarray:
        return -self.end_effector_jacobian().T @ w


def _closed_form(params: ArmParams, q1: float, q2: float) -> tuple[float, ...]:
    """Scalars of SPEC §5's model: ``m11, m12, m22, h, g1, g2, j11, j12, j21, j22``.

    ``h = m2 l1 lc2 sin q2`` builds the Coriolis matrix ``[[-h q2', -h (q1' + q2')],
    [h q1', 0]]``; ``j`` are the entries of the end-effector Jacobian.
    """
    m1, m2, l1, l2 = params.link1_mass, params.link2_mass, params.link1_length, params.link2_length
    lc1, lc2, g = l1 / 2, l2 / 2, params.gravity
    i1, i2 = params.link1_inertia, params.link2_inertia
    c1, s1, c2, s2 = math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2)
    c12, s12 = math.cos(q1 + q2), math.sin(q1 + q2)
    m11 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + i1 + i2
    m12 = m2 * (lc2**2 + l1 * lc2 * c2) + i2
    m22 = m2 * lc2**2 + i2
    g2 = m2 * lc2 * g * c12
    g1 = (m1 * lc1 + m2 * l1) * g * c1 + g2
    return (m11, m12, m22, m2 * l1 * lc2 * s2, g1, g2, -l1 * s1 - l2 * s12, -l2 * s12,
            l1 * c1 + l2 * c12, l2 * c12)


def study_terms(params: ArmParams, q: np.ndarray, v: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The study's closed forms ``M(q), C(q, q'), G(q), J(q)`` (SPEC §5) for ``params``.

    Independent of MuJoCo and Pinocchio (both agree with it to 1e-9, see the tests).
    """
    m11, m12, m22, h, g1, g2, j11, j12, j21, j22 = _closed_form(params, float(q[0]),
                                                                  float(q[1]))
    coriolis = np.array([[-h * v[1], -h * (v[0] + v[1])], [h * v[0], 0.0]])
    return (np.array([[m11, m12], [m12, m22]]), coriolis, np.array([g1, g2]),
            np.array([[j11, j12], [j21, j22]]))


class NominalRehabArm(ModelKinematicsPlant, RehabArm):
    """Paper mode: the study's closed-form equations instead of MuJoCo's physics.

    ``M q'' + C q' + G = tau - J' f`` (:func:`study_terms`, plus the optional viscous
    ``joint_damping``) is integrated by classical RK4 (one step per 5 ms sample by
    default) with the input and force held; MuJoCo only supplies kinematics
    (``mj_forward``) for rendering. Signals, limits and parameters are those of
    :class:`RehabArm`.
    """

    name = "arm-nominal"
    default_substeps = 1  # RK4 at the 5 ms sample: smooth closed-form dynamics

    def _acceleration(self, x: np.ndarray, tau: Sequence[float], f: Sequence[float]
                      ) -> np.ndarray:
        """``[q', q'']`` of the closed-form model (scalar arithmetic: the hot path)."""
        q1, q2, v1, v2 = (float(e) for e in x)
        m11, m12, m22, h, g1, g2, j11, j12, j21, j22 = _closed_form(self.params, q1, q2)
        b = self.params.joint_damping
        # tau - J' f - C q' - G - b q'
        r1 = tau[0] - j11 * f[0] - j21 * f[1] + h * (2 * v1 * v2 + v2 * v2) - g1 - b * v1
        r2 = tau[1] - j12 * f[0] - j22 * f[1] - h * v1 * v1 - g2 - b * v2
        det = m11 * m22 - m12 * m12  # M is symmetric positive definite: Cramer's rule
        return np.array([v1, v2, (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det])

    def _advance(self) -> None:
        tau = [float(v) for v in self.data.ctrl[self._actuator_ids]]
        f = [float(v) for v in self._w]
        self.integrate(lambda x: self._acceleration(x, tau, f))
