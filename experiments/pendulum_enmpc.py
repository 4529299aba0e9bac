"""GPMN-ENMPC on the inverted pendulum (SPEC §2 Example 1: Tables 1-3, Fig. 7).

Every run starts at ``x0`` and is scored by ``J = int l dt``,
``l = x' diag(20, 1) x + 0.01 u^2``. A run is computed in up to three modes:

paper
    SPEC's closest setting: the reduced model with the rigid-body coefficient 0.1, RK4 at
    0.01 s with the law evaluated as continuous state feedback, plans held for each
    optimisation interval, stopped at ``|x| < 1e-4``
    (:func:`controllers.enmpc.closed_loop_cost`).
euler_plant
    The predictor as the plant: Euler steps at the re-planning interval (0.1 s for
    GPMN-ENMPC, ``T_I`` for Primbs) with the input held, the cost summed the same way.
    SPEC's prototype reproduced Table 2's trend only in this mode (Tables 2 and 3).
physics
    The MuJoCo cart-pole ``cartpole`` through :func:`plants.rollout.rollout` at its 0.01 s
    sample (the law held over a sample) from ``[0, x0[0], 0, x0[1]]``, scored by
    :func:`controllers.enmpc.trajectory_cost`. The controllers balance the pole only, so
    the cart drifts on: the rail is made ``RAIL`` long (the MJCF's 5 m would stop it) and
    the cart's travel, the force peak and any saturation (1000 N) are reported.

Tables: 1, ``T x k x x0`` with our CMA-ES (4.8 ms per optimisation) and the document's
GA 50 x 50; 2, GA effort ``G/PS`` at ``T = 1.5, k = 1, x0 = (-1, 2)``; 3, the same case
under Primbs' CLF receding horizon (:class:`controllers.enmpc.PrimbsRHC`, ``N = T / T_I``
input pieces) and GPMN-ENMPC with the same GA. A run shared by several tables (Table 1's
GA cell at ``T = 1.5, k = 1``, Table 2's ``G50/PS50`` and Table 3's GPMN-ENMPC ``G50/PS50``
are one) is computed once. Tables 2 and 3 report the mean and median milliseconds per
optimisation (the document: MATLAB seconds, averaged). Also written: PMN's cost growth,
Fig. 7's responses in paper and physics mode (``fig7.png``: PMN, ENMPC ``(k, T) =
(1, 0.6)`` and ``(2, 1.5)`` with the GA), an MP4 of the last of them in physics mode
(``pendulum_physics.mp4``, the camera following the cart), and the reduced model checked
against MuJoCo's pole acceleration along that run.

``quick``: Table 1's ``T = 0.8, k = 1`` cells in paper mode, CMA-ES from ``(-1, 2)`` in
physics mode, Table 2's ``G50/PS50`` (Table 3's GPMN-ENMPC row) and Table 3's Primbs
``T_I = 0.1, G50/PS50`` in paper mode, all for 5 s instead of 20 s (most of ``J`` accrues
in the first 3 s); the figure and video show PMN and the physics cell. CMA-ES stops on
wall time, so its results vary with the machine's load; the GA is seeded (``seed``) and
repeatable.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from plantlab.controllers.enmpc import (  # noqa: E402
    PENDULUM_TABLE1,
    PENDULUM_X0,
    IntervalPolicy,
    PMNController,
    PrimbsRHC,
    closed_loop_cost,
    pendulum_enmpc,
    pendulum_setting,
    trajectory_cost,
)
from plantlab.controllers.population import GeneticOptimiser  # noqa: E402
from plantlab.plants.rollout import rollout  # noqa: E402
from plantlab.plants.trajectory import Trajectory, atomic_write, write_json  # noqa: E402
from plantlab.plants.video import write_video  # noqa: E402
from tqdm.auto import tqdm  # noqa: E402

from plantlab import plants  # noqa: E402

HORIZONS = (0.6, 0.8, 1.0, 1.5)
RAIL = 1e4
"""Physics mode's rail half-length (m), beyond any cart's travel in 20 s (PMN's is the
longest: its pole stays tilted, so the cart keeps accelerating)."""
TOL = 1e-4
"""Paper and Euler runs stop at ``|x| < TOL``."""
TABLE2 = {(100, 50): 26.2, (50, 50): 28.1, (50, 30): 30.8, (50, 20): 43.5, (50, 10): 45.7}
"""Document's Table 2: ``(G, PS) -> J`` (``x0 = (-1, 2), T = 1.5, k = 1``)."""
TABLE3 = {
    ("primbs", 0.1, 100, 50): (2.2075, 31.29), ("primbs", 0.1, 50, 50): (1.8027, 35.75),
    ("primbs", 0.05, 100, 50): (2.9910, 27.73), ("primbs", 0.05, 50, 50): (2.2463, 31.81),
    ("enmpc", 0.1, 50, 50): (1.3961, 28.1), ("enmpc", 0.1, 50, 30): (0.8557, 31.10),
}
"""Document's Table 3: ``(method, T_I, G, PS) -> (s per optimisation, J)``."""
FIG7_WINDOW = 5.0
"""Seconds shown in ``fig7.png`` (the document's Fig. 7 shows 5 s)."""


@dataclasses.dataclass(frozen=True)
class Case:
    """One closed loop of the study (hashable, so shared runs are computed once).

    ``method`` is ``"enmpc"``, ``"primbs"`` or ``"pmn"``; ``optimiser`` ``"ga"`` (``G``
    generations of ``PS``) or ``"cma_es"`` (GPMN-ENMPC only).
    """

    T: float
    x0: tuple[float, float] = PENDULUM_X0[0]
    order: int = 1
    optimiser: str = "ga"
    G: int = 50
    PS: int = 50
    method: str = "enmpc"
    T_I: float = 0.1

    @property
    def optimiser_name(self) -> str:
        """Timing key: ``pmn``, ``cma_es``, ``ga_50x50``, ``primbs_T_I=0.1_ga_100x50``..."""
        if self.method == "pmn":
            return "pmn"
        if self.optimiser == "cma_es":
            return "cma_es"
        ga = f"ga_{self.G}x{self.PS}"
        return ga if self.method == "enmpc" else f"primbs_T_I={self.T_I:g}_{ga}"

    def label(self) -> str:
        """Legend text."""
        if self.method == "pmn":
            return "PMN"
        return f"{self.method} (k={self.order}, T={self.T:g}) {self.optimiser_name}"

    def describe(self) -> dict[str, Any]:
        """The case as JSON."""
        if self.method == "pmn":
            return {"method": "pmn", "x0": list(self.x0)}
        return {"method": self.method, "T": self.T, "x0": list(self.x0), "k": self.order,
                "T_I": self.T_I, "optimiser": self.optimiser_name}

    def policy(self, seed: int) -> IntervalPolicy:
        """A fresh controller (the GA seeded with ``seed``)."""
        setting = pendulum_setting(self.order)
        ga = GeneticOptimiser(population=self.PS, generations=self.G, seed=seed)
        if self.method == "pmn":
            return PMNController(setting.problem)
        if self.method == "primbs":
            return PrimbsRHC(setting.problem, setting.stage_cost, self.T, T_I=self.T_I,
                             optimiser=ga, dynamics=setting.dynamics)
        return pendulum_enmpc(self.T, self.order, ga if self.optimiser == "ga" else None,
                              T_I=self.T_I)


@dataclasses.dataclass
class Run:
    """A finished closed loop: ``J``, per-optimisation ms and the response (model state)."""

    cost: float
    opt_ms: np.ndarray
    time: np.ndarray
    state: np.ndarray
    u: np.ndarray
    traj: Trajectory | None = None


class _PlanLog:
    """A policy that keeps a copy of itself after each re-planning (to recover ``u(t)``)."""

    def __init__(self, policy: IntervalPolicy) -> None:
        self._policy = policy
        self.plans: list[tuple[float, IntervalPolicy]] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self._policy, name)

    def advance(self, t: float, x: np.ndarray) -> None:
        """Re-plan, then keep a shallow copy (each plan replaces the policy's arrays)."""
        self._policy.advance(t, x)
        self.plans.append((t, copy.copy(self._policy)))

    def inputs(self, times: np.ndarray, states: np.ndarray) -> np.ndarray:
        """``u`` at each sample under the plan in force then."""
        starts = np.array([t for t, _ in self.plans])
        index = np.searchsorted(starts, times + 1e-9, side="right") - 1
        return np.array([self.plans[i][1].law(x)[0] for i, x in zip(index, states, strict=True)])


def _paper(policy: IntervalPolicy, x0: np.ndarray, stage_cost: Callable, duration: float) -> Run:
    """Paper mode (module docstring)."""
    log = _PlanLog(policy)
    res = closed_loop_cost(log, x0, stage_cost, t_final=duration, tol=TOL)
    return Run(res.cost, res.opt_ms, res.times, res.states, log.inputs(res.times, res.states))


def _euler(policy: IntervalPolicy, x0: np.ndarray, stage_cost: Callable, duration: float) -> Run:
    """Euler-plant mode: the predictor's own step (the re-planning interval) as the plant."""
    policy.reset()
    h, x, cost = policy.interval, x0.copy(), 0.0
    times, states, inputs, opt_ms = [], [], [], []
    for k in range(round(duration / h)):
        if np.linalg.norm(x) < TOL:
            break
        policy.advance(k * h, x)
        opt_ms.append(policy.last["opt_ms"])
        u = policy.law(x)
        times.append(k * h)
        states.append(x)
        inputs.append(u[0])
        cost += h * float(stage_cost(x, u))
        x = x + h * policy.model(x, u)
    return Run(cost, np.array(opt_ms), np.array(times), np.array(states), np.array(inputs))


def _physics(policy: IntervalPolicy, x0: np.ndarray, stage_cost: Callable,
             duration: float) -> Run:
    """Physics mode: the MuJoCo cart-pole on a :data:`RAIL` long rail."""
    plant = plants.make("cartpole", rail_half_length=RAIL)
    traj = rollout(plant, policy, None, duration, [0.0, x0[0], 0.0, x0[1]],
                   metadata={"experiment": "pendulum-enmpc"})
    opt_ms = traj.stats.get("opt_ms", np.full(len(traj), np.nan))
    states = np.stack([policy.model.from_plant_state(s) for s in traj.state])
    return Run(trajectory_cost(traj, policy.model, stage_cost), opt_ms[~np.isnan(opt_ms)],
               traj.time, states, traj.u_applied[:, 0], traj)


MODES = {"paper": _paper, "euler_plant": _euler, "physics": _physics}


def simulate(case: Case, mode: str, seed: int, duration: float) -> Run:
    """Run ``case`` in ``mode`` (a key of :data:`MODES`) for at most ``duration`` s."""
    stage_cost = pendulum_setting(case.order).stage_cost
    return MODES[mode](case.policy(seed), np.array(case.x0), stage_cost, duration)


def cart_travel(traj: Trajectory) -> dict[str, Any]:
    """Cart travel, force peak, saturation and the final pole state of a physics run."""
    states = np.vstack([traj.state, traj.final_state])
    travel = float(np.abs(states[:, 0]).max())
    return {"max_abs_cart_position_m": travel,
            "final_cart_velocity_m_s": float(traj.final_state[2]),
            "reached_rail": travel >= RAIL,
            "max_abs_force_N": float(np.abs(traj.u_applied).max()),
            "saturated_samples": int(traj.saturated.any(axis=1).sum()),
            "final_pole_state_norm": float(np.linalg.norm(traj.final_state[[1, 3]]))}


def pole_model_error(traj: Trajectory) -> dict[str, float]:
    """Reduced model (coefficient 0.1) vs MuJoCo's pole acceleration along ``traj``."""
    plant = plants.make("cartpole", rail_half_length=RAIL)
    model = pendulum_setting().problem.model
    gap, peak = 0.0, 0.0
    for x, u in zip(traj.state, traj.u_applied, strict=True):
        plant.set_state(x)
        plant.data.ctrl[:] = u
        mujoco.mj_forward(plant.model, plant.data)
        acc = plant.data.qacc[1]
        gap = max(gap, abs(model(x[[1, 3]], u)[1] - acc))
        peak = max(peak, abs(acc))
    return {"max_abs_error_rad_s2": float(gap), "max_abs_pole_acceleration_rad_s2": float(peak)}


def _summary(run: Run | None) -> dict[str, float] | None:
    """``J`` and the mean and median ms per optimisation of a run (``None``: not run)."""
    if run is None:
        return None
    return {"cost": run.cost, "ms_mean": float(run.opt_ms.mean()),
            "ms_median": float(np.median(run.opt_ms))}


def _table1_cases(quick: bool) -> dict[tuple[float, int, int], dict[str, Case]]:
    horizons, orders = ((0.8,), (1,)) if quick else (HORIZONS, (1, 2))
    return {(T, i, k): {"cma_es": Case(T, x0, k, "cma_es"), "ga_50x50": Case(T, x0, k)}
            for T in horizons for i, x0 in enumerate(PENDULUM_X0) for k in orders}


def _table2_cases(quick: bool) -> dict[tuple[int, int], Case]:
    keys = [(50, 50)] if quick else list(TABLE2)
    return {key: Case(1.5, G=key[0], PS=key[1]) for key in keys}


def _table3_cases(quick: bool) -> dict[tuple[str, float, int, int], Case]:
    keys = [("primbs", 0.1, 50, 50), ("enmpc", 0.1, 50, 50)] if quick else list(TABLE3)
    return {key: Case(1.5, method=key[0], T_I=key[1], G=key[2], PS=key[3]) for key in keys}


def _fig7_cases(quick: bool) -> tuple[Case, ...]:
    pmn = Case(0.0, method="pmn")
    if quick:
        return pmn, Case(0.8, optimiser="cma_es")
    return pmn, Case(0.6, order=1), Case(1.5, order=2)


def _jobs(quick: bool) -> list[tuple[Case, str]]:
    """Every ``(case, mode)`` the tables and figures need, each once."""
    t1 = [c for cells in _table1_cases(quick).values() for c in cells.values()]
    t23 = [*_table2_cases(quick).values(), *_table3_cases(quick).values()]
    figs = _fig7_cases(quick)
    jobs = [(c, "paper") for c in (*t1, *t23, *figs)]
    if not quick:
        jobs += [(c, "euler_plant") for c in t23]
        jobs += [(c, "physics") for c in (*t1, *t23)]
    jobs += [(c, "physics") for c in figs]
    return list(dict.fromkeys(jobs))


def plot_fig7(runs: dict[tuple[Case, str], Run], cases: tuple[Case, ...], path: Path) -> Path:
    """theta, theta', u over :data:`FIG7_WINDOW` (paper solid, physics dashed) and the
    cart's travel over the whole physics run."""
    fig, axes = plt.subplots(4, 1, figsize=(8, 10))
    for n, case in enumerate(cases):
        color = f"C{n}"
        for mode, style in (("paper", "-"), ("physics", "--")):
            run = runs[case, mode]
            shown = run.time <= FIG7_WINDOW
            for row, values in enumerate((run.state[:, 0], run.state[:, 1], run.u)):
                axes[row].plot(run.time[shown], values[shown], style, color=color, lw=1.2,
                               label=f"{case.label()}, {mode}")
        traj = runs[case, "physics"].traj
        axes[3].plot(traj.time, traj.state[:, 0], color=color, lw=1.2, label=case.label())
    for ax, name in zip(axes, ("theta (rad)", "theta' (rad/s)", "u (N)",
                               "cart position (m), physics"), strict=True):
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axes[2].set_xlabel("time (s)")
    axes[3].set_xlabel("time (s)")
    axes[0].legend(fontsize=7)
    axes[3].legend(fontsize=7)
    fig.suptitle("pendulum from (-1, 2): Fig. 7 (paper solid, physics dashed)")
    fig.tight_layout()
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=100))
    plt.close(fig)
    return path


def write_tracking_video(traj: Trajectory, path: Path, quick: bool) -> Path:
    """MP4 of a physics run, the camera following the cart-pole's centre of mass."""
    plant = plants.make("cartpole", rail_half_length=RAIL)
    camera = mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_CAMERA, plant.camera)
    plant.model.cam_mode[camera] = mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM
    size = (320, 240) if quick else (640, 480)
    return write_video(plant, traj, path, fps=30, width=size[0], height=size[1],
                       progress=not quick)


def _timing(runs: dict[tuple[Case, str], Run]) -> dict[str, dict[str, float]]:
    """Median and 99th percentile ms per optimisation, every mode pooled, per optimiser."""
    pooled: dict[str, list[np.ndarray]] = {}
    for (case, _), run in runs.items():
        if run.opt_ms.size:
            pooled.setdefault(case.optimiser_name, []).append(run.opt_ms)
    ms = {name: np.concatenate(parts) for name, parts in pooled.items()}
    return {"optimiser_ms_median": {k: float(np.median(v)) for k, v in ms.items()},
            "optimiser_ms_p99": {k: float(np.percentile(v, 99)) for k, v in ms.items()}}


COLUMNS = {"paper_mode": "paper", "euler_plant": "euler_plant", "physics_mode": "physics"}
"""Tables 2 and 3: column name -> mode."""


def _tables(runs: dict[tuple[Case, str], Run], quick: bool) -> dict[str, Any]:
    """Tables 1-3 as rows ``{case, document, paper_mode, [euler_plant,] physics_mode}``."""

    def costs(cells: dict[str, Case], mode: str) -> dict[str, float] | None:
        found = {name: runs[c, mode].cost for name, c in cells.items() if (c, mode) in runs}
        return found or None

    def columns(case: Case) -> dict[str, Any]:
        return {col: _summary(runs.get((case, mode))) for col, mode in COLUMNS.items()}

    table1 = [{"case": {"T": T, "x0": list(PENDULUM_X0[i]), "k": k},
               "document": PENDULUM_TABLE1[(T, i, k)],
               "paper_mode": costs(cells, "paper"), "physics_mode": costs(cells, "physics")}
              for (T, i, k), cells in _table1_cases(quick).items()]
    table2 = [{"case": {"G": G, "PS": PS}, "document": TABLE2[G, PS], **columns(case)}
              for (G, PS), case in _table2_cases(quick).items()]
    table3 = [{"case": dict(zip(("method", "T_I", "G", "PS"), key, strict=True)),
               "document": dict(zip(("s_per_optimisation", "cost"), TABLE3[key], strict=True)),
               **columns(case)}
              for key, case in _table3_cases(quick).items()]
    return {"table1": table1, "table2": table2, "table3": table3}


def pmn_growth(quick: bool) -> dict[str, float]:
    """PMN's ``J`` up to 10 s (and 20 s): it grows without bound (the table's "infinite")."""
    setting = pendulum_setting(1)
    return {f"J({t:g} s)": closed_loop_cost(PMNController(setting.problem),
                                            np.array(PENDULUM_X0[0]), setting.stage_cost,
                                            t_final=t, tol=0.0).cost
            for t in ((10.0,) if quick else (10.0, 20.0))}


def run(out: Path, quick: bool = False, seed: int = 0) -> dict[str, Any]:
    """Tables 1-3 in paper, Euler-plant and physics mode, Fig. 7 and a video (module
    docstring; ``quick``: a small subset for 5 s)."""
    duration = 5.0 if quick else 20.0
    jobs = _jobs(quick)
    runs = {}
    bar = tqdm(jobs, disable=quick, desc="pendulum-enmpc", unit="run")
    for case, mode in bar:
        bar.set_postfix_str(f"{mode}: {case.label()}")
        runs[case, mode] = simulate(case, mode, seed, duration)
    figs = _fig7_cases(quick)
    plot_fig7(runs, figs, out / "fig7.png")
    shown = runs[figs[-1], "physics"].traj
    write_tracking_video(shown, out / "pendulum_physics.mp4", quick)
    metrics = {
        **_tables(runs, quick),
        "pmn_cost_growth_from_(-1,2)": pmn_growth(quick),
        **_timing(runs),
        "physics_mode_cart": [{"case": case.describe(), **cart_travel(run.traj)}
                              for (case, mode), run in runs.items() if mode == "physics"],
        "reduced_model_check": {"case": figs[-1].describe(), **pole_model_error(shown)},
    }
    result = {"experiment": "pendulum-enmpc", "mode": "paper+euler_plant+physics",
              "metrics": metrics, "seed": seed, "duration_s": duration,
              "rail_half_length_m": RAIL,
              "paper": {"table1": {str(k): v for k, v in PENDULUM_TABLE1.items()},
                        "table2": {str(k): v for k, v in TABLE2.items()},
                        "table3": {str(k): v for k, v in TABLE3.items()},
                        "pmn": "infinite (converges too slowly)"}}
    write_json(out / "metrics.json", result)
    return result
