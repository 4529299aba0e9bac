"""Grey box before black box: the pneumatic NNGPC with NNARX models trained on simulated
data, from the nominal plant and from the grey-box-corrected one, driving a rig whose
parameters differ (issue #18).

1. The rig: the pneumatic plant with its load, friction and valve gain changed
   (setting ``rig``), as a real cylinder differs from its datasheet model.
2. Grey box: four 3 s runs of the rig from rest, fitted with ``mujoco.sysid``
   (:mod:`plantlab.identification.greybox`).
3. NNARX(4,4,1) with 12 units, trained as the study does on data collected from a
   simulated plant, three ways: the nominal plant, the corrected plant, and (the
   reference, what rig time buys) the rig itself.
4. NNGPC with each model on the rig through the study's steps: tracking RMSE, and each
   model's 10-step NRMSE on data collected from the rig.

Writes ``metrics.json`` and ``closed_loop.png`` (the three responses on the rig).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from plantlab import plants
from plantlab.controllers.nngpc import NNGPC
from plantlab.experiments.framework import Context, Experiment, Result
from plantlab.experiments.tables import markdown_table, record
from plantlab.identification import greybox
from plantlab.identification.collect import collect
from plantlab.identification.greybox_pipeline import NOISE
from plantlab.identification.nnarx import Lags
from plantlab.identification.training import fit_nnarx
from plantlab.identification.validation import validate
from plantlab.plants.figures import plt, save_figure
from plantlab.plants.metrics import rms, tracking_error
from plantlab.plants.rollout import rollout
from plantlab.plants.trajectory import Trajectory
from plantlab.studies import pneumatic_servo as study

#: the rig's parameters: 30 % more load, 40 % more friction, 20 % less valve gain
RIG = {"load_mass": 13.0, "friction": 140.0, "valve_area_per_volt": 1.6e-7}
SOURCES = ("nominal", "corrected", "rig")


def plot_responses(runs: dict[str, Trajectory], path: Path) -> Path:
    """The rig's piston under NNGPC with each model, beside the reference."""
    fig, ax = plt.subplots(figsize=(10, 4))
    first = next(iter(runs.values()))
    ax.plot(first.time, first.reference[:, 0], "k--", lw=1.0, label="reference")
    for label, traj in runs.items():
        ax.plot(traj.time, traj.output[:, 0], lw=1.2, label=f"NNARX from {label} data")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("piston position (m)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    fig.suptitle("NNGPC on the rig with models trained on simulated data")
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def run(ctx: Context) -> Result:
    """The four steps of the module docstring (``quick``: 600 samples, 1 restart)."""
    rig = plants.make("pneumatic", **ctx["rig"])
    setup = greybox.SETUPS["pneumatic"]
    runs = greybox.record(rig, 4, 3.0, setup, noise=NOISE["pneumatic"], seed=ctx.seed)
    fit = greybox.fit("pneumatic", runs)
    corrected = dict(zip(fit.names, map(float, fit.estimate), strict=True))
    sources = {"nominal": {}, "corrected": corrected, "rig": dict(ctx["rig"])}
    rig_data = collect(plants.make("pneumatic", **ctx["rig"]), ctx["samples"],
                       seed=ctx.seed + 1)
    levels = study.LEVELS[:ctx["levels"]]
    reference = study.step_reference(levels)
    duration = len(levels) * study.HOLD_S
    responses, models = {}, {}
    for label, params in sources.items():
        data = collect(plants.make("pneumatic", **params), ctx["samples"], seed=ctx.seed)
        model = fit_nnarx(data, Lags(*ctx["lags"]), ctx["hidden"], restarts=ctx["restarts"],
                          seed=ctx.seed).model
        plant = plants.make("pneumatic", **ctx["rig"])
        traj = rollout(plant, NNGPC(model, plant.dt), reference, duration)
        responses[label] = traj
        models[label] = {"k_step_nrmse_on_rig": validate(model, rig_data)["k_step_nrmse"],
                         "tracking_rmse": float(rms(tracking_error(traj)[:, 0]))}
    plot_responses(responses, ctx.out / "closed_loop.png")
    metrics: dict[str, Any] = {"rig": dict(ctx["rig"]), "greybox": fit.table(ctx["rig"]),
                               "models": models}
    return Result(metrics, mode="physics")


def docs_tables(folder: Path) -> dict[str, str]:
    """``Experiment.tables``: the grey-box estimates (block ``greybox``) and the three
    models' scores (block ``models``), for docs/identification.md."""
    metrics = record(folder)["metrics"]
    estimates = markdown_table(["parameter", "nominal", "rig", "estimate (95 %)"], [
        [r["parameter"], f"{r['start']:.4g}", f"{r['truth']:.4g}",
         f"{r['estimate']:.4g} +/- {r['interval_95']:.2g}"]
        for r in metrics["greybox"]], "Grey-box fit of the rig (4 runs of 3 s).")
    scores = markdown_table(["NNARX trained on", "10-step NRMSE on rig data",
                             "NNGPC tracking RMSE on the rig"], [
        [label, f"{m['k_step_nrmse_on_rig']:.4f}", f"{m['tracking_rmse']:.4f} m"]
        for label, m in metrics["models"].items()], "The study's NNARX and NNGPC, seed 0.")
    return {"greybox": estimates, "models": scores}


EXPERIMENT = Experiment(
    name="greybox-nngpc",
    summary="NNGPC on a rig with NNARX models from nominal vs grey-box-corrected simulation",
    run=run,
    mode="physics",
    settings={"rig": RIG, "samples": study.SAMPLES, "hidden": study.HIDDEN,
              "lags": study.LAGS.as_tuple(), "restarts": study.RESTARTS,
              "levels": len(study.LEVELS)},
    quick={"samples": 600, "restarts": 1, "levels": 6},
    tables=docs_tables,
)
