"""Pneumatic servo study end to end (SPEC §1): identify an NNARX model, then NNGPC.

1. Collect training and validation data (3000 samples each at 0.1 s) from the MuJoCo
   pneumatic plant under a weak stabilising feedback with excitation bursts
   (:mod:`plantlab.identification.collect`); train NNARX(4,4,1) with 12 hidden units by
   Levenberg-Marquardt (5 restarts); validate (one-step, 10-step, simulation, residual
   tests); sweep the hidden-unit count (full run only).
2. Drive the MuJoCo plant with the NN generalised predictive controller (the study's
   tuning, BFGS + soft line search, input limits inside the optimisation) through steps
   of increasing amplitude up to nearly the full stroke (the study's Fig. 3); the same
   with the study's clipping and with the reference previewed.
3. Write ``metrics.json`` (ours beside the document's qualitative result), the figures
   (training data like Fig. 2, closed loop like Fig. 3, validation), ``trajectory.npz``,
   and ``pneumatic.mp4`` (NNGPC beside the plant's PID baseline, which also runs the steps).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from plantlab import plants
from plantlab.controllers.nngpc import NNGPC
from plantlab.controllers.registry import make_controller
from plantlab.experiments.framework import Context, Experiment, Result
from plantlab.identification.nnarx import Lags
from plantlab.identification.pipeline import identify
from plantlab.plants.figures import plt, save_figure
from plantlab.plants.metrics import rms, stat_percentiles, tracking_error
from plantlab.plants.rollout import rollout
from plantlab.plants.trajectory import Trajectory
from plantlab.plants.video import write_comparison
from plantlab.studies import pneumatic_servo as study


def _rmse(traj: Trajectory) -> float:
    """Root-mean-square position tracking error (m)."""
    return float(rms(tracking_error(traj)[:, 0]))


def plot_closed_loop(traj: Trajectory, path: Path) -> Path:
    """Reference, output and input (the study's Fig. 3), the tuning in the title."""
    fig, (ax_y, ax_u) = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True)
    ax_y.plot(traj.time, traj.reference[:, 0], "k--", lw=1.0, label="reference")
    ax_y.plot(traj.time, traj.output[:, 0], lw=1.4, label="piston position")
    ax_y.set_ylabel("position (m)")
    ax_y.legend(loc="upper left", fontsize=8)
    ax_u.step(traj.time, traj.u_applied[:, 0], where="post", lw=1.0)
    for lim in (-5, 5):
        ax_u.axhline(lim, ls=":", color="gray", lw=0.8)
    ax_u.set_ylabel("valve command u (V)")
    ax_u.set_xlabel("time (s)")
    for ax in (ax_y, ax_u):
        ax.grid(alpha=0.3)
    tuning = traj.metadata["controller"]
    fig.suptitle("NNGPC on the MuJoCo pneumatic servo ("
                 + ", ".join(f"{k}={tuning[k]:g}" for k in ("N1", "N2", "Nu", "rho")) + ")")
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def run(ctx: Context) -> Result:
    """Identify, then drive the plant (``quick``: 600 samples, 1 restart, fewer steps)."""
    ident = identify("pneumatic", ctx.out, samples=ctx["samples"], hidden=ctx["hidden"],
                     lags=Lags(*ctx["lags"]), restarts=ctx["restarts"], seed=ctx.seed,
                     sweep=ctx["sweep"], progress=ctx.progress)
    levels = study.LEVELS[:ctx["levels"]]
    plant = plants.make("pneumatic")
    controller = study.CostComparingNNGPC(ident.model, plant.dt)
    reference = study.step_reference(levels)
    duration = len(levels) * study.HOLD_S
    traj = rollout(plant, controller, reference, duration, progress=ctx.progress,
                   metadata={"experiment": "pneumatic-nngpc", "seed": ctx.seed})
    clipped = rollout(plant, NNGPC(ident.model, plant.dt, constraints="clip"), reference,
                      duration)
    previewed = rollout(plant, NNGPC(ident.model, plant.dt, preview=reference), reference,
                        duration)
    pid = rollout(plant, make_controller("baseline", plant, reference), reference, duration)
    traj.save(ctx.out / "trajectory.npz")
    plot_closed_loop(traj, ctx.out / "closed_loop.png")
    if ctx["video"]:
        write_comparison([(plant, traj), (plant, pid)], ctx.out / "pneumatic.mp4", fps=30,
                         width=400, height=480, labels=("NNGPC", "PID (the plant's baseline)"),
                         progress=ctx.progress)
    stats = traj.stats
    overshoots = study.step_overshoots(traj, levels, study.HOLD_S)
    cost_in, cost_clip = stats["cost_inside"], stats["cost_clip"]
    solve = stat_percentiles(traj, "solve_ms")
    metrics = {
        "one_step_nrmse": ident.metrics["one_step_nrmse"],
        "k_step_nrmse": ident.metrics["k_step_nrmse"],
        "simulation_nrmse": ident.metrics["simulation_nrmse"],
        "tracking_rmse": _rmse(traj),
        "max_overshoot_pct": max(overshoots),
        "overshoot_pct_per_step": overshoots,
        "u_min": float(traj.u_applied.min()),
        "u_max": float(traj.u_applied.max()),
        "u_commanded_max_abs": float(np.abs(traj.u_commanded).max()),
        "solve_ms_median": solve["median"],
        "solve_ms_p99": solve["p99"],
        "iterations_mean": float(np.mean(stats["iterations"])),
        "evaluations_mean": float(np.mean(stats["evaluations"])),
        "caps_hit": int(np.sum(stats["cap_hit"])),
        "limits": {
            "cost_inside_sum": float(cost_in.sum()),
            "cost_clip_sum": float(cost_clip.sum()),
            "samples_clip_costlier": int(np.sum(cost_clip > cost_in * (1 + 1e-9) + 1e-12)),
            "max_clip_excess": float(np.max(cost_clip - cost_in)),
            "clip_tracking_rmse": _rmse(clipped),
            "clip_max_overshoot_pct": max(study.step_overshoots(clipped, levels, study.HOLD_S)),
        },
        "pid": {  # the plant's baseline on the same steps (the video's right panel)
            "tracking_rmse": _rmse(pid),
            "max_overshoot_pct": max(study.step_overshoots(pid, levels, study.HOLD_S)),
        },
        "preview": {  # beyond the study: the reference known N2 samples ahead
            "tracking_rmse": _rmse(previewed),
            "max_overshoot_pct": max(study.step_overshoots(previewed, levels, study.HOLD_S)),
        },
        "identification": ident.metrics,
        "controller": controller.describe(),
    }
    return Result(metrics, study.PAPER)


EXPERIMENT = Experiment(
    name="pneumatic-nngpc",
    summary="the pneumatic servo study end to end: identify NNARX(4,4,1), drive it by NNGPC",
    run=run,
    mode="physics",
    settings={"samples": study.SAMPLES, "hidden": study.HIDDEN,
              "lags": study.LAGS.as_tuple(), "restarts": study.RESTARTS, "sweep": study.SWEEP,
              "levels": len(study.LEVELS), "video": True},
    quick={"samples": 600, "restarts": 1, "sweep": (), "levels": 6},
)
