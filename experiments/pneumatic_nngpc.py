"""Pneumatic servo study end to end (SPEC §1): identify an NNARX model, then NNGPC.

1. Collect training and validation data (3000 samples each at 0.1 s) from the MuJoCo
   pneumatic plant under a weak stabilising feedback with excitation bursts
   (:mod:`identification.collect`); train NNARX(4,4,1) with 12 hidden units by
   Levenberg-Marquardt (5 restarts); validate (one-step, 10-step, simulation, residual
   tests); sweep the hidden-unit count (full run only).
2. Drive the MuJoCo plant with the NN generalised predictive controller (N1 = 1, N2 = 10,
   Nu = 2, rho = 0.05, BFGS + soft line search, input limits inside the optimisation)
   through steps of increasing amplitude up to nearly the full stroke (the study's Fig. 3).
3. Write ``metrics.json`` (ours beside the document's qualitative result), the figures
   (training data like Fig. 2, closed loop like Fig. 3, validation), ``trajectory.npz``,
   and ``pneumatic.mp4``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from plantlab.controllers.nngpc import NNGPC  # noqa: E402
from plantlab.controllers.references import steps  # noqa: E402
from plantlab.experiments.identify import identify  # noqa: E402
from plantlab.identification.nnarx import Lags  # noqa: E402
from plantlab.plants.rollout import rollout  # noqa: E402
from plantlab.plants.trajectory import Trajectory, atomic_write, write_json  # noqa: E402
from plantlab.plants.video import write_video  # noqa: E402

from plantlab import plants  # noqa: E402

#: set-point levels (m): steps of 0.02, 0.05, 0.1, 0.2, 0.3 and 0.44 m, up and down
LEVELS = (0.0, 0.01, -0.01, 0.025, -0.025, 0.05, -0.05, 0.1, -0.1, 0.15, -0.15, 0.22, -0.22)
HOLD_S = 5.0

PAPER = {
    "figure": "Fig. 3: steps of increasing amplitude up to nearly the full stroke",
    "result": "smooth response, little or no overshoot, same behaviour for small and large "
              "steps, u within -5..5",
    "settings": {"N1": 1, "N2": 10, "Nu": 2, "rho": 0.05, "hidden": 12, "lags": [4, 4, 1],
                 "samples": 3000, "dt": 0.1},
}


class CostComparingNNGPC(NNGPC):
    """NNGPC that also solves each sample's problem the study's way (unconstrained, then
    clipped) and records both optimal costs, outside the timed solve."""

    def compute(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        u = super().compute(t, y, r)
        costs = self.mode_costs()
        self.stats.update(cost_inside=costs["inside"], cost_clip=costs["clip"])
        return u


def step_reference(levels: tuple[float, ...] = LEVELS, hold_s: float = HOLD_S):
    """Piecewise-constant reference through ``levels``, each held ``hold_s`` seconds."""
    return steps(np.arange(len(levels)) * hold_s, list(levels))


def step_overshoots(traj: Trajectory, levels: tuple[float, ...], hold_s: float) -> list[float]:
    """Overshoot (% of the step size) after each step of the reference."""
    n_hold = int(round(hold_s / traj.dt))
    y = traj.output[:, 0]
    out = []
    for i in range(1, len(levels)):
        size = levels[i] - levels[i - 1]
        window = y[i * n_hold : (i + 1) * n_hold]
        beyond = np.sign(size) * (window - levels[i])
        out.append(float(max(0.0, beyond.max()) / abs(size) * 100.0))
    return out


def _rmse(traj: Trajectory) -> float:
    """Root-mean-square position tracking error (m)."""
    return float(np.sqrt(np.mean((traj.output[:, 0] - traj.reference[:, 0]) ** 2)))


def plot_closed_loop(traj: Trajectory, path: Path) -> Path:
    """Reference, output and input (the study's Fig. 3)."""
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
    fig.suptitle("NNGPC on the MuJoCo pneumatic servo (N1=1, N2=10, Nu=2, rho=0.05)")
    fig.tight_layout()
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110))
    plt.close(fig)
    return path


def run(out: Path, quick: bool = False, seed: int = 0, video: bool = True) -> dict[str, Any]:
    """Run the study (``quick``: 600 samples, 1 restart, fewer steps, no sweep)."""
    samples = 600 if quick else 3000
    ident = identify("pneumatic", out, samples=samples, hidden=12, lags=Lags(4, 4, 1),
                     restarts=1 if quick else 5, seed=seed,
                     sweep=() if quick else (2, 4, 6, 8, 10, 12, 14, 16), progress=not quick)
    levels = LEVELS[:6] if quick else LEVELS
    plant = plants.make("pneumatic")
    controller = CostComparingNNGPC(ident.model, plant.dt)
    reference = step_reference(levels)
    duration = len(levels) * HOLD_S
    traj = rollout(plant, controller, reference, duration, progress=not quick,
                   metadata={"experiment": "pneumatic-nngpc", "seed": seed})
    clipped = rollout(plant, NNGPC(ident.model, plant.dt, constraints="clip"), reference,
                      duration)
    previewed = rollout(plant, NNGPC(ident.model, plant.dt, preview=reference), reference,
                        duration)
    traj.save(out / "trajectory.npz")
    plot_closed_loop(traj, out / "closed_loop.png")
    if video:
        write_video(plant, traj, out / "pneumatic.mp4", fps=30, width=480, height=480,
                    progress=not quick)
    stats = traj.stats
    overshoots = step_overshoots(traj, levels, HOLD_S)
    cost_in, cost_clip = stats["cost_inside"], stats["cost_clip"]
    metrics = {
        "one_step_nrmse": ident.metrics["one_step_nrmse"],
        "k_step_nrmse": ident.metrics["k_step_nrmse"],
        "simulation_nrmse": ident.metrics["simulation_nrmse"],
        "tracking_rmse": _rmse(traj),
        "max_overshoot_pct": max(overshoots),
        "overshoot_pct_per_step": overshoots,
        "u_min": float(traj.u_applied.min()),
        "u_max": float(traj.u_applied.max()),
        "solve_ms_median": float(np.median(stats["solve_ms"])),
        "solve_ms_p99": float(np.percentile(stats["solve_ms"], 99)),
        "iterations_mean": float(np.mean(stats["iterations"])),
        "evaluations_mean": float(np.mean(stats["evaluations"])),
        "caps_hit": int(np.sum(stats["cap_hit"])),
        "limits": {
            "cost_inside_sum": float(cost_in.sum()),
            "cost_clip_sum": float(cost_clip.sum()),
            "samples_clip_costlier": int(np.sum(cost_clip > cost_in * (1 + 1e-9) + 1e-12)),
            "max_clip_excess": float(np.max(cost_clip - cost_in)),
            "clip_tracking_rmse": _rmse(clipped),
            "clip_max_overshoot_pct": max(step_overshoots(clipped, levels, HOLD_S)),
        },
        "preview": {  # beyond the study: the reference known N2 samples ahead
            "tracking_rmse": _rmse(previewed),
            "max_overshoot_pct": max(step_overshoots(previewed, levels, HOLD_S)),
        },
        "identification": ident.metrics,
    }
    result = {"experiment": "pneumatic-nngpc", "mode": "physics", "metrics": metrics,
              "paper": PAPER, "controller": controller.describe()}
    write_json(out / "metrics.json", result)
    return result
