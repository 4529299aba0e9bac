"""ADP on the power plant (SPEC §4, Wang, Zhou & Wen 1993) against exact Riccati solutions.

- CT HDP / integral RL (Vrabie): one trajectory, states sampled every 0.1 s, an update of
  ``P`` every 1.5 s (15 segments of T = 0.1 s), 60 s as in the document, then run on until
  it converges; ``A`` is never used. Also the model-based CT-HDP iterate 39 from ``P0 = 0``
  against the document's printed "CARE" matrix.
- DT ADHDP (Q-learning, value-iteration scheme, model-free) at 0.01 s, 400 updates as in the
  document, with the per-step cost ``(x'Qx + u'Ru) dt`` so that its ``P`` approximates the
  continuous one; Q-learning (Bradtke's policy scheme) at 0.1 s to convergence.
- Kleinman's policy iteration; the H-infinity Q-learning game on the discrete F-16 model.
- Forward-in-time HDP against the backward Riccati recursion (the seeds' comparison): the
  value iteration's iterate ``j`` is the optimal cost-to-go with ``j`` steps left, checked
  against the finite-horizon LQ values solved in one stacked least-squares problem each.

References are scipy's ``solve_continuous_are`` / ``solve_discrete_are`` (the augmented DARE
for the game). Figures: the P entries P11, P13, P24, P44 over time like the document's
(``p_entries.png``) and ``hdp_vs_riccati.png``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg

from plantlab.controllers.adp.basis import IterateHistory, value_kernel
from plantlab.controllers.adp.continuous import (
    ct_hdp_model,
    integral_rl,
    kleinman,
    linear_simulator,
)
from plantlab.controllers.adp.discrete import linear_step, q_learning, value_iteration
from plantlab.controllers.adp.hinf import hinf_q_learning
from plantlab.experiments.framework import Context, Experiment, Result
from plantlab.experiments.tables import markdown_table, record
from plantlab.plants.figures import plt, save_figure
from plantlab.plants.integrators import zoh
from plantlab.studies.adp import (
    ADHDP,
    CT_HDP,
    DOCUMENT_CARE,
    DOCUMENT_CT_HDP,
    DOCUMENT_DT_ADHDP,
    F16_A,
    F16_B,
    F16_E,
    F16_GAMMA,
    POWER_PLANT_A,
    POWER_PLANT_B,
    X0,
    Q,
    R,
    care,
    game_riccati,
)

PLOTTED = ((0, 0), (0, 2), (1, 3), (3, 3))


def rel_err(p: np.ndarray, ref: np.ndarray) -> float:
    return float(np.linalg.norm(p - ref) / np.linalg.norm(ref))


def updates_to(history: IterateHistory, ref: np.ndarray, tol: float) -> int | None:
    """First update whose iterate is within ``tol`` relative error (None: never)."""
    below = np.flatnonzero(history.relative_errors(ref) < tol)
    return int(below[0]) + 1 if below.size else None


def ct_hdp(updates: int) -> Any:
    """Vrabie's integral RL on the power plant (SPEC setting), probing kicks between updates."""
    return integral_rl(linear_simulator(POWER_PLANT_A, POWER_PLANT_B), POWER_PLANT_B, Q, R, X0,
                       T=CT_HDP["T"], sample_dt=CT_HDP["sample_dt"],
                       segments_per_update=CT_HDP["segments_per_update"], updates=updates,
                       probing=0.5, seed=0)


def plot_p_entries(histories: dict[str, tuple[np.ndarray, IterateHistory]], p_star: np.ndarray,
                   path: Path) -> Path:
    fig, axes = plt.subplots(1, len(histories), figsize=(6 * len(histories), 4), squeeze=False)
    for ax, (label, (times, history)) in zip(axes[0], histories.items(), strict=True):
        stack = np.array(history.iterates)
        for i, j in PLOTTED:
            line, = ax.step(times, stack[:, i, j], where="post", label=f"P({i + 1},{j + 1})")
            ax.axhline(p_star[i, j], color=line.get_color(), ls=":", lw=0.8)
        ax.set_xlabel("time (s)")
        ax.set_title(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Convergence of the P matrix parameters (dotted: scipy CARE)")
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    return path


def finite_horizon_values(a: np.ndarray, b: np.ndarray, horizons: int) -> list[np.ndarray]:
    """The optimal cost-to-go kernels of the finite-horizon LQ problems with ``1..horizons``
    steps and no terminal cost, each from the stacked (batch) least-squares solution
    ``min_U sum x_k'Qx_k + u_k'Ru_k`` over ``x = Phi x0 + Gamma U`` (no recursion): the
    backward Riccati difference equation's ``P`` at ``horizons - j`` steps from the end."""
    n, m = b.shape
    values = []
    for steps in range(1, horizons + 1):
        phi = np.vstack([np.linalg.matrix_power(a, k) for k in range(steps)])
        gamma = np.zeros((steps * n, steps * m))
        for k in range(1, steps):
            for i in range(k):
                gamma[k * n:(k + 1) * n, i * m:(i + 1) * m] = \
                    np.linalg.matrix_power(a, k - 1 - i) @ b
        qbar, rbar = np.kron(np.eye(steps), Q), np.kron(np.eye(steps), R)
        cross = gamma.T @ qbar @ phi
        values.append(phi.T @ qbar @ phi
                      - cross.T @ np.linalg.solve(gamma.T @ qbar @ gamma + rbar, cross))
    return values


def plot_forward_backward(forward: IterateHistory, backward: list[np.ndarray], path: Path
                          ) -> Path:
    """HDP's iterates forward in iteration against the backward Riccati recursion's values
    against the time to go (the seeds' comparison)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    steps = np.arange(1, len(backward) + 1)
    stack = np.array(forward.iterates[:len(backward)])
    for i, j in PLOTTED:
        line, = ax.plot(steps, stack[:, i, j], lw=2.5, alpha=0.5,
                        label=f"HDP iterate j, P({i + 1},{j + 1})")
        ax.plot(steps, [p[i, j] for p in backward], "k:", lw=1.0)
    ax.set_xlabel("HDP iteration j  /  steps to go N - k of the backward recursion")
    ax.set_ylabel("P entry")
    ax.set_title("Forward-in-time HDP (colour) = backward Riccati recursion (dotted), 0.1 s")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, dpi=100)


def run(ctx: Context) -> Result:
    """Every method against its exact reference; ``p_entries.png``."""
    seed = ctx.seed
    p_star = care()
    ct60 = ct_hdp(CT_HDP["updates"])  # 40 updates x 1.5 s = 60 s
    ct_long = ct_hdp(ctx["ct_hdp_long_updates"])
    model39 = ct_hdp_model(POWER_PLANT_A, POWER_PLANT_B, Q, R, CT_HDP["T"], iterations=39)

    dt = ADHDP["dt"]
    ad, bd = zoh(POWER_PLANT_A, POWER_PLANT_B, dt)
    adhdp = q_learning(linear_step(ad, bd), 4, 1, Q * dt, R * dt, probing=1.0, seed=seed,
                       max_iter=ADHDP["updates"], tol=1e-15)
    p_dt = scipy.linalg.solve_discrete_are(ad, bd, Q * dt, R * dt)

    ad1, bd1 = zoh(POWER_PLANT_A, POWER_PLANT_B, 0.1)
    bradtke = q_learning(linear_step(ad1, bd1), 4, 1, Q, R, k0=np.zeros((1, 4)),
                         scheme="policy", probing=1.0, seed=seed)
    p_dt1 = scipy.linalg.solve_discrete_are(ad1, bd1, Q, R)

    klein = kleinman(POWER_PLANT_A, POWER_PLANT_B, Q, R, np.zeros((1, 4)))
    kleinman_iters = updates_to(klein.history, p_star, 1e-9)

    gamma = F16_GAMMA
    p_game = game_riccati(gamma)
    game_plant = {"x": np.array([1.0, -1.0, 0.5])}

    def f16_step(u: np.ndarray, w: np.ndarray) -> np.ndarray:
        game_plant["x"] = F16_A @ game_plant["x"] + F16_B @ u + F16_E @ w
        return game_plant["x"]

    game = hinf_q_learning(f16_step, game_plant["x"], 1, 1, np.eye(3), np.eye(1), gamma,
                           probing=0.1, seed=seed)

    horizons = ctx["riccati_horizon"]
    forward = value_iteration(ad1, bd1, Q, R, max_iter=horizons, tol=1e-300).history
    backward = finite_horizon_values(ad1, bd1, horizons)
    plot_forward_backward(forward, backward, ctx.out / "hdp_vs_riccati.png")

    metrics = {
        "ct_hdp_rel_err": rel_err(ct60.p, p_star),
        "ct_hdp_updates": len(ct60.history),
        "ct_hdp_converged_rel_err": rel_err(ct_long.p, p_star),
        "ct_hdp_updates_to_1e-6": updates_to(ct_long.history, p_star, 1e-6),
        "ct_hdp_iter39_vs_document": float(np.abs(model39.p - DOCUMENT_CARE).max()),
        "ct_hdp_60s_vs_document_ct_hdp": float(np.abs(ct60.p - DOCUMENT_CT_HDP).max()),
        "care_vs_document_ct_hdp": float(np.abs(p_star - DOCUMENT_CT_HDP).max()),
        "dt_adhdp_rel_err": rel_err(adhdp.p, p_dt),
        "dt_adhdp_rel_err_vs_care": rel_err(adhdp.p, p_star),
        "dt_adhdp_vs_document": float(np.abs(adhdp.p - DOCUMENT_DT_ADHDP).max()),
        "dare_vs_document_dt_adhdp": float(np.abs(p_dt - DOCUMENT_DT_ADHDP).max()),
        "hdp_vs_backward_riccati_max_rel": float(max(
            np.linalg.norm(f - b) / np.linalg.norm(b)
            for f, b in zip(forward.iterates, backward, strict=False))),
        "riccati_horizon": horizons,
        "P_dt_adhdp": adhdp.p.tolist(),
        "dt_adhdp_updates": adhdp.iterations,
        "dt_adhdp_samples": adhdp.samples,
        "kleinman_iters": kleinman_iters,
        "q_learning_rel_err": rel_err(bradtke.p, p_dt1),
        "q_learning_samples": bradtke.samples,
        "hinf_rel_err": rel_err(game.p, p_game),
        "hinf_updates": len(game.history),
        "P_ct_hdp_60s": ct60.p.tolist(),
        "P_care": p_star.tolist(),
    }
    times_ct = 1.5 * np.arange(1, len(ct60.history) + 1)
    times_dt = dt * 15 * np.arange(1, len(adhdp.history) + 1)  # one update per 15 samples
    plot_p_entries({"CT HDP (integral RL), 0.1 s samples, 1.5 s updates": (times_ct, ct60.history),
                    "DT ADHDP (Q-learning), 0.01 s":
                        (times_dt, adhdp.history.mapped(lambda h: value_kernel(h, 4)))},
                   p_star, ctx.out / "p_entries.png")
    return Result(metrics, {"ct_hdp_after_40_updates": DOCUMENT_CT_HDP.tolist(),
                            "printed_care": DOCUMENT_CARE.tolist(),
                            "dt_adhdp_after_400_updates": DOCUMENT_DT_ADHDP.tolist()})


def compare(record: dict[str, Any]) -> list[dict[str, Any]]:
    """The power plant's P for a report, entry by entry (paper mode only: a linear model):
    CT HDP after the document's 40 updates against its printed P, the exact CARE solution
    against its printed one, and DT ADHDP after 400 updates against its printed P (upper
    triangle)."""
    rows = []
    for label, ours, theirs in (("CT HDP P (60 s of updates)", "P_ct_hdp_60s",
                                 "ct_hdp_after_40_updates"),
                                ("CARE P", "P_care", "printed_care"),
                                ("DT ADHDP P (400 updates)", "P_dt_adhdp",
                                 "dt_adhdp_after_400_updates")):
        mine, document = record["metrics"][ours], record["paper"][theirs]
        for i, row in enumerate(document):
            for j in range(i, len(row)):
                rows.append({"quantity": f"{label}[{i + 1},{j + 1}]",
                             "document": row[j], "paper": mine[i][j], "physics": None})
    return rows


def docs_tables(folder: Path) -> dict[str, str]:
    """``Experiment.tables``: docs/adp.md's results (block ``results``), each metric
    beside what the document (or an exact solution) says."""
    m = record(folder)["metrics"]
    rows = [
        ["`ct_hdp_rel_err` (integral RL: 0.1 s samples, 1.5 s updates, "
         f"{m['ct_hdp_updates']} updates)", f"{m['ct_hdp_rel_err']:.2g} vs the CARE",
         "document: P equal to P* to 4 digits after 40 updates"],
        ["`ct_hdp_60s_vs_document_ct_hdp` (the same P)",
         f"{m['ct_hdp_60s_vs_document_ct_hdp']:.2g} max abs", "the printed CT-HDP P"],
        ["`ct_hdp_converged_rel_err` (longer run)", f"{m['ct_hdp_converged_rel_err']:.2g}",
         "-"],
        ["`ct_hdp_updates_to_1e-6`", m["ct_hdp_updates_to_1e-6"], "-"],
        ["`ct_hdp_iter39_vs_document` (model-based iterate 39, P0 = 0, T = 0.1)",
         f"{m['ct_hdp_iter39_vs_document']:.3g} max abs", "the printed \"CARE\" matrix"],
        ["`care_vs_document_ct_hdp` (scipy CARE)", f"{m['care_vs_document_ct_hdp']:.2g} max abs",
         "the printed CT-HDP P, to 4 digits"],
        [f"`dt_adhdp_rel_err` (Q-learning value scheme, 0.01 s, {m['dt_adhdp_updates']} "
         "updates, cost (x'Qx + u'Ru) dt)",
         f"{m['dt_adhdp_rel_err']:.2g} vs the DARE ({m['dt_adhdp_rel_err_vs_care']:.2g} vs "
         "the CARE)", "document: converged after 400 updates"],
        ["`dt_adhdp_vs_document` (the same P)", f"{m['dt_adhdp_vs_document']:.2g} max abs",
         f"the printed DT ADHDP P (the DARE is {m['dare_vs_document_dt_adhdp']:.2g} from it)"],
        [f"`hdp_vs_backward_riccati_max_rel` (HDP iterates 1..{m['riccati_horizon']}, 0.1 s)",
         f"{m['hdp_vs_backward_riccati_max_rel']:.2g}",
         "finite-horizon LQ values (stacked least squares)"],
        ["`kleinman_iters` (to 1e-9, from K0 = 0)", m["kleinman_iters"], "-"],
        [f"`q_learning_rel_err` (Bradtke's policy scheme, 0.1 s, {m['q_learning_samples']} "
         "transitions)", f"{m['q_learning_rel_err']:.2g} vs the DARE", "-"],
        [f"`hinf_rel_err` (H-inf Q-learning, F-16, gamma = 1, {m['hinf_updates']} updates)",
         f"{m['hinf_rel_err']:.2g} vs the augmented DARE", "SPEC's P to 4 decimals"],
    ]
    return {"results": markdown_table(["metric", "ours", "document / reference"], rows,
                                      "Relative errors are Frobenius norms of P.")}


EXPERIMENT = Experiment(
    name="adp-power-plant",
    summary="ADP (CT HDP / integral RL, DT ADHDP, Q-learning, Kleinman, H-inf Q-learning) "
            "against exact Riccati solutions",
    run=run,
    mode="paper",
    settings={"ct_hdp_long_updates": 200, "riccati_horizon": 60},
    quick={"ct_hdp_long_updates": 120},
    compare=compare,
    tables=docs_tables,
)

