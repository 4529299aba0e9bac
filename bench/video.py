"""Video rendering: what the readout, the reference ghost and the plot panel cost.

Run ``python -m plantlab.bench.video [--quick] [--json]``. Per plant, frames per second of
a video panel (scene update, render, and the annotations: :mod:`plantlab.plants.video`) at
640x480 along a 5 s baseline run, with the readout, with readout and ghost, and with the
plot panel beside, each beside the bare scene (target: with the readout at least 0.8 of
it); the best of 5 interleaved rounds of 50 frames each, as the shared machine's timing
noise is larger than the differences measured. ``--quick``: the cart-pole only, one round
of 30 frames.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from plantlab.bench.common import emit, row
from plantlab.bench.common import parser as bench_parser

FRAMES, QUICK_FRAMES, ROUNDS = 50, 30, 5
PLANTS = ("pneumatic", "cartpole", "omni", "helicopter", "arm")
VARIANTS = {"readout": (False, True, False), "readout_ghost": (True, True, False),
            "readout_ghost_plot": (True, True, True)}


def _rates(plant: Any, traj: Any, times: np.ndarray, frames: int, rounds: int
           ) -> dict[str, float]:
    """Best frames/s per variant over ``rounds`` interleaved rounds of ``frames`` frames."""
    from plantlab.plants.video import Panel

    variants = {"bare": (False, False, False), **VARIANTS}
    panels = {k: Panel(plant, traj, times, 640, 480, None, *v, None)
              for k, v in variants.items()}
    best = dict.fromkeys(variants, 0.0)
    try:
        for panel in panels.values():
            panel.frame(0)  # GL context and first upload not timed
        for _ in range(rounds):
            for name, panel in panels.items():
                start = time.perf_counter()
                for i in range(frames):
                    panel.frame(i % len(times))
                best[name] = max(best[name], frames / (time.perf_counter() - start))
    finally:
        for panel in panels.values():
            panel.close()
    return best


def run(quick: bool = False) -> list[dict[str, Any]]:
    from plantlab import plants
    from plantlab.controllers import make_controller
    from plantlab.studies import scenario

    frames, rounds = (QUICK_FRAMES, 1) if quick else (FRAMES, ROUNDS)
    rows = []
    for name in (("cartpole",) if quick else PLANTS):
        plant = plants.make(name)
        task = scenario(plant)
        traj = task.run(plant, make_controller("baseline", plant, task.reference),
                        duration=5.0)
        rates = _rates(plant, traj, np.arange(0.0, 5.0, 1.0 / 30.0), frames, rounds)
        for label in VARIANTS:
            target = "target 0.8 x bare scene" if label == "readout" else "bare scene"
            rows.append(row(f"video/{name}/fps_640x480_{label}", rates[label], "frames/s",
                            target, rates["bare"]))
    return rows


def main() -> None:
    args = bench_parser(__doc__, "the cart-pole only, 30 frames").parse_args()
    emit(run(args.quick), args.json)


if __name__ == "__main__":
    main()
