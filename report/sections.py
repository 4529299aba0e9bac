"""What a report shows of one source: an experiment's output folder, a sweep's, or a
benchmark's JSON rows (``plantlab bench --json > bench.json``).

Every section carries the provenance of its numbers (command, seed, commit, package
versions), its tables and the figures and videos it links.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from plantlab.errors import PlantlabError
from plantlab.experiments.registry import experiment
from plantlab.sweeps.config import SweepError
from plantlab.sweeps.runner import column_names, flatten, read_table

MAX_SCALARS = 80
"""Scalar metrics listed for an experiment without comparisons."""
MAX_SWEEP_ROWS = 200
"""Rows of a sweep table shown (all rows stay in its Parquet file)."""


class ReportError(PlantlabError):
    """A source a report cannot read."""


@dataclasses.dataclass
class Table:
    """A captioned table of text cells."""

    caption: str
    header: list[str]
    rows: list[list[str]]


@dataclasses.dataclass
class Section:
    """One source's part of the report (``files``: figures and videos, paths relative to
    the source folder)."""

    title: str
    source: Path
    provenance: dict[str, Any]
    tables: list[Table]
    files: list[Path]
    markdown: list[str] = dataclasses.field(default_factory=list)


def cell(value: Any) -> str:
    """A number as 4 significant digits (whole numbers from 1e4 to 1e9), anything else as
    text (``-`` for none)."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.0f}" if 1e4 <= abs(value) < 1e9 else f"{value:.4g}"
    return str(value)


def relative_difference(ours: Any, document: Any) -> str:
    """``(ours - document) / |document|`` in percent, or ``-``."""
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in (ours, document)):
        return "-"
    if document == 0:
        return "-"
    return f"{100.0 * (ours - document) / abs(document):+.1f} %"


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ReportError(f"cannot read {path}: {exc}") from exc


def _media(folder: Path) -> list[Path]:
    return sorted(p.relative_to(folder) for p in folder.iterdir()
                  if p.suffix in (".png", ".mp4") and p.is_file())


def _provenance(record: dict[str, Any]) -> dict[str, Any]:
    return {key: record.get(key) for key in ("command", "seed", "quick", "mode", "commit",
                                              "versions")}


def experiment_section(folder: Path) -> Section:
    """An experiment's ``metrics.json`` (and ``tables.md``, figures, videos)."""
    record = _read_json(folder / "metrics.json")
    name = record.get("experiment")
    if not isinstance(name, str):
        raise ReportError(f"{folder / 'metrics.json'} is not an experiment's record")
    tables: list[Table] = []
    try:
        compare = experiment(name).compare
    except PlantlabError:  # an experiment of a plugin that is not installed here
        compare = None
    if compare is not None:
        try:
            rows = compare(record)
        except (KeyError, TypeError, ValueError) as exc:
            raise ReportError(f"{folder / 'metrics.json'}: not the record this version of "
                              f"{name} compares ({type(exc).__name__}: {exc}); rerun it") \
                from exc
        tables.append(Table(
            "The document's numbers, paper mode and physics mode (relative differences to "
            "the document)",
            ["quantity", "document", "paper mode", "physics mode", "paper vs doc",
             "physics vs doc"],
            [[r["quantity"], cell(r.get("document")), cell(r.get("paper")),
              cell(r.get("physics")), relative_difference(r.get("paper"), r.get("document")),
              relative_difference(r.get("physics"), r.get("document"))] for r in rows]))
    else:
        scalars = [(k, v) for k, v in flatten(record.get("metrics", {})).items()
                   if isinstance(v, int | float | str | bool)]
        tables.append(Table(f"Metrics (first {min(len(scalars), MAX_SCALARS)} of "
                            f"{len(scalars)} scalars; all in metrics.json)",
                            ["metric", "value"],
                            [[k, cell(v)] for k, v in scalars[:MAX_SCALARS]]))
    markdown = [(folder / "tables.md").read_text()] if (folder / "tables.md").is_file() else []
    return Section(f"Experiment {name}", folder, _provenance(record), tables, _media(folder),
                   markdown)


def sweep_section(folder: Path) -> Section:
    """A sweep's ``sweep.json`` and ``results.parquet``."""
    record = _read_json(folder / "sweep.json")
    try:
        rows = read_table(folder)
    except SweepError as exc:
        raise ReportError(str(exc)) from exc
    keys = [axis["key"] for axis in record.get("axes", [])]
    metrics = [k for k in column_names(rows) if k not in
               {"id", "sample", "status", "error", "artefacts", "commit", *keys}]
    header = ["id", *keys, "status", "error", *metrics]
    failed = sum(r.get("status") != "ok" for r in rows)
    caption = (f"{len(rows)} of {len(record.get('tasks', []))} tasks finished, {failed} "
               f"failed ({record.get('design')} design, seed {record.get('seed')}); "
               f"{'first ' + str(MAX_SWEEP_ROWS) + ' rows; ' if len(rows) > MAX_SWEEP_ROWS else ''}"
               "every row in results.parquet")
    table = Table(caption, header, [[_short(cell(r.get(k))) for k in header]
                                    for r in rows[:MAX_SWEEP_ROWS]])
    tables = [table]
    base = record.get("base", {})
    if "experiment" in base:
        try:
            case = experiment(base["experiment"]).cases.get(base.get("case"))
        except PlantlabError:
            case = None
        if case is not None and case.summarise is not None and rows:
            summary = case.summarise(rows)
            head = list(dict.fromkeys(k for r in summary for k in r))
            tables.insert(0, Table(f"Summary ({base['experiment']}:{base['case']})", head,
                                   [[cell(r.get(k)) for k in head] for r in summary]))
    commits = sorted({str(r.get("commit")) for r in rows})
    provenance = {**_provenance(record), "seed": record.get("seed"),
                  "commit": ", ".join(commits) if commits else record.get("commit")}
    return Section(f"Sweep {record.get('name')}", folder, provenance, tables, [])


def _short(text: str, limit: int = 120) -> str:
    """One line of at most ``limit`` characters (a long error's head)."""
    line = text.splitlines()[0] if text else text
    return line if len(line) <= limit else line[: limit - 3] + "..."


def bench_section(path: Path) -> Section:
    """A benchmark's JSON rows."""
    rows = _read_json(path)
    if not isinstance(rows, list) or not all(isinstance(r, dict) and "benchmark" in r
                                             for r in rows):
        raise ReportError(f"{path} is not plantlab bench --json output")
    header = ["benchmark", "value", "unit", "peer", "peer value", "ratio"]
    keys = ["benchmark", "value", "unit", "peer", "peer_value", "ratio"]
    table = Table("Benchmark rows (ratio = value / peer value)", header,
                  [[cell(r.get(k)) for k in keys] for r in rows])
    return Section(f"Benchmark {path.stem}", path.parent, {"file": path.name}, [table], [])


def section(source: Path) -> Section:
    """The section of any source (module docstring).

    Raises
    ------
    ReportError
        For a path that is none of them, or whose files are missing or damaged.
    """
    if source.is_file() and source.suffix == ".json":
        return bench_section(source)
    if (source / "metrics.json").is_file():
        return experiment_section(source)
    if (source / "sweep.json").is_file():
        return sweep_section(source)
    raise ReportError(f"{source} is neither an experiment's folder (metrics.json), a "
                      "sweep's (sweep.json) nor a benchmark's JSON file")
