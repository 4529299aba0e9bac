"""Cart-pole balance with LQR on MuJoCo's linearisation.

The pole starts tilted by 0.2 rad; the cart-pole's baseline LQR (discrete Riccati solution
on ``mujoco.mjd_transitionFD``, the plant's declared weights) balances it on the physics,
with encoder noise. Outputs: ``trajectory.npz``, ``response.png``, ``cartpole.mp4``.
"""

from __future__ import annotations

import numpy as np

from plantlab import plants
from plantlab.controllers import make_controller
from plantlab.experiments.framework import Context, Experiment, Result
from plantlab.plants.metrics import saturated_samples, stat_percentiles
from plantlab.plants.plotting import plot_response
from plantlab.plants.rollout import rollout
from plantlab.plants.video import write_video


def run(ctx: Context) -> Result:
    """Balance from the tilt; write the trajectory, the response and the video."""
    plant = plants.make("cartpole", noise_std=ctx["noise_std"], seed=ctx.seed)
    controller = make_controller("lqr", plant)
    x0 = np.array([0.0, ctx["tilt_rad"], 0.0, 0.0])
    traj = rollout(plant, controller, np.zeros(plant.ny), ctx["duration"], x0,
                   progress=ctx.progress, metadata={"experiment": "cartpole-lqr"})
    traj.save(ctx.out / "trajectory.npz")
    plot_response(traj, ctx.out / "response.png", title="cart-pole LQR balance (physics mode)")
    if ctx["video"]:
        write_video(plant, traj, ctx.out / "cartpole.mp4", fps=30, width=640, height=480,
                    progress=ctx.progress)
    angle = np.abs(traj.state[:, 1])
    settled = np.nonzero(angle > 0.01)[0]
    metrics = {
        "max_abs_pole_angle_rad": float(angle.max()),
        "final_abs_pole_angle_rad": float(angle[-1]),
        "settling_time_1pct_s": float(traj.time[settled[-1] + 1]) if settled.size
        and settled[-1] + 1 < len(traj) else 0.0,
        "max_cart_travel_m": float(np.abs(traj.state[:, 0]).max()),
        "max_abs_force_N": float(np.abs(traj.u_applied).max()),
        "saturated_samples": saturated_samples(traj),
        "closed_loop_poles_abs_max": float(np.abs(controller.closed_loop_poles).max()),
        "solve_ms_median": stat_percentiles(traj, "solve_ms")["median"],
    }
    return Result(metrics)


EXPERIMENT = Experiment(
    name="cartpole-lqr",
    summary="cart-pole balanced by LQR on MuJoCo's linearisation, with video",
    run=run,
    mode="physics",
    settings={"duration": 6.0, "tilt_rad": 0.2, "noise_std": (1e-4, 1e-4, 1e-3, 1e-3),
              "video": True},
    quick={"duration": 2.0},
)
