"""Robust NMPC by constraint tightening on the cart-pole and the omni robot (SPEC §3).

The problems, methods and disturbances are the study's (:mod:`plantlab.studies.
robust_mpc`); docs/robust-mpc.md derives the method and discusses the numbers. Per plant:

1. ``design``: ``L_f``, the tightening radii, the terminal ingredients with their checks and
   ``gamma_max`` of Algorithm 1 and Algorithm 2 (``M`` in ``ALGORITHM2_STEPS``);
2. ``domain_of_attraction``: the FHOCP's feasible set (least constraint violation 0, a
   phase-1 NLP) on a grid over two states, per method and disturbance level
   (``gamma_fractions`` of ``gamma_max``), the feasible fraction, and ``doa_<plant>.png``
   with closed loops drawn over it;
3. ``closed_loops`` (paper mode): the nominal model plus uniform, outward and bias
   disturbances at each level, from initial states inside every method's region:
   constraint violations, infeasible FHOCPs, ultimate bounds, solve times;
4. ``iss``: the ultimate bound of ``|x|`` from the origin under the outward disturbance
   against ``gamma`` (``iss_factors`` and ``beyond`` multiples of ``gamma_max``), the
   fitted log-log slope and gain up to ``gamma_max`` (``iss_gain.png``);
5. ``beyond``: at ``beyond`` multiples of ``gamma_max``, what breaks first (the terminal
   set, initial feasibility, infeasible FHOCPs, violations);
6. ``solve_time``: median and p99 IPOPT time per step and ``gamma_max`` against ``N``
   (``solve_time.png``);
7. ``physics``: the MuJoCo plant with parameter mismatch and random pushes; ``gamma``
   measured as the nominal model's one-step prediction error, then the nominal NMPC,
   Algorithm 1 at ``gamma_max`` and Algorithm 1 tightened as far as the problem allows
   towards the measured ``gamma`` (``physics_<plant>.png``: each method's worst run;
   ``robust_mpc_cartpole.mp4``: Algorithm 1's).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from plantlab.controllers.base import ControllerError
from plantlab.controllers.robust_mpc import Box
from plantlab.experiments.framework import Context, Experiment, ExperimentError, Result
from plantlab.experiments.tables import markdown_table, record
from plantlab.plants.figures import plt, save_figure
from plantlab.plants.metrics import percentiles, stat_percentiles
from plantlab.plants.progress import progress as progress_bar
from plantlab.plants.rollout import rollout
from plantlab.plants.trajectory import Trajectory
from plantlab.plants.video import write_video
from plantlab.studies import robust_mpc as study

FEASIBLE_TOL = study.FEASIBLE_TOL


# ---------------------------------------------------------------- domain of attraction
def domain_of_attraction(des: study.Design, levels: dict[str, float], points: int,
                         show: bool) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Feasible fraction per method and level on the slice grid, and the masks
    (``"<method>@<level>"`` to a boolean grid)."""
    a, b, states = study.grid(des, points)
    masks: dict[str, np.ndarray] = {}
    fractions: dict[str, dict[str, float]] = {}
    jobs = [(m, lv) for lv in levels for m in des.methods()]
    for method, level in progress_bar(jobs, enabled=show, desc=f"{des.problem.name} DOA",
                                      unit="grid"):
        if method == "nominal" and f"nominal@{next(iter(levels))}" in masks:
            mask = masks[f"nominal@{next(iter(levels))}"]  # the nominal ignores gamma
        else:
            ctrl = study.controller(des, method, levels[level])
            mask = np.array([ctrl.violation(x) < FEASIBLE_TOL for x in states])
        masks[f"{method}@{level}"] = mask.reshape(points, points)
        fractions.setdefault(level, {})[method] = float(mask.mean())
    return {"axes": [des.model.state_names[i] for i in des.problem.doa_axes],
            "grid_points": points, "feasible_fraction": fractions,
            "axis_values": [a.tolist(), b.tolist()]}, masks


def _initial_states(des: study.Design, masks: dict[str, np.ndarray], points: int,
                    count: int, seed: int) -> np.ndarray:
    """``count`` grid states feasible for every method at every level, drawn from the outer
    half (by the box-scaled norm) where the constraints matter."""
    _, _, states = study.grid(des, points)
    common = np.all([m.ravel() for m in masks.values()], axis=0)
    scaled = np.max(np.abs(states) / np.asarray(des.problem.x_bound), axis=1)
    candidates = np.flatnonzero(common & (scaled > 0))
    if not candidates.size:
        raise ControllerError(f"{des.problem.name}: no grid state is feasible for every "
                              "method; enlarge the grid")
    outer = candidates[scaled[candidates] >= np.median(scaled[candidates])]
    rng = np.random.default_rng(seed)
    return states[rng.choice(outer, size=min(count, outer.size), replace=False)]


# ------------------------------------------------------------------------ closed loops
def _run(des: study.Design, plant: Any, ctrl: Any, x0: np.ndarray, kind: str, gamma: float,
         seed: int, duration: float) -> Trajectory:
    dist = study.Disturbance(kind, gamma, plant, des.algorithms[1].terminal.p, seed)
    ctrl.reset()
    return rollout(plant, ctrl, None, duration, x0, disturbance=dist)


def _excess(box: Box, traj: Trajectory) -> float:
    """The largest excursion beyond the box over a run (negative: the smallest margin)."""
    states = np.vstack([traj.state, traj.final_state])
    return float(np.max(np.maximum(box.lower - states, states - box.upper)))


def _loop_summary(des: study.Design, trajs: list[Trajectory], infeasible: list[int]
                  ) -> dict[str, Any]:
    box = des.problem.x_box
    excess = [_excess(box, t) for t in trajs]
    return {"runs": len(trajs), "infeasible_events": int(sum(infeasible)),
            "runs_with_infeasible": int(sum(i > 0 for i in infeasible)),
            "violating_samples": int(sum(study.violation_count(box, t) for t in trajs)),
            "largest_excess": max(excess),
            "ultimate_bound": max(study.ultimate_bound(t) for t in trajs),
            "nlp_ms": stat_percentiles(trajs, "nlp_ms")}


def closed_loops(des: study.Design, levels: dict[str, float], x0s: np.ndarray,
                 kinds: tuple[str, ...], duration: float, seed: int, show: bool
                 ) -> tuple[dict[str, Any], dict[str, Trajectory]]:
    """Paper-mode closed loops per method, level and disturbance kind; the trajectories of
    the first initial state under the outward disturbance at the largest level."""
    plant = study.paper_plant(des)
    table: dict[str, Any] = {}
    shown: dict[str, Trajectory] = {}
    jobs = [(m, lv, k) for m in des.methods() for lv in levels for k in kinds]
    for method, level, kind in progress_bar(jobs, enabled=show,
                                            desc=f"{des.problem.name} closed loops",
                                            unit="case"):
        ctrl = study.controller(des, method, levels[level])
        trajs, infeasible = [], []
        for i, x0 in enumerate(x0s):
            trajs.append(_run(des, plant, ctrl, x0, kind, levels[level], seed + i, duration))
            infeasible.append(ctrl.infeasible)
        table.setdefault(method, {}).setdefault(level, {})[kind] = _loop_summary(
            des, trajs, infeasible)
        if level == list(levels)[-1] and kind == "outward":
            shown[method] = trajs
    return table, shown


# --------------------------------------------------------------------------------- ISS
def _fit(gammas: np.ndarray, bounds: np.ndarray) -> dict[str, float]:
    """Least-squares slope of ``log bound`` on ``log gamma`` and the largest
    ``bound / gamma``."""
    slope = float(np.polyfit(np.log(gammas), np.log(bounds), 1)[0])
    return {"loglog_slope": slope, "gain": float(np.max(bounds / gammas))}


def iss(des: study.Design, factors: tuple[float, ...], beyond: tuple[float, ...],
        duration: float, seed: int, show: bool) -> dict[str, Any]:
    """Ultimate bound of ``|x|`` from the origin under the outward disturbance, per method
    and ``gamma``; the fit over ``gamma <= gamma_max``."""
    plant = study.paper_plant(des)
    x0 = np.zeros(des.model.n)
    out: dict[str, Any] = {}
    all_factors = (*factors, *beyond)
    jobs = [(m, f) for m in des.methods() for f in all_factors]
    for method, factor in progress_bar(jobs, enabled=show, desc=f"{des.problem.name} ISS",
                                       unit="run"):
        gamma = factor * des.gamma_max
        entry = out.setdefault(method, {"factor": [], "gamma": [], "ultimate_bound": [],
                                        "infeasible_events": []})
        try:
            ctrl = study.controller(des, method, gamma)
        except ControllerError:
            continue  # no tightened problem at this level (reported under "beyond")
        traj = _run(des, plant, ctrl, x0, "outward", gamma, seed, duration)
        entry["factor"].append(factor)
        entry["gamma"].append(gamma)
        entry["ultimate_bound"].append(study.ultimate_bound(traj))
        entry["infeasible_events"].append(ctrl.infeasible)
    for entry in out.values():
        inside = np.array(entry["factor"]) <= 1.0
        if inside.sum() >= 2:
            entry["fit_up_to_gamma_max"] = _fit(np.array(entry["gamma"])[inside],
                                                np.array(entry["ultimate_bound"])[inside])
    return out


# ------------------------------------------------------------------------------ beyond
def beyond(des: study.Design, factors: tuple[float, ...], x0s: np.ndarray,
           duration: float, seed: int, show: bool) -> dict[str, Any]:
    """At ``gamma = factor gamma_max``: whether the tightened problem exists, the initial
    states still feasible, infeasible FHOCPs and violations under the outward and bias
    disturbances; and the first factor at which each of these breaks, per method."""
    plant = study.paper_plant(des)
    rows: dict[str, Any] = {}
    for method in progress_bar(["nominal", "algorithm1"], enabled=show,
                               desc=f"{des.problem.name} beyond gamma_max", unit="method"):
        rows[method] = []
        for factor in factors:
            gamma = factor * des.gamma_max
            row: dict[str, Any] = {"factor": factor, "gamma": gamma}
            try:
                ctrl = study.controller(des, method, gamma)
            except ControllerError as exc:
                rows[method].append({**row, "tightened_problem": str(exc)})
                continue
            feasible = [ctrl.violation(x) < FEASIBLE_TOL for x in x0s]
            trajs, infeasible = [], []
            for i, x0 in enumerate(x for x, ok in zip(x0s, feasible, strict=True) if ok):
                for kind in ("outward", "bias"):
                    trajs.append(_run(des, plant, ctrl, x0, kind, gamma, seed + i, duration))
                    infeasible.append(ctrl.infeasible)
            row.update(tightened_problem="exists", initially_feasible=int(sum(feasible)),
                       initial_states=len(x0s))
            if trajs:
                row.update(_loop_summary(des, trajs, infeasible))
            rows[method].append(row)
    first: dict[str, dict[str, float | None]] = {}
    for method, method_rows in rows.items():
        tests = {
            "tightened_problem_missing": lambda r: r.get("tightened_problem") != "exists",
            "initial_state_infeasible": lambda r: r.get("initially_feasible", 0)
            < r.get("initial_states", 0),
            "infeasible_fhocp": lambda r: r.get("infeasible_events", 0) > 0,
            "constraint_violation": lambda r: r.get("violating_samples", 0) > 0,
        }
        first[method] = {name: next((r["factor"] for r in method_rows if test(r)), None)
                         for name, test in tests.items()}
    return {"rows": rows, "first_factor_at_which": first}


# -------------------------------------------------------------------------- solve time
def solve_time(prob: study.Problem, horizons: tuple[int, ...], duration: float, seed: int,
               show: bool) -> dict[str, Any]:
    """Per ``N``: ``gamma_max`` and IPOPT's time per step of Algorithm 1 at it, over a
    closed loop (outward disturbance) from a state on a ray out of the origin, halved
    until the FHOCP is feasible."""
    out: dict[str, Any] = {}
    direction = 0.5 * np.asarray(prob.x_bound) * np.eye(len(prob.x_bound))[prob.doa_axes[0]]
    for horizon in progress_bar(horizons, enabled=show, desc=f"{prob.name} solve time",
                                unit="N"):
        des = study.design(prob, steps=(1,), seed=seed, horizon=horizon)
        ctrl = study.controller(des, "algorithm1", des.gamma_max)
        x0 = study.feasible_start(ctrl, direction)
        traj = _run(des, study.paper_plant(des), ctrl, x0, "outward", des.gamma_max, seed,
                    duration)
        out[str(horizon)] = {"gamma_max": des.gamma_max, "x0": x0.tolist(),
                             "nlp_ms": percentiles(traj.stats["nlp_ms"]),
                             "iterations": percentiles(traj.stats["iterations"]),
                             "infeasible_events": ctrl.infeasible}
    return out


# ----------------------------------------------------------------------------- physics
def _largest_tightening(des: study.Design, gamma: float, x0: np.ndarray
                        ) -> tuple[float, Any]:
    """The largest ``gamma' <= gamma`` (bisection in log between ``gamma_max`` and
    ``gamma``) whose tightened problem exists and is feasible at ``x0``."""

    def usable(g: float) -> Any:
        try:
            ctrl = study.controller(des, "algorithm1", g)
        except ControllerError:
            return None
        return ctrl if ctrl.violation(x0) < FEASIBLE_TOL else None

    ctrl = usable(gamma)
    if ctrl is not None:
        return gamma, ctrl
    lo, hi = np.log(des.gamma_max), np.log(gamma)
    best = (des.gamma_max, study.controller(des, "algorithm1", des.gamma_max))
    for _ in range(8):  # a ratio of 1e4 to within 4 %
        mid = 0.5 * (lo + hi)
        found = usable(float(np.exp(mid)))
        lo, hi = (mid, hi) if found is not None else (lo, mid)
        if found is not None:
            best = (float(np.exp(mid)), found)
    return best


def physics(des: study.Design, x0s: np.ndarray, runs: int, duration: float, seed: int,
            show: bool) -> tuple[dict[str, Any], dict[str, Trajectory], Any]:
    """Physics mode: measure ``gamma``, then run the methods with pushes."""
    prob = des.problem
    plant = study.physics_plant(prob)
    outputs = plant.output_signal.names
    nominal = study.controller(des, "nominal", 0.0, outputs)
    calibration: dict[str, list[np.ndarray]] = {"mismatch_only": [], "with_pushes": []}
    for i, x0 in enumerate(x0s):
        for label, pushes in (("mismatch_only", None),
                              ("with_pushes", study.Pushes(prob.push, prob.push_rate,
                                                           seed + i))):
            nominal.reset()
            traj = rollout(plant, nominal, None, duration, x0, disturbance=pushes)
            calibration[label].append(study.prediction_errors(des.F, traj))
    measured = {label: {"max": float(np.max(np.concatenate(e))),
                        "p99": float(np.percentile(np.concatenate(e), 99)),
                        "median": float(np.median(np.concatenate(e)))}
                for label, e in calibration.items()}
    gamma = measured["with_pushes"]["max"]
    used, tightened = _largest_tightening(des, gamma, x0s[0])
    ctrls = {"nominal": nominal,
             "algorithm1_gamma_max": study.controller(des, "algorithm1", des.gamma_max,
                                                      outputs),
             "algorithm1_tightened": study.controller(des, "algorithm1", used, outputs)}
    results: dict[str, Any] = {}
    shown: dict[str, Trajectory] = {}
    for label, ctrl in progress_bar(ctrls.items(), enabled=show,
                                    desc=f"{prob.name} physics", unit="method"):
        trajs, infeasible = [], []
        for r in range(runs):
            x0 = x0s[r % len(x0s)]
            ctrl.reset()
            trajs.append(rollout(plant, ctrl, None, duration, x0,
                                 disturbance=study.Pushes(prob.push, prob.push_rate,
                                                          seed + 100 + r)))
            infeasible.append(ctrl.infeasible)
        results[label] = _loop_summary(des, trajs, infeasible)
        shown[label] = max(trajs, key=lambda t: _excess(des.problem.x_box, t))
    return {
        "plant": plant.describe(),
        "gamma_measured": measured,
        "gamma_measured_how": (
            "|x(k+1) - F(x(k), u(k))| over closed loops of the nominal NMPC on the MuJoCo "
            "plant (parameters " + ", ".join(f"{k}={v:g}" for k, v in prob.mismatch.items())
            + f"; pushes N(0, {list(prob.push)}) with probability {prob.push_rate:g} per "
            f"sample) from {len(x0s)} initial states, F the design's sampled model"),
        "gamma_max": des.gamma_max,
        "gamma_over_gamma_max": gamma / des.gamma_max,
        "tightening_used": used,
        "runs": results,
    }, shown, plant


# ----------------------------------------------------------------------------- figures
COLOURS = {"nominal": "tab:gray", "algorithm1": "tab:blue", "algorithm2_M3": "tab:orange",
           "algorithm2_M5": "tab:green"}


def _colour(method: str) -> str:
    return COLOURS.get(method, "tab:red")


def _plot_doa(des: study.Design, doa: dict[str, Any], masks: dict[str, np.ndarray],
              levels: dict[str, float], shown: dict[str, list[Trajectory]], path: Path
              ) -> None:
    a, b = (np.array(v) for v in doa["axis_values"])
    i, j = des.problem.doa_axes
    fig, axes = plt.subplots(1, len(levels), figsize=(4.6 * len(levels), 4.2), squeeze=False)
    for ax, level in zip(axes[0], levels, strict=True):
        for method in des.methods():
            mask = masks[f"{method}@{level}"].astype(float).T
            if mask.min() < 0.5 < mask.max():
                ax.contour(a, b, mask, levels=[0.5], colors=[_colour(method)],
                           linewidths=1.6 if method == "nominal" else 1.1)
            frac = doa["feasible_fraction"][level][method]
            ax.plot([], [], color=_colour(method), label=f"{method} ({100 * frac:.0f} %)")
        if level == list(levels)[-1]:
            for method, trajs in shown.items():
                for traj in trajs:
                    ax.plot(traj.state[:, i], traj.state[:, j], color=_colour(method), lw=0.6,
                            alpha=0.7)
                    ax.plot(traj.state[0, i], traj.state[0, j], "k.", ms=4)
        ax.set_xlim(a[0], a[-1])
        ax.set_ylim(b[0], b[-1])
        ax.set_xlabel(doa["axes"][0])
        ax.set_ylabel(doa["axes"][1])
        ax.set_title(f"gamma = {levels[level]:.3g} ({level} gamma_max)", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"{des.problem.name}: feasible sets (domains of attraction) on the slice, "
                 "other states 0; closed loops at the largest level")
    fig.tight_layout()
    save_figure(fig, path, dpi=90)


def _plot_iss(results: dict[str, dict[str, Any]], gamma_max: dict[str, float],
              path: Path) -> None:
    fig, axes = plt.subplots(1, len(results), figsize=(5.5 * len(results), 4.2),
                             squeeze=False)
    for ax, (name, res) in zip(axes[0], results.items(), strict=True):
        for method, entry in res.items():
            if not entry["gamma"]:
                continue
            fit = entry.get("fit_up_to_gamma_max", {})
            label = method + (f" (slope {fit['loglog_slope']:.2f})" if fit else "")
            ax.loglog(entry["gamma"], entry["ultimate_bound"], "o-", color=_colour(method),
                      label=label, ms=4)
        ax.axvline(gamma_max[name], color="k", ls="--", lw=0.8)
        ax.text(gamma_max[name], ax.get_ylim()[0], " gamma_max", fontsize=8, va="bottom")
        ax.set_xlabel("gamma = |w| bound")
        ax.set_ylabel("ultimate bound of |x|")
        ax.set_title(f"{name}: outward disturbance from the origin", fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=90)


def _plot_solve_time(results: dict[str, dict[str, Any]], path: Path) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for name, res in results.items():
        horizons = [int(k) for k in res]
        for stat, style in (("median", "o-"), ("p99", "s--")):
            axes[0].plot(horizons, [v["nlp_ms"][stat] for v in res.values()], style,
                         label=f"{name} {stat}")
        axes[1].semilogy(horizons, [v["gamma_max"] for v in res.values()], "o-", label=name)
    axes[0].set_xlabel("N")
    axes[0].set_ylabel("IPOPT ms per step")
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel("N")
    axes[1].set_ylabel("gamma_max (Algorithm 1)")
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=90)


def _plot_physics(des: study.Design, trajs: dict[str, Trajectory], path: Path) -> None:
    n = des.model.n
    fig, axes = plt.subplots(n + 1, 1, figsize=(9, 1.6 * (n + 1)), sharex=True)
    bound = des.problem.x_bound
    for label, traj in trajs.items():
        for i in range(n):
            axes[i].plot(traj.time, traj.state[:, i], lw=1.0, label=label)
        axes[n].plot(traj.time, np.linalg.norm(traj.u_applied, axis=1), lw=1.0, label=label)
    for i in range(n):
        for sign in (-1, 1):
            axes[i].axhline(sign * bound[i], color="r", ls="--", lw=0.7)
        axes[i].set_ylabel(des.model.state_names[i], fontsize=8)
    axes[n].set_ylabel("|u|", fontsize=8)
    axes[n].set_xlabel("time (s)")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{des.problem.name}, physics mode (MuJoCo, mismatch and pushes): "
                 "constraints dashed")
    fig.tight_layout()
    save_figure(fig, path, dpi=90)


# --------------------------------------------------------------------------------- run
def _check_settings(ctx: Context) -> None:
    """Bad settings are reported before anything runs."""
    for name in ctx["plants"]:
        study.problem(name)
    unknown = set(ctx["disturbances"]) - set(study.DISTURBANCES)
    if unknown or not ctx["disturbances"]:
        raise ExperimentError(f"robust-mpc: disturbances must be among {study.DISTURBANCES}, "
                              f"got {ctx['disturbances']}")
    counts = {"grid": 3, "initial_states": 1, "physics_runs": 1}
    for key, least in counts.items():
        if ctx[key] < least:
            raise ExperimentError(f"robust-mpc: {key} must be at least {least}, got {ctx[key]}")
    if not ctx["duration_scale"] > 0:
        raise ExperimentError("robust-mpc: duration_scale must be > 0")
    if not (ctx["gamma_fractions"] and all(0 < f <= 1 for f in ctx["gamma_fractions"])):
        raise ExperimentError("robust-mpc: gamma_fractions must be in (0, 1] (levels up to "
                              "gamma_max; use beyond for larger ones)")
    if any(f <= 1 for f in ctx["beyond"]) or any(f <= 0 for f in ctx["iss_factors"]):
        raise ExperimentError("robust-mpc: beyond factors must exceed 1, iss_factors be > 0")
    if any(h < 1 for h in ctx["horizons"]):
        raise ExperimentError("robust-mpc: horizons must be >= 1")


def run(ctx: Context) -> Result:
    """Every part per plant (module docstring); ``quick`` shrinks grids and runs."""
    _check_settings(ctx)
    seed, show = ctx.seed, ctx.progress
    metrics: dict[str, Any] = {}
    iss_results, gamma_max, timing = {}, {}, {}
    for name in ctx["plants"]:
        prob = study.problem(name)
        duration = ctx["duration_scale"] * prob.duration
        des = study.design(prob, seed=seed)
        gamma_max[name] = des.gamma_max
        levels = {f"{f:g}": f * des.gamma_max for f in ctx["gamma_fractions"]}
        doa, masks = domain_of_attraction(des, levels, ctx["grid"], show)
        x0s = _initial_states(des, masks, ctx["grid"], ctx["initial_states"], seed)
        loops, shown = closed_loops(des, levels, x0s, tuple(ctx["disturbances"]), duration,
                                    seed, show)
        _plot_doa(des, doa, masks, levels, shown, ctx.out / f"doa_{name}.png")
        iss_results[name] = iss(des, tuple(ctx["iss_factors"]), tuple(ctx["beyond"]),
                                duration, seed, show)
        timing[name] = solve_time(prob, tuple(ctx["horizons"]), duration, seed, show)
        phys, phys_trajs, plant = physics(des, x0s, ctx["physics_runs"], duration, seed,
                                           show)
        _plot_physics(des, phys_trajs, ctx.out / f"physics_{name}.png")
        if name == "cartpole" and ctx["video"]:
            write_video(plant, phys_trajs["algorithm1_gamma_max"],
                        ctx.out / "robust_mpc_cartpole.mp4", width=480, height=360,
                        progress=show)
        metrics[name] = {
            "design": des.summary(),
            "gamma_levels": levels,
            "domain_of_attraction": doa,
            "initial_states": x0s.tolist(),
            "closed_loops": loops,
            "iss": iss_results[name],
            "beyond": beyond(des, tuple(ctx["beyond"]), x0s, duration, seed, show),
            "solve_time": timing[name],
            "physics": phys,
        }
    _plot_iss(iss_results, gamma_max, ctx.out / "iss_gain.png")
    _plot_solve_time(timing, ctx.out / "solve_time.png")
    return Result(metrics, {"note": "the document's example and its numbers are cut from "
                                    "our copy (SPEC §3); nothing to compare"})


METHOD_LABELS = {"nominal": "nominal", "algorithm1": "Algorithm 1",
                 "algorithm2_M3": "Algorithm 2, M = 3", "algorithm2_M5": "Algorithm 2, M = 5"}
"""The methods' names in docs/robust-mpc.md's tables."""
PLANT_LABELS = {"cartpole": "cart-pole", "omni": "omni"}


def _design_rows(name: str, design: dict[str, Any]) -> list[list[Any]]:
    lip = design["lipschitz"]
    rows = []
    for key in sorted(k for k in design if k.startswith("M")):
        d = design[key]
        limited = min(d["alpha_limits"], key=d["alpha_limits"].get)
        rows.append([PLANT_LABELS[name], f"{lip['value']:.4f} ({lip['sampled']:.4f}, "
                     f"{lip['refined']:.4f})", key[1:], f"{d['gamma_max']:.4g}",
                     f"{d['alpha']:.4g} ({limited})", f"{d['alpha_v']:.4g}",
                     f"{d['alpha_v_remark5']:.4g}", f"{d['terminal_level']:.4g}",
                     f"{d['lipschitz_v']:.4g}", f"{d['tightening_radii'][-1]:.3g}"])
    return rows


def _loop_rows(name: str, loops: dict[str, Any]) -> list[list[Any]]:
    rows = []
    for method in (k for k in METHOD_LABELS if k in loops):
        cases = [case for kinds in loops[method].values() for case in kinds.values()]
        rows.append([PLANT_LABELS[name], METHOD_LABELS[method],
                     sum(c["infeasible_events"] for c in cases),
                     sum(c["violating_samples"] for c in cases),
                     f"{max(c['largest_excess'] for c in cases):.2g}",
                     sum(c["runs"] for c in cases)])
    return rows


def docs_tables(folder: Path) -> dict[str, str]:
    """``Experiment.tables``: docs/robust-mpc.md's tables, per plant: ``design``,
    ``domain_of_attraction``, ``closed_loops``, ``iss``, ``beyond``, ``solve_time``,
    ``physics_gamma`` and ``physics_runs``."""
    m = record(folder)["metrics"]
    blocks = {}
    blocks["design"] = markdown_table(
        ["plant", "L_f (sampled, refined)", "M", "gamma_max", "alpha (limited by)", "alpha_v",
         "Remark 5's alpha_v", "alpha_M", "L_v", "r_N at gamma_max"],
        [r for name in m for r in _design_rows(name, m[name]["design"])],
        "Design (metrics.design): L_f with its sampled and refined estimates, per M.")
    rows = []
    for name in m:
        doa = m[name]["domain_of_attraction"]
        for level, shares in doa["feasible_fraction"].items():
            rows.append([f"{PLANT_LABELS[name]}, {level} gamma_max",
                         *(f"{100 * shares[k]:.1f} %" for k in METHOD_LABELS)])
    blocks["domain_of_attraction"] = markdown_table(
        ["plant, level", *METHOD_LABELS.values()], rows,
        "Share of the grid where the FHOCP is feasible (phase-1 violation below 1e-6).")
    blocks["closed_loops"] = markdown_table(
        ["plant", "method", "infeasible FHOCPs", "samples outside X", "largest excess",
         "runs"], [r for name in m for r in _loop_rows(name, m[name]["closed_loops"])],
        "Paper mode, every level and disturbance pooled per method.")
    blocks["iss"] = markdown_table(
        ["plant", "method", "log-log slope (gamma <= gamma_max)", "gain max bound / gamma"],
        [[PLANT_LABELS[name], METHOD_LABELS[method], f"{fit['loglog_slope']:.4f}",
          f"{fit['gain']:.4g}"]
         for name in m for method in METHOD_LABELS
         if "fit_up_to_gamma_max" in m[name]["iss"].get(method, {})
         for fit in [m[name]["iss"][method]["fit_up_to_gamma_max"]]],
        "Ultimate bound of |x| from the origin under the outward disturbance.")
    first = ("tightened_problem_missing", "initial_state_infeasible", "infeasible_fhocp",
             "constraint_violation")
    blocks["beyond"] = markdown_table(
        ["plant", "method", "tightened problem empty", "initial state infeasible",
         "infeasible FHOCP", "constraint violated"],
        [[PLANT_LABELS[name], METHOD_LABELS[method],
          *("-" if f[k] is None else f"{f[k]:g}" for k in first)]
         for name in m for method in METHOD_LABELS
         if method in m[name]["beyond"]["first_factor_at_which"]
         for f in [m[name]["beyond"]["first_factor_at_which"][method]]],
        "The first factor gamma / gamma_max at which each thing breaks (outward and bias).")
    blocks["solve_time"] = markdown_table(
        ["plant", "N", "gamma_max", "median ms", "p99 ms", "iterations (median)"],
        [[PLANT_LABELS[name], n, f"{t['gamma_max']:.2g}", f"{t['nlp_ms']['median']:.1f}",
          f"{t['nlp_ms']['p99']:.1f}", f"{t['iterations']['median']:.0f}"]
         for name in m for n, t in sorted(m[name]["solve_time"].items(),
                                          key=lambda item: int(item[0]))],
        "Algorithm 1 at its own gamma_max per horizon, IPOPT ms per step.")
    blocks["physics_gamma"] = markdown_table(
        ["plant", "measured gamma: mismatch only (max, p99)", "with pushes (max, p99)",
         "max / gamma_max", "tightening used / gamma_max"],
        [[PLANT_LABELS[name], *(f"{g[k]['max']:.2g}, {g[k]['p99']:.2g}"
                                for k in ("mismatch_only", "with_pushes")),
          f"{p['gamma_over_gamma_max']:.4g}", f"{p['tightening_used'] / p['gamma_max']:.3g}"]
         for name in m for p in [m[name]["physics"]] for g in [p["gamma_measured"]]],
        "gamma measured along nominal-NMPC closed loops on the MuJoCo plants.")
    labels = {"nominal": "nominal", "algorithm1_gamma_max": "Algorithm 1 at gamma_max",
              "algorithm1_tightened": "Algorithm 1, largest feasible tightening"}
    blocks["physics_runs"] = markdown_table(
        ["plant", "controller", "infeasible FHOCPs", "samples outside X", "largest excess",
         "ultimate bound"],
        [[PLANT_LABELS[name], labels[k], r["infeasible_events"], r["violating_samples"],
          f"{r['largest_excess']:.2g}", f"{r['ultimate_bound']:.3g}"]
         for name in m for k in labels if k in m[name]["physics"]["runs"]
         for r in [m[name]["physics"]["runs"][k]]],
        "Physics mode with pushes, per controller.")
    return blocks


EXPERIMENT = Experiment(
    name="robust-mpc",
    summary="Robust NMPC by constraint tightening (Algorithm 1 and 2 vs nominal NMPC): "
            "gamma_max, domains of attraction, ISS gain, solve time, paper and physics mode",
    run=run,
    mode="paper+physics",
    settings={"plants": ("cartpole", "omni"), "grid": 21, "initial_states": 6,
              "gamma_fractions": study.GAMMA_FRACTIONS, "disturbances": study.DISTURBANCES,
              "iss_factors": (0.01, 0.03, 0.1, 0.3, 1.0), "beyond": study.BEYOND_FACTORS,
              "horizons": (5, 10, 20, 40), "duration_scale": 1.0, "physics_runs": 4,
              "video": True},
    quick={"grid": 7, "initial_states": 1, "gamma_fractions": (1.0,), "iss_factors": (0.1, 1.0),
           "beyond": (100.0,), "horizons": (10, 20), "duration_scale": 0.25,
           "physics_runs": 1, "video": False},
    tables=docs_tables,
)
