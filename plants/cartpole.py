"""Inverted pendulum on a cart (SPEC §2 Example 1)."""

from __future__ import annotations

import dataclasses
from typing import Any

import mujoco
import numpy as np

from plantlab.plants.arrays import components, matrix, namespace, stack
from plantlab.plants.base import JointStatePlant, Signal
from plantlab.plants.errors import PlantError
from plantlab.plants.nominal import ControlAffineModel
from plantlab.plants.rollout import Scenario


@dataclasses.dataclass(frozen=True)
class CartPoleParams:
    """Physical parameters (SI). The pole is a uniform rod of length ``2 * half_length``.

    ``rail_half_length`` bounds the cart: the slider's joint range is ``+/-`` it and the
    rail and floor are drawn to match (a long rail leaves the cart free in practice).
    """

    cart_mass: float = 8.0
    pole_mass: float = 2.0
    half_length: float = 0.5
    cart_damping: float = 0.0
    pole_damping: float = 0.0
    force_limit: float = 1000.0
    gravity: float = 9.8
    rail_half_length: float = 5.0


class CartPole(JointStatePlant):
    """Cart-pole: state ``[x, theta, x', theta']``, input the cart force (N).

    ``theta`` is the pole angle from upright, positive towards +x. The outputs are the
    full state (encoders on cart and hinge, velocities from their derivatives).
    """

    name = "cartpole"
    xml_file = "cartpole.xml"
    Params = CartPoleParams
    state_signal = Signal(
        ("cart_position", "pole_angle", "cart_velocity", "pole_rate"), ("m", "rad", "m/s", "rad/s")
    )
    input_signal = Signal(("force",), ("N",))
    output_signal = state_signal
    disturbance_signal = Signal(("cart_force", "pole_torque"), ("N", "N m"))
    disturbance_joints = ("slider", "hinge")
    default_dt = 0.01
    default_substeps = 5
    camera = "track"  # follows the cart (the fixed "main" shows the whole rail)
    readout = ("pole_angle", "cart_position", "force")
    baseline = "lqr"
    #: LQR on MuJoCo's linearisation at the upright: Q on [x, theta, x', theta'], R on u
    controller_defaults = {"lqr": {"q": (1.0, 20.0, 0.5, 0.5), "r": (1e-3,)}}

    def default_scenario(self) -> Scenario:
        """Balance from a 0.2 rad tilt."""
        return Scenario(x0=[0.0, 0.2, 0.0, 0.0])

    def _edit_spec(self, spec: mujoco.MjSpec) -> None:
        p = self.params
        spec.option.gravity = [0.0, 0.0, -p.gravity]
        spec.body("cart").mass = p.cart_mass
        pole = spec.body("pole")
        pole.mass = p.pole_mass
        length = 2.0 * p.half_length
        i_rod = p.pole_mass * length**2 / 12.0
        pole.inertia = [i_rod, i_rod, 1e-6]
        pole.ipos = [0.0, 0.0, p.half_length]
        spec.geom("pole").fromto = [0, 0, 0, 0, 0, length]
        spec.site("tip").pos = [0, 0, length]
        spec.joint("slider").damping = [p.cart_damping, 0.0, 0.0]
        spec.joint("hinge").damping = [p.pole_damping, 0.0, 0.0]
        spec.actuator("force").ctrlrange = [-p.force_limit, p.force_limit]
        self._edit_rail(spec)

    def _edit_rail(self, spec: mujoco.MjSpec) -> None:
        """Slider range, rail and floor for ``rail_half_length`` (the MJCF draws 5 m).

        The floor keeps the MJCF's margin beyond each rail end and its checker squares
        their size; the visualiser's clip planes, which MuJoCo scales with the model's
        extent (hence with a long rail), keep the MJCF scene's distances.
        """
        half = self.params.rail_half_length
        rail, floor, grid = spec.geom("rail"), spec.geom("floor"), spec.material("grid")
        drawn = rail.fromto[3]
        stretch = (floor.size[0] - drawn + half) / floor.size[0]
        spec.joint("slider").range = [-half, half]
        rail.fromto = [-half, 0, 0, half, 0, 0]
        floor.size = [floor.size[0] * stretch, floor.size[1], floor.size[2]]
        grid.texrepeat = [grid.texrepeat[0] * stretch, grid.texrepeat[1]]
        scale = min(1.0, drawn / half)
        spec.visual.map.znear *= scale
        spec.visual.map.zfar *= scale

    # named accessors
    def cart_position(self) -> float:
        return float(self.data.qpos[0])

    def pole_angle(self) -> float:
        return float(self.data.qpos[1])

    def energy(self) -> float:
        """Kinetic plus potential energy (J), from MuJoCo's energy computation."""
        mujoco.mj_energyPos(self.model, self.data)
        mujoco.mj_energyVel(self.model, self.data)
        return float(self.data.energy.sum())

    @classmethod
    def _validate_params(cls, params: CartPoleParams) -> None:
        super()._validate_params(params)
        if min(params.half_length, params.force_limit, params.rail_half_length) <= 0:
            raise PlantError(
                f"{cls.name}: half_length, force_limit and rail_half_length must be > 0"
            )

    # --------------------------------------------------------------- nominal models
    @property
    def nominal(self) -> ControlAffineModel:
        """The study's printed model on ``[theta, theta']`` (coefficient 0.2, SPEC §2)."""
        return pendulum_model(self.params, printed=True)

    @property
    def physical_model(self) -> ControlAffineModel:
        """Exact rigid-body model on the full state ``[x, theta, x', theta']``."""
        p = self.params
        m, big_m, l, g = p.pole_mass, p.cart_mass, p.half_length, p.gravity
        inertia = m * (2 * l) ** 2 / 12.0 + m * l**2
        bc, bp = p.cart_damping, p.pole_damping

        def terms(x: np.ndarray) -> tuple[Any, ...]:
            """Components, ``M(theta)^-1`` (2 x 2: Cramer's rule) and the bias forces."""
            xp = namespace(x)
            _, theta, rate, pole_rate = components(x, 4)
            c, s = xp.cos(theta), xp.sin(theta)
            coupling = m * l * c
            det = (big_m + m) * inertia - coupling**2
            a11, a12, a22 = inertia / det, -coupling / det, (big_m + m) / det
            r1 = m * l * s * pole_rate**2 - bc * rate
            r2 = m * g * l * s - bp * pole_rate
            return rate, pole_rate, a11, a12, a22, r1, r2

        def f(x: np.ndarray) -> np.ndarray:
            rate, pole_rate, a11, a12, a22, r1, r2 = terms(x)
            return stack([rate, pole_rate, a11 * r1 + a12 * r2, a12 * r1 + a22 * r2], x)

        def gfun(x: np.ndarray) -> np.ndarray:
            _, _, a11, a12, _, _, _ = terms(x)
            return matrix([[0.0], [0.0], [a11], [a12]], x)

        return ControlAffineModel(
            f, gfun, self.state_signal.names, ("force",),
            description="exact cart-pole rigid-body dynamics from the MJCF parameters",
        )


def pendulum_model(params: CartPoleParams, printed: bool = True) -> ControlAffineModel:
    """Reduced pendulum model on ``[theta, theta']`` (SPEC §2 Example 1), batch-first.

    ``x2' = ((g/l) sin x1 - c x2^2 sin 2x1 - (a/l) cos x1 u) / (4/3 - m a cos^2 x1)`` with
    ``a = 1/(m + M)``. The study prints ``c = m a`` (0.2); the rigid-body derivation
    gives ``c = m a / 2`` (0.1, ``printed=False``). The states are named like the
    cart-pole's, so a controller on this model reads them from its outputs.
    """
    m, big_m, l, g = params.pole_mass, params.cart_mass, params.half_length, params.gravity
    a = 1.0 / (m + big_m)
    c = m * a if printed else m * a / 2.0

    def den(x: np.ndarray) -> tuple[Any, Any, Any, Any]:
        xp = namespace(x)
        angle, rate = components(x, 2)
        s, co = xp.sin(angle), xp.cos(angle)
        return rate, s, co, 4.0 / 3.0 - m * a * co**2

    def f(x: np.ndarray) -> np.ndarray:
        rate, s, co, d = den(x)
        return stack([rate, ((g / l) * s - 2.0 * c * rate**2 * s * co) / d], x)

    def gfun(x: np.ndarray) -> np.ndarray:
        _, _, co, d = den(x)
        return matrix([[0.0], [-(a / l) * co / d]], x)

    return ControlAffineModel(
        f, gfun, ("pole_angle", "pole_rate"), ("force",),
        description="printed model of SPEC §2 Ex. 1 (c = 0.2)" if printed
        else "reduced rigid-body model (c = 0.1)",
    )
