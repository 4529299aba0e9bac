"""NNARX(n, m, d) models: a 2-layer MLP (tanh hidden, linear output) on lagged data.

``yhat(t) = g(y(t-1), ..., y(t-n), u(t-d), ..., u(t-d-m+1))`` (NNSYSID's ``nnarx``
convention). The network works in normalised units: every regressor entry and the target
are scaled with the output's or the input's mean and standard deviation of the training
data (stored with the weights), so

``yhat = y_mean + y_std * (w2[:-1] @ tanh(w1 @ [phi_n; 1]) + w2[-1])``,
``phi_n = (phi - mean) / std`` entrywise.

With 8 regressors and 12 hidden units the model has 12 * 9 + 13 = 121 weights, the
study's count. This module is the numpy evaluator (prediction, Jacobians, files); torch and
Levenberg-Marquardt training live in :mod:`identification.training`.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from plantlab.identification.errors import IdentificationError
from plantlab.plants.trajectory import load_arrays, package_versions, save_arrays


@dataclasses.dataclass(frozen=True)
class Lags:
    """Model orders: ``n`` output lags, ``m`` input lags, input delay ``d`` (samples)."""

    n: int
    m: int
    d: int = 1

    def __post_init__(self) -> None:
        for name in ("n", "m", "d"):
            value = getattr(self, name)
            if int(value) != value or value < (0 if name == "n" else 1):
                raise IdentificationError(
                    f"lag {name} must be an integer >= {0 if name == 'n' else 1}, got {value!r}"
                )

    @classmethod
    def parse(cls, text: str) -> Lags:
        """From ``"n,m,d"`` (e.g. ``"4,4,1"``)."""
        try:
            n, m, d = (int(v) for v in text.split(","))
        except ValueError as exc:
            raise IdentificationError(f"lags must be 'n,m,d' integers, got {text!r}") from exc
        return cls(n, m, d)

    @property
    def n_regressors(self) -> int:
        return self.n + self.m

    @property
    def max_lag(self) -> int:
        """Samples of history needed before the first prediction."""
        return max(self.n, self.d + self.m - 1)

    def regressors(self, y: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Regressor matrix ``Phi`` (N - max_lag, n + m) and targets ``y(t)``, t >= max_lag.

        Row ``t`` is ``[y(t-1) .. y(t-n), u(t-d) .. u(t-d-m+1)]``.
        """
        y = np.asarray(y, dtype=float).reshape(-1)
        u = np.asarray(u, dtype=float).reshape(-1)
        if y.shape != u.shape:
            raise IdentificationError(f"y and u differ in length: {y.size} vs {u.size}")
        k = self.max_lag
        if y.size <= k:
            raise IdentificationError(
                f"{y.size} samples are too few for lags {self.as_tuple()} (need > {k})"
            )
        t = np.arange(k, y.size)
        cols = [y[t - i] for i in range(1, self.n + 1)]
        cols += [u[t - self.d - j] for j in range(self.m)]
        return np.stack(cols, axis=1), y[k:]

    def as_tuple(self) -> tuple[int, int, int]:
        return (self.n, self.m, self.d)


@dataclasses.dataclass(frozen=True)
class Scaling:
    """Means and standard deviations of the output and input (training data)."""

    y_mean: float
    y_std: float
    u_mean: float
    u_std: float

    def __post_init__(self) -> None:
        values = dataclasses.astuple(self)
        if not np.all(np.isfinite(values)) or self.y_std <= 0 or self.u_std <= 0:
            raise IdentificationError(f"bad scaling {values}: finite, std > 0 required")

    @classmethod
    def fit(cls, y: np.ndarray, u: np.ndarray) -> Scaling:
        """From data (a constant signal gets std 1 rather than 0)."""
        ys, us = float(np.std(y)), float(np.std(u))
        return cls(float(np.mean(y)), ys if ys > 0 else 1.0, float(np.mean(u)),
                   us if us > 0 else 1.0)

    def regressor_scale(self, lags: Lags) -> tuple[np.ndarray, np.ndarray]:
        """Per-regressor ``(mean, std)`` vectors."""
        mean = np.r_[np.full(lags.n, self.y_mean), np.full(lags.m, self.u_mean)]
        std = np.r_[np.full(lags.n, self.y_std), np.full(lags.m, self.u_std)]
        return mean, std


class NNARXModel:
    """An NNARX network with its lags and scaling (see the module docstring).

    Parameters
    ----------
    lags : Lags
    w1 : ndarray, shape (hidden, n + m + 1)
        Hidden-layer weights, last column the bias.
    w2 : ndarray, shape (hidden + 1,)
        Output weights, last entry the bias.
    scaling : Scaling
    metadata : dict, optional
        Plant, sample time, training details (kept in the saved file).
    """

    def __init__(self, lags: Lags, w1: np.ndarray, w2: np.ndarray, scaling: Scaling,
                 metadata: dict[str, Any] | None = None) -> None:
        w1 = np.asarray(w1, dtype=float)
        w2 = np.asarray(w2, dtype=float).reshape(-1)
        if w1.ndim != 2 or w1.shape[1] != lags.n_regressors + 1:
            raise IdentificationError(
                f"w1 must have shape (hidden, {lags.n_regressors + 1}), got {w1.shape}")
        if w2.shape != (w1.shape[0] + 1,):
            raise IdentificationError(f"w2 must have shape ({w1.shape[0] + 1},), got {w2.shape}")
        if not (np.all(np.isfinite(w1)) and np.all(np.isfinite(w2))):
            raise IdentificationError("network weights must be finite")
        self.lags, self.w1, self.w2, self.scaling = lags, w1, w2, scaling
        self.metadata = dict(metadata or {})
        self._mean, self._std = scaling.regressor_scale(lags)

    # ------------------------------------------------------------------ structure
    @property
    def n_hidden(self) -> int:
        return self.w1.shape[0]

    @property
    def n_weights(self) -> int:
        return self.w1.size + self.w2.size

    @property
    def theta(self) -> np.ndarray:
        """All weights as one vector ``[w1.ravel(), w2]``."""
        return np.r_[self.w1.ravel(), self.w2]

    def with_theta(self, theta: np.ndarray) -> NNARXModel:
        """A copy with the weight vector ``theta`` (layout of :attr:`theta`)."""
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (self.n_weights,):
            raise IdentificationError(f"theta must have {self.n_weights} entries")
        k = self.w1.size
        return NNARXModel(self.lags, theta[:k].reshape(self.w1.shape), theta[k:], self.scaling,
                          self.metadata)

    @classmethod
    def initial(cls, lags: Lags, hidden: int, scaling: Scaling, seed: int = 0,
                metadata: dict[str, Any] | None = None) -> NNARXModel:
        """Small random weights (uniform, +/- 0.5 / sqrt(fan-in)), seeded."""
        if int(hidden) != hidden or hidden < 1:
            raise IdentificationError(f"hidden units must be an integer >= 1, got {hidden!r}")
        rng = np.random.default_rng(seed)
        fan = lags.n_regressors + 1
        w1 = rng.uniform(-1, 1, (hidden, fan)) / np.sqrt(fan)
        w2 = rng.uniform(-1, 1, hidden + 1) / np.sqrt(hidden + 1)
        return cls(lags, w1, w2, scaling, metadata)

    # ------------------------------------------------------------------ evaluation
    def normalise(self, phi: np.ndarray) -> np.ndarray:
        return (np.asarray(phi, dtype=float) - self._mean) / self._std

    def hidden(self, phi_n: np.ndarray) -> np.ndarray:
        """Hidden-unit activations ``tanh(w1 [phi_n; 1])``, shape ``(..., hidden)``."""
        return np.tanh(phi_n @ self.w1[:, :-1].T + self.w1[:, -1])

    def predict_normalised(self, phi_n: np.ndarray) -> np.ndarray:
        """Network output (normalised units) for normalised regressors ``(..., n + m)``."""
        return self.hidden(phi_n) @ self.w2[:-1] + self.w2[-1]

    def predict(self, phi: np.ndarray) -> np.ndarray:
        """One-step predictions (output units) for raw regressors ``(..., n + m)``."""
        return self.scaling.y_mean + self.scaling.y_std * self.predict_normalised(
            self.normalise(phi))

    def regressor_jacobian(self, phi: np.ndarray) -> np.ndarray:
        """``d yhat / d phi`` in raw units, shape ``(..., n + m)``."""
        hidden = self.hidden(self.normalise(phi))
        dn = ((1.0 - hidden**2) * self.w2[:-1]) @ self.w1[:, :-1]
        return dn * self.scaling.y_std / self._std

    def one_step(self, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One-step-ahead predictions ``yhat(t|t-1)`` for ``t >= max_lag``."""
        phi, _ = self.lags.regressors(y, u)
        return self.predict(phi)

    # ------------------------------------------------------------------ checks & files
    def check_compatible(self, lags: Lags | None = None, plant: str | None = None,
                         dt: float | None = None) -> None:
        """Refuse use with other lags, another plant or another sample time.

        The plant and sample-time checks apply only when both sides know them (a model
        without ``plant``/``dt`` metadata is not refused on those grounds).
        """
        if lags is not None and lags != self.lags:
            raise IdentificationError(
                f"model lags {self.lags.as_tuple()} do not match {lags.as_tuple()}")
        have = self.metadata.get("plant")
        if plant is not None and have is not None and have != plant:
            raise IdentificationError(f"model was identified on {have!r}, not {plant!r}")
        have_dt = self.metadata.get("dt")
        if dt is not None and have_dt is not None and not np.isclose(have_dt, dt):
            raise IdentificationError(f"model sample time {have_dt} s does not match {dt} s")

    def save(self, path: str | Path) -> Path:
        """Write ``path`` (.npz: w1, w2, and the metadata with lags and scaling) and ``.json``."""
        meta = {**self.metadata, "lags": list(self.lags.as_tuple()),
                "scaling": dataclasses.asdict(self.scaling), "hidden": self.n_hidden,
                "n_weights": self.n_weights, "versions": package_versions()}
        return save_arrays(path, {"w1": self.w1, "w2": self.w2}, meta, compress=False)

    @classmethod
    def load(cls, path: str | Path) -> NNARXModel:
        try:
            arrays, meta = load_arrays(path, ("w1", "w2"), "NNARX model")
            lags = Lags(*meta["lags"])
            scaling = Scaling(**meta["scaling"])
        except (KeyError, ValueError, TypeError) as exc:
            raise IdentificationError(f"{path} is not an NNARX model file: {exc}") from exc
        keep = {k: v for k, v in meta.items()
                if k not in ("lags", "scaling", "hidden", "n_weights", "versions")}
        return cls(lags, arrays["w1"], arrays["w2"], scaling, keep)
