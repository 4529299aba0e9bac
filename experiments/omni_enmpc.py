"""GPMN-ENMPC vs feedback linearisation on the omni robot (SPEC §2 Ex. 2, Table 4).

Paper mode, on :func:`plants.omni.printed_model` (the document's model with its printed
constants, coupling sign +1). For each of Table 4's ten initial states the cost
``J = int 3(x1^2+x3^2+x5^2) + 5(x2^2+x4^2+x6^2) + |u|^2 dt`` is integrated by
:func:`controllers.enmpc.closed_loop_cost` (RK4 at ``h = 0.01`` s with the law as
continuous state feedback, the cost as an extra RK4 state, stop at ``|x| < 1e-3`` or
``t_final = 15`` s) for

- feedback linearisation, :class:`controllers.feedback_linearization.OmniFL` with
  ``kp = 1, kd = 2`` (a double pole at -1 per axis), unsaturated (``fl``), and the same law
  scaled onto the ball ``|u| <= 20`` (``fl_saturated``, extra, not in the document);
- GPMN-ENMPC: CLF ``V = x'Px`` with SPEC's ``P``, ``sigma = 0.1 |x|^2``, ball
  ``|u| <= 20``, Bernstein guide of order 1 over the six states for the three inputs
  (21 parameters, ``|theta_i| <= THETA_BOUND``), ``Z = 0.1 I``, ``T_I = 0.1``,
  ``T = 3.0`` s with ``T_o = 0.1`` (30 Euler steps), CMA-ES (``sigma0 = 0.5``, 10 %
  of the scouts uniform over the bounds, seeded) under a budget of ``BUDGET_MS = 60`` ms
  per optimisation (a batch starts only if it is predicted to end within the budget).
  Tuning (first states): ``T = 1`` left theta at 0 (PMN, J ~ 5800, worse than FL); the
  default CMA-ES step (10) and bound (100) saturate the guide and never beat theta = 0;
  ``T = 2, 3`` with ``sigma0 = 0.5``, ``|theta| <= 10`` beat FL and the document.

:func:`omni_batch_dynamics` batches any model of the :func:`plants.omni.omni_model` form
(constants read off the model, checked against it on random states; 25x faster than the
generic :func:`controllers.enmpc.model_batch_dynamics`, whose ``g`` falls back to a row
loop). Where ``K_V(x) ∩ U`` is empty (the CLF decrease cannot be met within the ball) the
law returns the ball point with the steepest decrease of ``V``, ``-R a/|a|``
(``CLFProblem(on_empty="steepest")``), and the event is counted (``infeasible_steps``:
law evaluations, four per RK4 step, in paper mode; ``infeasible_samples`` in physics mode).

Physics mode: the MuJoCo :class:`plants.omni.OmniRobot` (default parameters) through
:func:`plants.rollout.rollout` at its sample ``dt = 0.002`` s (the document's ``T_s``; two
1 ms physics steps) for 15 s from each state, ``J`` by
:func:`controllers.enmpc.trajectory_cost` on the applied torques. Both controllers use
the MJCF-derived ``OmniRobot().nominal`` (``ct = 0.263, cy = 0.641, kt = 1.754,
ky = 10.67``, coupling 0; the plant's output is the model state, ``from_plant_state`` the
identity), evaluate their law every sample and re-plan every ``T_I``; ENMPC settings as
above. Reported per case and controller (``metrics["physics"]``): ``J``, ``max |u|``,
wheel slip (mean over 0.1 s windows of ``r`` times the wheel's turn minus the no-slip turn,
m/s; instantaneous rates ripple by about 0.2 m/s at roller hand-overs even when coasting),
the largest wheel rate over the largest no-slip rate (spin-up), the base's largest height
change, the first time ``|x| < PHYSICS_TOL`` and the final ``|x|``, and the infeasible
CLF samples.

Why a traction ball. With the paper's settings unchanged (ball 20; measured again in full
runs as ``physics_probe_ball20``, first state) FL commands up to 12.3 N m on the derived
model (7.4 on the printed one) and ENMPC 20 N m, against a per-wheel friction limit of
``OmniRobot.traction_limit() = mu (M g / 3) r = 1.84`` N m: the wheels slip by up to 83
(FL) and 156-163 (ENMPC) m/s, spin to 13 and 22-23 times the no-slip rate (1800-3300
rad/s), the base hops by 47 and 145-175 mm, and ``J`` (3105; 3890-6190 for ENMPC over
three runs) measures the friction, not the laws. Physics mode therefore bounds both laws
by ``|u| <= traction_limit()`` (each wheel then within its at-rest limit; the plant's own
ball stays 20, so it clips nothing). From Table 4's states the CLF decrease is then
infeasible for the first 1.2-1.6 s (steepest decrease, counted); both laws brake on the
ball, the robot runs out to ``|x| ~ 19`` and is back within ``|x| < 1`` after 6.4-8.3 s;
slip stays within 0.2-0.7 m/s (up to ~10 % of 7 m/s while braking on the full ball; 0.04
m/s coasting), wheel rates within 8 % of the no-slip peak, the base within 0.2 mm.
Measured alternatives, first state: a ball of 0.8x the limit (slip 0.2-0.26 m/s, FL's
``J`` +23 %); ``sigma = 0.3`` or ``1.0`` instead of 0.1, or ``P`` from the FL closed
loop's Lyapunov equation, on the derived model (no speed-up of ENMPC's tail; ``sigma``
above ~0.24 makes ``K_V`` empty near the origin, P's yaw block); Table 4's states scaled
by 0.1 (within traction, but no longer Table 4); a heavier robot or more friction (the
acceleration limit ``mu g`` does not depend on the mass; ``mu = 1`` is already high).

The physics-mode ENMPC holds the guide's constant terms at 0
(``BernsteinGuide(vanish_at_origin=True)``, ``xi(0) = 0``): with the printed basis its
constant terms left a yaw offset near the origin (0.36-0.47 rad at 15 s from the first
state, also on the derived model without MuJoCo, so a property of the method on this model:
damping 0.26 instead of the printed 2.37, yaw gain 10.7 instead of 1.41); with them at 0 the
first state ends at ``|x| = 0.03``, ``J`` 4002 instead of 3997. Paper mode keeps the printed
basis (Table 4's comparison; with ``xi(0) = 0`` its first state costs 1253.8 instead of
1215.3 and ends at ``|x| = 0.005`` instead of 0.09).

Findings (physics): the saturated braking phase, the same for both laws, dominates ``J``
(2.6-3.3x paper mode); ENMPC ends within 0-2 % of FL, and its torques chatter after the
saturated phase (re-planned every 0.1 s on the full traction ball). Run-to-run variation
comes from the wall-clock budget.

Outputs: ``metrics.json``; ``responses.png`` (x, y, phi, torques of the first state, paper
and physics); ``paths.png`` (x-y paths of every case); ``physics_enmpc.npz`` and
``physics_enmpc.mp4`` (the first state's physics ENMPC run, 480x360, 30 fps).
``quick``: paper mode for the first two states; physics mode for the first state over
``QUICK_DURATION`` s with a ``QUICK_BUDGET_MS`` budget; no probe and no MP4 (3 s to render).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from plantlab.controllers.clf import CLFProblem, QuadraticCLF  # noqa: E402
from plantlab.controllers.enmpc import (  # noqa: E402
    ENMPC,
    BatchDynamics,
    ClosedLoopResult,
    IntervalPolicy,
    QuadraticStageCost,
    closed_loop_cost,
    trajectory_cost,
)
from plantlab.controllers.feedback_linearization import OmniFL  # noqa: E402
from plantlab.controllers.guides import BernsteinGuide  # noqa: E402
from plantlab.controllers.population import Budget, CMAESOptimiser  # noqa: E402
from plantlab.plants.nominal import ControlAffineModel  # noqa: E402
from plantlab.plants.omni import WHEELS, OmniRobot, printed_model  # noqa: E402
from plantlab.plants.rollout import rollout  # noqa: E402
from plantlab.plants.trajectory import Trajectory, atomic_write, write_json  # noqa: E402
from plantlab.plants.video import write_video  # noqa: E402
from tqdm.auto import tqdm  # noqa: E402

_B = np.array([[1.125, 0.125], [0.125, 0.156]])
_B3 = np.array([[1.125, 0.125], [0.125, 1.156]])
OMNI_P = np.block([
    [_B, np.zeros((2, 4))],
    [np.zeros((2, 2)), _B, np.zeros((2, 2))],
    [np.zeros((2, 4)), _B3],
])
"""SPEC §2 Ex. 2 CLF matrix ``blkdiag(B, B, B3)``."""
U_BOUND = 20.0
THETA_BOUND = 10.0
BUDGET_MS = 60.0
HORIZON = 3.0
CMA_SIGMA0 = 0.5
CMA_EXPLORE = 0.1
T_FINAL = 15.0
T_I = 0.1
FL_GAINS = (1.0, 2.0)
PHYSICS_TOL = 1.0
"""Physics mode reports the first time ``|x| < PHYSICS_TOL`` (module docstring)."""
QUICK_DURATION = 5.0
QUICK_BUDGET_MS = 20.0
VIDEO_SIZE = (480, 360)
OMNI_TABLE4 = (
    ((10, 5, 10, 5, 1, 0), 2661.7, 1377.0),
    ((10, 5, 10, 5, -1, 0), 3619.5, 1345.5),
    ((-10, -5, 10, 5, 1, 0), 2784.9, 1388.5),
    ((-10, -5, 10, 5, -1, 0), 8429.2, 1412.0),
    ((-10, -5, -10, -5, 1, 0), 394970.0, 1349.9),
    ((-10, -5, -10, -5, -1, 0), 4181.6, 1370.9),
    ((10, 5, -10, -5, 1, 0), 3322.0, 1406.0),
    ((10, 5, -10, -5, -1, 0), 1574500000.0, 1452.1),
    ((-5, -2, -10, -5, 1, 0), 1411.2, 856.1),
    ((-10, -5, -5, -2, 1, 0), 1547.5, 850.9),
)
"""Document's Table 4: ``(x0, FL cost, GPMN-ENMPC cost)``."""


def stage_cost() -> QuadraticStageCost:
    """``3(x1^2+x3^2+x5^2) + 5(x2^2+x4^2+x6^2) + |u|^2``."""
    return QuadraticStageCost(np.diag([3.0, 5.0, 3.0, 5.0, 3.0, 5.0]), np.eye(3))


def omni_batch_dynamics(model: ControlAffineModel) -> BatchDynamics:
    """Batched :func:`plants.omni.omni_model` ``X (B, 6) -> (f (B, 6), g (B, 6, 3))``.

    The constants (``ct, cy, c`` from ``f`` at unit states, ``kt, ky, alpha`` from ``g`` at
    0) are read off ``model``, so this batches the printed and the MJCF-derived model alike;
    the result is checked against ``model`` on random states.

    Raises
    ------
    ValueError
        If ``model`` is not of the :func:`plants.omni.omni_model` form.
    """
    e = np.eye(6)
    ct, cy, c = -model.f(e[1])[1], -model.f(e[5])[5], model.f(e[3] + e[5])[1]
    g0 = np.asarray(model.g(np.zeros(6)), float)
    kt, ky, alpha = np.hypot(g0[1], g0[3]), -g0[5], np.arctan2(g0[3], g0[1])

    def dyn(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f = np.stack([x[:, 1], -ct * x[:, 1] + c * x[:, 3] * x[:, 5], x[:, 3],
                      -ct * x[:, 3] - c * x[:, 1] * x[:, 5], x[:, 5], -cy * x[:, 5]], 1)
        g = np.zeros((x.shape[0], 6, 3))
        ang = x[:, 4:5] + alpha
        g[:, 1], g[:, 3], g[:, 5] = kt * np.cos(ang), kt * np.sin(ang), -ky
        return f, g

    probe = np.random.default_rng(7).uniform(-10, 10, (5, 6))
    f, g = dyn(probe)
    for i, x in enumerate(probe):
        if not (np.allclose(f[i], model.f(x), atol=1e-12) and np.allclose(g[i], model.g(x))):
            raise ValueError(f"not an omni_model: {model.description}")
    return dyn


class FLPolicy(IntervalPolicy):
    """:class:`OmniFL` as an :class:`IntervalPolicy` (regulation to 0), optional ball.

    ``saturate`` scales the law onto the problem's ball ``|u| <= problem.u_bound``.
    """

    name = "fl-omni"

    def __init__(self, problem: CLFProblem, saturate: bool, h: float = 0.01) -> None:
        super().__init__(problem, h, h)
        self.fl = OmniFL(problem.model, *FL_GAINS)
        self.saturate = saturate
        self.max_norm = 0.0

    def reset(self) -> None:
        """Clears the max-norm record."""
        super().reset()
        self.max_norm = 0.0

    def law(self, x: np.ndarray) -> np.ndarray:
        """``OmniFL.law(x, x)``, scaled onto the ball if ``saturate``."""
        u = self.fl.law(x, x)
        norm = float(np.linalg.norm(u))
        bound = self.problem.u_bound
        if self.saturate and norm > bound:
            u, norm = u * (bound / norm), bound
        self.max_norm = max(self.max_norm, norm)
        return u


def omni_problem(model: ControlAffineModel | None = None,
                 u_bound: float = U_BOUND) -> CLFProblem:
    """``V = x'Px``, ``sigma = 0.1 |x|^2``, ``|u| <= u_bound`` on ``model`` (default: the
    printed model); an empty ``K_V ∩ U`` gives the steepest-decrease point (counted)."""
    return CLFProblem(model or printed_model(), QuadraticCLF(OMNI_P, 0.1), u_bound=u_bound,
                      on_empty="steepest")


def omni_enmpc(seed: int = 0, budget_ms: float = BUDGET_MS, T: float = HORIZON,
               problem: CLFProblem | None = None, dt: float = 0.01,
               vanish_at_origin: bool = False) -> ENMPC:
    """The GPMN-ENMPC of the module docstring on ``problem`` (default :func:`omni_problem`),
    law sampled every ``dt``; ``vanish_at_origin`` holds the guide's constant terms at 0."""
    problem = problem or omni_problem()
    guide = BernsteinGuide(6, 1, 3, bound=THETA_BOUND, vanish_at_origin=vanish_at_origin)
    return ENMPC(
        problem, guide, stage_cost(), T,
        T_o=0.1, T_I=T_I, dt=dt, Z=0.1,
        optimiser=CMAESOptimiser(sigma0=CMA_SIGMA0, explore=CMA_EXPLORE, seed=seed),
        bound=THETA_BOUND, budget=Budget(evaluations=10**6, ms=budget_ms),
        dynamics=omni_batch_dynamics(problem.model),
    )


def _single_cost():
    q = stage_cost()
    return lambda x, u: float(q(x, u))


# ------------------------------------------------------------------------ paper mode
def paper_case(x0: np.ndarray, seed: int
               ) -> tuple[dict[str, ClosedLoopResult], dict[str, IntervalPolicy]]:
    """Paper mode from ``x0``: ``fl``, ``fl_saturated``, ``enmpc`` closed loops and their
    policies (for the counters)."""
    policies: dict[str, IntervalPolicy] = {
        "fl": FLPolicy(omni_problem(), saturate=False),
        "fl_saturated": FLPolicy(omni_problem(), saturate=True),
        "enmpc": omni_enmpc(seed),
    }
    cost = _single_cost()
    runs = {name: closed_loop_cost(policy, x0, cost, t_final=T_FINAL, tol=1e-3)
            for name, policy in policies.items()}
    return runs, policies


# ---------------------------------------------------------------------- physics mode
def physics_controllers(plant: OmniRobot, u_bound: float, seed: int, budget_ms: float
                        ) -> dict[str, IntervalPolicy]:
    """FL scaled onto ``|u| <= u_bound`` and the GPMN-ENMPC, both on ``plant.nominal``,
    sampled at ``plant.dt``."""
    model = plant.nominal
    return {
        "fl": FLPolicy(omni_problem(model, u_bound), saturate=True, h=plant.dt),
        "enmpc": omni_enmpc(seed, budget_ms, problem=omni_problem(model, u_bound),
                            dt=plant.dt, vanish_at_origin=True),
    }


def _qpos_columns(plant: OmniRobot, joints: tuple[str, ...]) -> np.ndarray:
    """``qpos`` addresses of named joints."""
    m = plant.model
    return np.array([m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)]
                     for j in joints])


def wheel_slip(plant: OmniRobot, traj: Trajectory, window: float = T_I
               ) -> tuple[np.ndarray, float]:
    """Wheel slip along the drive directions over ``window``-long intervals.

    Returns the mean slip speed ``r (wheel turn - no-slip turn) / window`` (m/s, shape
    ``(K, 3)``; the no-slip rate :meth:`plants.omni.OmniRobot.no_slip_wheel_speeds`
    integrated by trapezoids) and the largest wheel rate over the largest no-slip rate
    (1 without slip; wheels spinning up give far more). Averaging over ``window`` removes
    the ripple of the instantaneous rate at roller hand-overs.
    """
    angle = traj.qpos[:, _qpos_columns(plant, WHEELS)]
    no_slip = np.array([plant.no_slip_wheel_speeds(x) for x in traj.state])
    rolled = np.vstack([np.zeros(3), np.cumsum(0.5 * (no_slip[1:] + no_slip[:-1]), 0)])
    slip = plant.constants().wheel_radius * (angle - angle[0] - rolled * traj.dt)
    n = max(1, round(window / traj.dt))
    speed = np.diff(slip[::n], axis=0) / (n * traj.dt)
    ratio = np.abs(np.diff(angle, axis=0)).max() / traj.dt / np.abs(no_slip).max()
    return speed, float(ratio)


def physics_diagnostics(plant: OmniRobot, traj: Trajectory, policy: IntervalPolicy,
                        u_bound: float) -> dict[str, Any]:
    """Cost, input peak, slip, base hop, convergence and CLF events of a physics run."""
    slip, ratio = wheel_slip(plant, traj)
    norm = np.linalg.norm(np.vstack([traj.state, traj.final_state]), axis=1)
    below = np.flatnonzero(norm[:-1] < PHYSICS_TOL)
    height = traj.qpos[:, _qpos_columns(plant, ("z",))[0]]
    empty = policy.problem.empty_events  # FL never projects: 0
    return {
        "cost": trajectory_cost(traj, policy.model, stage_cost()),
        "max_input_norm": float(np.linalg.norm(traj.u_applied, axis=1).max()),
        "input_bound": u_bound,
        "plant_saturated_samples": int(traj.saturated.any(axis=1).sum()),
        "max_slip_m_s": float(np.abs(slip).max()),
        "max_wheel_speed_ratio": ratio,
        "max_base_height_deviation_m": float(np.abs(height - height[0]).max()),
        "initial_norm": float(norm[0]),
        "max_norm": float(norm.max()),
        "final_norm": float(norm[-1]),
        f"time_to_norm_{PHYSICS_TOL:g}": float(traj.time[below[0]]) if below.size else None,
        "infeasible_samples": int(empty),
        "infeasible_s": empty * traj.dt,
    }


def physics_case(plant: OmniRobot, x0: np.ndarray, u_bound: float, seed: int,
                 budget_ms: float, duration: float
                 ) -> dict[str, tuple[Trajectory, dict[str, Any]]]:
    """Both controllers on ``plant`` from ``x0``: trajectory and diagnostics each."""
    out = {}
    for name, policy in physics_controllers(plant, u_bound, seed, budget_ms).items():
        traj = rollout(plant, policy, duration=duration, x0=x0,
                       metadata={"experiment": "omni-enmpc", "controller_name": name})
        out[name] = traj, physics_diagnostics(plant, traj, policy, u_bound)
    return out


def _opt_ms(traj: Trajectory) -> np.ndarray:
    ms = traj.stats.get("opt_ms", np.array([]))
    return ms[np.isfinite(ms)]


# -------------------------------------------------------------------------- figures
def _series(run: ClosedLoopResult | Trajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(time, states, inputs)`` of a paper or physics run."""
    if isinstance(run, Trajectory):
        return run.time, run.state, run.u_applied
    return run.times, run.states, run.inputs


def plot_responses(runs: dict[str, dict[str, ClosedLoopResult | Trajectory]], x0: tuple,
                   path: Path) -> Path:
    """x, y, phi and the wheel torques vs time; one column per mode (``runs[mode][name]``)."""
    fig, axes = plt.subplots(4, len(runs), figsize=(6 * len(runs), 10), sharex=True,
                             squeeze=False)
    for col, (mode, named) in enumerate(runs.items()):
        for n, (name, run) in enumerate(named.items()):
            t, x, u = _series(run)
            for row, i in enumerate((0, 2, 4)):
                axes[row, col].plot(t, x[:, i], color=f"C{n}", lw=1.2, label=name)
            for j, style in enumerate(("-", "--", ":")):
                axes[3, col].plot(t, u[:, j], style, color=f"C{n}", lw=1.0,
                                  label=f"{name} u{j + 1}")
        axes[0, col].set_title(f"{mode} mode")
        for row, label in enumerate(("x (m)", "y (m)", "phi (rad)", "wheel torque (N m)")):
            axes[row, col].set_ylabel(label)
            axes[row, col].grid(alpha=0.3)
        axes[3, col].set_xlabel("time (s)")
        axes[0, col].legend(fontsize=8)
        axes[3, col].legend(fontsize=7, ncol=2)
    fig.suptitle(f"omni robot from {list(x0)}")
    fig.tight_layout()
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=100))
    plt.close(fig)
    return path


def plot_paths(paths: dict[str, dict[str, list[np.ndarray]]], path: Path) -> Path:
    """x-y paths of every case run, one panel per mode (``paths[mode][name]``: (N, 2)
    arrays), starts marked."""
    fig, axes = plt.subplots(1, len(paths), figsize=(6 * len(paths), 6), squeeze=False)
    for ax, (mode, named) in zip(axes[0], paths.items(), strict=True):
        for n, (name, xys) in enumerate(named.items()):
            for k, xy in enumerate(xys):
                ax.plot(xy[:, 0], xy[:, 1], color=f"C{n}", lw=1.0,
                        label=name if k == 0 else None)
                ax.plot(*xy[0], "o", color=f"C{n}", ms=3)
        ax.plot(0, 0, "k+", ms=12)
        ax.set_title(f"{mode} mode")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=100))
    plt.close(fig)
    return path


# ------------------------------------------------------------------------------ run
def _ms_summary(ms: list[np.ndarray]) -> dict[str, float]:
    values = np.concatenate(ms)
    return {"median": float(np.median(values)), "p99": float(np.percentile(values, 99))}


def _paper(cases: tuple, seed: int, progress: bool
           ) -> tuple[list[dict[str, Any]], dict[str, Any], list[dict[str, ClosedLoopResult]]]:
    """Paper-mode costs per case, the summary metrics and the closed loops."""
    costs, all_runs, times, converged = [], [], [], {}
    max_norm, fl_norm, infeasible = 0.0, 0.0, 0
    for x0, _, _ in tqdm(cases, desc="omni paper mode", unit="case", disable=not progress):
        runs, policies = paper_case(np.array(x0, float), seed)
        all_runs.append(runs)
        costs.append({name: r.cost for name, r in runs.items()})
        times.append(runs["enmpc"].opt_ms)
        fl_norm = max(fl_norm, policies["fl"].max_norm)
        max_norm = max(max_norm, float(np.max(np.linalg.norm(runs["enmpc"].inputs, axis=1))))
        infeasible += policies["enmpc"].problem.empty_events
        converged[str(list(x0))] = {**{name: bool(r.converged) for name, r in runs.items()},
                                    "enmpc_t_end": runs["enmpc"].t_end}
    ms = _ms_summary(times)
    metrics = {"max_input_norm": max_norm, "fl_max_input_norm": fl_norm,
               "infeasible_steps": infeasible, "converged": converged,
               "optimiser_ms_median": ms["median"], "optimiser_ms_p99": ms["p99"]}
    return costs, metrics, all_runs


def _physics(plant: OmniRobot, cases: tuple, u_bound: float, seed: int, budget_ms: float,
             duration: float, progress: bool
             ) -> tuple[list[dict[str, Any]], dict[str, float], list[dict[str, Trajectory]]]:
    """Physics-mode diagnostics per case, the optimiser timing and the trajectories."""
    diagnostics, all_trajs, times = [], [], []
    for x0, _, _ in tqdm(cases, desc="omni physics mode", unit="case",
                          disable=not progress):
        sim = physics_case(plant, np.array(x0, float), u_bound, seed, budget_ms, duration)
        all_trajs.append({name: traj for name, (traj, _) in sim.items()})
        diagnostics.append({name: diag for name, (_, diag) in sim.items()})
        times.append(_opt_ms(sim["enmpc"][0]))
    ms = _ms_summary(times)
    return diagnostics, {"physics_median": ms["median"], "physics_p99": ms["p99"]}, all_trajs


def _count_below(rows: list[dict[str, Any]], mode: str, other: str, name: str) -> int:
    """Cases where ``row[mode]["enmpc"] < row[other][name]`` (rows with ``mode`` run)."""
    return sum(r[mode]["enmpc"] < r[other][name] for r in rows if r[mode] is not None)


def run(out: Path, quick: bool = False, seed: int = 0) -> dict[str, Any]:
    """Table 4 in paper and physics mode, figures and video (``quick``: module docstring)."""
    out = Path(out)
    cases = OMNI_TABLE4[:2] if quick else OMNI_TABLE4
    physics_cases = cases[:1] if quick else cases
    duration, budget = (QUICK_DURATION, QUICK_BUDGET_MS) if quick else (T_FINAL, BUDGET_MS)
    plant = OmniRobot()
    u_bound = plant.traction_limit()
    costs, paper_metrics, paper_runs = _paper(cases, seed, not quick)
    diagnostics, physics_ms, physics_trajs = _physics(plant, physics_cases, u_bound, seed,
                                                      budget, duration, not quick)
    rows = [{"case": list(x0), "document": {"fl": doc_fl, "enmpc": doc_enmpc},
             "paper_mode": cost,
             "physics_mode": ({name: d["cost"] for name, d in diagnostics[i].items()}
                              if i < len(diagnostics) else None)}
            for i, ((x0, doc_fl, doc_enmpc), cost) in enumerate(zip(cases, costs, strict=True))]
    timing = {f"optimiser_ms_{stat}": {"cma_es": paper_metrics.pop(f"optimiser_ms_{stat}"),
                                       "cma_es_physics": physics_ms[f"physics_{stat}"]}
              for stat in ("median", "p99")}
    metrics = {
        "table4": rows, **paper_metrics, **timing,
        "physics": {str(list(x0)): d for (x0, _, _), d in zip(cases, diagnostics,
                                                               strict=False)},
        "count_enmpc_below_document_enmpc": _count_below(rows, "paper_mode", "document",
                                                         "enmpc"),
        "count_enmpc_below_fl": _count_below(rows, "paper_mode", "paper_mode", "fl"),
        "count_enmpc_below_fl_saturated": _count_below(rows, "paper_mode", "paper_mode",
                                                       "fl_saturated"),
        "count_physics_enmpc_below_fl": _count_below(rows, "physics_mode", "physics_mode",
                                                     "fl"),
        "n_states": len(rows),
    }
    if not quick:
        probe = physics_case(plant, np.array(cases[0][0], float), U_BOUND, seed, budget,
                             duration)
        metrics["physics_probe_ball20"] = {"case": list(cases[0][0]),
                                           **{name: d for name, (_, d) in probe.items()}}
    _figures(out, plant, cases[0][0], paper_runs, physics_trajs, quick)
    settings = _settings(seed, plant, u_bound, duration, budget)
    result = {"experiment": "omni-enmpc", "mode": "paper+physics", "metrics": metrics,
              "settings": settings}
    write_json(out / "metrics.json", result)
    return result


def _figures(out: Path, plant: OmniRobot, x0: tuple, paper_runs: list[dict[str, ClosedLoopResult]],
             physics_trajs: list[dict[str, Trajectory]], quick: bool) -> None:
    """``responses.png`` (first state), ``paths.png`` (every state run), the first
    state's physics ENMPC run as ``physics_enmpc.npz`` and (not ``quick``) its MP4."""
    shown = ("fl", "enmpc")
    plot_responses({"paper": {n: paper_runs[0][n] for n in shown},
                    "physics": physics_trajs[0]}, x0, out / "responses.png")
    paths = {"paper": {n: [r[n].states[:, [0, 2]] for r in paper_runs] for n in shown},
             "physics": {n: [t[n].state[:, [0, 2]] for t in physics_trajs] for n in shown}}
    plot_paths(paths, out / "paths.png")
    traj = physics_trajs[0]["enmpc"]
    traj.save(out / "physics_enmpc.npz")
    if not quick:
        write_video(plant, traj, out / "physics_enmpc.mp4", fps=30, width=VIDEO_SIZE[0],
                    height=VIDEO_SIZE[1], progress=True)


def _settings(seed: int, plant: OmniRobot, u_bound: float, duration: float,
              budget_ms: float) -> dict[str, Any]:
    """Both modes' settings for ``metrics.json``."""
    return {
        "model": "plants.omni.printed_model() (coupling sign +1)",
        "integrator": "RK4 h=0.01 s", "t_final": T_FINAL, "tol": 1e-3,
        "T": HORIZON, "T_o": 0.1, "T_I": T_I, "Z": 0.1, "theta_bound": THETA_BOUND,
        "guide": "Bernstein order 1, 6 states, 3 inputs (21 params)",
        "optimiser": (f"CMAESOptimiser(sigma0={CMA_SIGMA0}, explore={CMA_EXPLORE}, "
                      f"seed={seed}) budget {BUDGET_MS} ms"),
        "fl_gains": {"kp": FL_GAINS[0], "kd": FL_GAINS[1]}, "u_bound": U_BOUND,
        "physics": {
            "plant": "omni (MuJoCo, default OmniParams)", "dt": plant.dt,
            "substeps": plant.substeps, "model": plant.nominal.description,
            "u_bound": u_bound, "u_bound_source": "OmniRobot.traction_limit()",
            "duration": duration, "budget_ms": budget_ms, "tol": PHYSICS_TOL,
            "slip_window_s": T_I,
        },
    }
