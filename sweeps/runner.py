"""Run a sweep: every task once, each committed as its own row, resumable.

Output folder::

    sweep.json            the checked sweep, its tasks, versions and commit
    rows/ID.json          one finished task (written atomically: present means done)
    runs/ID/...           the task's artefacts (trajectory.npz and scenario.toml for a
                          scenario base; whatever the case writes)
    results.parquet       one row per task of the sweep (rebuilt from rows/ as tasks
                          finish and at the end)

A rerun skips every task with a row, so a killed sweep loses only the tasks in flight; a
task that raises is a row with ``status = "error"`` and its ``error``.
"""

from __future__ import annotations

import json
import shlex
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from plantlab.experiments.registry import experiment
from plantlab.plants.outputs import check_output_dir
from plantlab.plants.parallel import Outcome, run_tasks
from plantlab.plants.trajectory import atomic_write, package_versions, source_commit, write_json
from plantlab.scenarios import file as scenario_file
from plantlab.sweeps.config import Sweep, SweepError, Task, with_values

TABLE = "results.parquet"
TABLE_EVERY_S = 5.0
"""Seconds between rebuilds of the table while a sweep runs."""


def flatten(metrics: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested metrics as flat columns: ``{"a": {"b": 1}, "c": [2, 3]}`` ->
    ``{"a.b": 1, "c[0]": 2, "c[1]": 3}``."""
    out: dict[str, Any] = {}
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        elif isinstance(value, list | tuple):
            out.update(flatten({f"[{i}]": v for i, v in enumerate(value)}, name))
        else:
            out[name] = value
    return out


def execute(job: tuple[dict[str, Any], Task, str]) -> dict[str, Any]:
    """Run one task (in a worker): ``{"metrics": flat metrics, "artefacts": paths}``,
    the paths relative to the sweep's folder."""
    base, task, folder = job
    out = Path(folder)
    run_dir = out / "runs" / task.id
    run_dir.mkdir(parents=True, exist_ok=True)
    if "scenario" in base:
        metrics = _scenario_run(base["scenario"], task, run_dir)
    else:
        case = experiment(base["experiment"]).cases[base["case"]]
        params = {**case.defaults, **base["params"], **task.values}
        metrics = case.run(params, run_dir)
    artefacts = sorted(str(p.relative_to(out)) for p in run_dir.rglob("*") if p.is_file()
                       and not p.name.startswith("."))
    return {"metrics": flatten(metrics), "artefacts": artefacts}


def _scenario_run(scenario: dict[str, Any], task: Task, run_dir: Path) -> dict[str, Any]:
    resolved = scenario_file.resolve(with_values(scenario, task.values))
    traj, plant = scenario_file.run(resolved, metadata={"sweep_task": task.id})
    scenario_file.save(run_dir, traj, resolved)
    return scenario_file.summary(traj, plant)


def row(task: Task, outcome: Outcome, commit: str | None = None) -> dict[str, Any]:
    """The table row of a finished task (axis values, status, error, wall time, the
    commit that ran it, metrics, artefacts)."""
    result = outcome.value or {}
    head: dict[str, Any] = {"id": task.id}
    if task.sample is not None:
        head["sample"] = task.sample
    head.update(task.values)
    head.update({"status": "ok" if outcome.error is None else "error",
                 "error": outcome.error, "wall_s": outcome.wall_s, "commit": commit})
    metrics = {(f"metric.{k}" if k in head else k): v
               for k, v in result.get("metrics", {}).items()}
    return {**head, **metrics, "artefacts": result.get("artefacts", [])}


def finished_ids(out: Path, retry_failed: bool = False) -> set[str]:
    """Ids of the tasks with a committed row in ``out`` (with ``retry_failed``, only those
    whose row is ``ok``)."""
    rows = out / "rows"
    if not rows.is_dir():
        return set()
    if not retry_failed:
        return {p.stem for p in rows.glob("*.json")}
    return {p.stem for p in rows.glob("*.json")
            if _load_row(p).get("status") == "ok"}


def _load_row(path: Path) -> dict[str, Any]:
    return _load_json(path, "row", "delete it to rerun the task")


def _load_json(path: Path, what: str, remedy: str) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SweepError(f"damaged {what} {path}: {exc}; {remedy}") from exc


def _plain(value: Any) -> Any:
    """JSON for numpy scalars and arrays a case may return; text for anything else."""
    if isinstance(value, np.generic | np.ndarray):
        return value.tolist()
    return str(value)


def read_rows(out: Path, tasks: Iterable[Task]) -> list[dict[str, Any]]:
    """The committed rows of ``tasks`` in task order (missing ones left out).

    Raises
    ------
    SweepError
        For a row file that is not valid JSON (a damaged folder).
    """
    paths = [out / "rows" / f"{task.id}.json" for task in tasks]
    return [_load_row(path) for path in paths if path.is_file()]


def write_table(rows: list[dict[str, Any]], path: Path) -> Path:
    """Write ``rows`` as one Parquet table, atomically. Columns: the union of the rows'
    keys in first-seen order; a column mixing numbers with text (a metric that is
    ``"diverged"`` in some rows) keeps its numbers, the text going to ``NAME.text``; any
    other mixture is stored as JSON text."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrays = {}
    for name in column_names(rows):
        values = [r.get(name) for r in rows]
        try:
            arrays[name] = pa.array(values)
            continue
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            pass
        numbers = [v if _is_number(v) else None for v in values]
        if any(v is not None for v in numbers) and all(
                _is_number(v) or v is None or isinstance(v, str) for v in values):
            arrays[name] = pa.array(numbers, pa.float64())
            arrays[f"{name}.text"] = pa.array([v if isinstance(v, str) else None
                                               for v in values])
        else:
            arrays[name] = pa.array([None if v is None else json.dumps(v) for v in values])
    table = pa.table(arrays) if arrays else pa.table({"id": pa.array([], pa.string())})
    atomic_write(path, lambda f: pq.write_table(table, f))
    return path


def column_names(rows: Iterable[dict[str, Any]]) -> list[str]:
    """The union of the rows' keys, in first-seen order (a sweep table's columns)."""
    columns: dict[str, None] = {}
    for r in rows:
        columns.update(dict.fromkeys(r))
    return list(columns)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def read_table(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a sweep's Parquet table.

    Raises
    ------
    SweepError
        For a missing or damaged table.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    if path.is_dir():
        path = path / TABLE
    try:
        return pq.read_table(path).to_pylist()
    except (OSError, pa.ArrowInvalid) as exc:
        raise SweepError(f"cannot read the sweep table {path}: {exc}") from exc


def run_sweep(sweep: Sweep, out: str | Path, backend: str = "processes",
              workers: int | None = None, address: str | None = None,
              progress: bool = True, command: list[str] | None = None,
              retry_failed: bool = False) -> dict[str, Any]:
    """Run every task of ``sweep`` without a row in ``out`` (with ``retry_failed``, also
    those whose row is an error); return a summary ``{"tasks", "skipped", "ran",
    "failed", "table"}`` (module docstring). A case's ``prepare`` runs first, once, here.

    Raises
    ------
    SweepError
        If ``out`` holds a different sweep (another name or base), or a damaged row.
    PlantError
        For an output folder that cannot be written.
    """
    out = Path(out)
    check_output_dir(out)
    out.mkdir(parents=True, exist_ok=True)
    tasks = sweep.tasks()
    record_path = out / "sweep.json"
    invocation = {"command": shlex.join(["plantlab", *command]) if command else None,
                  "commit": source_commit(), "versions": package_versions(),
                  "backend": backend, "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    invocations = []
    if record_path.is_file():
        previous = _load_json(record_path, "sweep record", "use a new --out folder")
        if (previous.get("fingerprint"), previous.get("name")) != (sweep.fingerprint(),
                                                                    sweep.name):
            raise SweepError(f"{out} holds another sweep ({previous.get('name')}, or a "
                             "different base); use a new --out folder")
        invocations = previous.get("invocations", [])
    write_json(record_path, {**sweep.describe(), "fingerprint": sweep.fingerprint(),
                             "tasks": [{"id": t.id, "sample": t.sample, "values": t.values}
                                       for t in tasks],
                             **invocation, "invocations": [*invocations, invocation]})
    done = finished_ids(out, retry_failed)
    todo = [t for t in tasks if t.id not in done]
    base = _prepared(sweep.base, out) if todo else sweep.base
    failed, last_table = 0, time.monotonic()
    jobs = [(base, t, str(out)) for t in todo]
    for index, outcome in run_tasks(execute, jobs, backend, workers, address, progress,
                                    desc=sweep.name):
        line = row(todo[index], outcome, invocation["commit"])
        failed += line["status"] != "ok"
        text = json.dumps(line, default=_plain).encode()  # keys in column order
        atomic_write(out / "rows" / f"{todo[index].id}.json", lambda f, t=text: f.write(t))
        if time.monotonic() - last_table > TABLE_EVERY_S:
            write_table(read_rows(out, tasks), out / TABLE)
            last_table = time.monotonic()
    table = write_table(read_rows(out, tasks), out / TABLE)
    return {"tasks": len(tasks), "skipped": len(tasks) - len(todo), "ran": len(todo),
            "failed": failed, "table": str(table)}


def _prepared(base: dict[str, Any], out: Path) -> dict[str, Any]:
    """The base with its case's ``prepare`` applied (once, in the driver)."""
    if "experiment" not in base:
        return base
    case = experiment(base["experiment"]).cases[base["case"]]
    if case.prepare is None:
        return base
    extra = case.prepare({**case.defaults, **base["params"]}, out / "shared")
    return {**base, "params": {**base["params"], **extra}}
