"""Omnidirectional mobile robot with three omni-wheels at 120 degrees (SPEC §2 Example 2).

The MJCF robot (``mjcf/omni.xml``) is a 10.2 kg chassis (yaw inertia 0.32 kg m^2, a 0.5 m
disk) on slide x, slide y, slide z and a yaw hinge (no free joint, so ``qpos`` holds no
quaternion and trajectories interpolate linearly). Three wheels of radius r = 0.05 m sit at
L = 0.2 m from the yaw axis; wheel i drives along the body direction alpha_i = (120, 0, -120)
deg and sits at body angle alpha_i + 90 deg. Each wheel carries 12 passive ellipsoid rollers
on frictionless hinges (real bodies, not an anisotropic-friction trick); the wheel hinges carry
viscous damping b and the motors. The base rests on the rollers under gravity (1 ms physics
step, ``implicitfast``).

Nominal model (derived, :attr:`OmniRobot.nominal`). With no slip, wheel i spins at
``w_i = (v . d_i(phi) - L phi') / r`` with ``d_i(phi) = [cos(phi + alpha_i), sin(phi + alpha_i)]``
and the contacting roller at ``(v . n_i(phi)) / rho`` (``n_i`` the axle direction, ``rho`` the
roller's radius). Since ``sum_i d_i = 0`` and ``sum_i d_i d_i' = (3/2) I``, the kinetic energy is

    T = 1/2 M_eff |v|^2 + 1/2 I_eff phi'^2,
    M_eff = M + (3/2) J_w / r^2 + (3/2) J_r / rho^2,   I_eff = I + 3 J_w L^2 / r^2,

with M, I the whole robot's mass and yaw inertia, J_w a wheel's spin inertia (hub, rollers,
armature) and J_r a roller's spin inertia (below 0.05 % of M_eff). The mass matrix is
constant, so there are no Coriolis terms: **the coupling coefficient of the document's
``+/- c x4 x6`` terms is 0 in the derived model**. Wheel damping dissipates
``b sum w_i^2``, giving

    x2' = -3b/(2 M_eff r^2) x2 + 1/(M_eff r) sum_i cos(x5 + alpha_i) u_i
    x4' = -3b/(2 M_eff r^2) x4 + 1/(M_eff r) sum_i sin(x5 + alpha_i) u_i
    x6' = -3b L^2/(I_eff r^2) x6 - L/(I_eff r) sum_i u_i

All constants are read from the compiled model (:meth:`OmniRobot.constants`). With the default
parameters (document's printed value in brackets):

    1/(M_eff r)          1.7540  [1.7544]   (M = 11.238 kg, M_eff = 11.402 kg; 0.8772 = half)
    3b/(2 M_eff r^2)     0.2631  [2.3684]   (b = 0.005 N m s/rad; b = 0.045 gives 2.3679)
    L/(I_eff r)          10.674  [1.4113]   (I = 0.3620, I_eff = 0.3747 kg m^2)
    3b L^2/(I_eff r^2)   0.6405  [0.2602]   (5.764 with b = 0.045)
    coupling c           0       [0.5921 = 2.3684 / 4]

The input gain matches the document. Its yaw constants would need a yaw inertia of 2.83 kg m^2
for an 11.4 kg robot with L = 0.2 m (radius of gyration 0.5 m); in this model's structure its
four constants together imply L = 0.068 m and a radius of gyration of 0.29 m. We keep a
plausible 0.5 m disk robot. The wheel damping is a gearbox's viscous friction (torque-driven
motors, no back-EMF term): the document's 2.3684 (``wheel_damping=0.045``) decelerates a robot
coasting at the Table 4 speeds (7 m/s) at 1.7 g, more than friction can transmit, so the wheels
would skid from the first step. The printed model is the study's
(:func:`plantlab.studies.omni_enmpc.printed_model`).

Contact: the floor has contact priority (its friction, condim 3 and ``solref = 0.004 1`` set
every roller contact; static sinkage 0.12 mm), pyramidal cone, 3 no-slip iterations. Stiffer
contacts (0.002) made the base hop off its rollers at 5-7 m/s (0.5-2 % slip); this choice keeps
the wheels within 0.2-0.5 % of the no-slip speeds at 7 m/s and within 1 % under drive.

Traction: the friction limit per wheel is ``mu (M g / 3) r`` = 1.84 N m at ``mu = 1``
(:meth:`OmniRobot.traction_limit`), far below the declared ``||u||_2 <= 20``. Larger torques
make the wheels slip (as a real robot's would) and the no-slip nominal model no longer holds;
the free-spinning wheels then run up to ``u / b`` (thousands of rad/s at b = 0.005) and the
roller contacts chatter (the base hops by up to 0.15 m at ``|u| ~ 20 N m``; 5 mm at b = 0.045).
"""

from __future__ import annotations

import dataclasses
import math
import types

import mujoco
import numpy as np

from plantlab.plants.arrays import components, matrix, namespace, stack
from plantlab.plants.base import Plant, Signal
from plantlab.plants.errors import PlantError
from plantlab.plants.nominal import ControlAffineModel
from plantlab.plants.rollout import Scenario

#: wheel drive directions in the body frame (SPEC §2 Ex. 2), wheels 1, 2, 3
ALPHA = np.radians([120.0, 0.0, -120.0])
WHEELS = ("wheel1", "wheel2", "wheel3")


@dataclasses.dataclass(frozen=True)
class OmniParams:
    """Physical parameters (SI).

    ``body_mass`` and ``body_yaw_inertia`` are the chassis' (wheels and rollers come on top,
    from the MJCF); ``wheel_damping`` is the viscous damping on each wheel hinge (N m s/rad);
    ``floor_friction`` the floor's sliding friction coefficient (it sets the wheel contacts);
    ``torque_limit`` the per-wheel ``ctrlrange``; ``u_norm_max`` the bound on ``||u||_2``.
    """

    body_mass: float = 10.2
    body_yaw_inertia: float = 0.32
    wheel_damping: float = 0.005
    floor_friction: float = 1.0
    torque_limit: float = 20.0
    u_norm_max: float = 20.0


@dataclasses.dataclass(frozen=True)
class OmniConstants:
    """Constants of the no-slip rigid-body model, read from a compiled model.

    Attributes
    ----------
    mass, yaw_inertia : float
        Whole robot's mass M (kg) and yaw inertia I about the yaw axis (kg m^2).
    wheel_inertia : float
        One wheel's spin inertia J_w about its axle, rollers and armature included (kg m^2).
    roller_inertia, roller_radius : float
        One roller's spin inertia J_r (kg m^2) and its radius rho at the contact (m).
    wheel_radius, wheel_distance : float
        r (m) and L (m).
    wheel_damping : float
        b (N m s/rad).
    alpha : ndarray, shape (3,)
        Drive directions of wheels 1, 2, 3 in the body frame (rad).
    """

    mass: float
    yaw_inertia: float
    wheel_inertia: float
    roller_inertia: float
    roller_radius: float
    wheel_radius: float
    wheel_distance: float
    wheel_damping: float
    alpha: np.ndarray

    @property
    def effective_mass(self) -> float:
        """``M + (3/2) J_w / r^2 + (3/2) J_r / rho^2`` (kg)."""
        return (
            self.mass
            + 1.5 * self.wheel_inertia / self.wheel_radius**2
            + 1.5 * self.roller_inertia / self.roller_radius**2
        )

    @property
    def effective_yaw_inertia(self) -> float:
        """``I + 3 J_w L^2 / r^2`` (kg m^2)."""
        return self.yaw_inertia + 3.0 * self.wheel_inertia * (
            self.wheel_distance / self.wheel_radius
        ) ** 2

    @property
    def translational_gain(self) -> float:
        """``1 / (M_eff r)`` (document: 1.7544)."""
        return 1.0 / (self.effective_mass * self.wheel_radius)

    @property
    def yaw_gain(self) -> float:
        """``L / (I_eff r)`` (document: 1.4113)."""
        return self.wheel_distance / (self.effective_yaw_inertia * self.wheel_radius)

    @property
    def translational_damping(self) -> float:
        """``3 b / (2 M_eff r^2)`` (document: 2.3684)."""
        return 1.5 * self.wheel_damping / (self.effective_mass * self.wheel_radius**2)

    @property
    def yaw_damping(self) -> float:
        """``3 b L^2 / (I_eff r^2)`` (document: 0.2602)."""
        return (
            3.0 * self.wheel_damping * self.wheel_distance**2
            / (self.effective_yaw_inertia * self.wheel_radius**2)
        )


def omni_model(
    translational_damping: float,
    yaw_damping: float,
    translational_gain: float,
    yaw_gain: float,
    alpha: np.ndarray = ALPHA,
    coupling: float = 0.0,
    description: str = "",
) -> ControlAffineModel:
    """The SPEC §2 Ex. 2 model on ``[x, x', y, y', phi, phi']``, batch-first.

    ``x2' = -ct x2 + c x4 x6 + kt sum_i cos(x5 + alpha_i) u_i``,
    ``x4' = -ct x4 - c x2 x6 + kt sum_i sin(x5 + alpha_i) u_i``,
    ``x6' = -cy x6 - ky sum_i u_i``.
    """
    alpha = np.asarray(alpha, dtype=float)
    ct, cy, kt, ky, c = translational_damping, yaw_damping, translational_gain, yaw_gain, coupling

    def f(x: np.ndarray) -> np.ndarray:
        _, x2, _, x4, _, x6 = components(x, 6)
        return stack([x2, -ct * x2 + c * x4 * x6, x4, -ct * x4 - c * x2 * x6, x6, -cy * x6], x)

    def g(x: np.ndarray) -> np.ndarray:
        xp = namespace(x)
        phi = components(x, 6)[4]
        zero = [0.0] * alpha.size
        return matrix([zero, [kt * xp.cos(phi + a) for a in alpha], zero,
                       [kt * xp.sin(phi + a) for a in alpha], zero, [-ky] * alpha.size], x)

    return ControlAffineModel(
        f, g, OmniRobot.state_signal.names, OmniRobot.input_signal.names,
        description=description,
    )


class OmniRobot(Plant):
    """Three-wheeled omni robot: state ``[x, x', y, y', phi, phi']``, inputs wheel torques.

    Inputs are the motor torques (N m) on wheels 1, 2, 3, bounded by ``||u||_2 <= u_norm_max``
    (an input outside the ball is scaled onto it, see :meth:`saturate`) and per wheel by
    ``ctrlrange``. Outputs are the state. Disturbances are a world-frame force (N) on the base
    and a yaw torque (N m). See the module docstring for the nominal model.
    """

    name = "omni"
    xml_file = "omni.xml"
    Params = OmniParams
    state_signal = Signal(
        ("x", "x_rate", "y", "y_rate", "yaw", "yaw_rate"), ("m", "m/s", "m", "m/s", "rad", "rad/s")
    )
    input_signal = Signal(WHEELS, ("N m", "N m", "N m"))
    output_signal = state_signal
    disturbance_signal = Signal(("force_x", "force_y", "torque_yaw"), ("N", "N", "N m"))
    readout = ("x", "y", "yaw")
    disturbance_joints = ("x", "y", "yaw")
    default_dt = 0.002
    default_substeps = 2
    baseline = "lqr"
    #: LQR on the no-slip nominal model (rollers and wheels are not in the declared state)
    controller_defaults = {"lqr": {"q": (10.0, 1.0, 10.0, 1.0, 10.0, 1.0), "r": (0.1, 0.1, 0.1)}}

    def default_scenario(self) -> Scenario:
        """Back to the origin from 1.1 m away, turned by 0.5 rad."""
        return Scenario(x0=[1.0, 0.0, -0.5, 0.0, 0.5, 0.0])

    # ------------------------------------------------------------------ model edits
    def _edit_spec(self, spec: mujoco.MjSpec) -> None:
        p = self.params
        base = spec.body("base")
        base.mass = p.body_mass
        ixy = max(float(base.inertia[0]), 0.5 * p.body_yaw_inertia)  # keep A + B >= C
        base.inertia = [ixy, ixy, p.body_yaw_inertia]
        for w in WHEELS:
            spec.joint(w).damping = [p.wheel_damping, 0.0, 0.0]
            spec.actuator(w).ctrlrange = [-p.torque_limit, p.torque_limit]
        floor = spec.geom("floor")
        floor.friction = [p.floor_friction, floor.friction[1], floor.friction[2]]

    @classmethod
    def _validate_params(cls, params: OmniParams) -> None:
        super()._validate_params(params)
        if params.floor_friction <= 0 or params.torque_limit <= 0 or params.u_norm_max <= 0:
            raise PlantError(f"{cls.name}: floor_friction, torque_limit, u_norm_max must be > 0")
        if params.wheel_damping < 0:
            raise PlantError(f"{cls.name}: wheel_damping must be >= 0")

    def _setup(self) -> None:
        self._kin = self._kinematics()

    def _kinematics(self) -> types.SimpleNamespace:
        """Addresses and wheel geometry read from the compiled model."""
        m = self.model

        def joint(name: str) -> int:
            return self._ids(mujoco.mjtObj.mjOBJ_JOINT, [name])[0]

        base = joint("x")
        wheels = [joint(w) for w in WHEELS]
        wheel_bodies = [int(m.jnt_bodyid[j]) for j in wheels]
        rollers, placement = [], []
        for b in wheel_bodies:
            children = [i for i in range(m.nbody) if m.body_parentid[i] == b]
            rollers.append([m.body_dofadr[i] for i in children])
            # roller angle from the wheel's bottom (wheel frame: x axle, z up at qpos0)
            placement.append([np.arctan2(m.body_pos[i, 1], -m.body_pos[i, 2]) for i in children])
        first_roller = int(np.flatnonzero(m.body_parentid == wheel_bodies[0])[0])
        roller_geom = int(m.body_geomadr[first_roller])
        semi_axis, rho = (float(v) for v in m.geom_size[roller_geom, :2])
        radius = float(np.linalg.norm(m.body_pos[first_roller])) + rho
        # wheel positions and axle directions in the base frame (wheels are children of base)
        pos = m.body_pos[wheel_bodies, :2]
        axle = np.empty((3, 3))
        for i, (b, j) in enumerate(zip(wheel_bodies, wheels, strict=True)):
            mat = np.empty(9)
            mujoco.mju_quat2Mat(mat, m.body_quat[b])
            axle[i] = mat.reshape(3, 3) @ m.jnt_axis[j]
        drive = np.cross(axle, [0.0, 0.0, 1.0])  # d_i = n_i x z
        return types.SimpleNamespace(
            qpos=m.jnt_qposadr[base] + np.arange(4),  # x, y, z, yaw
            dof=m.jnt_dofadr[base] + np.arange(4),
            wheel_dof=np.array([m.jnt_dofadr[j] for j in wheels]),
            roller_dof=np.array(rollers),
            roller_dof_all=np.array(rollers).ravel(),
            roller_placement=np.array(placement),
            roller_semi_axis=semi_axis,
            wheel_qpos=np.array([m.jnt_qposadr[j] for j in wheels]),
            roller_geom=roller_geom,
            radius=radius,
            roller_radius=rho,
            distance=np.linalg.norm(pos, axis=1),
            alpha=np.arctan2(drive[:, 1], drive[:, 0]),
            z_rest=self._rest_height(m),
        )

    @staticmethod
    def _rest_height(m: mujoco.MjModel) -> float:
        """Height of the base's z slide once settled on its wheels (static sinkage)."""
        d = mujoco.MjData(m)
        mujoco.mj_step(m, d, nstep=int(round(0.3 / m.opt.timestep)))
        return float(d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "z")]])

    # ------------------------------------------------------------------ state
    def state(self) -> np.ndarray:
        k = self._kin
        q, v = self.data.qpos[k.qpos], self.data.qvel[k.dof]
        return np.array([q[0], v[0], q[1], v[1], q[3], v[3]])

    def _write_state(self, x: np.ndarray) -> None:
        """Set the base pose and velocity, the wheels and rollers rolling without slip.

        The base height is the settled one (no drop); wheel and roller angles are kept.
        """
        k = self._kin
        self.data.qpos[k.qpos] = [x[0], x[2], k.z_rest, x[4]]
        self.data.qvel[:] = 0.0
        self.data.qvel[k.dof] = [x[1], x[3], 0.0, x[5]]
        self.data.qvel[k.wheel_dof] = self.no_slip_wheel_speeds(x)
        phi = x[4] + k.alpha
        lateral = -np.sin(phi) * x[1] + np.cos(phi) * x[3]  # v . n_i
        self.data.qvel[k.roller_dof] = lateral[:, None] / self._roller_lever()
        self.data.qacc_warmstart[:] = 0.0

    def _roller_lever(self) -> np.ndarray:
        """Distance, shape (3, n_rollers), from each roller's axis to its floor contact.

        An ellipsoid roller (semi-axes a along its axis, rho across) tilted by theta from the
        bottom touches the floor at ``rho^2 cos(theta) / sqrt(a^2 sin^2 + rho^2 cos^2)`` from
        its axis; rollers away from the bottom get the value at which they will touch down
        (half a roller pitch), so that every roller spins as rolling requires.
        """
        k = self._kin
        half_pitch = np.pi / k.roller_placement.shape[1]
        theta = k.roller_placement + self.data.qpos[k.wheel_qpos][:, None]
        theta = np.minimum(np.abs(np.angle(np.exp(1j * theta))), half_pitch)
        a, rho = k.roller_semi_axis, k.roller_radius
        c, s = np.cos(theta), np.sin(theta)
        return rho**2 * c / np.sqrt((a * s) ** 2 + (rho * c) ** 2)

    def output(self) -> np.ndarray:
        return self.state()

    # ------------------------------------------------------------------ inputs
    @property
    def u_norm_max(self) -> float:
        """Bound on ``||u||_2`` (N m)."""
        return float(self.params.u_norm_max)

    def saturate(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Scale ``u`` onto the ball ``||u||_2 <= u_norm_max`` when outside it.

        ``u`` has shape ``(..., 3)`` (leading axes are a batch; the norm is per input
        vector). All three flags are True where the input was scaled; a per-wheel
        ``ctrlrange`` narrower than the ball clips further (and flags the clipped wheels).
        """
        u = np.asarray(u, dtype=float)
        # the norm as peak * |u / peak|: no overflow for huge finite inputs
        if u.ndim == 1:  # one control step: in Python floats (5x faster)
            values = u.tolist()
            peak = max(map(abs, values), default=0.0)
            ratio = math.hypot(*(v / peak for v in values)) if peak > 0 else 0.0
            outside = peak * ratio > self.u_norm_max
            applied = (u / peak) * (self.u_norm_max / ratio) if outside else u
        else:
            peak = np.abs(u).max(axis=-1, keepdims=True)
            unit = u / np.where(peak > 0, peak, 1.0)
            ratio = np.linalg.norm(unit, axis=-1, keepdims=True)
            outside = peak * ratio > self.u_norm_max
            applied = np.where(outside, unit * (self.u_norm_max / np.where(outside, ratio, 1.0)),
                               u)
        clipped = np.minimum(np.maximum(applied, self._limits[0]), self._limits[1])
        return clipped, (clipped != applied) | outside

    # ------------------------------------------------------------------ accessors
    def position(self) -> np.ndarray:
        """Base position ``[x, y]`` (m)."""
        return self.data.qpos[self._kin.qpos[:2]].copy()

    def velocity(self) -> np.ndarray:
        """Base velocity ``[x', y']`` in the world frame (m/s)."""
        return self.data.qvel[self._kin.dof[:2]].copy()

    def yaw(self) -> float:
        """Heading phi (rad, unwrapped)."""
        return float(self.data.qpos[self._kin.qpos[3]])

    def yaw_rate(self) -> float:
        return float(self.data.qvel[self._kin.dof[3]])

    def height(self) -> float:
        """Base z slide (m, 0 = wheel centres at r above the floor)."""
        return float(self.data.qpos[self._kin.qpos[2]])

    def wheel_speeds(self) -> np.ndarray:
        """Measured wheel spin rates relative to the base (rad/s), wheels 1, 2, 3."""
        return self.data.qvel[self._kin.wheel_dof].copy()

    def no_slip_wheel_speeds(self, x: np.ndarray | None = None) -> np.ndarray:
        """Wheel rates ``(v . d_i(phi) - L phi') / r`` for rolling without slip (rad/s)."""
        x = self.state() if x is None else np.asarray(x, dtype=float)
        k = self._kin
        phi = x[4] + k.alpha
        drive = np.cos(phi) * x[1] + np.sin(phi) * x[3]
        return (drive - k.distance * x[5]) / k.radius

    def traction_limit(self) -> float:
        """Wheel torque at which a wheel slips at rest: ``mu (M g / 3) r`` (N m)."""
        c = self.constants()
        g = float(np.linalg.norm(self.model.opt.gravity))
        return self.params.floor_friction * c.mass * g / 3.0 * c.wheel_radius

    # ------------------------------------------------------------------ nominal models
    def constants(self) -> OmniConstants:
        """Mass, inertias, r, L and b of the compiled model (mass matrix at ``qpos0``)."""
        k = self._kin
        m = self.model
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, full)
        return OmniConstants(
            mass=float(full[k.dof[0], k.dof[0]]),
            yaw_inertia=float(full[k.dof[3], k.dof[3]]),
            wheel_inertia=float(np.mean(np.diag(full)[k.wheel_dof])),
            roller_inertia=float(np.mean(np.diag(full)[k.roller_dof_all])),
            roller_radius=k.roller_radius,
            wheel_radius=k.radius,
            wheel_distance=float(np.mean(k.distance)),
            wheel_damping=float(np.mean(m.dof_damping[k.wheel_dof])),
            alpha=k.alpha.copy(),
        )

    @property
    def nominal(self) -> ControlAffineModel:
        """No-slip rigid-body model derived from the MJCF (SPEC §2 Ex. 2 form, coupling 0)."""
        c = self.constants()
        return omni_model(
            c.translational_damping, c.yaw_damping, c.translational_gain, c.yaw_gain,
            alpha=c.alpha,
            description=(
                "no-slip model derived from the MJCF: "
                f"ct={c.translational_damping:.4f}, cy={c.yaw_damping:.4f}, "
                f"kt={c.translational_gain:.4f}, ky={c.yaw_gain:.4f}, coupling 0"
            ),
        )
