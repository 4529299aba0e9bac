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
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from plantlab import plants
from plantlab.controllers.adp.discrete import ADPResult, plant_step, q_learning
from plantlab.controllers.linear import LQR
from plantlab.experiments.framework import Context, Experiment, Result
from plantlab.experiments.tables import markdown_table, record
from plantlab.plants.figures import plt, save_figure
from plantlab.plants.rollout import rollout
from plantlab.plants.trajectory import Trajectory
from plantlab.studies.adp import MUJOCO_CASES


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


def run(ctx: Context) -> Result:
    """Both plants: learn, compare, simulate, plot."""
    metrics = {}
    for name in MUJOCO_CASES:
        metrics[name], data = run_case(name, ctx["iterations"], ctx.seed)
        plot(name, data, ctx.out / f"{name}_q_learning.png")
    return Result(metrics, {"method": "Q-learning (Bradtke, Ydstie & Barto 1994) as in SPEC §4"})


def docs_tables(folder: Path) -> dict[str, str]:
    """``Experiment.tables``: docs/adp.md's MuJoCo table (block ``results``): per plant the
    samples, K's error against the LQR of ``mjd_transitionFD`` and the closed-loop costs."""
    rows = [[name, m["samples"], f"{m['k0_rel_err']:.3g}", f"{m['k_rel_err']:.2g}",
             f"{m['cost_learned']:.8g} / {m['cost_lqr_fd']:.8g}"]
            for name, m in record(folder)["metrics"].items()]
    return {"results": markdown_table(
        ["plant", "samples", "rel. error of K0", "rel. error of K", "closed-loop cost learned "
         "/ LQR"], rows, "Q-learning on MuJoCo data against the LQR of the linearisation.")}


EXPERIMENT = Experiment(
    tables=docs_tables,
    name="adp-mujoco",
    summary="model-free Q-learning of the cart-pole and helicopter LQR gains from physics data",
    run=run,
    mode="physics",
    settings={"iterations": 10},
    quick={"iterations": 4},
)
