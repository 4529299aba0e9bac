"""A plant whose dynamics are an ODE model: paper mode and Euler-plant mode of a study.

:class:`ModelPlant` integrates a :class:`plantlab.plants.nominal.ControlAffineModel`
``x' = f(x) + g(x) u + E w`` by RK4 or explicit Euler and runs under the same
:func:`plantlab.plants.rollout.rollout` as a MuJoCo plant, returning the same
:class:`plantlab.plants.trajectory.Trajectory`. The control law is either held over each
sample (zero-order hold, like every MuJoCo plant) or evaluated continuously, at every
integrator stage, from the controller's state-feedback law (the studies' "law evaluated
as continuous state feedback"). A running cost ``l(x, u)`` can be integrated with the
state by the same integrator; its increment over each sample is the plant statistic
``running_cost`` (the trajectory's ``stats["plant_running_cost"]``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from plantlab.plants.base import Signal, VectorStatePlant
from plantlab.plants.errors import PlantError
from plantlab.plants.integrators import integrator
from plantlab.plants.nominal import ControlAffineModel

StageCost = Callable[[np.ndarray, np.ndarray], np.ndarray]
HOLDS = ("sample", "continuous")


class ModelPlant(VectorStatePlant):
    """A sampled ODE model with full-state output.

    Parameters
    ----------
    model : ControlAffineModel
        The dynamics; its state and input names are the plant's signals.
    dt : float
        Sample time (s).
    substeps : int
        Integrator steps per sample (step ``dt / substeps``).
    method : {"rk4", "euler"}
        Integrator.
    hold : {"sample", "continuous"}
        ``"sample"``: the input is held over the sample; ``"continuous"``: the law
        ``u(x)`` the controller gives (:meth:`plantlab.controllers.base.Controller
        .state_feedback`) is evaluated at every integrator stage.
    u_min, u_max : float or array_like
        Input limits (default none); inputs outside are saturated and reported.
    disturbance_matrix : array_like, optional
        ``E`` of shape ``(n, nw)``: the disturbance enters the ODE as ``E w`` (default:
        none).
    additive_disturbance : bool
        Instead, the disturbance is a state-sized vector added after each sample,
        ``x(k+1) = F(x(k), u(k)) + w(k)`` (the robust-MPC studies' model).
    running_cost : callable, optional
        ``l(x, u)`` integrated with the state (see the module docstring).
    noise_std, seed :
        Measurement noise as for :class:`plantlab.plants.base.SampledPlant`.
    name : str
        Plant name in trajectories.
    x0 : array_like, optional
        Default initial state (zeros).
    units : sequence of str, optional
        Units of the states (default none given).
    """

    def __init__(
        self,
        model: ControlAffineModel,
        dt: float,
        substeps: int = 1,
        method: str = "rk4",
        hold: str = "sample",
        u_min: Any = -np.inf,
        u_max: Any = np.inf,
        disturbance_matrix: Any = None,
        additive_disturbance: bool = False,
        running_cost: StageCost | None = None,
        noise_std: float | Sequence[float] = 0.0,
        seed: int | None = None,
        name: str = "model",
        x0: Sequence[float] | None = None,
        units: Sequence[str] | None = None,
    ) -> None:
        self.name = name
        self.model = model
        n, m = model.n, model.m
        self.state_signal = Signal(model.state_names, tuple(units or ("",) * n))
        self.output_signal = self.state_signal
        self.input_signal = Signal(model.input_names, ("",) * m)
        e = np.zeros((n, 0)) if disturbance_matrix is None else np.asarray(
            disturbance_matrix, float)
        if e.ndim != 2 or e.shape[0] != n or not np.all(np.isfinite(e)):
            raise PlantError(f"{name}: disturbance_matrix must be finite with {n} rows")
        if additive_disturbance and e.shape[1]:
            raise PlantError(f"{name}: give a disturbance_matrix or additive_disturbance")
        self.disturbance_matrix = e
        self.additive_disturbance = bool(additive_disturbance)
        self.disturbance_signal = (
            Signal(tuple(f"w_{s}" for s in model.state_names), self.state_signal.units)
            if additive_disturbance else
            Signal(tuple(f"w{i + 1}" for i in range(e.shape[1])), ("",) * e.shape[1]))
        super().__init__(dt, u_min, u_max, x0, noise_std, seed)
        if not (float(substeps) == int(substeps) >= 1):
            raise PlantError(f"{name}: substeps must be an integer >= 1, got {substeps!r}")
        if hold not in HOLDS:
            raise PlantError(f"{name}: hold must be one of {', '.join(HOLDS)}, got {hold!r}")
        self.substeps, self.method, self.hold = int(substeps), method, hold
        self._step = integrator(method)
        self.continuous_law = hold == "continuous"
        self.running_cost = running_cost
        self._law: Callable[[np.ndarray], np.ndarray] | None = None

    # ------------------------------------------------------------------ interface
    @property
    def nominal(self) -> ControlAffineModel:
        """The model this plant integrates."""
        return self.model

    def step(self, u: Sequence[float], w: Sequence[float] | None = None,
             law: Callable[[np.ndarray], np.ndarray] | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`SampledPlant.step`; with ``hold="continuous"`` the input follows
        ``law(x)`` (saturated) at every integrator stage, and ``u`` is what it gave at the
        sample's start."""
        if self.continuous_law and law is None:
            raise PlantError(f"{self.name}: hold='continuous' needs the law u(x) to step")
        self._law = law if self.continuous_law else None
        return super().step(u, w)

    def _input_at(self, x: np.ndarray) -> np.ndarray:
        if self._law is None:
            return self._u
        return self.saturate(np.asarray(self._law(x), float).reshape(-1))[0]

    def _advance(self) -> None:
        h = self.dt / self.substeps
        drift = 0.0 if self.additive_disturbance else self.disturbance_matrix @ self._w
        n, cost = self.nx, self.running_cost

        def rhs(z: np.ndarray) -> np.ndarray:
            x = z[:n]
            u = self._input_at(x)
            xdot = self.model(x, u) + drift
            return xdot if cost is None else np.append(xdot, cost(x, u))

        z = self._x if cost is None else np.append(self._x, 0.0)
        for _ in range(self.substeps):
            z = self._step(rhs, z, h)
        self._x = z[:n] + self._w if self.additive_disturbance else z[:n].copy()
        self._steps += 1
        if cost is not None:
            self.stats = {"running_cost": float(z[n])}

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "model": self.model.description, "method": self.method,
                "substeps": self.substeps, "hold": self.hold,
                "additive_disturbance": self.additive_disturbance,
                "running_cost": self.running_cost is not None}
