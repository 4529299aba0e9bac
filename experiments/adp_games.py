"""H-infinity games and the other ADP methods of the Lewis seeds beyond SPEC §4 (issue #16),
each against an exact solution.

- CT H-infinity control by policy iteration on the HJI equation (Abu-Khalaf & Lewis): the
  power plant with its load disturbance (``studies.adp.POWER_PLANT_E``), a quadratic value
  basis, from the LQR control, against scipy's game CARE; the smallest gamma it reaches by
  continuation against the Riccati bound; the converse-HJI nonlinear game
  (``studies.adp.hji_example``) against its closed-form value.
- DT zero-sum game on the F-16 (gamma = 1): value iteration, policy iteration, game DHP and
  H-infinity Q-learning against the augmented DARE.
- AD-DHP on the power plant at 0.1 s against the DARE, beside Q-learning (ADHDP).
- H-infinity static output feedback (Gadewadikar, Lewis et al.) on the power plant measured
  at ``x2, x3`` only, its closed-loop H-infinity norm against gamma (the helicopter's runs
  in ``helicopter-hinf``).
- Model-free nonlinear HDP on the Nevistić-Primbs plant (RK4 at 0.02 s as the measured
  plant) against its known value and the optimal control's closed-loop cost.
- Fixed-final-time HJB with time-varying NN weights (Cheng, Lewis & Abu-Khalaf): on the
  power plant against the Riccati differential equation, on the Nevistić-Primbs plant
  (``studies.adp.FINITE_HORIZON``) the closed loop's cost against CasADi / IPOPT's direct
  collocation optimum of the same problem.

Figure ``convergence.png``: the relative error of every method's iterates.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg

from plantlab.controllers.adp.basis import IterateHistory, symmetric_from_weights, value_kernel
from plantlab.controllers.adp.discrete import ad_dhp, linear_step, q_learning
from plantlab.controllers.adp.finite_horizon import finite_horizon_hjb
from plantlab.controllers.adp.hinf import (
    game_dhp,
    game_policy_iteration,
    game_value_iteration,
    hinf_q_learning,
)
from plantlab.controllers.adp.hji import hji_minimum_gamma, hji_policy_iteration
from plantlab.controllers.adp.nonlinear import (
    closed_loop_cost,
    hdp_model_free,
    odd_polynomial_basis,
    polynomial_basis,
)
from plantlab.controllers.adp.output_feedback import hinf_norm, hinf_static_output_feedback
from plantlab.experiments.framework import Context, Experiment, Result
from plantlab.experiments.tables import markdown_table, record
from plantlab.plants.figures import plt, save_figure
from plantlab.plants.integrators import zoh
from plantlab.plants.nominal import linear_model
from plantlab.studies.adp import (
    F16_A,
    F16_B,
    F16_E,
    F16_GAMMA,
    FINITE_HORIZON,
    POWER_PLANT_A,
    POWER_PLANT_B,
    POWER_PLANT_E,
    POWER_PLANT_MEASURED,
    Q,
    R,
    care,
    collocation_optimum,
    ct_game_riccati,
    ct_game_riccati_minimum_gamma,
    f16_short_period,
    game_riccati,
    hjb_example,
    hji_example,
    load_input,
    riccati_differential,
    sampled,
)

LABELS = {"value_iteration": "value iteration", "policy_iteration": "policy iteration",
          "dhp": "DHP", "q_learning": "H-inf Q-learning", "ad_dhp": "AD-DHP",
          "adhdp": "ADHDP (Q-learning)"}
"""Method names in the table and the figure."""


def _rel(p: np.ndarray, ref: np.ndarray) -> float:
    return float(np.linalg.norm(p - ref) / np.linalg.norm(ref))


Curves = dict[str, tuple[IterateHistory, np.ndarray]]
"""``convergence.png``'s curves: label -> (iterates as ``P``, the exact ``P``)."""


def ct_games(gamma: float, rtol: float, seed: int) -> tuple[dict[str, Any], Curves]:
    """The HJI policy iteration on the power plant and the nonlinear example."""
    plant = linear_model(POWER_PLANT_A, POWER_PLANT_B, "power plant")
    k_lqr = POWER_PLANT_B.T @ care()
    basis = polynomial_basis(4, 2)
    res = hji_policy_iteration(plant, load_input, Q, R, gamma, basis, 1.0, lambda x: -k_lqr @ x,
                               samples=100, inner=500, seed=seed)
    reference = ct_game_riccati(gamma)
    reached, _ = hji_minimum_gamma(plant, load_input, Q, R, basis, 1.0, lambda x: -k_lqr @ x,
                                   rtol=rtol, samples=100, inner=5000, seed=seed)
    bound = ct_game_riccati_minimum_gamma()
    ex = hji_example()
    nonlinear = hji_policy_iteration(ex["model"], ex["disturbance"], ex["q"], 1.0, ex["gamma"],
                                     polynomial_basis(2, 4), 1.0,
                                     lambda x: np.array([-x[0] - 3.0 * x[1]]), samples=400,
                                     seed=seed)
    probe = np.random.default_rng(seed + 1).uniform(-1, 1, (1000, 2))
    curve = {f"CT HJI policy iteration (power plant, gamma = {gamma:g})":
             (res.history.mapped(lambda w: symmetric_from_weights(w, 4)), reference)}
    return {
        "gamma": gamma,
        "hji_rel_err": _rel(symmetric_from_weights(res.weights, 4), reference),
        "hji_value_equations": len(res.history),
        "hji_control_updates": len(set(res.history.times)),
        "hji_minimum_gamma_reached": reached,
        "riccati_minimum_gamma": bound,
        "hji_minimum_gamma_rtol": rtol,
        "nonlinear_gamma": ex["gamma"],
        "nonlinear_value_max_abs_err": float(np.abs(nonlinear.value(probe)
                                                    - ex["value"](probe)).max()),
        "nonlinear_value_equations": len(nonlinear.history),
    }, curve


def dt_games(seed: int) -> tuple[dict[str, Any], Curves]:
    """The F-16 game by every DT method against the augmented DARE."""
    reference = game_riccati(F16_GAMMA)
    args = (F16_A, F16_B, F16_E, np.eye(3), 1.0, F16_GAMMA)
    results = {"value_iteration": game_value_iteration(*args),
               "policy_iteration": game_policy_iteration(*args),
               "dhp": game_dhp(*args, seed=seed)}
    plant, x0 = f16_short_period(), np.array([1.0, -1.0, 0.5])
    plant.reset(x0)
    results["q_learning"] = hinf_q_learning(lambda u, w: plant.step(u, w)[0], x0, 1, 1,
                                            np.eye(3), np.eye(1), F16_GAMMA, probing=0.1,
                                            seed=seed)
    metrics = {f"{name}_rel_err": _rel(res.p, reference) for name, res in results.items()}
    metrics.update({f"{name}_updates": len(res.history) for name, res in results.items()})
    histories = {name: res.history for name, res in results.items() if name != "dhp"}
    histories["dhp"] = results["dhp"].history.mapped(lambda w: 0.5 * w)
    return metrics, {f"DT game {LABELS[name]} (F-16)": (h, reference)
                     for name, h in histories.items()}


def ad_dhp_case(seed: int) -> tuple[dict[str, Any], Curves]:
    """AD-DHP and ADHDP (Q-learning) on the power plant at 0.1 s against the DARE."""
    ad, bd = zoh(POWER_PLANT_A, POWER_PLANT_B, 0.1)
    reference = scipy.linalg.solve_discrete_are(ad, bd, Q, R)
    runs = {"ad_dhp": ad_dhp(linear_step(ad, bd), 4, 1, Q, R, seed=seed),
            "adhdp": q_learning(linear_step(ad, bd), 4, 1, Q, R, seed=seed)}
    metrics = {}
    for name, res in runs.items():
        metrics.update({f"{name}_rel_err": _rel(res.p, reference),
                        f"{name}_updates": res.iterations, f"{name}_samples": res.samples})
    histories = {"ad_dhp": runs["ad_dhp"].history.mapped(
                     lambda w: value_kernel(0.25 * (w + w.T), 4)),
                 "adhdp": runs["adhdp"].history.mapped(lambda h: value_kernel(h, 4))}
    return metrics, {f"{LABELS[name]} (power plant, 0.1 s)": (h, reference)
                     for name, h in histories.items()}


def finite_horizon_case(seed: int, degrees: tuple[int, ...], intervals: int
                        ) -> dict[str, Any]:
    """Time-varying weights against the RDE (power plant) and against collocation."""
    horizon, s_lin = 5.0, 2.0 * Q
    linear = finite_horizon_hjb(linear_model(POWER_PLANT_A, POWER_PLANT_B), Q, R,
                                polynomial_basis(4, 2), 1.0, horizon, terminal=s_lin,
                                samples=60, seed=seed)

    riccati = riccati_differential(horizon, s_lin)
    case = FINITE_HORIZON
    model, s_nl = hjb_example(), case["terminal"] * np.eye(2)
    optimum = collocation_optimum(model, np.eye(2), np.eye(1), s_nl, case["horizon"],
                                  case["x0"], intervals)
    costs = {}
    for degree in degrees:
        result = finite_horizon_hjb(model, np.eye(2), 1.0, polynomial_basis(2, degree),
                                    case["region"], case["horizon"], terminal=s_nl,
                                    samples=600, seed=seed)
        costs[str(degree)] = result.closed_loop_cost(case["x0"], np.eye(2), s_nl)
    return {
        "riccati_max_rel_err": max(
            _rel(symmetric_from_weights(linear.weights(t), 4), riccati(t).reshape(4, 4))
            for t in np.linspace(0.0, horizon, 51)),
        "riccati_horizon": horizon,
        "weights_ode_evaluations": linear.evaluations,
        "collocation_optimum": optimum,
        "collocation_intervals": intervals,
        "closed_loop_cost_by_degree": costs,
        "closed_loop_gap_by_degree": {d: c / optimum - 1.0 for d, c in costs.items()},
    }


def output_feedback_and_model_free(seed: int) -> dict[str, Any]:
    """The power plant's H-infinity static output feedback and the model-free HDP."""
    c, gamma = POWER_PLANT_MEASURED, 20.0
    sof = hinf_static_output_feedback(POWER_PLANT_A, POWER_PLANT_B, c, POWER_PLANT_E, Q, R,
                                      gamma)
    gain = sof.k @ c
    norm = hinf_norm(POWER_PLANT_A - POWER_PLANT_B @ gain, POWER_PLANT_E,
                     np.vstack([Q, -gain]))
    model, dt = hjb_example(), 0.02
    hdp = hdp_model_free(sampled(model, dt), model.g, np.eye(2), 1.0, polynomial_basis(2, 2),
                         odd_polynomial_basis(2, 3), 1.0, dt, seed=seed)
    x0 = np.array([[0.8, -0.6], [-0.5, 0.9]])
    optimal = closed_loop_cost(model, lambda x: -(np.cos(2 * x[:, 0]) + 2)[:, None]
                               * x[:, 1:2], x0, np.eye(2), 1.0)
    ours = closed_loop_cost(model, hdp.policy, x0, np.eye(2), 1.0)
    return {"sof_gamma": gamma, "sof_closed_loop_hinf_norm": norm,
            "sof_iterations": len(sof.history), "sof_gain": sof.k.tolist(),
            "model_free_hdp_weights": hdp.weights.tolist(),
            "model_free_hdp_weights_max_abs_err": float(np.abs(hdp.weights
                                                               - [0.5, 0.0, 1.0]).max()),
            "model_free_hdp_updates": len(hdp.history),
            "model_free_hdp_transitions": hdp.samples,
            "model_free_hdp_cost_ratio_max": float(np.max(ours / optimal))}


def plot_convergence(curves: Curves, path: Path) -> Path:
    """Relative error of the iterates of every method, log scale."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for label, (history, reference) in curves.items():
        errors = history.relative_errors(reference)
        ax.semilogy(np.arange(1, errors.size + 1), np.maximum(errors, 1e-16), label=label)
    ax.set_xscale("log")
    ax.set_xlabel("update")
    ax.set_ylabel("||P_j - P*||_F / ||P*||_F")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title("H-infinity games and AD-DHP against their exact Riccati solutions")
    fig.tight_layout()
    return save_figure(fig, path, dpi=100)


def run(ctx: Context) -> Result:
    """Every method against its exact reference; ``convergence.png``."""
    ct, ct_curve = ct_games(ctx["gamma"], ctx["minimum_gamma_rtol"], ctx.seed)
    dt, dt_curves = dt_games(ctx.seed)
    ad, ad_curves = ad_dhp_case(ctx.seed)
    finite = finite_horizon_case(ctx.seed, tuple(ctx["degrees"]), ctx["collocation_intervals"])
    plot_convergence({**ct_curve, **dt_curves, **ad_curves}, ctx.out / "convergence.png")
    others = output_feedback_and_model_free(ctx.seed)
    return Result({"ct_game": ct, "dt_game": dt, "ad_dhp": ad, "finite_horizon": finite,
                   "others": others},
                  {"method": "Lewis ADP seeds: HJI policy iteration (Abu-Khalaf & Lewis), DT "
                             "game PI / HDP / DHP (Al-Tamimi, Lewis & Abu-Khalaf), AD-DHP "
                             "(Werbos), fixed-final-time HJB (Cheng, Lewis & Abu-Khalaf)"})


def docs_tables(folder: Path) -> dict[str, str]:
    """``Experiment.tables``: docs/adp.md's games table (block ``results``)."""
    m = record(folder)["metrics"]
    ct, dt, ad, fh, ot = (m[k] for k in ("ct_game", "dt_game", "ad_dhp", "finite_horizon",
                                         "others"))
    rows = [
        [f"CT HJI policy iteration, power plant + load, gamma = {ct['gamma']:g}",
         f"{ct['hji_rel_err']:.2g}", f"{ct['hji_value_equations']} value equations "
         f"({ct['hji_control_updates']} control updates)", "scipy game CARE"],
        ["CT HJI, smallest gamma reached (continuation)",
         f"{ct['hji_minimum_gamma_reached']:.4f}",
         f"step tolerance {ct['hji_minimum_gamma_rtol']:g}",
         f"Riccati bound {ct['riccati_minimum_gamma']:.4f} "
         f"({100 * (ct['hji_minimum_gamma_reached'] / ct['riccati_minimum_gamma'] - 1):+.1f} %)"],
        [f"CT HJI, converse-HJI nonlinear game, gamma = {ct['nonlinear_gamma']:g}",
         f"{ct['nonlinear_value_max_abs_err']:.2g} max abs on V",
         f"{ct['nonlinear_value_equations']} value equations", "V* = x1^4/4 + x2^2/2"],
        *([f"DT game {LABELS[name]}, F-16, gamma = 1", f"{dt[f'{name}_rel_err']:.2g}",
           f"{dt[f'{name}_updates']} updates", "augmented DARE"]
          for name in ("value_iteration", "policy_iteration", "dhp", "q_learning")),
        *([f"{LABELS[name]}, power plant at 0.1 s", f"{ad[f'{name}_rel_err']:.2g}",
           f"{ad[f'{name}_updates']} updates, {ad[f'{name}_samples']} transitions", "DARE"]
          for name in ("ad_dhp", "adhdp")),
        [f"fixed-final-time HJB weights w(t), power plant, T = {fh['riccati_horizon']:g} s",
         f"{fh['riccati_max_rel_err']:.2g} (worst of 51 times)",
         f"{fh['weights_ode_evaluations']} ODE evaluations", "Riccati differential equation"],
        *([f"fixed-final-time HJB, Nevistić-Primbs plant, T = 3 s, degree {d}",
           f"closed-loop cost {cost:.6f} ({100 * fh['closed_loop_gap_by_degree'][d]:+.4f} %)",
           "-", f"collocation optimum {fh['collocation_optimum']:.6f} "
                f"({fh['collocation_intervals']} intervals)"]
          for d, cost in fh["closed_loop_cost_by_degree"].items()),
        [f"H-inf static output feedback, power plant from x2, x3, gamma = {ot['sof_gamma']:g}",
         f"closed-loop H-inf norm {ot['sof_closed_loop_hinf_norm']:.4g}",
         f"{ot['sof_iterations']} iterations", "below gamma (bounded real lemma)"],
        ["model-free nonlinear HDP, Nevistić-Primbs plant at 0.02 s",
         f"{ot['model_free_hdp_weights_max_abs_err']:.2g} max abs on V's weights; closed loop "
         f"x{ot['model_free_hdp_cost_ratio_max']:.4f} the optimum's",
         f"{ot['model_free_hdp_updates']} updates, {ot['model_free_hdp_transitions']} "
         "transitions", "V* = x1^2/2 + x2^2, u* = -(cos 2x1 + 2) x2"],
    ]
    return {"results": markdown_table(["method, problem", "result (relative error of P)", "effort",
                                       "exact reference"], rows,
                                      "Relative errors are Frobenius norms of P.")}


EXPERIMENT = Experiment(
    name="adp-games",
    summary="Lewis ADP beyond SPEC §4: H-infinity games (CT HJI policy iteration, DT game VI / "
            "PI / DHP / Q-learning), AD-DHP and the fixed-final-time HJB, against exact "
            "solutions and CasADi collocation",
    run=run,
    mode="paper",
    settings={"gamma": 5.0, "minimum_gamma_rtol": 1e-3, "degrees": (2, 4, 6),
              "collocation_intervals": 800},
    quick={"minimum_gamma_rtol": 1e-2, "degrees": (4,), "collocation_intervals": 100},
    tables=docs_tables,
)
