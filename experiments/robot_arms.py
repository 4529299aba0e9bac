"""Robot arms of example-robot-data under the arm controllers (:mod:`plantlab.studies.robot_arms`).

For every robot, controller, mode (paper: Pinocchio ABA + RK4, ``ROBOT-nominal``;
physics: MuJoCo) and fault, the waypoint task (ruckig joint moves) is run and scored:
tracking RMSE per joint, the largest error against the BLF bounds, URDF limit violations,
torque RMS and peak, saturated samples and controller time per step. The controllers
keep the nominal model under every fault. Then each robot tracks its Cartesian circle in
physics mode under every controller; the UR5 and the Panda are filmed doing it under the
NN controller with the lowest circle RMSE. Writes ``metrics.json``, ``runs.json`` (one row
per run), ``tables.md`` (the tables of ``docs/robots.md``), a figure per robot and the MP4s.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from plantlab import plants
from plantlab.experiments.framework import Context, Experiment, Result
from plantlab.experiments.tables import record
from plantlab.plants.errors import PlantError
from plantlab.plants.figures import plt, save_figure
from plantlab.plants.progress import progress as progress_bar
from plantlab.plants.rollout import rollout
from plantlab.plants.trajectory import Trajectory, write_json
from plantlab.plants.video import write_video
from plantlab.studies import robot_arms as study

MODES = {"paper": "-nominal", "physics": ""}
NN_CONTROLLERS = ("two_layer_nn", "blf_nn")
FILMED = ("ur5", "panda")


def run_case(robot: str, mode: str, fault: str, controllers: tuple[str, ...], seed: int,
             reference: Any, model_plant: Any) -> dict[str, Trajectory | str]:
    """Every controller on one robot, mode and fault (fresh controllers each)."""
    options, disturbance = study.fault(robot, fault, seed)
    plant = plants.make(robot + MODES[mode], **options)
    out: dict[str, Trajectory | str] = {}
    for name, controller in study.make_controllers(model_plant, reference, controllers).items():
        try:
            out[name] = rollout(plant, controller, reference, study.task_duration(reference),
                                study.start_state(reference), disturbance=disturbance,
                                metadata={"experiment": "robot-arms", "robot": robot,
                                          "mode": mode, "fault": fault, "seed": seed,
                                          "controller_name": name})
        except PlantError as exc:  # a diverged simulation or a non-finite torque
            out[name] = str(exc)
    return out


def plot_robot(robot: str, runs: dict[str, Trajectory | str], bounds: dict[str, np.ndarray],
               path: Path) -> Path:
    """Nominal physics-mode moves: tracking error, ``|z1| / ka`` and torque per controller."""
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    for name, traj in runs.items():
        if not isinstance(traj, Trajectory):
            continue
        n = traj.u_applied.shape[1]
        e = traj.state[:, :n] - traj.reference[:, :n]
        axes[0].semilogy(traj.time, np.linalg.norm(e, axis=1) + 1e-12, lw=1.0, label=name)
        axes[1].plot(traj.time, (np.abs(e) / bounds["ka"]).max(axis=1), lw=1.0, label=name)
        axes[2].plot(traj.time, np.linalg.norm(traj.u_applied, axis=1), lw=0.8, label=name)
    axes[1].axhline(1.0, color="r", ls=":", lw=1.0, label="bound ka")
    axes[1].set_ylim(0, 1.5)
    for ax, label in zip(axes, ("|q - qd| (rad)", "max_i |z1_i| / ka_i", "|tau| (N m)"),
                         strict=True):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, ncol=3)
    axes[2].set_xlabel("time (s)")
    fig.suptitle(f"{robot}: waypoint moves, physics mode, nominal")
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    return path


def _cell(row: dict[str, Any], key: str, fmt: str) -> str:
    return "diverged" if "diverged" in row else format(row[key], fmt)


def tables(rows: list[dict[str, Any]], circles: dict[str, dict[str, Any]]) -> str:
    """The docs' tables (Markdown) from ``runs.json``'s rows and ``metrics.json``'s
    circles: nominal runs in both modes, the faults in physics mode, the circles."""
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    robots = list(dict.fromkeys(r["robot"] for r in rows))
    faults = [f for f in dict.fromkeys(r["fault"] for r in rows) if f != "nominal"]
    index = {(r["robot"], r["mode"], r["fault"], r["controller"]): r for r in rows}
    out = ["Nominal, waypoint moves: RMSE of the worst joint (rad) in both modes; in physics "
           "mode max |z1|/ka, the largest torque of any joint (N m), saturated samples and "
           "the controller's median ms per step.", "",
           "| robot | controller | paper RMSE | physics RMSE | physics max z1/ka | peak torque "
           "(N m) | saturated | ms/step |", "|---|---|---|---|---|---|---|---|"]
    for robot in robots:
        for c in controllers:
            paper = index.get((robot, "paper", "nominal", c))
            phys = index.get((robot, "physics", "nominal", c))
            if paper is None and phys is None:
                continue
            cells = [robot, c, "-" if paper is None else _cell(paper, "rmse_max", ".2e")]
            if phys is None or "diverged" in phys:
                cells += ["-" if phys is None else "diverged", "-", "-", "-", "-"]
            else:
                cells += [f"{phys['rmse_max']:.2e}", f"{phys['max_z1_over_ka']:.2f}",
                          f"{max(phys['torque_peak']):.4g}", str(phys["saturated_samples"]),
                          f"{phys['controller_ms_median']:.3f}"]
            out.append("| " + " | ".join(cells) + " |")
    out += ["", "Faults, physics mode: RMSE of the worst joint (rad).", "",
            "| robot | controller | " + " | ".join(faults) + " |",
            "|---|---|" + "---|" * len(faults)]
    for robot in robots:
        for c in controllers:
            cells = [index.get((robot, "physics", f, c)) for f in faults]
            if all(cell is None for cell in cells):
                continue
            out.append(f"| {robot} | {c} | " + " | ".join(
                "-" if cell is None else _cell(cell, "rmse_max", ".2e") for cell in cells)
                + " |")
    if circles:
        out += ["", "Cartesian circle, physics mode: joint RMSE of the worst joint (rad), "
                "largest radial error of the end effector (mm).", "",
                "| robot | " + " | ".join(controllers) + " |",
                "|---|" + "---|" * len(controllers)]
        for robot in (r for r in robots if r in circles):
            scored = circles[robot]
            cells = []
            for c in controllers:
                run = scored.get(c, {})
                cells.append("diverged" if "diverged" in run or not run else
                             f"{run['rmse_max']:.2e} / "
                             f"{1e3 * run['cartesian_radial_error_max_m']:.2f}")
            out.append(f"| {robot} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def docs_tables(folder: Path) -> dict[str, str]:
    """``Experiment.tables``: docs/robots.md's tables (block ``results``) from a finished
    run's ``runs.json`` and ``metrics.json``."""
    rows = json.loads((Path(folder) / "runs.json").read_text())
    return {"results": tables(rows, record(folder)["metrics"]["circle"])}


def run(ctx: Context) -> Result:
    """The grid, the circles, the figures and the videos (module docstring)."""
    controllers = tuple(ctx["controllers"])
    rows: list[dict[str, Any]] = []
    metrics: dict[str, Any] = {"moves": {}, "circle": {}, "bounds": {}}
    cases = [(r, m, f) for r in ctx["robots"] for m in ctx["modes"] for f in ctx["faults"]]
    tasks: dict[str, Any] = {}
    for robot, mode, fault in progress_bar(cases, enabled=ctx.progress, desc="robot-arms",
                                           unit="case"):
        if robot not in tasks:
            model_plant = plants.make(robot)
            reference = study.moves_task(model_plant)
            tasks[robot] = (model_plant, reference, study.barrier_bounds(model_plant, reference))
            metrics["bounds"][robot] = {k: v.tolist() for k, v in tasks[robot][2].items()}
        model_plant, reference, bounds = tasks[robot]
        runs = run_case(robot, mode, fault, controllers, ctx.seed, reference, model_plant)
        for name, traj in runs.items():
            scored = study.run_metrics(traj, model_plant, reference, bounds)
            metrics["moves"].setdefault(robot, {}).setdefault(mode, {}).setdefault(
                fault, {})[name] = scored
            rows.append({"robot": robot, "mode": mode, "fault": fault, "controller": name,
                         **scored})
        if mode == "physics" and fault == "nominal":
            plot_robot(robot, runs, bounds, ctx.out / f"{robot}_moves.png")
    if ctx["circle"]:
        for robot in progress_bar(list(ctx["robots"]), enabled=ctx.progress, desc="circles",
                                  unit="robot"):
            model_plant = plants.make(robot)
            reference = study.circle_task(model_plant)
            bounds = study.barrier_bounds(model_plant, reference)
            runs = run_case(robot, "physics", "nominal", controllers, ctx.seed, reference,
                            model_plant)
            scored = {name: study.run_metrics(traj, model_plant, reference, bounds)
                      for name, traj in runs.items()}
            for name, traj in runs.items():
                if isinstance(traj, Trajectory):
                    centre = study.circle_centre(model_plant)
                    radius = study.TASKS[robot].radius
                    ee = np.array([model_plant.rigid_body.frame_position(q)
                                   for q in traj.state[:, :model_plant.nu]])
                    scored[name]["cartesian_radial_error_max_m"] = float(
                        np.abs(np.linalg.norm(ee - centre, axis=1) - radius).max())
            metrics["circle"][robot] = scored
            finished = [c for c in NN_CONTROLLERS
                        if isinstance(runs.get(c), Trajectory) and "rmse_max" in scored[c]]
            if ctx["video"] and robot in FILMED and finished:
                best = min(finished, key=lambda c: scored[c]["rmse_max"])
                metrics["circle"][robot]["filmed"] = best
                write_video(model_plant, runs[best], ctx.out / f"{robot}_circle_{best}.mp4",
                            fps=30, width=480, height=360, progress=ctx.progress)
    write_json(ctx.out / "runs.json", rows)
    return Result(metrics, mode="paper+physics")


def compare(record: dict[str, Any]) -> list[dict[str, Any]]:
    """Nominal moves for a report: each robot's and controller's worst-joint RMSE (rad) in
    paper and physics mode (no document: the study is ours)."""
    moves = record["metrics"]["moves"]
    rows = []
    for robot, modes in moves.items():
        paper = modes.get("paper", {}).get("nominal", {})
        physics = modes.get("physics", {}).get("nominal", {})
        for name in dict.fromkeys([*paper, *physics]):
            rows.append({"quantity": f"{robot}, {name}: RMSE (rad)", "document": None,
                         "paper": _rmse_or_diverged(paper.get(name)),
                         "physics": _rmse_or_diverged(physics.get(name))})
    return rows


def _rmse_or_diverged(scored: dict[str, Any] | None) -> float | str | None:
    if scored is None:
        return None
    return "diverged" if "diverged" in scored else scored["rmse_max"]


EXPERIMENT = Experiment(
    name="robot-arms",
    summary="example-robot-data arms (UR5, Panda, double pendulum, SO-101) under computed "
            "torque, PD + gravity, the two-layer NN and the BLF laws; paper and physics "
            "mode, faults, Cartesian circles",
    run=run,
    mode="paper+physics",
    settings={"robots": ("ur5", "panda", "double-pendulum", "so101"),
              "controllers": study.CONTROLLERS, "modes": tuple(MODES),
              "faults": study.FAULTS, "circle": True, "video": True},
    quick={"robots": ("double-pendulum",), "faults": ("nominal", "payload_1kg"),
           "video": False},
    compare=compare,
    tables=docs_tables,
)
