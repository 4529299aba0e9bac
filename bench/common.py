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


def step_rows(name: str, plant: Any, samples: int, repeats: int) -> list[dict[str, Any]]:
    """``NAME/steps_per_s``, ``Plant.step`` at zero input, and ``NAME/floor_steps_per_s``,
    the least any Python step function does (write ``ctrl``, ``mj_step(nstep=substeps)``,
    copy ``qpos`` and ``qvel`` out), each against a bare ``mj_step(nstep=substeps)`` loop on
    the same model (physics steps per second), all three from the plant's reset state (for
    the pneumatic plant the bare loops hold the reset's piston force: the same physics as
    its sealed chambers, no end-stop contact)."""
    zero = np.zeros(plant.nu)
    model, data = plant.model, plant.data

    def wrapped() -> None:
        plant.reset()
        for _ in range(samples):
            plant.step(zero)

    def floor() -> None:
        plant.reset()
        ctrl, qpos, qvel = data.ctrl, data.qpos, data.qvel
        for _ in range(samples):
            ctrl[:] = 0.0
            mujoco.mj_step(model, data, nstep=plant.substeps)
            np.concatenate([qpos, qvel])

    def bare() -> None:
        plant.reset()
        for _ in range(samples):
            mujoco.mj_step(model, data, nstep=plant.substeps)

    steps = samples * plant.substeps
    bare_rate = steps / best(bare, repeats)
    return [row(f"{name}/steps_per_s", steps / best(wrapped, repeats), "steps/s",
                "bare mj_step loop", bare_rate),
            row(f"{name}/floor_steps_per_s", steps / best(floor, repeats), "steps/s",
                "bare mj_step loop", bare_rate)]
