"""Model validation as NNSYSID's ``nnvalid``: predictions, NRMSE and residual correlations.

All prediction functions return arrays aligned with ``data.y[max_lag:]`` (the samples the
model can predict), so ``nrmse(data.y[model.lags.max_lag:], prediction)`` compares them.

- :func:`one_step`: ``yhat(t | t-1)`` from measured outputs and inputs.
- :func:`k_step`: ``yhat(t | t-k)``: the model is iterated ``k`` times from measured
  outputs up to ``t-k``, its own predictions replacing the outputs after that (inputs are
  always measured). The first ``k - 1`` targets cannot start ``k`` samples back inside
  the data; they start from the first ``max_lag`` measured samples instead (fewer steps).
- :func:`simulate`: free run from the first ``max_lag`` measured outputs
  (``k_step`` with ``k = len(data)``).
- :func:`correlation_tests`: residual autocorrelation and input-residual cross-correlation
  with the 95% bounds ``+/- 1.96 / sqrt(N)`` of a white residual independent of the input.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from plantlab.identification.dataset import Dataset
from plantlab.identification.errors import IdentificationError
from plantlab.identification.nnarx import NNARXModel
from plantlab.plants.figures import plt, save_figure


@dataclasses.dataclass(frozen=True)
class CorrelationTest:
    """A normalised correlation function with its 95% whiteness bounds.

    Attributes
    ----------
    name : str
    lags : ndarray of int
    values : ndarray
        Correlation coefficient at each lag (in [-1, 1]).
    bound : float
        ``1.96 / sqrt(N)``.
    """

    name: str
    lags: np.ndarray
    values: np.ndarray
    bound: float

    @property
    def inside_fraction(self) -> float:
        """Fraction of the lags whose value lies within ``+/- bound``."""
        return float(np.mean(np.abs(self.values) <= self.bound))

    def passed(self, min_fraction: float = 0.95) -> bool:
        """Whether at least ``min_fraction`` of the values lie inside the bounds."""
        return self.inside_fraction >= min_fraction


def _targets(model: NNARXModel, data: Dataset) -> np.ndarray:
    model.check_compatible(plant=data.metadata.get("plant"), dt=data.dt)
    return model.lags.regressors(data.y, data.u)[1]


def one_step(model: NNARXModel, data: Dataset) -> np.ndarray:
    """One-step-ahead predictions ``yhat(t | t-1)``, aligned with ``data.y[max_lag:]``."""
    _targets(model, data)
    return model.one_step(data.y, data.u)


def k_step(model: NNARXModel, data: Dataset, k: int) -> np.ndarray:
    """Recursive ``k``-step-ahead predictions ``yhat(t | t-k)`` (module docstring).

    All prediction origins are iterated together (``k`` vectorised passes).
    """
    pred, start = _predictions(model, data, k)
    target = np.arange(start, len(data))
    origin = np.maximum(target - int(k) + 1, start)
    return pred[origin - start, target - origin]


def block_prediction(model: NNARXModel, data: Dataset, k: int) -> np.ndarray:
    """Free runs of ``k`` samples restarted from the measured outputs every ``k`` samples
    (SysIdentPy's ``predict(steps_ahead=k)``): sample ``t`` is predicted ``1 + (t - t0) mod
    k`` steps ahead, so its error averages horizons 1..k. Aligned with
    ``data.y[max_lag:]``."""
    pred, start = _predictions(model, data, k)
    target = np.arange(start, len(data))
    origin = start + (target - start) // int(k) * int(k)
    return pred[origin - start, target - origin]


def _predictions(model: NNARXModel, data: Dataset, k: int) -> tuple[np.ndarray, int]:
    """``pred[o - start, i]``: ``yhat(o + i)`` from the measured outputs before ``o``, for
    every origin ``o >= start = max_lag`` and ``i < k``; and ``start``."""
    if int(k) != k or k < 1:
        raise IdentificationError(f"prediction horizon k must be an integer >= 1, got {k!r}")
    _targets(model, data)
    lags, k = model.lags, int(k)
    start, n_data = lags.max_lag, len(data)
    origins = np.arange(start, n_data)
    u = np.r_[data.u, np.zeros(k)]  # inputs past the end feed only discarded predictions
    pred = np.empty((origins.size, k))
    for i in range(k):
        t = origins + i
        ys = [pred[:, i - lag] if lag <= i else data.y[t - lag] for lag in range(1, lags.n + 1)]
        us = [u[t - lags.d - j] for j in range(lags.m)]
        pred[:, i] = model.predict(np.stack(ys + us, axis=1))
    return pred, start


def simulate(model: NNARXModel, data: Dataset) -> np.ndarray:
    """Free-run simulation from the first ``max_lag`` measured outputs, measured inputs.

    Aligned with ``data.y[max_lag:]``.
    """
    _targets(model, data)
    lags, sc = model.lags, model.scaling
    y = (data.y - sc.y_mean) / sc.y_std
    u = (data.u - sc.u_mean) / sc.u_std
    u_slots = lags.d + np.arange(lags.m)
    for t in range(lags.max_lag, len(data)):
        y[t] = model.predict_normalised(np.r_[y[t - lags.n:t][::-1], u[t - u_slots]])
    return sc.y_mean + sc.y_std * y[lags.max_lag:]


def nrmse(y: np.ndarray, yhat: np.ndarray) -> float:
    """Normalised RMS error ``sqrt(mean((y - yhat)^2)) / std(y)`` (population std).

    0 is a perfect fit; 1 is no better than predicting the mean of ``y``.
    """
    y, yhat = np.asarray(y, dtype=float), np.asarray(yhat, dtype=float)
    if y.shape != yhat.shape or y.size == 0:
        raise IdentificationError(f"nrmse needs equal, non-empty shapes: {y.shape}, {yhat.shape}")
    std = float(np.std(y))
    if std == 0:
        raise IdentificationError("nrmse is undefined for a constant signal")
    return float(np.sqrt(np.mean((y - yhat) ** 2)) / std)


def correlation(a: np.ndarray, b: np.ndarray, lags: np.ndarray) -> np.ndarray:
    """``r_ab(tau) = sum_t a(t) b(t + tau) / sqrt(sum a^2 sum b^2)`` of mean-removed signals.

    A peak at ``tau > 0`` means ``a`` leads ``b`` by ``tau`` samples.
    """
    a = np.asarray(a, dtype=float) - np.mean(a)
    b = np.asarray(b, dtype=float) - np.mean(b)
    lags = np.asarray(lags, dtype=int)
    if a.shape != b.shape or np.max(np.abs(lags)) >= a.size:
        raise IdentificationError(f"correlation needs equal lengths above the largest lag "
                                  f"{np.max(np.abs(lags))}: {a.shape}, {b.shape}")
    scale = np.sqrt((a @ a) * (b @ b))
    if scale == 0:
        raise IdentificationError("correlation of a constant signal is undefined")
    n = a.size
    return np.array([a[max(0, -tau):n - max(0, tau)] @ b[max(0, tau):n - max(0, -tau)]
                     for tau in lags]) / scale


def correlation_tests(model: NNARXModel, data: Dataset,
                      max_corr_lag: int = 25) -> tuple[CorrelationTest, CorrelationTest]:
    """Residual autocorrelation (lags 1..max_corr_lag) and input-residual cross-correlation.

    The cross-correlation ``r_ue(tau) = corr(u(t), e(t + tau))`` covers lags
    ``-max_corr_lag..max_corr_lag``; ``u`` is the input aligned with the residuals
    (``data.u[model.lags.max_lag:]``). Means are removed first. Bounds
    ``+/- 1.96 / sqrt(N)`` with ``N`` the number of residuals.
    """
    if int(max_corr_lag) != max_corr_lag or max_corr_lag < 1:
        raise IdentificationError(
            f"correlation max_corr_lag must be an integer >= 1, got {max_corr_lag!r}")
    e = _targets(model, data) - one_step(model, data)
    u = data.u[model.lags.max_lag:]
    bound = 1.96 / np.sqrt(e.size)
    auto_lags = np.arange(1, max_corr_lag + 1)
    cross_lags = np.arange(-max_corr_lag, max_corr_lag + 1)
    return (CorrelationTest("residual autocorrelation", auto_lags, correlation(e, e, auto_lags),
                            bound),
            CorrelationTest("input-residual cross-correlation", cross_lags,
                            correlation(u, e, cross_lags), bound))


def validate(model: NNARXModel, data: Dataset, k: int = 10,
             max_corr_lag: int = 25) -> dict[str, Any]:
    """NRMSE of one-step, ``k``-step and simulated outputs, and the correlation tests.

    Returns
    -------
    dict
        ``one_step_nrmse``, ``k_step_nrmse``, ``k``, ``simulation_nrmse``,
        ``residual_autocorr_inside_bounds``, ``cross_corr_inside_bounds`` (fractions of
        lags inside ``+/- correlation_bound``), ``correlation_bound``, ``residual_rms``
        (output units) and ``samples`` (residuals ``N = len(data) - max_lag``).
    """
    y = _targets(model, data)
    yhat = one_step(model, data)
    auto, cross = correlation_tests(model, data, max_corr_lag)
    return {"one_step_nrmse": nrmse(y, yhat), "k_step_nrmse": nrmse(y, k_step(model, data, k)),
            "k": int(k), "simulation_nrmse": nrmse(y, simulate(model, data)),
            "residual_autocorr_inside_bounds": auto.inside_fraction,
            "cross_corr_inside_bounds": cross.inside_fraction, "correlation_bound": auto.bound,
            "residual_rms": float(np.sqrt(np.mean((y - yhat) ** 2))), "samples": int(y.size)}


def plot_validation(model: NNARXModel, data: Dataset, path: str | Path, k: int = 10,
                    max_corr_lag: int = 25) -> Path:
    """PNG of the one-step, ``k``-step and simulated outputs and both correlation tests.

    Written atomically; returns the path.
    """
    y = _targets(model, data)
    t = data.time[model.lags.max_lag:]
    fig, axes = plt.subplots(5, 1, figsize=(8, 12))
    predictions = (("one-step prediction", one_step(model, data)),
                   (f"{k}-step prediction", k_step(model, data, k)),
                   ("simulation", simulate(model, data)))
    for ax, (label, yhat) in zip(axes[:3], predictions, strict=True):
        ax.plot(t, y, lw=1.0, color="k", label="measured")
        ax.plot(t, yhat, lw=0.9, ls="--", label=label)
        ax.set_title(f"{label}: NRMSE {nrmse(y, yhat):.4f}", fontsize=9)
        ax.set_ylabel("output", fontsize=8)
        ax.legend(fontsize=7, loc="best")
        ax.grid(alpha=0.3)
    axes[2].set_xlabel("time (s)")
    for ax, test in zip(axes[3:], correlation_tests(model, data, max_corr_lag), strict=True):
        ax.stem(test.lags, test.values, basefmt=" ")
        for sign in (-1, 1):
            ax.axhline(sign * test.bound, ls="--", lw=0.8, color="r")
        ax.set_title(f"{test.name}: {100 * test.inside_fraction:.0f}% inside "
                     f"+/-{test.bound:.3f}", fontsize=9)
        ax.set_xlabel("lag (samples)")
        ax.grid(alpha=0.3)
    fig.suptitle(f"NNARX{model.lags.as_tuple()}, {model.n_hidden} hidden units: "
                 f"{model.metadata.get('plant') or 'validation'}")
    fig.tight_layout()
    path = Path(path)
    save_figure(fig, path, dpi=100)
    return path
