"""NNARX training speed: Levenberg-Marquardt (ours, numpy) vs torch L-BFGS and Adam; and
NNARX accuracy against SysIdentPy's polynomial NARX (FROLS) and NARXNN.

Run ``python -m plantlab.bench.identification [--quick] [--json] [--data PATH.npz]``. The study's
model, NNARX(4, 4, 1) with 12 hidden units (121 weights), is trained from the same seeded
initial weights on 3000 samples by :func:`identification.training.train_lm` and by
:func:`identification.training.train_torch` (float64, one thread, ``lbfgs`` and ``adam``),
all on the same criterion ``PI`` (weight decay 1e-4). Rows, for each torch peer:

- ``train_seconds``: wall time of the training call (best of the repeats);
- ``criterion``: final ``PI`` (lower is better, so a ratio < 1 favours LM);
- ``iterations``: LM accepted steps vs the peer's iterations.

On the pneumatic data, :func:`peer_scores` adds ``nnarx/peer/*`` rows: the study's
NNARX trained as the pipeline does (5 LM restarts; 1 with ``--quick``) against
SysIdentPy's FROLS (polynomial degree 2, lags 4/4, AIC) and NARXNN (the same lags, 12
tanh units, Adam; 30 epochs with ``--quick``, else 300), fitted on the same training data
and scored on a second collection (seed + 1): validation NRMSE one step ahead, 10 steps
ahead (pure: each sample from the measurements 10 samples before it) and in SysIdentPy's
blocks of 10 (``predict(steps_ahead=10)``: free runs restarted every 10 samples, so the
error averages horizons 1-10), and training seconds.

By default the data are 3000 samples collected from the MuJoCo pneumatic servo as the
study's pipeline collects them (:func:`identification.collect.collect`); ``--data`` takes
a Dataset file, and ``--synthetic`` a synthetic second-order nonlinear system
(Narendra & Parthasarathy 1990, example 2:
``y(t) = y(t-1) y(t-2) (y(t-1) + 2.5) / (1 + y(t-1)^2 + y(t-2)^2) + u(t-1)``) driven by
random steps with output noise. Both sides run on one thread (``OPENBLAS_NUM_THREADS=1``
unless set, torch ``threads=1``): on a shared 2-core machine a second BLAS thread made
the LM iterations up to 25x slower. ``--quick`` caps the iterations (LM and L-BFGS 100,
Adam 1000) and times one repeat.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from plantlab import plants  # noqa: E402
from plantlab.bench.common import emit, row  # noqa: E402
from plantlab.bench.common import parser as bench_parser
from plantlab.identification.collect import collect  # noqa: E402
from plantlab.identification.dataset import Dataset  # noqa: E402
from plantlab.identification.nnarx import NNARXModel, Scaling  # noqa: E402
from plantlab.identification.training import (  # noqa: E402
    TrainingResult,
    fit_nnarx,
    train_lm,
    train_torch,
)
from plantlab.identification.validation import (  # noqa: E402
    block_prediction,
    k_step,
    nrmse,
    one_step,
)
from plantlab.studies.pneumatic_servo import HIDDEN, LAGS, SAMPLES  # noqa: E402

#: the horizon of the peer comparison (the NNGPC's N2)
PEER_K = 10


def synthetic_data(samples: int = SAMPLES, noise: float = 0.02, seed: int = 0) -> Dataset:
    """Narendra's second-order nonlinear system (module docstring), random-step input."""
    rng = np.random.default_rng(seed)
    hold = rng.integers(1, 8, samples)
    u = np.repeat(rng.uniform(-1.5, 1.5, samples), hold)[:samples]
    y = np.zeros(samples)
    for t in range(2, samples):
        y[t] = (y[t - 1] * y[t - 2] * (y[t - 1] + 2.5) / (1 + y[t - 1] ** 2 + y[t - 2] ** 2)
                + u[t - 1])
    y += noise * rng.standard_normal(samples)
    return Dataset(u, y, 1.0, {"plant": "narendra2", "excitation": "random steps",
                                "noise_std": noise, "seed": seed})


def pneumatic_data(samples: int = SAMPLES, seed: int = 0) -> Dataset:
    """Training data from the MuJoCo pneumatic servo, collected as the study does."""
    return collect(plants.make("pneumatic"), samples, seed=seed)


def _trainers(quick: bool) -> dict[str, Any]:
    cap = {"max_iter": 100} if quick else {}
    adam = {"max_iter": 1000} if quick else {}
    return {"lm": lambda m, d: train_lm(m, d, **cap),
            "torch lbfgs": lambda m, d: train_torch(m, d, optimiser="lbfgs", **cap),
            "torch adam": lambda m, d: train_torch(m, d, optimiser="adam", **adam)}


def _best_run(train: Any, model: NNARXModel, data: Dataset, repeats: int) -> TrainingResult:
    """The run with the shortest training time (the trainers are deterministic)."""
    return min((train(model, data) for _ in range(repeats)), key=lambda r: r.seconds)


def run(quick: bool = False, data: Dataset | None = None, seed: int = 0
        ) -> list[dict[str, Any]]:
    """Bench rows (module docstring); the SysIdentPy rows on the default (collected
    pneumatic) data only, whose validation set is a second collection."""
    peers = data is None
    data = data or pneumatic_data(seed=seed)
    model = NNARXModel.initial(LAGS, HIDDEN, Scaling.fit(data.y, data.u), seed,
                               {"plant": data.metadata.get("plant"), "dt": data.dt})
    repeats = 1 if quick else 3
    train_torch(model, data, max_iter=2)  # torch's one-off start-up (about 1 s) is not timed
    results = {name: _best_run(train, model, data, repeats)
               for name, train in _trainers(quick).items()}
    ours = results.pop("lm")
    rows = []
    for peer, result in results.items():
        rows += [row("nnarx121/train_seconds", ours.seconds, "s", peer, result.seconds),
                 row("nnarx121/criterion", ours.criterion, "PI", peer, result.criterion),
                 row("nnarx121/iterations", ours.iterations, "it", peer, result.iterations)]
    if peers:
        try:
            scores = peer_scores(data, pneumatic_data(len(data), seed=seed + 1), quick, seed)
        except ImportError as exc:  # sysidentpy is in the dev extra only
            print(f"bench identification: no SysIdentPy comparison ({exc})", file=sys.stderr)
        else:
            rows += peer_rows(scores)
    return rows


def sysidentpy_k_step(model: Any, x: np.ndarray, y: np.ndarray, k: int) -> np.ndarray:
    """Pure ``k``-step-ahead predictions of a SysIdentPy model (each sample from the
    measured outputs ``k`` samples before it): the last sample of each of its
    ``predict(steps_ahead=k)`` blocks, over ``k`` shifted starts. Aligned with
    ``y[max_lag:]``; samples no block ends on before ``max_lag + k - 1`` are NaN."""
    out = np.full(len(y), np.nan)
    lag = model.max_lag
    for shift in range(k):
        pred = model.predict(X=x[shift:], y=y[shift:], steps_ahead=k)[:, 0]
        ends = np.arange(lag + k - 1, len(pred), k)
        out[shift + ends] = pred[ends]
    return out[lag:]


def _scores(y: np.ndarray, one: np.ndarray, kth: np.ndarray, block: np.ndarray,
            seconds: float, k: int) -> dict[str, float]:
    """NRMSEs on the same samples for every model (the pure ``k``-step error from the
    ``k``-th target on, where every model has a full-horizon prediction)."""
    return {"one_step_nrmse": nrmse(y, one), "k_step_nrmse": nrmse(y[k - 1:], kth[k - 1:]),
            "block_nrmse": nrmse(y, block), "train_seconds": seconds}


def peer_scores(train: Dataset, validation: Dataset, quick: bool = False, seed: int = 0,
                k: int = PEER_K) -> dict[str, dict[str, float]]:
    """Ours (LM, the study's NNARX(4,4,1), 12 units), SysIdentPy's polynomial NARX (FROLS,
    degree 2, lags 4/4, AIC over 15 terms) and its ``NARXNN`` (the same lags, 12 tanh
    units, Adam) on the same data: validation NRMSE one step, ``k`` steps (pure) and in
    SysIdentPy's blocks of ``k``, and training seconds."""
    import time

    import torch
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.model_structure_selection import FROLS
    from sysidentpy.neural_network import NARXNN

    xt, yt = train.u[:, None], train.y[:, None]
    xv, yv = validation.u[:, None], validation.y[:, None]
    target = validation.y[LAGS.max_lag:]
    start = time.perf_counter()
    ours = fit_nnarx(train, LAGS, HIDDEN, restarts=1 if quick else 5, seed=seed).model
    scores = {"ours (LM)": _scores(target, one_step(ours, validation),
                                   k_step(ours, validation, k),
                                   block_prediction(ours, validation, k),
                                   time.perf_counter() - start, k)}
    torch.manual_seed(seed)
    peers = {
        "SysIdentPy FROLS": FROLS(order_selection=True, n_info_values=15, ylag=4, xlag=4,
                                  info_criteria="aic", basis_function=Polynomial(degree=2)),
        "SysIdentPy NARXNN": NARXNN(
            ylag=4, xlag=4, basis_function=Polynomial(degree=1), epochs=30 if quick else 300,
            net=torch.nn.Sequential(torch.nn.Linear(8, HIDDEN), torch.nn.Tanh(),
                                    torch.nn.Linear(HIDDEN, 1)),  # float32, its dtype
            random_state=seed),
    }
    for name, peer in peers.items():
        start = time.perf_counter()
        peer.fit(X=xt, y=yt)
        seconds = time.perf_counter() - start
        lag = peer.max_lag
        scores[name] = _scores(target, peer.predict(X=xv, y=yv, steps_ahead=1)[lag:, 0],
                               sysidentpy_k_step(peer, xv, yv, k),
                               peer.predict(X=xv, y=yv, steps_ahead=k)[lag:, 0], seconds,
                               k)
    return scores


def peer_rows(scores: dict[str, dict[str, float]]) -> list[dict[str, Any]]:
    """Ours against each SysIdentPy model, per score."""
    ours = scores["ours (LM)"]
    return [row(f"nnarx/peer/{metric}", ours[metric], "NRMSE" if "nrmse" in metric else "s",
                name, value[metric])
            for name, value in scores.items() if name != "ours (LM)" for metric in value]


def main(argv: list[str] | None = None) -> None:
    parser = bench_parser(__doc__, "capped iterations, one repeat")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--data", type=Path, help="a Dataset .npz")
    source.add_argument("--synthetic", action="store_true",
                        help="Narendra's system instead of the pneumatic plant")
    args = parser.parse_args(argv)
    data = None
    if args.data:
        data = Dataset.load(args.data)
    elif args.synthetic:
        data = synthetic_data()
    emit(run(args.quick, data), args.json)


if __name__ == "__main__":
    main()
