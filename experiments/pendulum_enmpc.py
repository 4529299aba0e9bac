"""GPMN-ENMPC on the inverted pendulum (SPEC §2 Example 1: Tables 1-3, Fig. 7).

Every run starts at ``x0`` and is scored by ``J = int l dt``,
``l = x' diag(20, 1) x + 0.01 u^2``. A run is computed in up to three modes:

paper
    SPEC's closest setting: the reduced model with the rigid-body coefficient 0.1, RK4 at
    0.01 s with the law evaluated as continuous state feedback, plans held for each
    optimisation interval, stopped at ``|x| < 1e-4``.
euler_plant
    The predictor as the plant: Euler steps at the re-planning interval (0.1 s for
    GPMN-ENMPC, ``T_I`` for Primbs) with the input held, the cost summed the same way.
    SPEC's prototype reproduced Table 2's trend only in this mode (Tables 2 and 3).
physics
    The MuJoCo cart-pole at its 0.01 s sample (the law held over a sample) from
    ``[0, x0[0], 0, x0[1]]``. The controllers balance the pole only, so the cart drifts
    on: the rail is made ``RAIL`` long (the MJCF's 5 m would stop it) and the cart's
    travel, the force peak and any saturation (1000 N) are reported.

Each mode is one :func:`plantlab.plants.rollout.rollout` with a different plant
(:mod:`plantlab.studies.pendulum_enmpc`); the runs are spread over ``workers`` processes
(:func:`plantlab.plants.parallel.run_tasks`). A cell of Table 1 is the case ``table1``,
what the sweep ``pendulum-table1`` runs.

Tables: 1, ``T x k x x0`` with our CMA-ES (by default the number of generations that
4.8 ms per optimisation bought on the idle development machine, reproducible; the setting
``cma_ms`` gives the real-time budget) and the document's GA 50 x 50; 2, GA effort
``G/PS`` at ``T = 1.5, k = 1, x0 = (-1, 2)``; 3, the same case under Primbs' CLF receding
horizon (:class:`plantlab.controllers.enmpc.PrimbsRHC`, ``N = T / T_I``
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
in the first 3 s); the figure and video show PMN and the physics cell. Both optimisers
are seeded (``seed``) and, under evaluation budgets, repeatable.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from plantlab.experiments.framework import (
    Context,
    Experiment,
    ExperimentError,
    Result,
    SweepCase,
)
from plantlab.experiments.tables import markdown_table, record, versus
from plantlab.plants.figures import plt, save_figure
from plantlab.plants.metrics import stat_percentiles
from plantlab.plants.parallel import run_in_order
from plantlab.plants.trajectory import Trajectory
from plantlab.plants.video import write_video
from plantlab.studies import pendulum_enmpc as study
from plantlab.studies.pendulum_enmpc import Case

FIG7_WINDOW = 5.0
"""Seconds shown in ``fig7.png`` (the document's Fig. 7 shows 5 s)."""
COLUMNS = {"paper_mode": "paper", "euler_plant": "euler_plant", "physics_mode": "physics"}
"""Tables 2 and 3: column name -> mode."""


def _summary(run: Trajectory | None) -> dict[str, float] | None:
    """``J`` and the mean and median ms per optimisation of a run (``None``: not run)."""
    if run is None:
        return None
    ms = run.stats["opt_ms"][np.isfinite(run.stats["opt_ms"])]
    return {"cost": study.cost(run), "ms_mean": float(ms.mean()),
            "ms_median": float(np.median(ms))}


def _table1_cases(quick: bool) -> dict[tuple[float, int, int], dict[str, Case]]:
    horizons, orders = ((0.8,), (1,)) if quick else (study.HORIZONS, (1, 2))
    return {(T, i, k): {"cma_es": Case(T, x0, k, "cma_es"), "ga_50x50": Case(T, x0, k)}
            for T in horizons for i, x0 in enumerate(study.X0) for k in orders}


def _table2_cases(quick: bool) -> dict[tuple[int, int], Case]:
    keys = [(50, 50)] if quick else list(study.TABLE2)
    return {key: Case(1.5, G=key[0], PS=key[1]) for key in keys}


def _table3_cases(quick: bool) -> dict[tuple[str, float, int, int], Case]:
    keys = [("primbs", 0.1, 50, 50), ("enmpc", 0.1, 50, 50)] if quick else list(study.TABLE3)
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


def plot_fig7(runs: dict[tuple[Case, str], Trajectory], cases: tuple[Case, ...],
              path: Path) -> Path:
    """theta, theta', u over :data:`FIG7_WINDOW` (paper solid, physics dashed) and the
    cart's travel over the whole physics run."""
    fig, axes = plt.subplots(4, 1, figsize=(8, 10))
    for n, case in enumerate(cases):
        color = f"C{n}"
        for mode, style in (("paper", "-"), ("physics", "--")):
            run = runs[case, mode]
            shown = run.time <= FIG7_WINDOW
            states = study.model_states(run)
            for row, values in enumerate((states[:, 0], states[:, 1], run.u_applied[:, 0])):
                axes[row].plot(run.time[shown], values[shown], style, color=color, lw=1.2,
                               label=f"{case.label()}, {mode}")
        traj = runs[case, "physics"]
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
    return save_figure(fig, path, dpi=100)


def write_tracking_video(traj: Trajectory, path: Path, quick: bool, progress: bool) -> Path:
    """MP4 of a physics run (the cart-pole's camera follows the cart)."""
    plant = study.physics_plant()
    size = (320, 240) if quick else (640, 480)
    return write_video(plant, traj, path, fps=30, width=size[0], height=size[1],
                       progress=progress)


def _timing(runs: dict[tuple[Case, str], Trajectory]) -> dict[str, dict[str, float]]:
    """Median and 99th percentile ms, and the median cost evaluations, per optimisation,
    every mode pooled, per optimiser."""
    pooled: dict[str, list[Trajectory]] = {}
    for (case, _), run in runs.items():
        if "opt_ms" in run.stats:
            pooled.setdefault(case.optimiser_name, []).append(run)
    ms = {name: stat_percentiles(trajs, "opt_ms") for name, trajs in pooled.items()}
    return {"optimiser_ms_median": {k: v["median"] for k, v in ms.items()},
            "optimiser_ms_p99": {k: v["p99"] for k, v in ms.items()},
            "optimiser_evaluations_median": {
                name: stat_percentiles(trajs, "evaluations")["median"]
                for name, trajs in pooled.items()}}


def _tables(runs: dict[tuple[Case, str], Trajectory], quick: bool) -> dict[str, Any]:
    """Tables 1-3 as rows ``{case, document, paper_mode, [euler_plant,] physics_mode}``."""

    def costs(cells: dict[str, Case], mode: str) -> dict[str, float] | None:
        found = {name: study.cost(runs[c, mode]) for name, c in cells.items()
                 if (c, mode) in runs}
        return found or None

    def columns(case: Case) -> dict[str, Any]:
        return {col: _summary(runs.get((case, mode))) for col, mode in COLUMNS.items()}

    table1 = [{"case": {"T": T, "x0": list(study.X0[i]), "k": k},
               "document": study.TABLE1[(T, i, k)],
               "paper_mode": costs(cells, "paper"), "physics_mode": costs(cells, "physics")}
              for (T, i, k), cells in _table1_cases(quick).items()]
    table2 = [{"case": {"G": G, "PS": PS}, "document": study.TABLE2[G, PS], **columns(case)}
              for (G, PS), case in _table2_cases(quick).items()]
    table3 = [{"case": dict(zip(("method", "T_I", "G", "PS"), key, strict=True)),
               "document": dict(zip(("s_per_optimisation", "cost"), study.TABLE3[key],
                                    strict=True)),
               **columns(case)}
              for key, case in _table3_cases(quick).items()]
    return {"table1": table1, "table2": table2, "table3": table3}


def run(ctx: Context) -> Result:
    """Tables 1-3 in paper, Euler-plant and physics mode, Fig. 7 and a video."""
    quick, duration = ctx.quick, ctx["duration"]
    jobs = _jobs(quick)
    trajs = run_in_order(_simulate, [(c, m, ctx.seed, duration, ctx["cma_ms"])
                                     for c, m in jobs], ctx["workers"], ctx.progress,
                         "pendulum-enmpc")
    runs = dict(zip(jobs, trajs, strict=True))
    figs = _fig7_cases(quick)
    plot_fig7(runs, figs, ctx.out / "fig7.png")
    shown = runs[figs[-1], "physics"]
    if ctx["video"]:
        write_tracking_video(shown, ctx.out / "pendulum_physics.mp4", quick, ctx.progress)
    metrics = {
        **_tables(runs, quick),
        "pmn_cost_growth_from_(-1,2)": {f"J({t:g} s)": study.pmn_cost(t)
                                        for t in ctx["pmn_horizons"]},
        **_timing(runs),
        "physics_mode_cart": [{"case": case.describe(), **study.cart_travel(run)}
                              for (case, mode), run in runs.items() if mode == "physics"],
        "reduced_model_check": {"case": figs[-1].describe(), **study.pole_model_error(shown)},
    }
    paper = {"table1": {str(k): v for k, v in study.TABLE1.items()},
             "table2": {str(k): v for k, v in study.TABLE2.items()},
             "table3": {str(k): v for k, v in study.TABLE3.items()},
             "pmn": study.PMN_RESULT}
    return Result(metrics, paper)


def _simulate(job: tuple[Case, str, int, float, float | None]) -> Trajectory:
    return study.simulate(*job)


def table1_case(params: dict[str, Any], out: Path | None = None) -> dict[str, Any]:
    """One cell of Table 1: GPMN-ENMPC with horizon ``T`` (s), guide order ``k``, from
    ``X0[x0]`` (0: (-1, 2), 1: (0.5, -1)), optimiser ``cma_es`` or ``ga_50x50``, in
    ``mode`` (paper, euler_plant or physics), for ``duration`` s: ``J`` and the ms per
    optimisation (``cma_ms`` > 0: a real-time CMA-ES budget; 0: the evaluation budget)."""
    if params["optimiser"] not in ("cma_es", "ga_50x50"):
        raise ExperimentError(f"optimiser: cma_es or ga_50x50, got {params['optimiser']!r}")
    if params["mode"] not in study.MODES:
        raise ExperimentError(f"mode: one of {', '.join(study.MODES)}, got {params['mode']!r}")
    if not isinstance(params["x0"], int) or params["x0"] not in range(len(study.X0)):
        raise ExperimentError(f"x0: an index of {study.X0}, got {params['x0']!r}")
    case = Case(float(params["T"]), study.X0[params["x0"]], int(params["k"]),
                "cma_es" if params["optimiser"] == "cma_es" else "ga")
    traj = study.simulate(case, params["mode"], int(params["seed"]), float(params["duration"]),
                          float(params["cma_ms"]) or None)
    return {"document": study.TABLE1.get((case.T, params["x0"], case.order)),
            **_summary(traj)}


def compare(record: dict[str, Any]) -> list[dict[str, Any]]:
    """Table 1 for a report: each cell's ``J`` by the document's GA and by our CMA-ES in
    paper and physics mode, beside the document's (a GA's)."""
    rows = []
    for row in record["metrics"]["table1"]:
        case = row["case"]
        where = f"Table 1 J, T = {case['T']:g} s, x0 = {tuple(case['x0'])}, k = {case['k']}"
        for optimiser, label in (("ga_50x50", "GA 50 x 50"), ("cma_es", "CMA-ES")):
            rows.append({"quantity": f"{where} ({label})", "document": row["document"],
                         "paper": (row["paper_mode"] or {}).get(optimiser),
                         "physics": (row["physics_mode"] or {}).get(optimiser)})
    return rows


def docs_tables(folder: Path) -> dict[str, str]:
    """``Experiment.tables``: docs/clf-nmpc.md's pendulum Tables 1-3 (blocks ``table1``,
    ``table2``, ``table3``) and the optimisers' timing (``timing``)."""
    metrics = record(folder)["metrics"]
    rows = []
    for row in metrics["table1"]:
        case = row["case"]
        cells = [(row[mode] or {}).get(name) for mode in ("paper_mode", "physics_mode")
                 for name in ("ga_50x50", "cma_es")]
        rows.append([f"{case['T']:g}", "(" + ", ".join(f"{v:g}" for v in case["x0"]) + ")",
                     case["k"], f"{row['document']:g}",
                     *(versus(v, row["document"]) for v in cells)])
    blocks = {"table1": markdown_table(
        ["T", "x0", "k", "document", "paper GA 50x50", "paper CMA-ES", "physics GA",
         "physics CMA-ES"], rows, "Table 1: J to 20 s (difference to the document's J).")}

    def runs(row: dict[str, Any]) -> list[str]:
        return ["-" if row.get(col) is None else
                f"{row[col]['cost']:.2f} / {row[col]['ms_median']:.0f}" for col in COLUMNS]

    heads = ["paper J / ms median", "Euler plant J / ms", "physics J / ms"]
    blocks["table2"] = markdown_table(
        ["G/PS", "document", *heads],
        [[f"G{r['case']['G']}/PS{r['case']['PS']}", f"{r['document']:g}", *runs(r)]
         for r in metrics["table2"]],
        "Table 2 (x0 = (-1, 2), T = 1.5, k = 1): J and median ms per optimisation.")
    blocks["table3"] = markdown_table(
        ["method", "T_I", "G/PS", "document s / J", *heads],
        [[r["case"]["method"], f"{r['case']['T_I']:g}",
          f"G{r['case']['G']}/PS{r['case']['PS']}",
          f"{r['document']['s_per_optimisation']:g} / {r['document']['cost']:g}", *runs(r)]
         for r in metrics["table3"]],
        "Table 3 (x0 = (-1, 2), T = 1.5, k = 1): Primbs and GPMN-ENMPC with the same GA.")
    blocks["timing"] = markdown_table(
        ["optimiser", "ms median", "ms p99", "cost evaluations median"],
        [[name, f"{ms:.2f}", f"{metrics['optimiser_ms_p99'][name]:.2f}",
          f"{metrics['optimiser_evaluations_median'][name]:.0f}"]
         for name, ms in metrics["optimiser_ms_median"].items()],
        "Per optimisation over every run of the tables, all modes pooled.")
    return blocks


EXPERIMENT = Experiment(
    name="pendulum-enmpc",
    summary="GPMN-ENMPC on the inverted pendulum: Tables 1-3 (paper, Euler-plant and physics "
            "mode), Fig. 7, MP4",
    run=run,
    mode="paper+euler_plant+physics",
    settings={"duration": 20.0, "pmn_horizons": (10.0, 20.0), "cma_ms": None, "video": True,
              "workers": None},
    quick={"duration": 5.0, "pmn_horizons": (10.0,)},
    cases={"table1": SweepCase(table1_case, {"T": 0.8, "x0": 0, "k": 1, "optimiser": "cma_es",
                                             "mode": "paper", "duration": 20.0, "seed": 0,
                                             "cma_ms": 0.0},
                               "one cell of Table 1 in one mode: J, ms per optimisation")},
    compare=compare,
    tables=docs_tables,
)
