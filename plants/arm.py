"""Two-link knee-rehabilitation arm in the vertical plane (SPEC §5).

The link parameters are **assumed** (the study's Table I is missing from our copy):
``m1 = 2.00 kg, m2 = 0.85 kg, l1 = 0.35 m, l2 = 0.31 m, lc_i = l_i / 2,
I1 = 61.25e-3, I2 = 20.42e-3 kg m^2, g = 9.81``. The robot obeys
``M(q) q'' + C(q, q') q' + G(q) = tau - J(q)' f`` where ``f`` is the interaction force
the end effector exerts on the patient's leg; the plant's disturbance input is ``f``.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from plants.base import JointStatePlant, Signal
from plants.errors import PlantError
from plants.rigid_body import RigidBodyModel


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

    def _advance(self, nstep: int) -> None:
        if not self._w.any():  # no interaction force: one call for all substeps
            self.data.qfrc_applied[:] = 0.0
            mujoco.mj_step(self.model, self.data, nstep=nstep)
            return
        for _ in range(nstep):
            self.data.qfrc_applied[:] = self._disturbance_qfrc(self._w)
            mujoco.mj_step(self.model, self.data)

    def _disturbance_qfrc(self, w: np.ndarray) -> np.ndarray:
        return -self.end_effector_jacobian().T @ w
