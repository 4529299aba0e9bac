"""Model-free Q-learning of balancing/hover LQR gains from MuJoCo physics data (SPEC §4).

For the cart-pole upright and the hovering helicopter: Q-learning (action-dependent HDP,
Bradtke's policy-iteration scheme, batch least squares on a quadratic basis of
``z = [x; u]``) learns the discrete LQR gain from transitions sampled on the physics
(``step(x, u)``: set the MuJoCo state, hold ``u`` for one sample, read the next state),
with probing noise. Only the initial gain uses a model: the LQR of a deliberately wrong one
(cart-pole: pole 3 kg, cart 6 kg; helicopter: mass 2.6 kg, roll/pitch inertias 0.06/0.035),
since Bradtke's scheme needs a stabilising ``K0``. The learned gain is compared with the LQR
of ``mujoco.mjd_transitionFD``'s linearisation (same Q, R), and both run in closed loop on
the physics from the same initial state; the cost ``sum x'Qx + u'Ru`` is reported.

Model-free HDP (issue #16, ``studies.adp.CARTPOLE_HDP``) on the cart-pole's pole
``[theta, theta']``: the critic fitted by RLS to measured physics transitions, only the
reduced model's input column ``g`` used (by the actor), trained on a box larger than the
LQR's good range, against the LQR of ``mjd_transitionFD``'s linearisation and today's
model-based HDP (:func:`hdp_actor_critic` on the reduced rigid-body model), all three in
closed loop on the physics; ``cartpole_hdp.png``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from plantlab import plants
from plantlab.controllers.adp.discrete import ADPResult, gain_controller, plant_step, q_learning
from plantlab.controllers.adp.nonlinear import (
    hdp_actor_critic,
    hdp_model_free,
    odd_polynomial_basis,
    policy_controller,
    polynomial_basis,
)
from plantlab.controllers.base import Controller
from plantlab.controllers.linear import LQR
from plantlab.experiments.framework import Context, Experiment, Result
from plantlab.experiments.tables import markdown_table, record
from plantlab.plants.cartpole import CartPole, pendulum_model
from plantlab.plants.figures import plt, save_figure
from plantlab.plants.metrics import columns
from plantlab.plants.nominal import output_positions
from plantlab.plants.rollout import rollout
from plantlab.plants.trajectory import Trajectory
from plantlab.studies.adp import CARTPOLE_HDP, MUJOCO_CASES, POLE_STATES, pole_lqr, pole_step
from plantlab.studies.pendulum_enmpc import STAGE_Q, STAGE_R, physics_plant
from plantlab.studies.pendulum_enmpc import cost as pendulum_cost

HDP_LABELS = {"lqr": "LQR (mjd_transitionFD)", "model_based_hdp": "model-based HDP",
              "model_free_hdp": "model-free HDP"}


def cost(traj: Trajectory, q: np.ndarray, r: np.ndarray) -> float:
    """``sum_k x_k'Q x_k + u_k'R u_k`` over the run (the discrete LQR criterion)."""
    x, u = traj.state, traj.u_applied
    return float(np.einsum("ki,ij,kj->", x, q, x) + np.einsum("ki,ij,kj->", u, r, u))


def learned_gains(result: ADPResult, n: int) -> np.ndarray:
    """``K_j = H_uu^-1 H_ux`` of every iterate."""
    return np.array([np.linalg.solve(h[n:, n:], h[n:, :n]) for h in result.history.iterates])


def run_case(name: str, iterations: int, seed: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """Learn, compare and simulate one plant; return metrics and plotting data."""
    case = MUJOCO_CASES[name]
    plant = plants.make(name)
    weights = plant.controller_defaults["lqr"]
    q, r = np.diag(weights["q"]), np.diag(weights["r"])
    zero_x, zero_u = np.zeros(plant.nx), np.zeros(plant.nu)
    reference = LQR.from_plant(plant, q=q, r=r, x_eq=zero_x, u_eq=zero_u)
    k0 = LQR.from_plant(plants.make(name, **case["rough"]), q=q, r=r, x_eq=zero_x,
                        u_eq=zero_u).k
    result = q_learning(plant_step(plant), plant.nx, plant.nu, q, r, k0=k0, scheme="policy",
                        probing=case["probing"], x_scale=case["x_scale"], seed=seed,
                        max_iter=iterations, tol=1e-12)
    gains = learned_gains(result, plant.nx)
    rel = np.linalg.norm(gains - reference.k, axis=(1, 2)) / np.linalg.norm(reference.k)
    x0 = plant.default_scenario().x0
    runs = {label: rollout(plant, controller, None, case["duration"], x0)
            for label, controller in (("learned", result.controller()),
                                      ("lqr_fd", reference))}
    metrics = {
        "k_rel_err": float(rel[-1]),
        "k0_rel_err": float(np.linalg.norm(k0 - reference.k) / np.linalg.norm(reference.k)),
        "iterations": result.iterations,
        "samples": result.samples,
        "cost_learned": cost(runs["learned"], q, r),
        "cost_lqr_fd": cost(runs["lqr_fd"], q, r),
        "K_learned": result.k.tolist(),
        "K_lqr_fd": reference.k.tolist(),
        "x0": list(map(float, x0)),
    }
    metrics["cost_ratio"] = metrics["cost_learned"] / metrics["cost_lqr_fd"]
    return metrics, {"rel": rel, "runs": runs}


def plot(name: str, data: dict[str, Any], path: Path) -> Path:
    fig, (ax_k, ax_x) = plt.subplots(1, 2, figsize=(11, 3.8))
    ax_k.semilogy(np.arange(1, data["rel"].size + 1), data["rel"], "o-")
    ax_k.set_xlabel("policy iteration")
    ax_k.set_ylabel("||K_j - K_lqr|| / ||K_lqr||")
    for label, traj in data["runs"].items():
        ax_x.plot(traj.time, traj.state, lw=1.0, ls="-" if label == "learned" else "--")
    ax_x.set_xlabel("time (s)")
    ax_x.set_ylabel("state (solid: learned K, dashed: LQR of mjd_transitionFD)")
    for ax in (ax_k, ax_x):
        ax.grid(alpha=0.3)
    fig.suptitle(f"{name}: model-free Q-learning on MuJoCo physics data")
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    return path


def pole_controllers(plant: CartPole, iterations: int, seed: int
                     ) -> tuple[dict[str, Controller], dict[str, Any]]:
    """The three pole controllers of the HDP case (:data:`HDP_LABELS`) and the learning
    metrics: the model-free HDP, the model-based HDP and the LQR, same cost and sample."""
    case, dt = CARTPOLE_HDP, plant.dt
    model = pendulum_model(plant.params, printed=False)
    critic = polynomial_basis(2, case["critic_degree"])
    free = hdp_model_free(pole_step(plant), model.g, STAGE_Q, STAGE_R, critic,
                          odd_polynomial_basis(2, case["actor_degree"]), case["region"], dt,
                          iterations=iterations, seed=seed)
    based = hdp_actor_critic(model, STAGE_Q, STAGE_R, critic, case["region"], dt=dt,
                             iterations=iterations, samples=case["model_based_samples"],
                             seed=seed)
    lqr = pole_lqr(plant, STAGE_Q, STAGE_R)
    outputs = plant.output_signal.names
    k_full = np.zeros((plant.nu, plant.ny))  # the pole gains, zero on the cart's outputs
    k_full[:, output_positions(POLE_STATES, outputs)] = lqr.k
    controllers = {
        "lqr": gain_controller(k_full),
        "model_based_hdp": policy_controller(based, outputs),
        "model_free_hdp": policy_controller(free, outputs, POLE_STATES),
    }
    iterates = np.array(free.history.iterates[-50:])
    jitter = np.linalg.norm(np.diff(iterates, axis=0), axis=1).max() / np.linalg.norm(free.weights)
    quadratic = critic.exponents.sum(axis=1) == 2
    return controllers, {
        "model_free_updates": len(free.history), "model_free_converged": free.converged,
        "model_free_transitions": free.samples,
        "model_free_last_50_max_rel_step": float(jitter),
        "model_based_updates": len(based.history),
        "quadratic_weights": {"lqr": [lqr.p[0, 0], 2 * lqr.p[0, 1], lqr.p[1, 1]],
                              "model_based_hdp": based.weights[quadratic].tolist(),
                              "model_free_hdp": free.weights[quadratic].tolist()},
    }


def pole_run(plant: CartPole, controller: Controller, start: tuple[float, float]
             ) -> tuple[Trajectory, float | None]:
    """One physics run from pole state ``start`` (cart at rest); its cost (the pendulum
    study's ``J``, ``dt sum x'Qx + u'Ru`` on the pole), ``None`` if it fell or did not
    settle."""
    case = CARTPOLE_HDP
    x0 = np.zeros(plant.nx)
    x0[output_positions(POLE_STATES, plant.state_signal.names)] = start
    traj = rollout(plant, controller, None, case["duration"], x0)
    angle = columns(traj, POLE_STATES[:1])[:, 0]
    balanced = np.abs(angle).max() < case["fall_angle"] and abs(angle[-1]) < 1e-2
    return traj, pendulum_cost(traj) if balanced else None


def tilts(step: float) -> list[float]:
    """Initial tilts ``step, 2 step, ...`` up to ``CARTPOLE_HDP["largest_tilt"]`` (rad)."""
    count = int(round(CARTPOLE_HDP["largest_tilt"] / step))
    return [round(step * k, 10) for k in range(1, count + 1)]


def hdp_case(iterations: int, tilt_step: float, seed: int
             ) -> tuple[dict[str, Any], dict[str, Any]]:
    """Learn the three pole controllers, run them from every start and tilt; metrics and
    plotting data."""
    plant, grid = physics_plant(), tilts(tilt_step)
    controllers, metrics = pole_controllers(plant, iterations, seed)
    costs, runs = {}, {}
    for name, controller in controllers.items():
        outcomes = [pole_run(plant, controller, start) for start in CARTPOLE_HDP["starts"]]
        costs[name] = [cost for _, cost in outcomes]
        runs[name] = outcomes[CARTPOLE_HDP["starts"].index((1.0, 0.0))][0]
    tilt_costs = {name: [pole_run(plant, controller, (tilt, 0.0))[1]
                         for tilt in grid]
                  for name, controller in controllers.items()}
    metrics.update({
        "starts": [list(start) for start in CARTPOLE_HDP["starts"]],
        "costs": costs,
        "tilts": grid,
        "tilt_costs": tilt_costs,
        "largest_tilt_balanced": {name: largest_balanced(grid, c)
                                  for name, c in tilt_costs.items()},
    })
    return metrics, {"runs": runs, "tilts": grid, "tilt_costs": tilt_costs}


def largest_balanced(grid: list[float], costs: list[float | None]) -> float:
    """The largest tilt of ``grid`` up to which every tilt was balanced (cost not None)."""
    fails = [k for k, cost in enumerate(costs) if cost is None]
    return float(grid[fails[0] - 1]) if fails and fails[0] > 0 else (
        0.0 if fails else float(grid[-1]))


def plot_hdp(data: dict[str, Any], path: Path) -> Path:
    """Closed-loop cost by initial tilt (gaps: fell), and the pole angle from 1 rad."""
    fig, (ax_c, ax_x) = plt.subplots(1, 2, figsize=(11, 3.8))
    grid = data["tilts"]
    for name, costs in data["tilt_costs"].items():
        values = np.array([np.nan if c is None else c for c in costs])
        ax_c.semilogy(grid, values, "o-", ms=3, label=f"{HDP_LABELS[name]}, balances up to "
                                                      f"{largest_balanced(grid, costs):g} rad")
        ax_x.plot(data["runs"][name].time, data["runs"][name].state[:, 1], label=HDP_LABELS[name])
    ax_c.axvspan(0, CARTPOLE_HDP["region"][0], color="0.9", label="training box")
    ax_c.set_xlabel("initial tilt (rad), at rest")
    ax_c.set_ylabel("closed-loop cost over 5 s (gaps: fell)")
    ax_x.set_xlabel("time (s)")
    ax_x.set_ylabel("pole angle (rad), from 1 rad")
    for ax in (ax_c, ax_x):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("cart-pole (MuJoCo physics): model-free HDP against LQR and model-based HDP")
    fig.tight_layout()
    return save_figure(fig, path, dpi=100)


def run(ctx: Context) -> Result:
    """Both plants: learn, compare, simulate, plot."""
    metrics = {}
    for name in MUJOCO_CASES:
        metrics[name], data = run_case(name, ctx["iterations"], ctx.seed)
        plot(name, data, ctx.out / f"{name}_q_learning.png")
    metrics["cartpole_hdp"], data = hdp_case(ctx["hdp_iterations"], ctx["hdp_tilt_step"],
                                             ctx.seed)
    plot_hdp(data, ctx.out / "cartpole_hdp.png")
    return Result(metrics, {"method": "Q-learning (Bradtke, Ydstie & Barto 1994) as in SPEC "
                                      "§4; model-free HDP (issue #16)"})


def docs_tables(folder: Path) -> dict[str, str]:
    """``Experiment.tables``: docs/adp.md's MuJoCo table (block ``results``): per plant the
    samples, K's error against the LQR of ``mjd_transitionFD`` and the closed-loop costs;
    and the model-free HDP case (block ``hdp``)."""
    metrics = record(folder)["metrics"]
    rows = [[name, m["samples"], f"{m['k0_rel_err']:.3g}", f"{m['k_rel_err']:.2g}",
             f"{m['cost_learned']:.8g} / {m['cost_lqr_fd']:.8g}"]
            for name, m in ((name, metrics[name]) for name in MUJOCO_CASES)]
    return {"results": markdown_table(
        ["plant", "samples", "rel. error of K0", "rel. error of K", "closed-loop cost learned "
         "/ LQR"], rows, "Q-learning on MuJoCo data against the LQR of the linearisation."),
        "hdp": hdp_table(metrics["cartpole_hdp"])}


def hdp_table(m: dict[str, Any]) -> str:
    """The HDP case's closed-loop costs per start, the largest tilt balanced and the
    quadratic part of each value."""
    def cell(cost: float | None, lqr: float | None) -> str:
        if cost is None:
            return "fell"
        return f"{cost:.4g}" if lqr is None else f"{cost:.4g} ({cost / lqr:.3f})"
    names = list(HDP_LABELS)
    rows = [[f"({start[0]:g}, {start[1]:g})", cell(m["costs"]["lqr"][k], None),
             *(cell(m["costs"][name][k], m["costs"]["lqr"][k]) for name in names[1:])]
            for k, start in enumerate(m["starts"])]
    rows.append(["largest tilt balanced (rad)",
                 *(f"{m['largest_tilt_balanced'][name]:g}" for name in names)])
    rows.append(["V's quadratic weights (theta^2, theta theta', theta'^2)",
                 *(", ".join(f"{w:.4g}" for w in m["quadratic_weights"][name])
                   for name in names)])
    return markdown_table(
        ["start (theta, theta')", *HDP_LABELS.values()], rows,
        f"Cost dt sum x'Qx + u'Ru over {CARTPOLE_HDP['duration']:g} s on the physics (ratio to "
        f"the LQR's); model-free HDP: {m['model_free_updates']} updates, "
        f"{m['model_free_transitions']} transitions; model-based HDP: "
        f"{m['model_based_updates']} updates.")


EXPERIMENT = Experiment(
    tables=docs_tables,
    name="adp-mujoco",
    summary="model-free Q-learning of the cart-pole and helicopter LQR gains from physics data; "
            "model-free HDP on the cart-pole's pole beyond the LQR's range",
    run=run,
    mode="physics",
    settings={"iterations": 10, "hdp_iterations": CARTPOLE_HDP["iterations"],
              "hdp_tilt_step": CARTPOLE_HDP["tilt_step"]},
    quick={"iterations": 4, "hdp_iterations": 100, "hdp_tilt_step": 0.1},
)
