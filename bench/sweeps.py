"""Sweep speed-up: one sweep on one process, on every core, and on a local Ray.

Run ``python -m plantlab.bench.sweeps [--quick] [--json]`` or ``plantlab bench --suite
sweeps``. The sweep is the helicopter's feedback-linearisation pole case (4 poles x paper
and physics mode, ``DURATION`` s each: 8 tasks of about 2 s); each backend runs it
into a fresh folder, so nothing is skipped. Rows:

- ``sweep_speedup[processes, N]``: one-process wall time / N-process wall time, vs the
  1.8x target on 2 cores;
- ``sweep_speedup[ray, N]``: the same on a local Ray of N CPUs, started and warmed up
  (its workers up and plantlab imported, by a sweep of 0.5 s tasks) before the clock;
  that start-up is reported as ``ray_start_s``.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from plantlab.bench.common import emit, row
from plantlab.bench.common import parser as bench_parser
from plantlab.plants.parallel import default_workers, start_ray
from plantlab.sweeps.config import Sweep, parse
from plantlab.sweeps.runner import run_sweep

TARGET = 1.8
DURATION = 48.0


def pole_sweep(duration: float) -> Sweep:
    """The benchmark's sweep (module docstring)."""
    return parse({"sweep": {"name": "bench-poles"},
                  "base": {"experiment": "helicopter-hinf", "case": "fl_pole",
                           "params": {"duration": duration}},
                  "axis": [{"key": "pole", "values": [2.0, 4.0, 6.0, 8.0]},
                           {"key": "mode", "values": ["paper", "physics"]}]})


def _wall(sweep: Sweep, **options: Any) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        summary = run_sweep(sweep, Path(tmp) / "out", progress=False, **options)
        wall = time.perf_counter() - start
    if summary["failed"]:
        raise RuntimeError(f"benchmark sweep had {summary['failed']} failed tasks")
    return wall


def run(quick: bool = False) -> list[dict[str, Any]]:
    """The speed-up rows (``quick``: 3 s tasks)."""
    sweep = pole_sweep(3.0 if quick else DURATION)
    workers = default_workers()
    one = _wall(sweep, workers=1)
    many = _wall(sweep, workers=workers)
    rows = [row(f"sweep_speedup[processes, {workers}]", one / many, "x", "target", TARGET),
            row("sweep_wall_s[1 process]", one, "s", f"{workers} processes", many)]
    try:
        import ray
    except ImportError:
        return rows
    start = time.perf_counter()
    start_ray(workers)
    _wall(pole_sweep(0.5), backend="ray", workers=workers)  # workers up, plantlab imported
    started = time.perf_counter() - start
    try:
        on_ray = _wall(sweep, backend="ray", workers=workers)
    finally:
        ray.shutdown()
    rows += [row(f"sweep_speedup[ray, {workers}]", one / on_ray, "x", "target", TARGET),
             row("ray_start_s", started, "s", "1-process sweep", one)]
    return rows


def main() -> None:
    args = bench_parser(__doc__, "3 s tasks").parse_args()
    emit(run(args.quick), args.json)


if __name__ == "__main__":
    main()
