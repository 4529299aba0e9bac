"""An example plantlab plugin package (the worked example of docs/plugins.md).

It registers, through entry points in its ``pyproject.toml``:

- the MuJoCo plant ``rod-pendulum``: a rod balanced upright on a motorised hinge, its
  own MJCF file beside this module, with a batch-first nominal model;
- the plant ``double-integrator``: a unit mass on a frictionless rail, ``x'' = u / m``,
  integrated by plantlab's :class:`~plantlab.plants.model_plant.ModelPlant`;
- the controller ``pole-placement``: state feedback ``u = -K (y - r)`` with the
  closed-loop poles of the plant's sampled linearisation placed at ``exp(-omega dt)``;
- the experiment ``pole-placement-demo``: the cart-pole balanced by it, metrics and a plot.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import scipy.signal

from plantlab.controllers.base import Controller, ControllerError
from plantlab.experiments.framework import Context, Experiment, Result
from plantlab.plants import make
from plantlab.plants.base import JointStatePlant, Signal
from plantlab.plants.errors import PlantError
from plantlab.plants.metrics import saturated_samples
from plantlab.plants.model_plant import ModelPlant
from plantlab.plants.nominal import ControlAffineModel
from plantlab.plants.plotting import plot_response
from plantlab.plants.rollout import Scenario, rollout


@dataclasses.dataclass(frozen=True)
class RodParams:
    """Physical parameters (SI): a uniform rod of ``mass`` and ``length`` on a hinge with
    viscous ``damping`` (N m s/rad), driven by a torque within ``+/- torque_limit``."""

    mass: float = 1.0
    length: float = 0.5
    damping: float = 0.0
    torque_limit: float = 5.0
    gravity: float = 9.81


class RodPendulum(JointStatePlant):
    """A rod on a motorised hinge: state ``[angle, rate]`` (angle from upright, rad),
    input the hinge torque (N m); the outputs are the state."""

    name = "rod-pendulum"
    xml_file = str(Path(__file__).with_name("pendulum.xml"))
    Params = RodParams
    state_signal = Signal(("angle", "rate"), ("rad", "rad/s"))
    input_signal = Signal(("torque",), ("N m",))
    output_signal = state_signal
    disturbance_signal = Signal(("torque_disturbance",), ("N m",))
    disturbance_joints = ("hinge",)
    default_dt = 0.01
    default_substeps = 5
    baseline = "lqr"
    controller_defaults = {"lqr": {"q": (10.0, 1.0), "r": (0.1,)}}

    def _edit_spec(self, spec: mujoco.MjSpec) -> None:
        p = self.params
        spec.option.gravity = [0.0, 0.0, -p.gravity]
        rod = spec.body("rod")
        rod.mass = p.mass
        rod.ipos = [0.0, 0.0, p.length / 2]
        rod.inertia = [p.mass * p.length**2 / 12, p.mass * p.length**2 / 12, 1e-6]
        spec.geom("rod").fromto = [0, 0, 0, 0, 0, p.length]
        spec.joint("hinge").damping = [p.damping, 0.0, 0.0]
        spec.actuator("torque").ctrlrange = [-p.torque_limit, p.torque_limit]

    def default_scenario(self) -> Scenario:
        """Back upright from a 0.3 rad tilt."""
        return Scenario(x0=[0.3, 0.0], duration=3.0)

    @property
    def nominal(self) -> ControlAffineModel:
        """``I theta'' = m g (l/2) sin theta - b theta' + u`` with ``I = m l^2 / 3``."""
        p = self.params
        inertia = p.mass * p.length**2 / 3.0
        weight = p.mass * p.gravity * p.length / 2.0

        def f(x: np.ndarray) -> np.ndarray:
            return np.stack([x[..., 1], (weight * np.sin(x[..., 0]) - p.damping * x[..., 1])
                             / inertia], axis=-1)

        gmat = np.array([[0.0], [1.0 / inertia]])
        return ControlAffineModel(
            f, lambda x: np.broadcast_to(gmat, np.shape(x)[:-1] + gmat.shape),
            self.state_signal.names, self.input_signal.names,
            description="rigid rod on a hinge, from the parameters")


class DoubleIntegrator(ModelPlant):
    """A mass ``m`` (kg) on a rail pushed by a force (N): state ``[position, velocity]``.

    Parameters
    ----------
    mass : float
        The mass (kg).
    force_limit : float
        ``|u| <= force_limit`` (N).
    dt : float
        Sample time (s).
    **options
        ``noise_std``, ``seed`` of :class:`~plantlab.plants.model_plant.ModelPlant`.
    """

    baseline = "pole-placement"
    controller_defaults = {"lqr": {"q": (1.0, 0.1), "r": (0.01,)}}

    def __init__(self, mass: float = 1.0, force_limit: float = 10.0, dt: float = 0.01,
                 **options: Any) -> None:
        if not mass > 0:
            raise PlantError(f"mass must be > 0, got {mass!r}")
        self.mass = float(mass)

        def f(x: np.ndarray) -> np.ndarray:
            return np.stack([x[..., 1], np.zeros_like(x[..., 1])], axis=-1)

        gmat = np.array([[0.0], [1.0 / self.mass]])

        def g(x: np.ndarray) -> np.ndarray:
            return np.broadcast_to(gmat, np.shape(x)[:-1] + gmat.shape)

        model = ControlAffineModel(f, g, ("position", "velocity"), ("force",),
                                   description=f"double integrator, m = {self.mass} kg")
        super().__init__(model, dt, substeps=2, u_min=-force_limit, u_max=force_limit,
                         name="double-integrator", units=("m", "m/s"), **options)

    def default_scenario(self) -> Scenario:
        """From 1 m away, back to the origin."""
        return Scenario(x0=[1.0, 0.0], duration=5.0)


class PolePlacement(Controller):
    """``u = -K (y - r)``: every closed-loop pole of the sampled linearisation at
    ``exp(-omega dt)`` (distinct poles spread by 10 % so that any input count works).

    Parameters
    ----------
    a, b : ndarray
        The sampled linearisation (``plant.linearize``).
    dt : float
        Sample time (s).
    omega : float
        Closed-loop bandwidth (rad/s).
    """

    name = "pole-placement"

    def __init__(self, a: np.ndarray, b: np.ndarray, dt: float, omega: float = 4.0) -> None:
        super().__init__()
        if not omega > 0:
            raise ControllerError(f"omega must be > 0, got {omega!r}")
        n = a.shape[0]
        poles = np.exp(-omega * dt * np.linspace(1.0, 1.1, n))
        self.k = scipy.signal.place_poles(a, b, poles).gain_matrix
        self.omega = float(omega)

    @classmethod
    def from_plant(cls, plant: Any, reference: Any = None, omega: float = 4.0,
                   **params: Any) -> PolePlacement:
        """Place the poles of ``plant.linearize`` at the default state, zero input."""
        if params:
            raise ControllerError(f"pole-placement takes omega only, not {', '.join(params)}")
        a, b = plant.linearize(plant.default_state(), np.zeros(plant.nu))
        return cls(a, b, plant.dt, omega)

    def _compute(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        return -self.k @ (y - r)

    def describe(self) -> dict[str, Any]:
        return {"controller": self.name, "omega": self.omega, "K": self.k.tolist()}


def run(ctx: Context) -> Result:
    """Balance the cart-pole from a tilt with :class:`PolePlacement`."""
    plant = make("cartpole")
    controller = PolePlacement.from_plant(plant, omega=ctx["omega"])
    traj = rollout(plant, controller, None, ctx["duration"], [0.0, ctx["tilt"], 0.0, 0.0])
    plot_response(traj, ctx.out / "response.png", title="cart-pole, pole placement")
    metrics = {"final_abs_pole_angle_rad": float(abs(traj.final_state[1])),
               "max_abs_force_N": float(np.abs(traj.u_applied).max()),
               "saturated_samples": saturated_samples(traj)}
    return Result(metrics)


EXPERIMENT = Experiment(
    name="pole-placement-demo",
    summary="the cart-pole balanced by the plugin's pole placement",
    run=run,
    mode="physics",
    settings={"duration": 3.0, "tilt": 0.1, "omega": 4.0},
    quick={"duration": 1.0},
)
