"""Tasks: what an environment asks of a plant, each from the plant's study.

A :class:`Task` is a scenario (initial state and its random spread, reference, disturbance,
duration), the plant options the study runs the plant with, the constraints, and the
study's cost, which becomes the reward: per sample ``k``

``reward_k = -(e_k' Q e_k + u_k' R u_k + du_k' S du_k) * (dt if integral else 1)``

with ``e_k = y_k - r_k`` the noise-free output error at the sample's start, ``u_k`` the
input the plant applied over it and ``du_k = u_k - u_(k-1)``. ``integral=True`` turns a
continuous-time cost ``J = int l dt`` into its zero-order-hold quadrature (the episode
return is ``-J``, as :func:`plantlab.plants.metrics.integral_cost` computes it); ``False``
keeps a sampled criterion's sum (the robust MPC's and NNGPC's).

:func:`task` finds a plant's task: the studies declare theirs by plant class (subclasses,
the paper-mode plants among them, inherit it); any other plant, a plugin's included, gets
:func:`generic_task` from its default scenario.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from plantlab.controllers.nngpc import STUDY_RHO
from plantlab.plants.arm import RehabArm
from plantlab.plants.base import SampledPlant
from plantlab.plants.cartpole import CartPole
from plantlab.plants.constraints import Constraint
from plantlab.plants.errors import PlantError
from plantlab.plants.helicopter import PlanarHelicopter
from plantlab.plants.omni import OmniRobot
from plantlab.plants.pneumatic import PneumaticServo
from plantlab.studies import helicopter_hinf, omni_enmpc, pneumatic_servo, rehab_arm, robust_mpc


@dataclasses.dataclass(frozen=True)
class Task:
    """A plant's task for environments (module docstring).

    Attributes
    ----------
    name : str
        Short name (``regulate``, ``track-steps``, ...).
    description : str
        What it asks and where its cost comes from.
    q, r, s : array_like
        Weights on the output error (``ny`` or ``ny x ny``), the input and its change
        (``nu`` each, or scalars).
    integral : bool
        Reward ``-l dt`` (a continuous-time cost) or ``-l`` (a sampled criterion).
    x0 : array_like, optional
        Initial state (``None``: the plant's default).
    x0_spread : array_like, optional
        Each reset adds a uniform draw in ``[-spread, spread]`` to ``x0``.
    reference : callable or array_like, optional
        ``r(t)`` (``None``: zeros, a regulation task).
    disturbance : callable, optional
        ``disturbance(plant, seed)`` builds the study's disturbance (anything ``rollout``
        takes) for an episode.
    duration : float
        Episode length (s).
    constraints : tuple of Constraint
        The study's constraints (an environment may end an episode on a violation).
    plant_options : dict
        Constructor arguments the study runs the plant with (``dt``, ``substeps``,
        parameters).
    failure_cost : float
        What each sample left costs when an environment ends the episode at a violation
        (``done_on_violation``); default 0.
    """

    name: str
    description: str
    q: Any
    r: Any = 0.0
    s: Any = 0.0
    integral: bool = True
    x0: Sequence[float] | None = None
    x0_spread: Sequence[float] | None = None
    reference: Any = None
    disturbance: Callable[[Any, int], Any] | None = None
    duration: float = 10.0
    constraints: tuple[Constraint, ...] = ()
    plant_options: dict[str, Any] = dataclasses.field(default_factory=dict)
    failure_cost: float = 0.0

    def weights(self, plant: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Q, R, S)`` as matrices sized for ``plant``."""

        def square(value: Any, n: int, what: str) -> np.ndarray:
            arr = np.asarray(value, float)
            arr = np.diag(np.broadcast_to(arr, (n,))) if arr.ndim < 2 else arr
            if arr.shape != (n, n) or not np.all(np.isfinite(arr)):
                raise PlantError(f"task {self.name}: {what} must be {n} x {n} and finite")
            return arr

        return (square(self.q, plant.ny, "q"), square(self.r, plant.nu, "r"),
                square(self.s, plant.nu, "s"))

    @property
    def tracking(self) -> bool:
        """Whether the reference moves or is non-zero (then it is observed)."""
        return self.reference is not None


def cost_function(task: Task, plant: Any) -> Callable[..., float]:
    """``l(e, u, du)`` of ``task`` on ``plant``, times ``dt`` for an integral cost."""
    q, r, s = task.weights(plant)
    scale = plant.dt if task.integral else 1.0

    def cost(e: np.ndarray, u: np.ndarray, du: np.ndarray) -> float:
        return float((e @ q @ e + u @ r @ u + du @ s @ du) * scale)

    return cost


# ------------------------------------------------------------------- the studies' tasks
def _pneumatic(_: type) -> Task:
    rho = STUDY_RHO
    half = 0.5 * PneumaticServo.Params().stroke
    return Task(
        name="track-steps",
        description=("the pneumatic servo study's Fig. 3 set-point steps (SPEC §1) at the "
                     "NNGPC's 0.1 s sample; reward: minus the NNGPC criterion per sample, "
                     f"((r - y) / s)^2 + rho du^2 with rho = {rho:g} and s = 0.1 m (the "
                     "identified model's output spread, NNGPC's default scale); the end stops "
                     f"(|x| <= {half:g} m) as a constraint"),
        q=1.0 / 0.1**2, s=rho, integral=False,
        reference=pneumatic_servo.step_reference(),
        duration=len(pneumatic_servo.LEVELS) * pneumatic_servo.HOLD_S,
        constraints=(Constraint.box("output", -half, half, 1, "end_stops"),),
    )


def _cartpole(_: type) -> Task:
    prob = robust_mpc.problem("cartpole")
    corner = float(np.dot(prob.q, np.square(prob.x_bound)))
    return Task(
        name="regulate",
        description=("the robust-MPC study's cart-pole (SPEC §3, docs/robust-mpc.md): "
                     "balance upright from a random state in half the state box, |F| <= "
                     f"{prob.u_bound[0]:g} N as the actuator limit; reward: minus the MPC "
                     "stage cost x'Qx + u'Ru per sample, Q = diag(10, 10, 1, 1), R = 1e-3; "
                     "the state box as a constraint; ending at a violation costs each sample "
                     f"left the stage cost at the box's corner ({corner:g})"),
        q=np.diag(prob.q), r=prob.r, integral=False,
        x0=np.zeros(4), x0_spread=0.5 * np.asarray(prob.x_bound),
        duration=prob.duration,
        constraints=(Constraint.box("state", -np.asarray(prob.x_bound), prob.x_bound,
                                    name="state_box"),),
        plant_options={"dt": prob.dt, "substeps": prob.physics_substeps,
                       "force_limit": float(prob.u_bound[0])},
        failure_cost=corner,
    )


def _omni(plant_cls: type) -> Task:
    cost = omni_enmpc.stage_cost()
    return Task(
        name="regulate",
        description=("back to the origin from the omni plant's default state (SPEC §2 "
                     "Ex. 2); reward: minus the study's stage cost 3(x^2 + y^2 + phi^2) + "
                     "5(rates^2) + |u|^2 integrated over the sample"),
        q=cost.q, r=cost.r, integral=True, x0_spread=0.1 * np.ones(6),
        duration=omni_enmpc.T_FINAL,
    )


def _helicopter(_: type) -> Task:
    index = helicopter_hinf.INDEX
    return Task(
        name="regulate-disturbed",
        description=("hold the hover at the origin against the H-inf study's disturbances "
                     "(SPEC §2 Ex. 3: constant known accelerations and a sinusoidal attitude "
                     "torque); reward: minus the study's index (weights 5e4 on positions, 1 "
                     "on rates, |u|^2) integrated over the sample"),
        q=index.q, r=index.r, integral=True, x0=np.zeros(8),
        disturbance=lambda plant, seed: helicopter_hinf.disturbance(plant),
        duration=helicopter_hinf.T_FINAL,
    )


def _arm(_: type) -> Task:
    ka = rehab_arm.KA
    return Task(
        name="track-qd",
        description=("the rehabilitation task (SPEC §5): follow qd from q(0) = qd(0) under "
                     "the interaction force, at the study's 1 ms sample; reward: minus "
                     "|z1 / ka|^2 integrated over the sample (z1 = q - qd, ka the error "
                     "bounds); the joint and rate limits kc1, kc2 as constraints"),
        q=np.diag(np.concatenate([1.0 / ka**2, np.zeros(2)])), integral=True,
        x0=rehab_arm.X0, reference=rehab_arm.TASK,
        disturbance=lambda plant, seed: rehab_arm.interaction_force(plant.dt, seed),
        duration=rehab_arm.DURATION,
        constraints=(Constraint.box("state", -np.concatenate([rehab_arm.KC1, rehab_arm.KC2]),
                                    np.concatenate([rehab_arm.KC1, rehab_arm.KC2]),
                                    name="kc"),),
        plant_options=dict(rehab_arm.SAMPLING),
    )


TASKS: dict[type, Callable[[type], Task]] = {
    PneumaticServo: _pneumatic, CartPole: _cartpole, OmniRobot: _omni,
    PlanarHelicopter: _helicopter, RehabArm: _arm,
}
"""Each study's task, by plant class."""


def generic_task(plant: SampledPlant) -> Task:
    """A plant without a study: its default scenario, reward ``-|y - r|^2 dt``."""
    scenario = plant.default_scenario()
    return Task(name="default-scenario",
                description=f"{plant.name}'s default scenario; reward -|y - r|^2 dt",
                q=1.0, integral=True, x0=scenario.x0, reference=scenario.reference,
                duration=scenario.duration,
                disturbance=(None if scenario.disturbance is None else
                             lambda p, seed: scenario.disturbance))


def task(plant_cls: type[SampledPlant]) -> Task:
    """The task of a plant class: its study's, else :func:`generic_task` of a default
    instance."""
    for cls in plant_cls.__mro__:
        if cls in TASKS:
            return TASKS[cls](plant_cls)
    return generic_task(plant_cls())
