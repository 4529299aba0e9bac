"""Response plots (PNG) of outputs, references and inputs, like the studies' figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from plantlab.plants.figures import plt, save_figure
from plantlab.plants.trajectory import Trajectory


def plot_response(traj: Trajectory, path: str | Path, title: str | None = None) -> Path:
    """Plot each output with its reference, then the inputs (commanded and applied).

    Input limits are drawn dashed; saturated samples are marked. Written atomically.
    """
    meta = traj.metadata.get("plant", {})
    out_names = meta.get("outputs", [f"y{i}" for i in range(traj.output.shape[1])])
    in_names = meta.get("inputs", [f"u{i}" for i in range(traj.u_applied.shape[1])])
    ny, nu = len(out_names), len(in_names)
    ncol = 2 if ny > 4 else 1
    nrow = int(np.ceil(ny / ncol)) + 1
    fig = plt.figure(figsize=(7 * ncol, 1.9 * nrow + 0.6))
    grid = fig.add_gridspec(nrow, ncol)
    t = traj.time
    for i, name in enumerate(out_names):
        ax = fig.add_subplot(grid[i // ncol, i % ncol])
        ax.plot(t, traj.output[:, i], lw=1.4, label="output")
        ax.plot(t, traj.reference[:, i], "--", lw=1.1, color="k", label="reference")
        ax.set_ylabel(name, fontsize=8)
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(fontsize=7, loc="best")
    ax = fig.add_subplot(grid[nrow - 1, :])
    for j, name in enumerate(in_names):
        line, = ax.step(t, traj.u_applied[:, j], where="post", lw=1.2, label=f"{name} applied")
        if not np.array_equal(traj.u_applied[:, j], traj.u_commanded[:, j]):
            ax.step(t, traj.u_commanded[:, j], where="post", lw=0.8, ls=":",
                    color=line.get_color(), label=f"{name} commanded")
        sat = traj.saturated[:, j]
        if sat.any():
            ax.plot(t[sat], traj.u_applied[sat, j], "x", ms=3, color=line.get_color())
    for key in ("u_min", "u_max"):
        for j, lim in enumerate(meta.get(key, [])):
            span = np.ptp(traj.u_applied[:, j]) + abs(traj.u_applied[:, j]).max()
            if np.isfinite(lim) and abs(lim) < 2 * span + 1e-9:
                ax.axhline(lim, ls="--", lw=0.8, color="gray")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("input", fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best", ncol=min(nu, 3))
    controller = traj.metadata.get("controller", {}).get("controller", "")
    fig.suptitle(title or f"{meta.get('plant', '')}: {controller}")
    fig.tight_layout()
    path = Path(path)
    save_figure(fig, path, dpi=110)
    return path
