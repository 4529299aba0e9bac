"""NNARX training speed: Levenberg-Marquardt (ours, numpy) vs torch L-BFGS and Adam.

Run ``python -m plantlab.bench.identification [--quick] [--json] [--data PATH.npz]``. The study's
model, NNARX(4, 4, 1) with 12 hidden units (121 weights), is trained from the same seeded
initial weights on 3000 samples by :func:`identification.training.train_lm` and by
:func:`identification.training.train_torch` (float64, one thread, ``lbfgs`` and ``adam``),
all on the same criterion ``PI`` (weight decay 1e-4). Rows, for each torch peer:

- ``train_seconds``: wall time of the training call (best of the repeats);
- ``criterion``: final ``PI`` (lower is better, so a ratio < 1 favours LM);
- ``iterations``: LM accepted steps vs the peer's iterations.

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
from plantlab.identification.training import TrainingResult, train_lm, train_torch  # noqa: E402
from plantlab.studies.pneumatic_servo import HIDDEN, LAGS, SAMPLES  # noqa: E402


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


def run(quick: bool = False, data: Dataset | None = None, seed: int = 0) -> list[dict[str, Any]]:
    """Bench rows (module docstring)."""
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
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = bench_parser(__doc__, "capped iterations, one repeat")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--data", type=Path, help="a Dataset .npz")
    source.add_argument("--synthetic", action="store_true",
                        help="Narendra's system instead of the pneumatic plant")
    args = parser.parse_args(argv)
    if args.data:
        data = Dataset.load(args.data)
    elif args.synthetic:
        data = synthetic_data()
    else:
        data = pneumatic_data()
    emit(run(args.quick, data), args.json)


if __name__ == "__main__":
    main()
