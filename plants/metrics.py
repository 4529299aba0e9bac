"""Metrics over a :class:`plantlab.plants.trajectory.Trajectory`, shared by every experiment.

Tracking errors and their RMS, statistics of per-sample solver figures (median, 99th
percentile), saturation, bound and constraint violations, the integral cost of a stage
cost along the run, and the time to converge.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from plantlab.plants.errors import PlantError
from plantlab.plants.trajectory import Trajectory

StageCost = Callable[[np.ndarray, np.ndarray], np.ndarray]


def tracking_error(traj: Trajectory) -> np.ndarray:
    """``y - r`` per sample, shape ``(N, ny)``."""
    return traj.output - traj.reference


def rms(values: np.ndarray) -> np.ndarray:
    """Root mean square over samples (axis 0)."""
    return np.sqrt(np.mean(np.asarray(values, float) ** 2, axis=0))


def percentiles(values: np.ndarray) -> dict[str, float]:
    """Median and 99th percentile of the finite entries (``nan`` where there are none)."""
    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    if not values.size:
        return {"median": float("nan"), "p99": float("nan")}
    return {"median": float(np.median(values)), "p99": float(np.percentile(values, 99))}


def stat_percentiles(trajs: Trajectory | Sequence[Trajectory], key: str) -> dict[str, float]:
    """:func:`percentiles` of the statistic ``key`` (e.g. ``solve_ms``) pooled over runs;
    samples where it was not recorded (NaN) are left out."""
    runs = [trajs] if isinstance(trajs, Trajectory) else list(trajs)
    return percentiles(np.concatenate([r.stats.get(key, np.array([])) for r in runs]))


def saturated_samples(traj: Trajectory) -> int:
    """Samples where any input was saturated by the plant."""
    return int(traj.saturated.any(axis=1).sum())


def violations(values: np.ndarray, bound: Any, strict: bool = False) -> int:
    """Samples (rows) where some ``|value|`` exceeds its ``bound`` (``strict``: reaches it).

    ``bound`` broadcasts against the columns of ``values``.
    """
    excess = np.abs(np.asarray(values, float)) - np.asarray(bound, float)
    outside = excess >= 0 if strict else excess > 0
    return int(np.asarray(outside).reshape(len(excess), -1).any(axis=1).sum())


def columns(traj: Trajectory, names: Sequence[str]) -> np.ndarray:
    """The trajectory's states named ``names`` (from its metadata), shape ``(N, len)``.

    Raises
    ------
    PlantError
        If a name is not among the trajectory's states.
    """
    states = list(traj.metadata.get("plant", {}).get("states", []))
    missing = [n for n in names if n not in states]
    if missing:
        raise PlantError(f"the trajectory has no states {', '.join(missing)}")
    return traj.state[:, [states.index(n) for n in names]]


def integral_cost(traj: Trajectory, stage_cost: StageCost,
                  states: Sequence[str] | None = None, input_scale: Any = 1.0) -> float:
    """``J = sum_k l(x_k, u_k) dt``: the left Riemann sum of a stage cost along the run,
    the quadrature of a zero-order-hold loop.

    Where the plant integrated the running cost itself (a ModelPlant's
    ``plant_running_cost`` statistic), that integral is returned instead (same cost by
    construction). ``states`` picks the cost's states by name (default: all), and the
    applied inputs are multiplied by ``input_scale`` (e.g. ``1 / inertia`` for a model
    whose inputs are accelerations).
    """
    if "plant_running_cost" in traj.stats:
        return float(np.sum(traj.stats["plant_running_cost"]))
    x = traj.state if states is None else columns(traj, states)
    u = np.asarray(traj.u_applied, float) * input_scale
    return float(np.sum(stage_cost(x, u)) * traj.dt)


def time_below(traj: Trajectory, tol: float) -> float | None:
    """First sample time where ``|x| < tol`` (``None`` if never)."""
    below = np.flatnonzero(np.linalg.norm(traj.state, axis=1) < tol)
    return float(traj.time[below[0]]) if below.size else None


def tracking_summary(traj: Trajectory) -> dict[str, Any]:
    """Tracking errors per output, input peaks, saturation and solve times of a run."""
    err = tracking_error(traj)
    names = traj.metadata["plant"]["outputs"]
    return {
        "rms_error": dict(zip(names, rms(err).tolist(), strict=True)),
        "max_abs_error": dict(zip(names, np.abs(err).max(axis=0).tolist(), strict=True)),
        "final_error": dict(zip(names, err[-1].tolist(), strict=True)),
        "max_abs_input": np.abs(traj.u_applied).max(axis=0).tolist(),
        "saturated_samples": saturated_samples(traj),
        "solve_ms": stat_percentiles(traj, "solve_ms"),
    }


def constraint_violation_steps(traj: Trajectory) -> dict[str, int]:
    """Samples where each recorded constraint was violated (excess ``> 0``)."""
    return {name: int(np.sum(excess > 0)) for name, excess in traj.constraints.items()}


def cvar(values: Sequence[float], fraction: float = 0.1) -> float:
    """Conditional value at risk: the mean of the worst (largest) ``ceil(fraction n)``
    values (at least one)."""
    values = np.sort(np.asarray(values, float))[::-1]
    if not values.size or not 0 < fraction <= 1:
        raise PlantError("cvar needs values and a fraction in (0, 1]")
    return float(values[: max(1, int(np.ceil(fraction * values.size)))].mean())


def run_set_summary(runs: Sequence[Trajectory | str],
                    failed: Callable[[Trajectory], bool] | None = None,
                    fraction: float = 0.1) -> dict[str, Any]:
    """Statistics of a set of runs of one scenario (safe-control-gym's metric set).

    Parameters
    ----------
    runs : sequence of Trajectory or str
        The runs; a string stands for a run that raised (a diverged simulation, a
        non-finite input) and counts as a failure.
    failed : callable, optional
        Whether a finished run failed (default: it violated a recorded constraint).
    fraction : float
        The worst fraction of the CVaR (default the worst 10 %).

    Returns
    -------
    dict
        ``runs``, ``failures``, ``failure_rate``; ``rmse`` (per finished run the RMS of
        ``|y - r|`` over samples): ``mean``, ``std``, ``median``, ``worst``, ``cvar``;
        ``constraint_violation_steps`` (total and per constraint), ``saturation_s`` (time
        with a saturated input: mean and max per run) and ``solve_ms`` (median and 99th
        percentile pooled over runs).
    """
    if not runs:
        raise PlantError("run_set_summary needs at least one run")
    finished = [r for r in runs if isinstance(r, Trajectory)]
    failed = failed or (lambda t: any(v > 0 for v in constraint_violation_steps(t).values()))
    failures = (len(runs) - len(finished)) + sum(bool(failed(t)) for t in finished)
    rmse = [float(np.sqrt(np.mean(np.sum(tracking_error(t) ** 2, axis=1))))
            for t in finished]
    steps: dict[str, int] = {}
    for t in finished:
        for name, count in constraint_violation_steps(t).items():
            steps[name] = steps.get(name, 0) + count
    saturation = [saturated_samples(t) * t.dt for t in finished]
    out: dict[str, Any] = {"runs": len(runs), "failures": failures,
                           "failure_rate": failures / len(runs),
                           "constraint_violation_steps": {"total": sum(steps.values()),
                                                          **steps}}
    if finished:
        out["rmse"] = {"mean": float(np.mean(rmse)), "std": float(np.std(rmse)),
                       "median": float(np.median(rmse)), "worst": float(np.max(rmse)),
                       "cvar": cvar(rmse, fraction), "cvar_fraction": fraction}
        out["saturation_s"] = {"mean": float(np.mean(saturation)),
                               "max": float(np.max(saturation))}
        out["solve_ms"] = stat_percentiles(finished, "solve_ms")
    return out
