"""Sweep files (TOML): a base run and axes, expanded into tasks with stable ids.

A file::

    [sweep]
    name = "cartpole-masses"        # default: the file's stem
    design = "grid"                 # grid: every combination | sample: `samples` draws
    samples = 32                    # sample design: draws of the random axes
    seed = 0                        # seeds every random draw

    [base]                          # one of:
    scenario = "cartpole.toml"      #   a scenario file (relative to this file), or an
                                    #   inline [base.scenario] table (plantlab simulate's form)
    # experiment = "rehab-arm"      #   a registered experiment's case function:
    # case = "robustness"           #   its name, fixed parameters in [base.params]

    [[axis]]
    key = "plant.params.pole_mass"  # scenario: a dotted key into the scenario table;
    values = [0.1, 0.2, 0.5]        # case: a parameter name
    [[axis]]
    key = "seed"
    range = [0, 4]                  # integers 0..3; [start, stop, num] for num floats
    [[axis]]                        # (linspace, stop included)
    key = "plant.params.cart_mass"
    uniform = [0.5, 1.5]            # seeded draws: uniform, log_uniform [low, high],
    count = 3                       # normal [mean, std]; `count` of them in a grid

In a grid every axis is a list (``values``, ``range``, or ``count`` draws) and the tasks
are their product; in a sample the random axes are drawn ``samples`` times together and
every draw is crossed with the list axes (so every controller of a ``values`` axis meets
the same draws: a paired comparison). A task's id is a hash of the base (scenario files
inlined) and its values (and its sample number), so it is the same on every machine and
every rerun.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from plantlab.errors import PlantlabError
from plantlab.experiments.registry import experiment
from plantlab.scenarios import file as scenario_file

DESIGNS = ("grid", "sample")
DRAWS = ("uniform", "log_uniform", "normal")
AXIS_KINDS = ("values", "range", *DRAWS)


class SweepError(PlantlabError):
    """A sweep file that cannot be read or does not describe a sweep."""


@dataclasses.dataclass(frozen=True)
class Task:
    """One run of a sweep: its stable ``id``, the axes' ``values`` and, in a sample design,
    its ``sample`` number."""

    id: str
    values: dict[str, Any]
    sample: int | None = None


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A checked sweep file: ``base`` is ``{"scenario": table}`` or ``{"experiment": name,
    "case": name, "params": table}``; ``axes`` the axis tables in file order."""

    name: str
    design: str
    samples: int
    seed: int
    base: dict[str, Any]
    axes: tuple[dict[str, Any], ...]

    def tasks(self) -> list[Task]:
        """Every task, in a deterministic order."""
        if self.design == "grid":
            lists = [axis_values(axis, self.seed, i) for i, axis in enumerate(self.axes)]
            combos = itertools.product(*lists) if lists else [()]
            return [self._task(dict(zip(self.keys, combo, strict=True)))
                    for combo in combos]
        rng = np.random.default_rng(self.seed)
        drawn = [a for a in self.axes if _random(a)]
        listed = [a for a in self.axes if not _random(a)]
        lists = [axis_values(a, self.seed, i) for i, a in enumerate(listed)]
        out = []
        for k in range(self.samples):
            draw = {a["key"]: _draw(a, rng) for a in drawn}
            for combo in itertools.product(*lists):
                values = {**draw, **dict(zip((a["key"] for a in listed), combo, strict=True))}
                out.append(self._task({key: values[key] for key in self.keys}, k))
        return out

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(axis["key"] for axis in self.axes)

    def fingerprint(self) -> str:
        """Hash of the base a task's id depends on."""
        return _hash({"base": self.base})

    def _task(self, values: dict[str, Any], sample: int | None = None) -> Task:
        key = {"base": self.fingerprint(), "values": values}
        if sample is not None:
            key["sample"] = sample
        return Task(_hash(key)[:12], values, sample)

    def describe(self) -> dict[str, Any]:
        """JSON-serialisable form (written as ``sweep.json``)."""
        return {"name": self.name, "design": self.design, "samples": self.samples,
                "seed": self.seed, "base": self.base, "axes": list(self.axes)}


def _hash(value: Any) -> str:
    return hashlib.sha256(json.dumps(value, sort_keys=True, default=str).encode()).hexdigest()


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise SweepError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def axis_values(axis: Mapping[str, Any], seed: int, index: int) -> list[Any]:
    """The values a grid takes along ``axis`` (draws seeded by ``seed`` and the axis'
    position ``index``)."""
    if "values" in axis:
        return list(axis["values"])
    if "range" in axis:
        spec = axis["range"]
        if len(spec) == 2:
            return list(range(int(spec[0]), int(spec[1])))
        return np.linspace(spec[0], spec[1], int(spec[2])).tolist()
    rng = np.random.default_rng([seed, index])
    return [_draw(axis, rng) for _ in range(axis["count"])]


def _draw(axis: Mapping[str, Any], rng: np.random.Generator) -> float:
    kind = next(k for k in DRAWS if k in axis)
    a, b = axis[kind]
    if kind == "uniform":
        return float(rng.uniform(a, b))
    if kind == "log_uniform":
        return float(np.exp(rng.uniform(np.log(a), np.log(b))))
    return float(rng.normal(a, b))


def _random(axis: Mapping[str, Any]) -> bool:
    return any(k in axis for k in DRAWS)


def _check_axis(axis: Any, i: int, design: str) -> dict[str, Any]:
    where = f"axis[{i}]"
    if not isinstance(axis, dict) or not isinstance(axis.get("key"), str) or not axis["key"]:
        raise SweepError(f"{where}: a table with a key (the parameter it sets)")
    kinds = [k for k in AXIS_KINDS if k in axis]
    if len(kinds) != 1:
        raise SweepError(f"{where} ({axis['key']}): exactly one of {', '.join(AXIS_KINDS)}")
    unknown = sorted(set(axis) - {"key", "count", *AXIS_KINDS})
    if unknown:
        raise SweepError(f"{where}: unknown key(s) {', '.join(unknown)}")
    kind = kinds[0]
    spec = axis[kind]
    if kind == "values":
        if not isinstance(spec, list) or not spec:
            raise SweepError(f"{where}.values: a non-empty list")
        if len({json.dumps(v, sort_keys=True) for v in spec}) != len(spec):
            raise SweepError(f"{where}.values: duplicate values")
    elif kind == "range":
        if not isinstance(spec, list) or len(spec) not in (2, 3):
            raise SweepError(f"{where}.range: [start, stop] (integers) or [start, stop, num]")
        numbers = [_number(v, f"{where}.range") for v in spec]
        if len(spec) == 2 and (numbers[1] <= numbers[0] or any(v != int(v) for v in numbers)):
            raise SweepError(f"{where}.range: integers with start < stop, got {spec}")
        if len(spec) == 3 and (numbers[2] < 1 or numbers[2] != int(numbers[2])):
            raise SweepError(f"{where}.range: num must be an integer >= 1, got {spec[2]}")
    else:
        if not isinstance(spec, list) or len(spec) != 2:
            raise SweepError(f"{where}.{kind}: [a, b]")
        a, b = (_number(v, f"{where}.{kind}") for v in spec)
        if kind != "normal" and not a < b or kind == "log_uniform" and a <= 0:
            raise SweepError(f"{where}.{kind}: need 0 < low < high (log) or low < high")
        if kind == "normal" and b <= 0:
            raise SweepError(f"{where}.normal: the standard deviation must be > 0")
        if design == "grid":
            count = axis.get("count")
            if isinstance(count, bool) or not isinstance(count, int) or count < 1:
                raise SweepError(f"{where}: a random axis in a grid needs count >= 1")
    return dict(axis)


def _base(table: Any, folder: Path) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise SweepError("[base]: a table naming a scenario or an experiment's case")
    if "scenario" in table:
        extra = sorted(set(table) - {"scenario"})
        if extra:
            raise SweepError(f"[base]: a scenario base takes no {', '.join(extra)}")
        scenario = table["scenario"]
        if isinstance(scenario, str):
            path = Path(scenario) if Path(scenario).is_absolute() else folder / scenario
            try:
                scenario = scenario_file.load(path)
            except PlantlabError as exc:
                raise SweepError(f"[base].scenario: {exc}") from exc
        if not isinstance(scenario, dict):
            raise SweepError("[base].scenario: a file name or a scenario table")
        return {"scenario": scenario}
    if "experiment" in table:
        extra = sorted(set(table) - {"experiment", "case", "params"})
        if extra:
            raise SweepError(f"[base]: unknown key(s) {', '.join(extra)}")
        exp = experiment(table["experiment"])
        case = table.get("case")
        if case not in exp.cases:
            known = ", ".join(exp.cases) or "none"
            raise SweepError(f"[base].case: experiment {exp.name} has the cases {known}, "
                             f"got {case!r}")
        params = table.get("params", {})
        if not isinstance(params, dict):
            raise SweepError("[base].params: a table")
        return {"experiment": exp.name, "case": case, "params": params}
    raise SweepError("[base]: give scenario = FILE (or a [base.scenario] table) or "
                     "experiment = NAME with case = NAME")


def parse(config: dict[str, Any], folder: Path = Path("."), name: str = "sweep") -> Sweep:
    """Check a sweep table (the file's contents) and return the :class:`Sweep`.

    Raises
    ------
    SweepError
        Naming the first bad key: unknown keys, a missing base, an axis without exactly
        one kind, bad ranges or draws, a case parameter the case does not take.
    """
    unknown = sorted(set(config) - {"sweep", "base", "axis"})
    if unknown:
        raise SweepError(f"unknown top-level key(s) {', '.join(unknown)} (sweep, base, axis)")
    head = config.get("sweep", {})
    if not isinstance(head, dict):
        raise SweepError("[sweep]: a table")
    bad = sorted(set(head) - {"name", "design", "samples", "seed"})
    if bad:
        raise SweepError(f"[sweep]: unknown key(s) {', '.join(bad)}")
    design = head.get("design", "grid")
    if design not in DESIGNS:
        raise SweepError(f"[sweep].design: one of {', '.join(DESIGNS)}, got {design!r}")
    samples, seed = head.get("samples", 0), head.get("seed", 0)
    for key, value in (("samples", samples), ("seed", seed)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise SweepError(f"[sweep].{key}: an integer >= 0, got {value!r}")
    if design == "sample" and samples < 1:
        raise SweepError("[sweep].samples: a sample design needs samples >= 1")
    axes = config.get("axis", [])
    if not isinstance(axes, list):
        raise SweepError("axis: an array of tables ([[axis]])")
    checked = tuple(_check_axis(a, i, design) for i, a in enumerate(axes))
    keys = [a["key"] for a in checked]
    if len(set(keys)) != len(keys):
        raise SweepError(f"axes set the same key twice: {keys}")
    base = _base(config.get("base"), folder)
    if "experiment" in base:
        _check_case_keys(base, keys)
    sweep = Sweep(str(head.get("name", name)), design, samples, seed, base, checked)
    if "scenario" in base:
        _check_scenario(sweep)
    return sweep


def _check_scenario(sweep: Sweep) -> None:
    """Resolve the base scenario with the first task's values: a misspelt key or a bad
    base is refused before anything runs (a bad value in a later task is that task's
    error row)."""
    tasks = sweep.tasks()
    if not tasks:
        return
    try:
        scenario_file.resolve(with_values(sweep.base["scenario"], tasks[0].values))
    except PlantlabError as exc:
        raise SweepError(f"the base scenario with the first task's values "
                         f"{tasks[0].values} does not resolve: {exc}") from exc


def _check_case_keys(base: dict[str, Any], keys: list[str]) -> None:
    case = experiment(base["experiment"]).cases[base["case"]]
    given = set(base["params"]) | set(keys)
    unknown = sorted(given - set(case.defaults))
    if unknown:
        raise SweepError(f"{base['experiment']}:{base['case']} takes the parameters "
                         f"{', '.join(sorted(case.defaults))}; not {', '.join(unknown)}")


def load(path: str | Path) -> Sweep:
    """Read and check a sweep file (:func:`parse`)."""
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"no sweep file {path}")
    try:
        with path.open("rb") as f:
            config = tomllib.load(f)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, OSError) as exc:
        raise SweepError(f"{path} is not a readable TOML sweep: {exc}") from exc
    return parse(config, path.parent, path.stem)


def with_values(table: dict[str, Any], values: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``table`` with every ``{dotted key: value}`` of a task set in it."""
    for key, value in values.items():
        table = set_key(table, key, value)
    return table


def set_key(table: dict[str, Any], dotted: str, value: Any) -> dict[str, Any]:
    """A copy of ``table`` with ``value`` at the dotted key (tables created on the way).

    Raises
    ------
    SweepError
        Where the path runs through a value that is not a table.
    """
    out = copy.deepcopy(table)
    node = out
    parts = dotted.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise SweepError(f"axis key {dotted}: {part} is not a table")
    node[parts[-1]] = value
    return out
