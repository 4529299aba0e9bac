"""Plant-library speed: physics steps/s, closed-loop real-time factor, render rate, batches.

Run ``python -m plantlab.bench.plants [--quick] [--json]`` or ``plantlab bench``. Each row compares
our number with a peer measured in the same run (or with the issue's target):

- ``steps_per_s``: physics substeps per second through ``Plant.step`` (zero input) vs a
  bare ``mujoco.mj_step(nstep=...)`` loop on the same model (the wrapper's overhead;
  the pneumatic plant's peer has no chamber dynamics). ``floor_steps_per_s``: the least
  a Python step function can do (write ``ctrl``, step, copy the state out) vs the same
  bare loop, the ceiling of any per-sample wrapper.
- ``realtime_factor``: simulated / wall time of a closed-loop ``rollout`` with the
  plant's baseline controller vs the target (50x; 10x for the omni robot).
- ``render_fps_320x240``: off-screen frames/s vs the target (200 frames/s);
  ``render_fps_640x480`` vs the 320x240 rate.
- ``batch_speedup_2v1``: wall time of the same batch on 1 vs 2 threads
  (``open_loop_batch``, i.e. ``mujoco.rollout``) or 1 vs 2 worker processes
  (``closed_loop_batch``, for the pneumatic plant's chamber dynamics), vs the
  1.7x target.

The ratio column is value / peer value: >= 1 means a target is met.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from plantlab import plants
from plantlab.bench.common import best, emit, row, step_rows
from plantlab.bench.common import parser as bench_parser
from plantlab.controllers import make_controller
from plantlab.plants.batch import closed_loop_batch, open_loop_batch
from plantlab.plants.rollout import Scenario
from plantlab.plants.video import render_rate
from plantlab.studies import scenario

RTF_TARGET = {"omni": 10.0}


def _best_pair(one: Callable[[], Any], two: Callable[[], Any], repeats: int) -> tuple[float, float]:
    """Best wall times of two alternatives, run interleaved (shared machine noise)."""
    times: tuple[list[float], list[float]] = ([], [])
    for _ in range(repeats):
        for fn, out in zip((one, two), times, strict=True):
            start = time.perf_counter()
            fn()
            out.append(time.perf_counter() - start)
    return min(times[0]), min(times[1])


def baseline_setup(name: str) -> tuple[plants.Plant, Any, Scenario]:
    """The plant ``name``, its baseline controller and its default scenario."""
    plant = plants.make(name)
    task = scenario(plant)
    return plant, make_controller("baseline", plant, task.reference), task


def bench_plant(name: str, quick: bool) -> list[dict[str, Any]]:
    """All rows for one plant."""
    repeats = 2 if quick else 3
    plant = plants.make(name)
    rows = []

    samples = max(1, int(round((0.5 if quick else 2.0) / plant.dt)))
    rows += step_rows(name, plant, samples, repeats)

    plant, controller, task = baseline_setup(name)
    duration = 2.0 if quick else 10.0
    wall = best(lambda: task.run(plant, controller, duration=duration), repeats)
    rows.append(row(f"{name}/realtime_factor[{plant.baseline}]", duration / wall, "x",
                     "target", RTF_TARGET.get(name, 50.0)))

    plant.reset(task.x0)
    frames = 30 if quick else 100
    small = render_rate(plant, 320, 240, frames)
    rows.append(row(f"{name}/render_fps_320x240", small, "frames/s", "target", 200.0))
    rows.append(row(f"{name}/render_fps_640x480", render_rate(plant, 640, 480, frames),
                     "frames/s", "320x240 rate", small))

    rows.append(_batchrow(name, plant, quick))
    return rows


def _batchrow(name: str, plant: plants.Plant, quick: bool) -> dict[str, Any]:
    rng = np.random.default_rng(0)
    if plant.physics_selection() is not None:
        batch, seconds = (16, 0.5) if quick else (64, 4.0)
        nsample = max(1, int(round(seconds / plant.dt)))
        x0 = np.tile(plant.default_state(), (batch, 1))
        span = np.minimum(plant.u_max, 1.0) * 0.1
        inputs = rng.uniform(-span, span, (batch, nsample, plant.nu))
        open_loop_batch(plant, x0, inputs, nthread=2)  # warm the thread pool
        one, two = _best_pair(lambda: open_loop_batch(plant, x0, inputs, nthread=1),
                              lambda: open_loop_batch(plant, x0, inputs, nthread=2),
                              2 if quick else 7)
        label = "mujoco.rollout"
    else:
        task = scenario(plant)
        x0s = [plant.default_state() if task.x0 is None else task.x0] * (4 if quick else 16)
        duration = 4.0 if quick else 20.0
        setup = functools.partial(baseline_setup, name)

        def run(workers: int) -> Callable[[], Any]:
            return lambda: closed_loop_batch(setup, x0s, duration, workers=workers,
                                             progress=False)

        one, two = _best_pair(run(1), run(2), 1 if quick else 2)
        label = "closed-loop processes"
    return row(f"{name}/batch_speedup_2v1[{label}]", one / two, "x", "target", 1.7)


def run(quick: bool = False, names: list[str] | None = None) -> list[dict[str, Any]]:
    rows = []
    for name in names or plants.plant_names():
        rows.extend(bench_plant(name, quick))
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = bench_parser(__doc__, "shorter runs")
    parser.add_argument("--plant", action="append", help="only these plants")
    args = parser.parse_args(argv)
    emit(run(args.quick, args.plant), args.json)


if __name__ == "__main__":
    main()
