"""The identification pipeline: excite the plant, fit an NNARX network, validate it.

Used by ``plantlab identify``, the ``pneumatic-nngpc`` experiment and the NNGPC benchmark.
Writes into the output folder: ``train.npz``/``validation_data.npz`` (datasets), ``model.npz`` (the
network), ``validation.json`` (metrics), ``training_data.png`` (like the study's Fig. 2),
``validation.png`` and, with ``sweep``, ``hidden_sweep.json``/``hidden_sweep.png`` and the
Lipschitz lag-space estimate ``lipschitz.json`` (He & Asada 1993).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from plantlab import plants
from plantlab.identification.collect import collect, loop_simulation
from plantlab.identification.dataset import Dataset
from plantlab.identification.errors import IdentificationError
from plantlab.identification.nnarx import Lags, NNARXModel
from plantlab.identification.structure import (
    best_hidden,
    hidden_sweep,
    lipschitz_orders,
    plot_sweep,
)
from plantlab.identification.training import fit_nnarx
from plantlab.identification.validation import nrmse, plot_validation, validate
from plantlab.plants.figures import plt, save_figure
from plantlab.plants.trajectory import write_json


@dataclasses.dataclass(frozen=True)
class Identified:
    """What :func:`identify` produced."""

    model: NNARXModel
    train: Dataset
    validation: Dataset
    metrics: dict[str, Any]


def collect_and_fit(
    plant_name: str,
    samples: int,
    hidden: int,
    lags: Lags,
    restarts: int = 5,
    seed: int = 0,
    progress: bool = False,
) -> Identified:
    """Collect training and validation data (``samples`` each), train and validate.

    Raises
    ------
    IdentificationError
        For a plant that is not single-input single-output, or too few samples for the lags.
    """
    min_samples = 10 * (lags.max_lag + lags.n_regressors + 1)
    if samples < min_samples:
        raise IdentificationError(
            f"{samples} samples are too few for lags {lags.as_tuple()}: use >= {min_samples}")
    plant = plants.make(plant_name)
    if plant.nu != 1 or plant.ny != 1:
        raise IdentificationError(
            f"the NNARX pipeline identifies single-input single-output plants; {plant_name} "
            f"has {plant.nu} inputs and {plant.ny} outputs")
    train = collect(plant, samples, seed=seed, progress=progress)
    val = collect(plant, samples, seed=seed + 1, progress=progress)
    result = fit_nnarx(train, lags, hidden, restarts=restarts, seed=seed, progress=progress)
    model = result.model
    metrics = validate(model, val, k=10)
    k0 = lags.max_lag
    metrics["loop_simulation_nrmse"] = nrmse(val.y[k0:], loop_simulation(model, val)[k0:])
    metrics.update({"hidden": hidden, "lags": list(lags.as_tuple()), "n_weights": model.n_weights,
                    "training_seconds": result.seconds, "training_iterations": result.iterations,
                    "training_stop": result.stop_reason, "collected_samples": samples,
                    "seed": seed})
    return Identified(model, train, val, metrics)


def identify(
    plant_name: str,
    out: Path,
    samples: int,
    hidden: int,
    lags: Lags,
    restarts: int = 5,
    seed: int = 0,
    sweep: tuple[int, ...] = (),
    progress: bool = True,
) -> Identified:
    """:func:`collect_and_fit`, then write the datasets, model, metrics and figures.

    ``sweep`` lists hidden-unit counts to compare by one-step error on the validation set.
    """
    ident = collect_and_fit(plant_name, samples, hidden, lags, restarts, seed, progress)
    model, train, val, metrics = ident.model, ident.train, ident.validation, ident.metrics
    train.save(out / "train.npz")
    val.save(out / "validation_data.npz")
    model.save(out / "model.npz")
    plot_training_data(train, out / "training_data.png")
    plot_validation(model, val, out / "validation.png")
    if sweep:
        rows = hidden_sweep(train, val, lags, hidden_units=sweep, restarts=max(1, restarts // 2),
                            seed=seed, progress=progress)
        write_json(out / "hidden_sweep.json", {"rows": rows, "best": best_hidden(rows)})
        plot_sweep(rows, out / "hidden_sweep.png")
        metrics["hidden_sweep_best"] = best_hidden(rows)
        table = lipschitz_orders(train.y, train.u, d=lags.d)
        write_json(out / "lipschitz.json", {"index": table.index, "n": table.n_values,
                                            "m": table.m_values, "suggested": table.suggest(),
                                            "table": table.format()})
        metrics["lipschitz_suggested_lags"] = [*table.suggest(), lags.d]
    write_json(out / "validation.json", metrics)
    return ident


def plot_training_data(data: Dataset, path: Path) -> Path:
    """Input and output of a dataset (the study's Fig. 2), PNG written atomically."""
    fig, (ax_u, ax_y) = plt.subplots(2, 1, figsize=(10, 5), sharex=True)
    ax_u.step(data.time, data.u, where="post", lw=0.7)
    ax_u.set_ylabel(f"{data.metadata.get('input', 'u')}")
    ax_y.plot(data.time, data.y, lw=0.9)
    ax_y.set_ylabel(f"{data.metadata.get('output', 'y')}")
    ax_y.set_xlabel("time (s)")
    for ax in (ax_u, ax_y):
        ax.grid(alpha=0.3)
    fig.suptitle(f"training data: {data.metadata.get('plant', '')}, {len(data)} samples at "
                 f"{data.dt} s")
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    return path

