"""Cart-pole balance with LQR on MuJoCo's linearisation (the interim ``plantlab demo``).

The pole starts tilted by ``tilt`` rad; the LQR of ``controllers.linear.LQR.from_plant``
(discrete Riccati solution on ``mujoco.mjd_transitionFD``) balances it on the physics.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from plantlab.controllers import make_controller
from plantlab.plants.plotting import plot_response
from plantlab.plants.rollout import rollout
from plantlab.plants.trajectory import write_json
from plantlab.plants.video import write_video

from plantlab import plants


def run(out: Path, quick: bool = False, seed: int = 0, video: bool = True) -> dict[str, Any]:
    """Balance from a 0.2 rad tilt for 6 s (2 s with ``quick``); write outputs into ``out``."""
    plant = plants.make("cartpole", noise_std=(1e-4, 1e-4, 1e-3, 1e-3), seed=seed)
    controller = make_controller("lqr", plant)
    duration = 2.0 if quick else 6.0
    x0 = np.array([0.0, 0.2, 0.0, 0.0])
    traj = rollout(plant, controller, np.zeros(plant.ny), duration, x0, progress=not quick,
                   metadata={"experiment": "cartpole-lqr", "seed": seed})
    traj.save(out / "trajectory.npz")
    plot_response(traj, out / "response.png", title="cart-pole LQR balance (physics mode)")
    if video:
        write_video(plant, traj, out / "cartpole.mp4", fps=30, width=640, height=480,
                    progress=not quick)
    angle = np.abs(traj.state[:, 1])
    settled = np.nonzero(angle > 0.01)[0]
    metrics = {
        "max_abs_pole_angle_rad": float(angle.max()),
        "final_abs_pole_angle_rad": float(angle[-1]),
        "settling_time_1pct_s": float(traj.time[settled[-1] + 1]) if settled.size
        and settled[-1] + 1 < len(traj) else 0.0,
        "max_cart_travel_m": float(np.abs(traj.state[:, 0]).max()),
        "max_abs_force_N": float(np.abs(traj.u_applied).max()),
        "saturated_samples": int(traj.saturated.any(axis=1).sum()),
        "closed_loop_poles_abs_max": float(np.abs(controller.closed_loop_poles).max()),
        "solve_ms_median": float(np.median(traj.stats["solve_ms"])),
    }
    result = {"experiment": "cartpole-lqr", "mode": "physics", "metrics": metrics,
              "paper": {}, "metadata": traj.metadata}
    write_json(out / "metrics.json", result)
    return result
