"""What the benchmark scripts share: result rows and their text table."""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np


def row(name: str, value: float, unit: str, peer: str, peer_value: float) -> dict[str, Any]:
    """One benchmark result beside its peer (values to 6 significant figures)."""
    return {"name": name, "value": float(f"{value:.6g}"), "unit": unit, "peer": peer,
            "peer_value": float(f"{peer_value:.6g}")}


def format_table(rows: list[dict[str, Any]]) -> str:
    """Rows as a text table with the ratio value / peer value."""
    width = max(len(r["name"]) for r in rows)
    peer_width = max(len(r["peer"]) for r in rows)
    lines = [f"{'benchmark':<{width}}  {'value':>12}  {'unit':<9} {'peer':<{peer_width}} "
             f"{'peer value':>12}  {'ratio':>7}"]
    for r in rows:
        ratio = r["value"] / r["peer_value"] if r["peer_value"] else float("nan")
        lines.append(f"{r['name']:<{width}}  {r['value']:>12.5g}  {r['unit']:<9} "
                     f"{r['peer']:<{peer_width}} {r['peer_value']:>12.5g}  {ratio:>7.3g}")
    return "\n".join(lines)


def parser(doc: str, quick_help: str) -> argparse.ArgumentParser:
    """The options every benchmark script takes: ``--quick`` and ``--json``."""
    p = argparse.ArgumentParser(description=doc.splitlines()[0])
    p.add_argument("--quick", action="store_true", help=quick_help)
    p.add_argument("--json", action="store_true", help="print rows as JSON")
    return p


def emit(rows: list[dict[str, Any]], as_json: bool) -> None:
    """Print the rows as a JSON list or as a table."""
    print(json.dumps(rows, indent=2) if as_json else format_table(rows))


def best(fn: Callable[[], Any], repeats: int) -> float:
    """Best wall time of ``repeats`` calls (s)."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def step_rows(name: str, plant: Any, samples: int, repeats: int) -> dict[str, Any]:
    """The ``NAME/steps_per_s`` row: ``Plant.step`` at zero input against a bare
    ``mj_step(nstep=substeps)`` loop on the same model (physics steps per second)."""
    zero = np.zeros(plant.nu)

    def wrapped() -> None:
        plant.reset()
        for _ in range(samples):
            plant.step(zero)

    def bare() -> None:
        mujoco.mj_resetData(plant.model, plant.data)
        for _ in range(samples):
            mujoco.mj_step(plant.model, plant.data, nstep=plant.substeps)

    steps = samples * plant.substeps
    return row(f"{name}/steps_per_s", steps / best(wrapped, repeats), "steps/s",
               "bare mj_step loop", steps / best(bare, repeats))
