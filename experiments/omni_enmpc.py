"""GPMN-ENMPC vs feedback linearisation on the omni robot (SPEC §2 Ex. 2, Table 4).

Paper mode, on :func:`plantlab.studies.omni_enmpc.printed_model` (the document's model
with its printed constants, coupling sign +1). For each of Table 4's ten initial states the
cost ``J = int 3(x1^2+x3^2+x5^2) + 5(x2^2+x4^2+x6^2) + |u|^2 dt`` is integrated by the
paper-mode plant (RK4 at ``h = 0.01`` s with the law as continuous state feedback, the
cost as an extra RK4 state, stop at ``|x| < 1e-3`` or ``t_final = 15`` s) for

- feedback linearisation, :class:`controllers.feedback_linearization.OmniFL` with
  ``kp = 1, kd = 2`` (a double pole at -1 per axis), unsaturated (``fl``), and the same law
  scaled onto the ball ``|u| <= 20`` (``fl_saturated``, extra, not in the document);
- GPMN-ENMPC: CLF ``V = x'Px`` with SPEC's ``P``, ``sigma = 0.1 |x|^2``, ball
  ``|u| <= 20``, Bernstein guide of order 1 over the six states for the three inputs
  (21 parameters, ``|theta_i| <= THETA_BOUND``), ``Z = 0.1 I``, ``T_I = 0.1``,
  ``T = 3.0`` s with ``T_o = 0.1`` (30 Euler steps), CMA-ES (``sigma0 = 0.5``, 10 %
  of the scouts uniform over the bounds, seeded) under the generations that 60 ms per
  optimisation bought on the idle development machine (reproducible; the setting
  ``cma_ms`` gives the real-time budget, a batch starting only if it is predicted to end
  within it).
  Tuning (first states): ``T = 1`` left theta at 0 (PMN, J ~ 5800, worse than FL); the
  default CMA-ES step (10) and bound (100) saturate the guide and never beat theta = 0;
  ``T = 2, 3`` with ``sigma0 = 0.5``, ``|theta| <= 10`` beat FL and the document.

The models are batch-first (:func:`plantlab.plants.omni.omni_model`). Where ``K_V(x) ∩ U``
is empty (the CLF decrease cannot be met within the ball) the law returns the ball point
with the steepest decrease of ``V``, ``-R a/|a|`` (``CLFProblem(on_empty="steepest")``), and
the event is counted (``infeasible_steps``: law evaluations, four per RK4 step, in paper
mode; ``infeasible_samples`` in physics mode).

Physics mode: the MuJoCo :class:`plantlab.plants.omni.OmniRobot` (default parameters)
through the same :func:`plantlab.plants.rollout.rollout` at its sample ``dt = 0.002`` s
(the document's ``T_s``; two 1 ms physics steps) for 15 s from each state, ``J`` the
Riemann sum on the applied torques. Both controllers use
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
came from the wall-clock budget; under the default evaluation budget the runs repeat.

Outputs: ``metrics.json``; ``responses.png`` (x, y, phi, torques of the first state, paper
and physics); ``paths.png`` (x-y paths of every case); ``physics_enmpc.npz`` and
``physics_enmpc.mp4`` (the first state's physics ENMPC run, 480x360, 30 fps).
``quick``: paper mode for the first two states; physics mode for the first state over
5 s; no probe and no MP4 (3 s to render).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from plantlab.controllers.population import Budget
from plantlab.experiments.framework import (
    Context,
    Experiment,
    ExperimentError,
    Result,
    SweepCase,
)
from plantlab.experiments.tables import markdown_table, number, record
from plantlab.plants.figures import plt, save_figure
from plantlab.plants.metrics import stat_percentiles
from plantlab.plants.omni import OmniRobot
from plantlab.plants.parallel import run_in_order
from plantlab.plants.rollout import rollout
from plantlab.plants.trajectory import Trajectory
from plantlab.plants.video import write_comparison
from plantlab.studies import omni_enmpc as study

VIDEO_SIZE = (480, 360)


def paper_case(x0: np.ndarray, seed: int, budget: Budget
               ) -> tuple[dict[str, Trajectory], dict[str, Any]]:
    """Paper mode from ``x0``: the ``fl``, ``fl_saturated`` and ``enmpc`` runs and their
    policies (for the counters)."""
    plant = study.paper_plant()
    policies = study.paper_controllers(seed, budget)
    runs = {name: rollout(plant, policy, None, study.T_FINAL, x0, stop=study.paper_converged)
            for name, policy in policies.items()}
    return runs, policies


def physics_case(plant: OmniRobot, x0: np.ndarray, u_bound: float, seed: int,
                 budget: Budget, duration: float
                 ) -> dict[str, tuple[Trajectory, dict[str, Any]]]:
    """Both controllers on ``plant`` from ``x0``: trajectory and diagnostics each."""
    out = {}
    policies = study.physics_controllers(plant, u_bound, seed, budget)
    for name, policy in policies.items():
        traj = rollout(plant, policy, duration=duration, x0=x0,
                       metadata={"experiment": "omni-enmpc", "controller_name": name})
        out[name] = traj, study.physics_diagnostics(plant, traj, policy, u_bound)
    return out


# -------------------------------------------------------------------------- figures
def plot_responses(runs: dict[str, dict[str, Trajectory]], x0: tuple, path: Path) -> Path:
    """x, y, phi and the wheel torques vs time; one column per mode (``runs[mode][name]``)."""
    fig, axes = plt.subplots(4, len(runs), figsize=(6 * len(runs), 10), sharex=True,
                             squeeze=False)
    for col, (mode, named) in enumerate(runs.items()):
        for n, (name, run) in enumerate(named.items()):
            for row, i in enumerate((0, 2, 4)):
                axes[row, col].plot(run.time, run.state[:, i], color=f"C{n}", lw=1.2,
                                    label=name)
            for j, style in enumerate(("-", "--", ":")):
                axes[3, col].plot(run.time, run.u_applied[:, j], style, color=f"C{n}",
                                  lw=1.0, label=f"{name} u{j + 1}")
        axes[0, col].set_title(f"{mode} mode")
        for row, label in enumerate(("x (m)", "y (m)", "phi (rad)", "wheel torque (N m)")):
            axes[row, col].set_ylabel(label)
            axes[row, col].grid(alpha=0.3)
        axes[3, col].set_xlabel("time (s)")
        axes[0, col].legend(fontsize=8)
        axes[3, col].legend(fontsize=7, ncol=2)
    fig.suptitle(f"omni robot from {list(x0)}")
    fig.tight_layout()
    return save_figure(fig, path, dpi=100)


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
    save_figure(fig, path, dpi=100)
    return path


# ------------------------------------------------------------------------------ run
def _paper_task(job: tuple[np.ndarray, int, Budget]) -> tuple[dict[str, Trajectory],
                                                               dict[str, float]]:
    """:func:`paper_case` in a worker: the runs and the policies' counters."""
    runs, policies = paper_case(*job)
    return runs, {"fl_max_norm": policies["fl"].max_norm,
                  "empty_events": policies["enmpc"].problem.empty_events}


def _physics_task(job: tuple[np.ndarray, float, int, Budget, float]
                  ) -> dict[str, tuple[Trajectory, dict[str, Any]]]:
    """:func:`physics_case` on a fresh :class:`OmniRobot` in a worker."""
    return physics_case(OmniRobot(), *job)


def _paper(cases: tuple, seed: int, budget: Budget, ctx: Context
           ) -> tuple[list[dict[str, Any]], dict[str, Any], list[dict[str, Trajectory]]]:
    """Paper-mode costs per case, the summary metrics and the runs."""
    done = run_in_order(_paper_task, [(np.array(x0, float), seed, budget)
                                      for x0, _, _ in cases],
                        ctx["workers"], ctx.progress, "omni paper mode")
    costs, all_runs, converged = [], [], {}
    max_norm, fl_norm, infeasible = 0.0, 0.0, 0
    for (x0, _, _), (runs, counters) in zip(cases, done, strict=True):
        all_runs.append(runs)
        costs.append({name: study.cost(r) for name, r in runs.items()})
        fl_norm = max(fl_norm, counters["fl_max_norm"])
        max_norm = max(max_norm, float(np.max(np.linalg.norm(runs["enmpc"].u_applied, axis=1))))
        infeasible += counters["empty_events"]
        converged[str(list(x0))] = {
            **{name: bool(np.linalg.norm(r.final_state) < study.PAPER_TOL)
               for name, r in runs.items()},
            "enmpc_t_end": runs["enmpc"].metadata["duration"]}
    ms = stat_percentiles([r["enmpc"] for r in all_runs], "opt_ms")
    metrics = {"max_input_norm": max_norm, "fl_max_input_norm": fl_norm,
               "infeasible_steps": infeasible, "converged": converged,
               "optimiser_ms_median": ms["median"], "optimiser_ms_p99": ms["p99"]}
    return costs, metrics, all_runs


def _physics(cases: tuple, u_bound: float, seed: int, budget: Budget, duration: float,
             ctx: Context
             ) -> tuple[list[dict[str, Any]], dict[str, float], list[dict[str, Trajectory]]]:
    """Physics-mode diagnostics per case, the optimiser timing and the trajectories."""
    sims = run_in_order(_physics_task, [(np.array(x0, float), u_bound, seed, budget, duration)
                                        for x0, _, _ in cases],
                        ctx["workers"], ctx.progress, "omni physics mode")
    all_trajs = [{name: traj for name, (traj, _) in sim.items()} for sim in sims]
    diagnostics = [{name: diag for name, (_, diag) in sim.items()} for sim in sims]
    if not all_trajs:
        return diagnostics, {"physics_median": float("nan"), "physics_p99": float("nan")}, []
    ms = stat_percentiles([t["enmpc"] for t in all_trajs], "opt_ms")
    return diagnostics, {"physics_median": ms["median"], "physics_p99": ms["p99"]}, all_trajs


def table4_case(params: dict[str, Any], out: Path | None = None) -> dict[str, Any]:
    """One initial state of Table 4 (``state``: its row, 0-9) in ``mode`` paper (the
    study's model, every controller, to convergence) or physics (MuJoCo, FL and ENMPC,
    ``physics_duration`` s): each controller's cost beside the document's."""
    if not isinstance(params["state"], int) or params["state"] not in range(len(study.TABLE4)):
        raise ExperimentError(f"state: a row of Table 4 (0-{len(study.TABLE4) - 1}), "
                              f"got {params['state']!r}")
    x0, doc_fl, doc_enmpc = study.TABLE4[params["state"]]
    seed = int(params["seed"])
    budget = study.cma_budget(float(params["cma_ms"]) or None, int(params["cma_generations"]))
    if params["mode"] == "paper":
        runs, _ = paper_case(np.array(x0, float), seed, budget)
        costs = {name: study.cost(r) for name, r in runs.items()}
    elif params["mode"] == "physics":
        plant = OmniRobot()
        sim = physics_case(plant, np.array(x0, float), plant.traction_limit(), seed, budget,
                           float(params["physics_duration"]))
        costs = {name: d["cost"] for name, (_, d) in sim.items()}
    else:
        raise ExperimentError(f"mode: paper or physics, got {params['mode']!r}")
    return {"x0": list(x0), "document": {"fl": doc_fl, "enmpc": doc_enmpc}, "cost": costs}


def _count_below(rows: list[dict[str, Any]], mode: str, other: str, name: str) -> int:
    """Cases where ``row[mode]["enmpc"] < row[other][name]`` (rows with ``mode`` run)."""
    return sum(r[mode]["enmpc"] < r[other][name] for r in rows if r[mode] is not None)


def run(ctx: Context) -> Result:
    """Table 4 in paper and physics mode, figures and video (module docstring)."""
    cases = study.TABLE4[:ctx["paper_states"]]
    physics_cases = cases[:ctx["physics_states"]]
    duration, seed = ctx["physics_duration"], ctx.seed
    budget = study.cma_budget(ctx["cma_ms"], ctx["cma_generations"])
    plant = OmniRobot()
    u_bound = plant.traction_limit()
    costs, paper_metrics, paper_runs = _paper(cases, seed, budget, ctx)
    diagnostics, physics_ms, physics_trajs = _physics(physics_cases, u_bound, seed, budget,
                                                      duration, ctx)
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
        "physics_input_bound": u_bound,
        "physics_model": plant.nominal.description,
    }
    if ctx["probe_ball20"]:
        probe = physics_case(plant, np.array(cases[0][0], float), study.U_BOUND, seed, budget,
                             duration)
        metrics["physics_probe_ball20"] = {"case": list(cases[0][0]),
                                           **{name: d for name, (_, d) in probe.items()}}
    _figures(ctx, plant, cases[0][0], paper_runs, physics_trajs)
    paper = {"table4": [{"case": list(x0), "fl": fl, "enmpc": enmpc}
                        for x0, fl, enmpc in study.TABLE4]}
    return Result(metrics, paper)


def _figures(ctx: Context, plant: OmniRobot, x0: tuple,
             paper_runs: list[dict[str, Trajectory]],
             physics_trajs: list[dict[str, Trajectory]]) -> None:
    """``responses.png`` (first state), ``paths.png`` (every state run), the first
    state's physics ENMPC run as ``physics_enmpc.npz`` and (with ``video``) the MP4 of it
    beside FL's."""
    shown = ("fl", "enmpc")
    plot_responses({"paper": {n: paper_runs[0][n] for n in shown},
                    "physics": physics_trajs[0]}, x0, ctx.out / "responses.png")
    paths = {"paper": {n: [r[n].state[:, [0, 2]] for r in paper_runs] for n in shown},
             "physics": {n: [t[n].state[:, [0, 2]] for t in physics_trajs] for n in shown}}
    plot_paths(paths, ctx.out / "paths.png")
    traj = physics_trajs[0]["enmpc"]
    traj.save(ctx.out / "physics_enmpc.npz")
    if ctx["video"]:
        write_comparison([(plant, physics_trajs[0][n]) for n in shown],
                         ctx.out / "physics_enmpc.mp4", fps=30, width=VIDEO_SIZE[0],
                         height=VIDEO_SIZE[1], labels=("FL", "GPMN-ENMPC"),
                         progress=ctx.progress)


def compare(record: dict[str, Any]) -> list[dict[str, Any]]:
    """Table 4 for a report: each state's FL and GPMN-ENMPC cost in paper and physics mode
    beside the document's."""
    rows = []
    for row in record["metrics"]["table4"]:
        for name, label in (("fl", "FL"), ("enmpc", "GPMN-ENMPC")):
            rows.append({"quantity": f"Table 4 cost, x0 = {tuple(row['case'])}, {label}",
                         "document": row["document"][name],
                         "paper": (row["paper_mode"] or {}).get(name),
                         "physics": (row["physics_mode"] or {}).get(name)})
    return rows


def docs_tables(folder: Path) -> dict[str, str]:
    """``Experiment.tables``: docs/clf-nmpc.md's Table 4 (block ``table4``): FL and
    GPMN-ENMPC costs per initial state, the document's, paper and physics mode."""
    metrics = record(folder)["metrics"]
    rows = []
    for row in metrics["table4"]:
        ours = [(row[mode] or {}).get(name) for mode in ("paper_mode", "physics_mode")
                for name in ("fl", "enmpc")]
        rows.append(["(" + ",".join(f"{v:g}" for v in row["case"]) + ")",
                     f"{row['document']['fl']:g}", f"{row['document']['enmpc']:g}",
                     *(number(v, ".1f") for v in ours)])
    ms = {k: metrics[f"optimiser_ms_{k}"] for k in ("median", "p99")}
    caption = (f"Cost J per initial state; ENMPC below the document's ENMPC in "
               f"{metrics['count_enmpc_below_document_enmpc']}/{metrics['n_states']} and below "
               f"our FL in {metrics['count_enmpc_below_fl']}/{metrics['n_states']} (paper), "
               f"below FL in {metrics['count_physics_enmpc_below_fl']}/{metrics['n_states']} "
               f"(physics); ms per re-plan median / p99: paper "
               f"{ms['median']['cma_es']:.0f} / {ms['p99']['cma_es']:.0f}, physics "
               f"{ms['median']['cma_es_physics']:.0f} / {ms['p99']['cma_es_physics']:.0f}.")
    return {"table4": markdown_table(
        ["x0", "document FL", "document ENMPC", "paper FL", "paper ENMPC", "physics FL",
         "physics ENMPC"], rows, caption)}


EXPERIMENT = Experiment(
    name="omni-enmpc",
    summary="GPMN-ENMPC vs feedback linearisation on the omni robot: Table 4 in paper and "
            "physics mode",
    run=run,
    mode="paper+physics",
    settings={"paper_states": len(study.TABLE4), "physics_states": len(study.TABLE4),
              "physics_duration": study.T_FINAL, "cma_generations": study.CMA_GENERATIONS,
              "cma_ms": None, "probe_ball20": True, "video": True, "workers": None},
    quick={"paper_states": 2, "physics_states": 1, "physics_duration": 5.0,
           "cma_generations": 4, "probe_ball20": False, "video": False},
    cases={"table4": SweepCase(table4_case, {"state": 0, "mode": "paper", "seed": 0,
                                             "cma_generations": study.CMA_GENERATIONS,
                                             "cma_ms": 0.0,
                                             "physics_duration": study.T_FINAL},
                               "one initial state of Table 4 in one mode: the costs")},
    compare=compare,
    tables=docs_tables,
)
