"""SPEC §3: robust NMPC by constraint tightening (Raimondo, Limon, Alamo, Magni) on the
cart-pole and the omni robot, the study's part: problems, designs, the compared methods,
the disturbance sequences and the physics-mode plants.

Problems (ours: the document's example is cut from our copy; docs/robust-mpc.md gives the
reasons):

- ``cartpole``: balance upright, state ``[x, theta, x', theta']`` with
  ``|x| <= 1 m``, ``|theta| <= 0.5 rad``, ``|x'| <= 2 m/s``, ``|theta'| <= 3 rad/s``,
  ``|F| <= 60 N``, ``T_s = 0.02 s``, ``N = 20``, ``Q = diag(10, 10, 1, 1)``,
  ``R = 1e-3``; the exact rigid-body model (:attr:`plantlab.plants.cartpole.CartPole.
  physical_model`), open-loop unstable.
- ``omni``: back to the origin, state ``[x, x', y, y', phi, phi']`` with
  ``|x|, |y| <= 1 m``, ``|x'|, |y'| <= 0.5 m/s``, ``|phi| <= 0.5 rad``,
  ``|phi'| <= 1 rad/s``, wheel torques in the traction ball ``|u| <= 1.84 N m`` (and the
  same per wheel), ``T_s = 0.1 s``, ``N = 10``, ``Q = diag(10, 1, 10, 1, 10, 1)``,
  ``R = 0.1 I``; the no-slip model derived from the MJCF
  (:attr:`plantlab.plants.omni.OmniRobot.nominal`), open-loop marginally stable.

Methods: ``nominal`` (no tightening, Algorithm 1's terminal set and cost),
``algorithm1`` (``M = 1``) and ``algorithm2_M<M>`` for :data:`ALGORITHM2_STEPS`.
Disturbances of ``|w| <= gamma`` (:class:`Disturbance`): ``uniform`` in the ball,
``outward`` (``gamma P x / |P x|``: along the terminal cost's gradient, the direction that
increases ``V_f`` fastest) and ``bias`` (a constant direction drawn once).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from plantlab import plants
from plantlab.controllers.robust_mpc import (
    Admissible,
    Box,
    Lipschitz,
    RobustMPC,
    SampledMap,
    admissible_gamma,
    lipschitz_constant,
    sampled_map,
    terminal_level,
    terminal_set,
    tightening_radii,
)
from plantlab.errors import PlantlabError
from plantlab.plants.base import SampledPlant
from plantlab.plants.model_plant import ModelPlant
from plantlab.plants.nominal import ControlAffineModel
from plantlab.plants.trajectory import Trajectory

ALGORITHM2_STEPS = (3, 5)
"""The two larger ``M`` of Algorithm 2 (``M = 1`` is Algorithm 1)."""
GAMMA_FRACTIONS = (0.25, 0.5, 1.0)
"""The three disturbance levels, as fractions of Algorithm 1's ``gamma_max``."""
BEYOND_FACTORS = (10.0, 100.0, 1e3, 1e4, 1e5)
"""Levels beyond the guarantee, as multiples of ``gamma_max``."""
DISTURBANCES = ("uniform", "outward", "bias")
LIPSCHITZ_SAMPLES, TERMINAL_SAMPLES = 4000, 2000
FEASIBLE_TOL = 1e-6
"""Least total constraint violation below which an FHOCP counts as feasible."""


@dataclasses.dataclass(frozen=True)
class Problem:
    """One plant's robust-MPC problem.

    Attributes
    ----------
    name, plant : str
        The problem's name and the registry name of its MuJoCo plant.
    model_attribute : str
        The plant's attribute holding the prediction model (``physical_model``,
        ``nominal``).
    dt : float
        Sample time (s).
    horizon : int
        ``N``.
    q, r : tuple of float
        Diagonals of the stage weights.
    x_bound, u_bound : tuple of float
        ``|x_i| <= x_bound_i``, ``|u_j| <= u_bound_j``.
    u_ball : float or None
        Also ``|u| <= u_ball``.
    doa_axes : tuple of int
        The two states of the domain-of-attraction slice (the others 0).
    substeps : int
        RK4 steps per sample of the prediction model ``F`` (and of the paper-mode plant):
        the cart-pole's one step is within 2.3e-7 of the exact flow over ``X x U``, the
        omni robot's four within 9.5e-7 (32 steps as reference).
    physics_substeps : int
        MuJoCo steps per sample in physics mode.
    mismatch : dict
        Physics mode's parameter overrides (the model keeps the defaults).
    push : tuple of float
        Physics mode's random pushes: the standard deviation of each disturbance channel
        of the plant (N, N m), applied for one sample with probability ``push_rate``.
    push_rate : float
    duration : float
        Closed-loop run length (s).
    """

    name: str
    plant: str
    model_attribute: str
    dt: float
    horizon: int
    q: tuple[float, ...]
    r: tuple[float, ...]
    x_bound: tuple[float, ...]
    u_bound: tuple[float, ...]
    u_ball: float | None
    doa_axes: tuple[int, int]
    substeps: int
    physics_substeps: int
    mismatch: dict[str, float]
    push: tuple[float, ...]
    push_rate: float
    duration: float

    @property
    def x_box(self) -> Box:
        return Box.symmetric(self.x_bound)

    @property
    def u_box(self) -> Box:
        return Box.symmetric(self.u_bound)

    def model(self) -> ControlAffineModel:
        """The prediction model, from the plant with its default parameters."""
        return getattr(plants.make(self.plant), self.model_attribute)


TRACTION = 1.837413
"""The omni robot's traction limit per wheel, ``mu (M g / 3) r`` (N m), at the defaults
(:meth:`plantlab.plants.omni.OmniRobot.traction_limit`)."""

PROBLEMS = {
    "cartpole": Problem(
        name="cartpole", plant="cartpole", model_attribute="physical_model", dt=0.02,
        horizon=20, q=(10.0, 10.0, 1.0, 1.0), r=(1e-3,), x_bound=(1.0, 0.5, 2.0, 3.0),
        u_bound=(60.0,), u_ball=None, doa_axes=(1, 3), substeps=1, physics_substeps=10,
        mismatch={"pole_mass": 2.2, "cart_damping": 0.5, "pole_damping": 0.005},
        push=(2.0, 0.2), push_rate=0.05, duration=5.0),
    "omni": Problem(
        name="omni", plant="omni", model_attribute="nominal", dt=0.1, horizon=10,
        q=(10.0, 1.0, 10.0, 1.0, 10.0, 1.0), r=(0.1, 0.1, 0.1),
        x_bound=(1.0, 0.5, 1.0, 0.5, 0.5, 1.0), u_bound=(TRACTION,) * 3, u_ball=TRACTION,
        doa_axes=(0, 2), substeps=4, physics_substeps=100, mismatch={"body_mass": 11.0},
        push=(2.0, 2.0, 0.2), push_rate=0.05, duration=6.0),
}


def problem(name: str) -> Problem:
    """The problem ``name`` (``cartpole`` or ``omni``).

    Raises
    ------
    PlantlabError
        For an unknown name.
    """
    if name not in PROBLEMS:
        raise PlantlabError(f"unknown robust-MPC problem {name!r}; known: "
                            f"{', '.join(PROBLEMS)}")
    return PROBLEMS[name]


# --------------------------------------------------------------------------- design
@dataclasses.dataclass(frozen=True)
class Design:
    """A problem's computed ingredients at one horizon: ``L_f`` and, per ``M``,
    ``gamma_max`` with its terminal set and level."""

    problem: Problem
    horizon: int
    model: ControlAffineModel
    F: SampledMap
    lipschitz: Lipschitz
    algorithms: dict[int, Admissible]

    @property
    def gamma_max(self) -> float:
        """Algorithm 1's ``gamma_max``."""
        return self.algorithms[1].gamma

    def methods(self) -> list[str]:
        """``nominal``, ``algorithm1`` and ``algorithm2_M<M>`` per larger ``M``."""
        return ["nominal", "algorithm1", *(f"algorithm2_M{m}" for m in self.algorithms
                                           if m > 1)]

    def summary(self) -> dict[str, Any]:
        """Everything computed, for ``metrics.json``."""
        lip = self.lipschitz
        out: dict[str, Any] = {
            "model": self.model.description, "horizon": self.horizon,
            "lipschitz": {"value": lip.value, "sampled": lip.sampled, "refined": lip.refined,
                          "samples": lip.samples, "safety": lip.safety,
                          "at": lip.at.tolist()},
        }
        for steps, adm in self.algorithms.items():
            term = adm.terminal
            out[f"M{steps}"] = {
                "gamma_max": adm.gamma, "alpha": term.alpha, "alpha_v": term.alpha_v,
                "alpha_v_remark5": term.alpha_v_remark5, "terminal_level": adm.level,
                "lipschitz_v": term.lipschitz_v, "growth": adm.growth,
                "alpha_limits": term.limits, "terminal_checks": term.checks,
                "tightening_radii": tightening_radii(adm.gamma, lip.value,
                                                     self.horizon).tolist(),
                "K": term.k.tolist(), "P": term.p.tolist()}
        return out


def design(prob: Problem, steps: Sequence[int] = (1, *ALGORITHM2_STEPS), seed: int = 0,
           horizon: int | None = None, lipschitz_samples: int = LIPSCHITZ_SAMPLES,
           terminal_samples: int = TERMINAL_SAMPLES) -> Design:
    """``L_f`` of the sampled model over ``X x U`` and ``gamma_max`` per ``M`` in ``steps``
    (which must include 1) at ``horizon`` (default the problem's ``N``).

    Raises
    ------
    PlantlabError
        If a terminal condition fails its numerical check (the design is not certified).
    """
    if 1 not in steps:
        raise PlantlabError("the design needs M = 1 (Algorithm 1) among its steps")
    n_h = horizon or prob.horizon
    model = prob.model()
    F = sampled_map(model, prob.dt, prob.substeps)
    lip = lipschitz_constant(F, prob.x_box, prob.u_box, samples=lipschitz_samples, seed=seed)
    algorithms = {m: admissible_gamma(F, np.diag(prob.q), np.diag(prob.r), prob.x_box,
                                      prob.u_box, lip.value, n_h, prob.u_ball, steps=m,
                                      samples=terminal_samples, seed=seed)
                  for m in sorted(steps)}
    for m, adm in algorithms.items():
        failed = adm.terminal.failed_checks()
        if failed:
            raise PlantlabError(f"{prob.name}, M = {m}: terminal conditions violated on fresh "
                                f"samples of Phi: {failed}")
    return Design(prob, n_h, model, F, lip, algorithms)


def controller(des: Design, method: str, gamma: float,
               outputs: Sequence[str] | None = None) -> RobustMPC:
    """``method`` tightened for ``|w| <= gamma`` (the nominal ignores ``gamma`` and uses
    Algorithm 1's terminal set).

    Up to the method's ``gamma_max`` the terminal set is the design's; beyond it, it is
    recomputed inside ``X_{N-1}`` tightened at ``gamma`` (no guarantee then).

    Raises
    ------
    PlantlabError
        For an unknown method; :class:`plantlab.controllers.base.ControllerError` when the
        tightened sets are empty or no terminal set fits at ``gamma``.
    """
    prob = des.problem
    steps = 1 if method in ("nominal", "algorithm1") else _steps(method, des)
    adm = des.algorithms[steps]
    radii = tightening_radii(0.0 if method == "nominal" else gamma, des.lipschitz.value,
                             des.horizon)
    terminal, level = adm.terminal, adm.level
    if method != "nominal" and gamma > adm.gamma:
        terminal = terminal_set(des.F, np.diag(prob.q), np.diag(prob.r),
                                prob.x_box.shrink(radii[-1]), prob.u_box, prob.u_ball,
                                TERMINAL_SAMPLES)
        level = terminal_level(des.F, terminal, steps, TERMINAL_SAMPLES)
    return RobustMPC(des.model, prob.dt, des.horizon, np.diag(prob.q), np.diag(prob.r),
                     prob.x_box, prob.u_box, terminal, radii, steps=steps,
                     terminal_level=level, u_bound=prob.u_ball, substeps=prob.substeps,
                     outputs=outputs, label=method)


def _steps(method: str, des: Design) -> int:
    prefix = "algorithm2_M"
    if method.startswith(prefix) and method[len(prefix):].isdigit():
        steps = int(method[len(prefix):])
        if steps in des.algorithms:
            return steps
    raise PlantlabError(f"unknown robust-MPC method {method!r}; known: "
                        f"{', '.join(des.methods())}")


# ---------------------------------------------------------------------- disturbances
class Disturbance:
    """``w(k)`` with ``|w| <= gamma`` for a plant ``x(k+1) = F(x, u) + w`` (called with the
    sample time; reads the plant's current state for ``outward``).

    Parameters
    ----------
    kind : str
        ``uniform`` (uniform in the ball), ``outward`` (``gamma P x / |P x|``) or ``bias``
        (a constant unit direction drawn from the seed).
    gamma : float
    plant : SampledPlant
        The disturbed plant.
    p : ndarray
        ``V_f``'s matrix (for ``outward``).
    seed : int
    """

    def __init__(self, kind: str, gamma: float, plant: SampledPlant, p: np.ndarray,
                 seed: int = 0) -> None:
        if kind not in DISTURBANCES:
            raise PlantlabError(f"unknown disturbance {kind!r}; known: {DISTURBANCES}")
        if not (np.isfinite(gamma) and gamma >= 0):
            raise PlantlabError(f"gamma must be finite and >= 0, got {gamma!r}")
        self.kind, self.gamma, self.plant, self.p = kind, float(gamma), plant, p
        self.rng = np.random.default_rng(seed)
        self.direction = _unit(self.rng.standard_normal(plant.nx))

    def __call__(self, t: float) -> np.ndarray:
        n = self.plant.nx
        if self.kind == "uniform":
            radius = self.rng.uniform() ** (1.0 / n)
            return self.gamma * radius * _unit(self.rng.standard_normal(n))
        if self.kind == "outward":  # at the origin: the bias direction
            push = _unit(self.p @ self.plant.state())
            return self.gamma * (push if push.any() else self.direction)
        return self.gamma * self.direction


def _unit(v: np.ndarray) -> np.ndarray:
    norm = float(np.linalg.norm(v))
    return v / norm if norm > 0 else np.zeros_like(v)


# ------------------------------------------------------------------------------ modes
def paper_plant(des: Design) -> ModelPlant:
    """The prediction model plus an additive disturbance per sample (RK4, held input)."""
    prob = des.problem
    return ModelPlant(des.model, prob.dt, method="rk4", substeps=prob.substeps,
                      u_min=-np.asarray(prob.u_bound), u_max=np.asarray(prob.u_bound),
                      additive_disturbance=True, name=f"{prob.name}-paper")


def physics_plant(prob: Problem) -> SampledPlant:
    """The MuJoCo plant at the problem's sample time with its parameter mismatch."""
    return plants.make(prob.plant, dt=prob.dt, substeps=prob.physics_substeps,
                       **prob.mismatch)


class Pushes:
    """Physics mode's random pushes: each sample, with probability ``rate``, a Gaussian
    generalised force of per-channel standard deviation ``scale`` held for one sample."""

    def __init__(self, scale: Sequence[float], rate: float, seed: int = 0) -> None:
        self.scale, self.rate = np.asarray(scale, float), float(rate)
        self.rng = np.random.default_rng(seed)

    def __call__(self, t: float) -> np.ndarray:
        if self.rng.uniform() >= self.rate:
            return np.zeros_like(self.scale)
        return self.scale * self.rng.standard_normal(self.scale.size)


def prediction_errors(F: SampledMap, traj: Trajectory) -> np.ndarray:
    """``|x(k+1) - F(x(k), u(k))|`` per sample of a run: the measured ``w`` (the nominal
    model's one-step prediction error under the inputs applied)."""
    states = np.vstack([traj.state, traj.final_state])
    predicted = F(states[:-1], traj.u_applied)
    return np.linalg.norm(states[1:] - predicted, axis=1)


def violation_count(box: Box, traj: Trajectory, tol: float = 1e-7) -> int:
    """Samples (including the final state) outside ``box`` by more than ``tol`` (IPOPT
    relaxes bounds by 1e-8)."""
    states = np.vstack([traj.state, traj.final_state])
    return int(np.sum(~box.contains(states, tol)))


def ultimate_bound(traj: Trajectory, tail: float = 0.5) -> float:
    """``max |x|`` over the last ``tail`` fraction of a run (the ISS ultimate bound)."""
    states = np.vstack([traj.state, traj.final_state])
    return float(np.linalg.norm(states[int((1.0 - tail) * len(states)):], axis=1).max())


def feasible_start(ctrl: RobustMPC, x0: Sequence[float], tol: float = FEASIBLE_TOL
                   ) -> np.ndarray:
    """``x0`` halved until ``ctrl``'s FHOCP is feasible from it (least violation below
    ``tol``; the origin always is).

    Raises
    ------
    PlantlabError
        If not even ``x0 / 2^20`` is feasible.
    """
    x = np.asarray(x0, float)
    for _ in range(20):
        if ctrl.violation(x) < tol:
            return x
        x = 0.5 * x
    raise PlantlabError(f"{ctrl.name}: no feasible state on the ray to {list(x0)}")


def grid(des: Design, points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The domain-of-attraction slice: ``points x points`` initial states spanning ``X``
    along :attr:`Problem.doa_axes` (the other states 0); returns the two axes' values and
    the states ``(points * points, n)``."""
    prob = des.problem
    i, j = prob.doa_axes
    a = np.linspace(-prob.x_bound[i], prob.x_bound[i], points)
    b = np.linspace(-prob.x_bound[j], prob.x_bound[j], points)
    states = np.zeros((points * points, des.model.n))
    states[:, i] = np.repeat(a, points)
    states[:, j] = np.tile(b, points)
    return a, b, states

