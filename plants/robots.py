"""Robot arms of example-robot-data as plants: MuJoCo (physics mode) and Pinocchio's ABA
integrated by RK4 (paper mode), both built from one prepared URDF (:mod:`plants.urdf`).

Every robot is a fixed-base arm of ``n`` torque-controlled joints: state ``[q, q']``
(outputs: the whole state, joint encoders and rates), inputs the joint torques (N m, the
URDF's effort limits), disturbance a world-frame wrench ``[f, m]`` (N, N m) at the end
effector, applied as ``J(q)' w``. The plant's parameters are its faults: a payload on the
end effector and added joint damping and friction, written into the URDF so that the
plant's own Pinocchio model (:attr:`URDFRobot.rigid_body`) includes them; a controller that
should not know a fault takes its model from a nominal plant. Robot geoms do not collide
(contacts are off: a tracking study, and Pinocchio has none).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, ClassVar

import mujoco
import numpy as np

from plantlab.plants.base import JointStatePlant, ModelKinematicsPlant, Signal
from plantlab.plants.errors import PlantError
from plantlab.plants.rigid_body import RigidBodyModel
from plantlab.plants.urdf import (
    RobotDescription,
    pinocchio_model,
    prepare_urdf,
    robot_data_root,
    urdf_features,
)

WRENCH = Signal(("force_x", "force_y", "force_z", "torque_x", "torque_y", "torque_z"),
                ("N", "N", "N", "N m", "N m", "N m"))


@dataclasses.dataclass(frozen=True)
class RobotParams:
    """Faults of a robot (SI): a payload (kg) at the end-effector frame, viscous damping
    (N m s/rad) and Coulomb friction (N m) added to every joint, and gravity (m/s^2)."""

    payload_mass: float = 0.0
    joint_damping: float = 0.0
    joint_friction: float = 0.0
    gravity: float = 9.81


def _camera_pose(lookat: Any, distance: float, azimuth: float, elevation: float
                 ) -> dict[str, list[float]]:
    """Position and ``xyaxes`` of a fixed camera looking at ``lookat`` (like the viewer's
    free camera: azimuth and elevation in degrees)."""
    if not -90.0 < elevation < 90.0:
        raise PlantError(f"camera elevation must be strictly between -90 and 90 degrees, "
                         f"got {elevation}")
    yaw, pitch = np.radians(azimuth), np.radians(elevation)
    forward = np.array([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw),
                        np.sin(pitch)])
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return {"pos": (np.asarray(lookat, float) - distance * forward).tolist(),
            "xyaxes": [*right, *up]}


class URDFRobot(JointStatePlant):
    """A robot arm of example-robot-data in MuJoCo (see the module docstring).

    Subclasses set :attr:`description`; the signals follow from its joints
    (:func:`robot_plants` makes both modes' classes). ``mjcf_path`` may name another URDF
    with the same joints (``package://example-robot-data/`` paths are resolved).
    """

    description: ClassVar[RobotDescription]
    Params = RobotParams
    xml_file = ""
    default_dt = 0.001
    default_substeps = 1
    disturbance_signal = WRENCH
    baseline = "computed-torque"

    @classmethod
    def default_mjcf(cls) -> Path:
        """The robot's URDF in the installed example-robot-data."""
        return robot_data_root() / "robots" / cls.description.urdf

    @classmethod
    def _validate_params(cls, params: RobotParams) -> None:
        if min(params.payload_mass, params.joint_damping, params.joint_friction) < 0:
            raise PlantError(f"{cls.name}: payload_mass, joint_damping and joint_friction "
                             "must be >= 0")

    def _load_spec(self, path: Path) -> mujoco.MjSpec:
        if not path.is_file():
            raise PlantError(f"{self.name}: URDF file {path} does not exist")
        p = self.params
        self.urdf_text = prepare_urdf(path, self.description, p.payload_mass, p.joint_damping,
                                      p.joint_friction)
        try:
            return mujoco.MjSpec.from_string(self.urdf_text)
        except Exception as exc:  # MuJoCo's parser raises ValueError with its message
            raise PlantError(f"{self.name}: MuJoCo cannot load {path}: {exc}") from exc

    def _edit_spec(self, spec: mujoco.MjSpec) -> None:
        d = self.description
        spec.option.gravity = [0.0, 0.0, -self.params.gravity]
        spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
        for geom in spec.geoms:  # display only: no contacts
            geom.contype = geom.conaffinity = 0
        self._pinocchio = pinocchio_model(self.urdf_text)
        self._pinocchio.gravity.linear = np.array([0.0, 0.0, -self.params.gravity])
        limits = self._pinocchio.effortLimit
        for joint, effort, actuator in zip(d.joints, limits, self.input_signal.names,
                                           strict=True):
            act = spec.add_actuator(name=actuator, target=joint,
                                    trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.ctrlrange = [-effort, effort]
        spec.body(d.end_effector).add_site(name="end_effector", size=[0.01, 0, 0],
                                           rgba=[1, 0.5, 0, 1])
        world = spec.worldbody
        world.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.05], contype=0,
                       pos=[0.0, 0.0, d.floor],
                       conaffinity=0, rgba=[0.85, 0.85, 0.82, 1])
        world.add_light(pos=[0, 0, 3], dir=[0, 0, -1], diffuse=[0.7, 0.7, 0.7])
        world.add_camera(name="main", **_camera_pose(*d.camera))
        spec.visual.global_.offwidth, spec.visual.global_.offheight = 1280, 960

    def _setup(self) -> None:
        names = tuple(self.model.joint(i).name for i in range(self.model.njnt))
        if names != self.description.joints:
            raise PlantError(f"{self.name}: MuJoCo's joints {names} are not the description's "
                             f"{self.description.joints}")
        pin_names = tuple(self._pinocchio.names)[1:]
        if pin_names != self.description.joints:
            raise PlantError(f"{self.name}: Pinocchio's joints {pin_names} are not the "
                             f"description's {self.description.joints}")
        self._site = self._ids(mujoco.mjtObj.mjOBJ_SITE, ["end_effector"])[0]
        self._jac = np.zeros((6, self.model.nv))
        self._rigid_body: RigidBodyModel | None = None

    def default_state(self) -> np.ndarray:
        """At rest in the description's home configuration."""
        return np.r_[self.description.home, np.zeros(self.model.nv)]

    @property
    def rigid_body(self) -> RigidBodyModel:
        """Pinocchio model of this robot, from the same prepared URDF (faults included)."""
        if self._rigid_body is None:
            self._rigid_body = RigidBodyModel(self._pinocchio, self.description.end_effector)
        return self._rigid_body

    def joint_limits(self) -> dict[str, np.ndarray]:
        """The URDF's limits: ``lower``, ``upper`` (rad), ``velocity`` (rad/s), ``effort``
        (N m), as Pinocchio read them."""
        m = self.rigid_body.model
        return {"lower": m.lowerPositionLimit.copy(), "upper": m.upperPositionLimit.copy(),
                "velocity": m.velocityLimit.copy(), "effort": m.effortLimit.copy()}

    def urdf_features(self) -> dict[str, dict[str, Any]]:
        """Which URDF features MuJoCo and Pinocchio use (:func:`plants.urdf.urdf_features`)."""
        return urdf_features(self.urdf_text, self.model, self.rigid_body.model)

    def end_effector_position(self) -> np.ndarray:
        """World position (m) of the end-effector frame at the current state."""
        self._kinematics()
        return self.data.site_xpos[self._site].copy()

    def end_effector_jacobian(self) -> np.ndarray:
        """MuJoCo's 6 x n Jacobian ``[J_p; J_r]`` of the end-effector frame (world axes) at
        the current state."""
        self._kinematics()
        mujoco.mj_jacSite(self.model, self.data, self._jac[:3], self._jac[3:], self._site)
        return self._jac.copy()

    def _kinematics(self) -> None:
        """Frames of the current ``qpos`` (after ``mj_step`` MuJoCo's are the previous
        sample's, computed at the start of the step)."""
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)

    def _disturbance_qfrc(self, w: np.ndarray) -> np.ndarray:
        """The end-effector wrench as joint torques ``J(q)' w``."""
        if not np.count_nonzero(w):
            self._qfrc[:] = 0.0
            return self._qfrc
        return self.end_effector_jacobian().T @ w


class NominalURDFRobot(ModelKinematicsPlant, URDFRobot):
    """Paper mode: ``q'' = ABA(q, q', tau - D q' + J' w)`` (Pinocchio, the same URDF),
    integrated by RK4 with the input and wrench held; MuJoCo only gives kinematics for
    rendering. ``D`` is the URDF's joint damping (plus the fault's). Coulomb friction is
    not modelled here (a discontinuity RK4 cannot integrate at 1 ms on wrist inertias of
    1e-4 kg m^2): the friction fault's dry part acts in physics mode only.
    """

    def _advance(self) -> None:
        body, n = self.rigid_body, self.model.nv
        damping = body.model.damping
        tau = self.data.ctrl[self._actuator_ids].copy()
        if np.count_nonzero(self._w):
            tau = tau + body.wrench_jacobian(self.data.qpos).T @ self._w

        def rhs(x: np.ndarray) -> np.ndarray:
            v = x[n:]
            return np.r_[v, body.forward_dynamics(x[:n], v, tau - damping * v)]

        self.integrate(rhs)


def robot_plants(key: str, class_name: str, description: RobotDescription
                 ) -> tuple[type[URDFRobot], type[NominalURDFRobot]]:
    """The physics-mode and paper-mode plant classes of one robot: ``class_name`` registered
    as ``key`` and ``class_nameNominal`` as ``key-nominal``."""
    joints = description.joints
    signals = {
        "description": description,
        "state_signal": Signal(tuple(f"q_{j}" for j in joints)
                               + tuple(f"rate_{j}" for j in joints),
                               ("rad",) * len(joints) + ("rad/s",) * len(joints)),
        "input_signal": Signal(tuple(f"tau_{j}" for j in joints), ("N m",) * len(joints)),
        "readout": (f"q_{joints[0]}", f"q_{joints[1]}", f"tau_{joints[0]}"),
    }
    signals["output_signal"] = signals["state_signal"]
    physics = type(class_name, (URDFRobot,), {"name": key, "__module__": __name__, **signals,
                                              "__doc__": f"{key} in MuJoCo. {description.note}"})
    paper = type(f"{class_name}Nominal", (NominalURDFRobot, physics),
                 {"name": f"{key}-nominal", "__module__": __name__,
                  "__doc__": f"{key}, paper mode (Pinocchio ABA + RK4)."})
    return physics, paper


ROBOTS: dict[str, RobotDescription] = {
    "ur5": RobotDescription(
        urdf="ur_description/urdf/ur5_robot.urdf",
        joints=("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
                "wrist_2_joint", "wrist_3_joint"),
        end_effector="tool0", home=(0.0, -1.2, 1.6, -1.97, -1.57, 0.0),
        camera=((0.1, 0.1, 0.35), 1.4, 60, -20), friction_fault=(0.5, 1.0),
        note="Universal Robots UR5, 6 joints, as shipped (no changes)."),
    "panda": RobotDescription(
        urdf="panda_description/urdf/panda.urdf",
        joints=tuple(f"panda_joint{i}" for i in range(1, 8)),
        end_effector="panda_hand_tcp", home=(0.0, -0.4, 0.0, -2.2, 0.0, 1.8, 0.785),
        locked=("panda_finger_joint1", "panda_finger_joint2"),
        camera=((0.3, 0.0, 0.45), 1.7, 135, -20), friction_fault=(0.3, 0.5),
        note="Franka Emika Panda, 7 arm joints; the two finger joints are locked closed "
             "(fixed at 0, their 2 x 15 g ride on the hand)."),
    "double-pendulum": RobotDescription(
        urdf="double_pendulum_description/urdf/double_pendulum_simple.urdf",
        joints=("joint1", "joint2"), end_effector="link3", home=(0.5, -1.0),
        effort=(2.0, 2.0), velocity=(10.0, 10.0), position=((-2 * np.pi, 2 * np.pi),) * 2,
        camera=((0.0, 0.0, 0.0), 1.0, 0, -5), floor=-0.35, friction_fault=(0.005, 0.02),
        note="Two-link pendulum about x (upright at q = 0), no meshes. Its URDF gives "
             "zero effort, velocity and position limits; we set 2 N m, 10 rad/s and +/-2 pi "
             "(one turn either way, so that hanging, q = +/-pi, is not at a stop)."),
    "so101": RobotDescription(
        urdf="so_arm_description/urdf/so101.urdf",
        joints=("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll"),
        end_effector="gripper_frame_link", home=(0.0, -0.5, 0.6, 0.8, 0.0),
        locked=("gripper",), camera=((0.15, 0.0, 0.15), 0.75, 135, -25),
        friction_fault=(0.002, 0.01),
        note="LeRobot SO-101 (hobby-servo arm), 5 joints; the gripper joint is locked "
             "closed."),
}
"""The supported robots (``plantlab.make(key)``; ``key-nominal`` is paper mode)."""

UR5, UR5Nominal = robot_plants("ur5", "UR5", ROBOTS["ur5"])
Panda, PandaNominal = robot_plants("panda", "Panda", ROBOTS["panda"])
DoublePendulum, DoublePendulumNominal = robot_plants("double-pendulum", "DoublePendulum",
                                                     ROBOTS["double-pendulum"])
SO101, SO101Nominal = robot_plants("so101", "SO101", ROBOTS["so101"])
