"""A learning controller against the studies' own: SAC (stable-baselines3) on two tasks.

1. **Pneumatic servo, set-point steps** (:func:`plantlab.studies.tasks.task` of the
   pneumatic plant: the study's Fig. 3 steps at 0.1 s, reward minus the NNGPC criterion):
   SAC sees the regressor NNGPC's NNARX(4, 4, 1) model sees (the last 4 positions and
   references, the last 4 valve commands), against NNGPC on a model identified as in the
   pneumatic study.
2. **Cart-pole regulation** (the robust-MPC study's cart-pole: random states in half the
   state box, |F| <= 60 N, reward minus the MPC stage cost): SAC sees the state, against
   the discrete LQR designed for that same cost.

Both agents train with an evaluation-count budget (environment steps; one torch thread by
default, so that a seed gives the same agent on any machine), then every
controller, the trained policies included (:class:`plantlab.controllers.policy
.PolicyController`), runs through the same :func:`plantlab.plants.rollout.rollout` on the
same scenarios: the step schedule for the servo, ``eval_runs`` initial states drawn from
the task for the cart-pole. Metrics: tracking RMSE (and its spread and CVaR over the
cart-pole runs), overshoot, input effort, constraint violations, the task's cost, solve
time; figures, learning curves and an MP4 of each policy. Needs ``pip install -e ".[rl]"``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from plantlab import plants
from plantlab.controllers.nngpc import NNGPC
from plantlab.controllers.policy import ObservationHistory, PolicyController
from plantlab.controllers.registry import make_controller
from plantlab.envs.gym_env import PlantEnv
from plantlab.envs.wrappers import HistoryObservation
from plantlab.experiments.framework import Context, Experiment, ExperimentError, Result
from plantlab.experiments.tables import markdown_table, record
from plantlab.identification.pipeline import identify
from plantlab.plants.figures import plt, save_figure
from plantlab.plants.metrics import rms, run_set_summary, stat_percentiles
from plantlab.plants.progress import progress as progress_bar
from plantlab.plants.registry import plant_class
from plantlab.plants.rollout import rollout
from plantlab.plants.trajectory import Trajectory
from plantlab.plants.video import write_video
from plantlab.studies import pneumatic_servo
from plantlab.studies.tasks import Task, cost_function, task

HISTORY = {"pneumatic": (4, 4), "cartpole": (1, 0)}
"""Observations and actions each agent sees: NNARX(4, 4, 1)'s regressor for the servo (it
measures only the position), the state for the cart-pole."""
DONE_ON_VIOLATION = {"pneumatic": False, "cartpole": True}
"""Training episodes of the cart-pole end when the state leaves the box (charged the
task's failure cost for the samples left), as a fallen pole teaches nothing more; the
evaluation runs never stop early."""


def _sb3() -> Any:
    try:
        import stable_baselines3
    except ImportError as exc:
        raise ExperimentError('rl-vs-classic needs stable-baselines3: pip install -e ".[rl]"'
                              ) from exc
    return stable_baselines3


def make_env(plant: str) -> Any:
    """The training environment: the plant's task with the agent's history."""
    from stable_baselines3.common.monitor import Monitor

    observations, actions = HISTORY[plant]
    env = PlantEnv(plant, done_on_violation=DONE_ON_VIOLATION[plant])
    return Monitor(HistoryObservation(env, observations, actions))


def train(plant: str, steps: int, seed: int, net: int, learning_starts: int, show: bool
          ) -> tuple[Any, dict[str, Any]]:
    """SAC on ``plant``'s task for ``steps`` environment steps; the model and its learning
    curve (episode returns against steps) and wall time."""
    sb3 = _sb3()
    from stable_baselines3.common.callbacks import BaseCallback

    env = make_env(plant)
    bar = progress_bar(total=steps, enabled=show, desc=f"SAC {plant}", unit="step")

    class Progress(BaseCallback):
        def _on_step(self) -> bool:
            bar.update(1)
            return True

    model = sb3.SAC("MlpPolicy", env, seed=seed, learning_starts=learning_starts,
                    policy_kwargs={"net_arch": [net, net]}, verbose=0, device="cpu")
    start = time.perf_counter()
    model.learn(total_timesteps=steps, callback=Progress())
    bar.close()
    returns = env.get_episode_rewards()
    lengths = np.cumsum(env.get_episode_lengths()).tolist()
    return model, {"steps": steps, "episodes": len(returns), "episode_returns": returns,
                   "episode_end_steps": lengths, "train_s": time.perf_counter() - start}


def policy_controller(model: Any, plant: str, tracking: bool, size: int, nu: int
                      ) -> PolicyController:
    """The trained policy (deterministic) as a controller with its history."""
    observations, actions = HISTORY[plant]
    history = ObservationHistory(size, nu, observations, actions)
    return PolicyController(lambda obs: model.predict(obs, deterministic=True)[0], tracking,
                            history, name="sac")


def task_cost(traj: Trajectory, the_task: Task, plant: Any) -> float:
    """The task's cost of a run (minus the episode return the environment would give)."""
    cost = cost_function(the_task, plant)
    e = traj.output - traj.reference
    u = traj.u_applied
    du = np.diff(np.vstack([np.zeros((1, u.shape[1])), u]), axis=0)
    return float(sum(cost(e[k], u[k], du[k]) for k in range(len(traj))))


def _summary(runs: list[Trajectory], the_task: Task, plant: Any) -> dict[str, Any]:
    out = run_set_summary(runs)
    out["task_cost"] = {"mean": float(np.mean([task_cost(t, the_task, plant) for t in runs])),
                        "per_run": [task_cost(t, the_task, plant) for t in runs]}
    out["input_rms"] = float(np.sqrt(np.mean(np.concatenate([t.u_applied for t in runs])
                                             ** 2)))
    out["solve_ms"] = stat_percentiles(runs, "solve_ms")
    return out


# ----------------------------------------------------------------------------- servo
def pneumatic(ctx: Context) -> tuple[dict[str, Any], dict[str, Trajectory], Any]:
    the_task = task(plant_class("pneumatic"))
    plant = plants.make("pneumatic", **the_task.plant_options)
    ident = identify("pneumatic", ctx.out / "identification", samples=ctx["samples"],
                     hidden=pneumatic_servo.HIDDEN, lags=pneumatic_servo.LAGS,
                     restarts=ctx["restarts"], seed=ctx.seed, progress=ctx.progress)
    model, curve = train("pneumatic", ctx["pneumatic_steps"], ctx.seed, ctx["net"],
                         ctx["learning_starts"], ctx.progress)
    controllers = {"nngpc": NNGPC(ident.model, plant.dt),
                   "sac": policy_controller(model, "pneumatic", True, 2, 1)}
    runs = {name: rollout(plant, ctrl, the_task.reference, the_task.duration,
                          constraints=the_task.constraints)
            for name, ctrl in controllers.items()}
    levels, hold = pneumatic_servo.LEVELS, pneumatic_servo.HOLD_S
    metrics: dict[str, Any] = {"task": the_task.description, "learning": curve,
                               "identification_simulation_nrmse":
                                   ident.metrics["simulation_nrmse"]}
    for name, traj in runs.items():
        overshoot = pneumatic_servo.step_overshoots(traj, levels, hold)
        metrics[name] = {**_summary([traj], the_task, plant),
                         "tracking_rmse_m": float(rms(traj.output - traj.reference)[0]),
                         "max_overshoot_pct": max(overshoot),
                         "overshoot_pct_per_step": overshoot}
    return metrics, runs, (model, plant)


# ------------------------------------------------------------------------- cart-pole
def cartpole(ctx: Context) -> tuple[dict[str, Any], dict[str, list[Trajectory]], Any]:
    the_task = task(plant_class("cartpole"))
    plant = plants.make("cartpole", **the_task.plant_options)
    q, r = the_task.weights(plant)[:2]
    model, curve = train("cartpole", ctx["cartpole_steps"], ctx.seed, ctx["net"],
                         ctx["learning_starts"], ctx.progress)
    controllers = {"lqr": make_controller("lqr", plant, q=np.diag(q), r=np.diag(r)),
                   "sac": policy_controller(model, "cartpole", False, 4, 1)}
    rng = np.random.default_rng(ctx.seed + 1)
    episode = PlantEnv("cartpole").episode
    x0s = [episode.initial_state(rng) for _ in range(ctx["eval_runs"])]
    runs = {name: [rollout(plant, ctrl, None, the_task.duration, x0,
                           constraints=the_task.constraints) for x0 in x0s]
            for name, ctrl in controllers.items()}
    metrics: dict[str, Any] = {"task": the_task.description, "learning": curve,
                               "initial_states": [x.tolist() for x in x0s]}
    for name, trajs in runs.items():
        peak = [float(np.abs(t.state[:, 1]).max()) for t in trajs]
        final = [float(np.linalg.norm(t.final_state)) for t in trajs]
        metrics[name] = {**_summary(trajs, the_task, plant), "peak_tilt_rad": max(peak),
                         "final_state_norm_max": max(final)}
    return metrics, runs, (model, plant)


# --------------------------------------------------------------------------- figures
def _plot(servo: dict[str, Trajectory], cart: dict[str, list[Trajectory]],
          curves: dict[str, dict[str, Any]], path: Path) -> Path:
    fig, axes = plt.subplots(2, 3, figsize=(15, 7))
    for name, traj in servo.items():
        axes[0, 0].plot(traj.time, traj.output[:, 0], lw=1.1, label=name)
        axes[1, 0].step(traj.time, traj.u_applied[:, 0], where="post", lw=0.8, label=name)
    first = next(iter(servo.values()))
    axes[0, 0].plot(first.time, first.reference[:, 0], "k--", lw=0.9, label="reference")
    axes[0, 0].set_ylabel("piston position (m)")
    axes[1, 0].set_ylabel("valve command (V)")
    axes[0, 0].set_title("pneumatic servo: the study's steps", fontsize=9)
    for name, trajs in cart.items():
        traj = trajs[0]
        axes[0, 1].plot(traj.time, traj.state[:, 1], lw=1.1, label=name)
        axes[1, 1].plot(traj.time, traj.state[:, 0], lw=1.1, label=name)
    for sign in (-1, 1):
        axes[0, 1].axhline(0.5 * sign, color="r", ls=":", lw=0.8)
        axes[1, 1].axhline(1.0 * sign, color="r", ls=":", lw=0.8)
    axes[0, 1].set_ylabel("pole angle (rad)")
    axes[1, 1].set_ylabel("cart position (m)")
    axes[0, 1].set_title("cart-pole: first evaluation state (constraints dotted)",
                         fontsize=9)
    for row, (name, curve) in enumerate(curves.items()):
        ax = axes[row, 2]
        if curve["episode_returns"]:
            ax.plot(curve["episode_end_steps"], curve["episode_returns"], ".-", lw=0.8)
        ax.set_title(f"SAC learning curve: {name}", fontsize=9)
        ax.set_ylabel("episode return")
        ax.set_xlabel("environment steps")
    for ax in axes[:, :2].ravel():
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path, dpi=100)


def run(ctx: Context) -> Result:
    """Train, evaluate, compare (module docstring)."""
    _sb3()
    import torch

    for key in ("pneumatic_steps", "cartpole_steps", "eval_runs", "net", "samples",
                "restarts", "torch_threads"):
        if int(ctx[key]) < 1:
            raise ExperimentError(f"rl-vs-classic: {key} must be >= 1, got {ctx[key]}")
    torch.set_num_threads(int(ctx["torch_threads"]))  # the same numbers on every machine
    servo_metrics, servo_runs, (servo_model, servo_plant) = pneumatic(ctx)
    cart_metrics, cart_runs, (cart_model, cart_plant) = cartpole(ctx)
    _plot(servo_runs, cart_runs, {"pneumatic": servo_metrics["learning"],
                                  "cartpole": cart_metrics["learning"]},
          ctx.out / "rl_vs_classic.png")
    servo_model.save(ctx.out / "sac_pneumatic.zip")
    cart_model.save(ctx.out / "sac_cartpole.zip")
    if ctx["video"]:
        write_video(cart_plant, cart_runs["sac"][0], ctx.out / "sac_cartpole.mp4", width=480,
                    height=360, progress=ctx.progress)
        write_video(servo_plant, servo_runs["sac"], ctx.out / "sac_pneumatic.mp4", width=360,
                    height=480, progress=ctx.progress)
    return Result({"pneumatic": servo_metrics, "cartpole": cart_metrics},
                  {"note": "no document reports an RL agent; the classical controllers are "
                           "the studies' (NNGPC) and the LQR of the robust-MPC study's cost"})


def docs_tables(folder: Path) -> dict[str, str]:
    """``Experiment.tables``: docs/environments.md's comparison (block ``results``)."""
    m = record(folder)["metrics"]
    rows = []
    for task_name, label, unit, names in (("pneumatic", "pneumatic steps", "V",
                                           ("nngpc", "sac")),
                                          ("cartpole", "cart-pole", "N", ("lqr", "sac"))):
        for name in names:
            run = m[task_name][name]
            costs = run["task_cost"]["per_run"]
            rmse = run["rmse"]
            several = len(costs) > 1
            rows.append([
                label, name.upper(),
                f"{run['task_cost']['mean']:.1f}" + (f" (median {np.median(costs):.0f})"
                                                      if several else ""),
                (f"{rmse['mean']:.3g} (median {rmse['median']:.2g}; CVaR {rmse['cvar']:.3g})"
                 if several else f"{run['tracking_rmse_m']:.4f} m"),
                f"{run['failures']} / {run['runs']}",
                run["constraint_violation_steps"]["total"],
                f"{run['input_rms']:.3g} {unit}",
                f"{run['max_overshoot_pct']:.3g} %" if "max_overshoot_pct" in run else "-"])
    return {"results": markdown_table(
        ["task", "controller", "task cost (mean)", "RMSE of y - r", "failures (runs)",
         "violation samples", "input RMS", "max overshoot"], rows,
        "The same scenarios for every controller; cart-pole over the evaluation states.")}


EXPERIMENT = Experiment(
    name="rl-vs-classic",
    summary="SAC (stable-baselines3) against NNGPC on the pneumatic steps and LQR on the "
            "cart-pole regulation, on the same scenarios (needs the rl extra)",
    run=run,
    mode="physics",
    settings={"pneumatic_steps": 30000, "cartpole_steps": 40000, "learning_starts": 1000,
              "net": 64, "eval_runs": 20, "samples": pneumatic_servo.SAMPLES,
              "restarts": pneumatic_servo.RESTARTS, "torch_threads": 1, "video": True},
    quick={"pneumatic_steps": 200, "cartpole_steps": 200, "learning_starts": 100,
           "eval_runs": 2, "samples": 400, "restarts": 1, "video": False},
    tables=docs_tables,
)
