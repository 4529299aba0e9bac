"""The experiment framework: an experiment declares its name, settings and ``run(context)``;
:func:`run_experiment` stages the output folder and writes ``metrics.json`` in one schema.

``metrics.json``::

    {"experiment": NAME, "mode": "paper+physics", "settings": {...}, "seed": N,
     "quick": false, "versions": {...}, "commit": "<git sha>[+dirty]" or null,
     "command": "plantlab run NAME ...",
     "metrics": {...}, "paper": {...}}

``settings`` are the experiment's declared defaults, with its ``quick`` overrides under
``--quick`` and the caller's overrides (``plantlab run NAME --set key=value``) on top; an
unknown setting is bad input. Figures are written with :mod:`plantlab.plants.figures`.
"""

from __future__ import annotations

import dataclasses
import shlex
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from plantlab.errors import PlantlabError
from plantlab.experiments.tables import tables_markdown
from plantlab.plants.outputs import staged_output
from plantlab.plants.trajectory import atomic_write, package_versions, source_commit, write_json


class ExperimentError(PlantlabError):
    """Bad input to an experiment: unknown name or setting, a value of the wrong type."""


@dataclasses.dataclass(frozen=True)
class Result:
    """What an experiment's ``run`` returns: its metrics, the document's numbers beside
    them, and the modes it ran (e.g. ``"paper+physics"``)."""

    metrics: dict[str, Any]
    paper: dict[str, Any] = dataclasses.field(default_factory=dict)
    mode: str = ""


@dataclasses.dataclass(frozen=True)
class Context:
    """What ``run`` gets: the (staging) output folder, seed, settings and whether to show
    progress (a terminal run) or be quick."""

    out: Path
    seed: int
    quick: bool
    settings: Mapping[str, Any]
    progress: bool = True

    def __getitem__(self, key: str) -> Any:
        """``context["duration"]``: a setting."""
        return self.settings[key]


@dataclasses.dataclass(frozen=True)
class SweepCase:
    """One run of an experiment's grid as a function of its parameters: what a sweep file
    names as ``experiment = NAME, case = CASE`` and what the experiment's own grid runs.

    Attributes
    ----------
    run : callable
        ``run(params, out) -> metrics``: module level (it is sent to worker processes),
        ``params`` every key of ``defaults`` (overridden by the sweep), ``out`` a folder
        for the run's artefacts; the metrics are scalars or lists/dicts of them.
    defaults : mapping
        Every parameter with its default.
    summary : str
        One line for ``plantlab list``.
    prepare : callable, optional
        ``prepare(params, folder) -> params``: run once in the sweep's driver before any
        task (with the defaults and the sweep's fixed parameters), for what every task
        shares (an identified model written into ``folder``); returns parameters merged
        into every task's.
    summarise : callable, optional
        ``summarise(rows) -> rows``: a sweep table's summary for reports (each row a dict
        of scalars), e.g. a Monte-Carlo's distribution per controller.
    """

    run: Callable[[dict[str, Any], Path], dict[str, Any]]
    defaults: Mapping[str, Any]
    summary: str = ""
    prepare: Callable[[dict[str, Any], Path], dict[str, Any]] | None = None
    summarise: Callable[[list[dict[str, Any]]], list[dict[str, Any]]] | None = None


@dataclasses.dataclass(frozen=True)
class Experiment:
    """A registered experiment.

    Attributes
    ----------
    name : str
        Registry name (``plantlab run NAME``).
    summary : str
        One line for ``plantlab list`` and ``--help``.
    run : callable
        ``run(context) -> Result``.
    mode : str
        The modes it runs (``"paper"``, ``"physics"``, ``"paper+physics"``, ...).
    settings : mapping
        Every setting with its default (the full run).
    quick : mapping
        Overrides for ``--quick`` (a small, fast subset).
    cases : mapping
        Named :class:`SweepCase` s: the experiment's runs as functions of parameters.
    compare : callable, optional
        ``compare(record) -> rows``: from a ``metrics.json`` record, the numbers a report
        sets side by side, each ``{"quantity", "document", "paper", "physics"}`` (``None``
        where there is none).
    tables : callable, optional
        ``tables(folder) -> {key: markdown}``: the tables its docs show, from a finished
        run's folder (its ``metrics.json`` and the files the run wrote); every run writes
        them to ``tables.md``. A doc shows block ``key`` of the run committed in
        ``docs/reports/NAME`` between ``<!-- report: docs/reports/NAME#key -->`` and
        ``<!-- /report -->``, and ``tests/test_report.py`` checks that it is the same.
    """

    name: str
    summary: str
    run: Callable[[Context], Result]
    mode: str
    settings: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    quick: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    cases: Mapping[str, SweepCase] = dataclasses.field(default_factory=dict)
    compare: Callable[[dict[str, Any]], list[dict[str, Any]]] | None = None
    tables: Callable[[Path], dict[str, str]] | None = None

    def resolve(self, quick: bool = False, overrides: Mapping[str, Any] | None = None
                ) -> dict[str, Any]:
        """The settings of a run: defaults, ``quick`` overrides, then ``overrides``.

        Raises
        ------
        ExperimentError
            For a setting the experiment does not declare, or a value whose type differs
            from the default's (numbers convert).
        """
        settings = dict(self.settings)
        if quick:
            settings.update(self.quick)
        for key, value in (overrides or {}).items():
            if key not in settings:
                known = ", ".join(sorted(settings)) or "none"
                raise ExperimentError(f"experiment {self.name} has no setting {key!r}; "
                                      f"known: {known}")
            settings[key] = _coerce(self.name, key, settings[key], value)
        return settings


def _coerce(name: str, key: str, default: Any, value: Any) -> Any:
    """``value`` in the type of ``default`` (bool, int, float, tuple or str; None: any)."""
    if default is None or isinstance(value, type(default)) and not isinstance(default, bool):
        return value
    try:
        if isinstance(default, bool):
            if isinstance(value, str) and value.lower() in ("true", "false", "1", "0"):
                return value.lower() in ("true", "1")
            if isinstance(value, int | float) and value in (0, 1):
                return bool(value)
            raise ValueError(f"{value!r} is not true or false")
        if isinstance(default, int | float) and not isinstance(value, list | tuple | str):
            converted = type(default)(value)
            if isinstance(default, int) and converted != value:
                raise ValueError(f"{value!r} is not an integer")
            return converted
        if isinstance(default, tuple):
            return tuple(value) if isinstance(value, list | tuple) else (value,)
    except (TypeError, ValueError) as exc:
        raise ExperimentError(f"experiment {name}: setting {key} = {value!r}: {exc}") from exc
    raise ExperimentError(f"experiment {name}: setting {key} needs a "
                          f"{type(default).__name__}, got {value!r}")


def run_experiment(experiment: Experiment, out: str | Path, quick: bool = False, seed: int = 0,
                   overrides: Mapping[str, Any] | None = None, progress: bool = True,
                   command: list[str] | None = None) -> dict[str, Any]:
    """Run ``experiment`` into ``out`` (staged: complete or untouched); return the record
    written as ``metrics.json`` (module docstring)."""
    settings = experiment.resolve(quick, overrides)
    commit, versions = source_commit(), package_versions()  # the code that starts the run
    with staged_output(out) as tmp:
        result = experiment.run(Context(Path(tmp), seed, quick, settings, progress))
        record = {
            "experiment": experiment.name,
            "mode": result.mode or experiment.mode,
            "settings": settings,
            "seed": seed,
            "quick": quick,
            "versions": versions,
            "commit": commit,
            "command": shlex.join(["plantlab", *command]) if command else None,
            "metrics": result.metrics,
            "paper": result.paper,
        }
        write_json(Path(tmp) / "metrics.json", record)
        if experiment.tables is not None:
            text = tables_markdown(experiment.tables(Path(tmp))).encode()
            atomic_write(Path(tmp) / "tables.md", lambda f: f.write(text))
    return record
