"""Scenario files (TOML): everything a closed-loop run needs, resolved and reproducible.

A file (every key but ``plant.name`` optional)::

    seed = 0                      # the plant's noise seed; default seed of disturbances
    duration = 5.0                # s (default: the plant's default scenario's)
    initial_state = [0.0, 0.2, 0.0, 0.0]

    [plant]
    name = "cartpole"
    dt = 0.01                     # also substeps, noise_std, mjcf_path
    [plant.params]                # the plant's physical parameters
    pole_mass = 2.2

    [controller]
    name = "lqr"                  # default: the plant's baseline
    [controller.params]
    q = [1.0, 20.0, 0.5, 0.5]

    [reference]                   # constant | steps | smooth_moves | joint_trajectory
    kind = "constant"
    value = [0.0, 0.0, 0.0, 0.0]

    [[disturbance]]               # channel: observation | action | dynamics
    channel = "dynamics"          # target: "plant" (default) or "body:NAME"
    kind = "white"                # impulse | step | periodic | white | uniform |
    std = [1.0, 0.0]              # brownian | state_dependent | sum | mapped
    dt = 0.01

    [[constraint]]
    signal = "state"              # state | input | output
    lower = [-1.0, -0.5, -2.0, -3.0]
    upper = [1.0, 0.5, 2.0, 3.0]

:func:`resolve` checks a file (unknown keys, wrong types and non-finite numbers are
refused naming the key's path) and fills in every default: the plant's parameters, the
controller's declared defaults, the default scenario's reference and initial state, the
random disturbances' seeds. :func:`run` simulates a resolved scenario; ``plantlab
simulate`` writes the resolved file as ``scenario.toml`` beside the trajectory, and running
that file again gives the same trajectory, bit for bit.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from plantlab.controllers.registry import CONTROLLERS, make_controller
from plantlab.errors import PlantlabError
from plantlab.plants.constraints import from_config as constraint_from_config
from plantlab.plants.disturbances import Channels, Disturbance, channels_from_config
from plantlab.plants.references import Constant
from plantlab.plants.references import from_config as reference_from_config
from plantlab.plants.registry import plant_class
from plantlab.plants.rollout import rollout
from plantlab.plants.trajectory import Trajectory
from plantlab.studies import scenario as default_scenario


class ScenarioError(PlantlabError):
    """A scenario file that cannot be read or does not describe a run."""


TOP = {"seed": int, "duration": float, "initial_state": list, "plant": dict,
       "controller": dict, "reference": dict, "disturbance": list, "constraint": list}
PLANT = {"name": str, "dt": float, "substeps": int, "noise_std": (float, list),
         "mjcf_path": str, "params": dict}
CONTROLLER = {"name": str, "params": dict}
RANDOM_KINDS = ("white", "uniform", "brownian")


# ------------------------------------------------------------------------ reading
def load(path: str | Path) -> dict[str, Any]:
    """Read a scenario file (not yet checked: see :func:`resolve`).

    Raises
    ------
    ScenarioError
        If the file is missing, unreadable or not valid TOML.
    """
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"no scenario file {path}")
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, OSError) as exc:
        raise ScenarioError(f"{path} is not a readable TOML scenario: {exc}") from exc


def _check_finite(value: Any, where: str) -> None:
    """Refuse NaN and infinities anywhere inside ``value``."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ScenarioError(f"{where}: must be finite, got {value}")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_finite(v, f"{where}.{k}" if where else k)
    if isinstance(value, list):
        for i, v in enumerate(value):
            _check_finite(v, f"{where}[{i}]")


def _check_keys(table: Any, schema: dict[str, Any], where: str) -> dict[str, Any]:
    """Refuse unknown keys and values of the wrong type in ``table``."""
    if not isinstance(table, dict):
        raise ScenarioError(f"{where or 'the file'}: expected a table, got {table!r}")
    prefix = f"{where}." if where else ""
    for key, value in table.items():
        if key not in schema:
            raise ScenarioError(f"{prefix}{key}: unknown key (known: {', '.join(schema)})")
        want = schema[key]
        types = want if isinstance(want, tuple) else (want,)
        ok = any(isinstance(value, t) and not (t is int and isinstance(value, bool))
                 for t in types) or (float in types and isinstance(value, int)
                                     and not isinstance(value, bool))
        if not ok:
            names = " or ".join(t.__name__ for t in types)
            raise ScenarioError(f"{prefix}{key}: expected {names}, got {value!r}")
    _check_finite(table, where)
    return table


def _plain(value: Any) -> Any:
    """``value`` with numpy types, tuples and arrays as TOML-writable Python values."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items() if v is not None}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _seed_disturbances(items: list[Any], seed: int) -> list[Any]:
    """Give every random disturbance without a seed ``seed + 1, seed + 2, ...`` in order."""
    counter = [seed]

    def fill(item: Any) -> Any:
        if not isinstance(item, dict):
            return item
        item = dict(item)
        if item.get("kind") in RANDOM_KINDS and "seed" not in item:
            counter[0] += 1
            item["seed"] = counter[0]
        for key in ("terms",):
            if isinstance(item.get(key), list):
                item[key] = [fill(t) for t in item[key]]
        if isinstance(item.get("of"), dict):
            item["of"] = fill(item["of"])
        return item

    return [fill(item) for item in items]


# ---------------------------------------------------------------------- resolving
def _plant(config: dict[str, Any], seed: int) -> Any:
    table = _check_keys(config.get("plant"), PLANT, "plant")
    if "name" not in table:
        raise ScenarioError("plant.name: required (a registered plant name)")
    options = {k: v for k, v in table.items() if k not in ("name", "params")}
    params = table.get("params", {})
    try:
        cls = plant_class(table["name"])
    except PlantlabError as exc:
        raise ScenarioError(f"plant.name: {exc}") from exc
    if dataclasses.is_dataclass(getattr(cls, "Params", None)):
        known = [f.name for f in dataclasses.fields(cls.Params)]
        for key in params:
            if key not in known:
                raise ScenarioError(f"plant.params.{key}: unknown parameter of {cls.name} "
                                    f"(known: {', '.join(known)})")
    try:
        return cls(seed=seed, **options, **params)
    except (PlantlabError, TypeError) as exc:
        raise ScenarioError(f"plant: {exc}") from exc


def _resolved_plant(plant: Any, table: dict[str, Any]) -> dict[str, Any]:
    """The plant table with every option the plant's constructor names filled in (and
    those given)."""
    described = plant.describe()
    named = inspect.signature(type(plant)).parameters  # options it names (not **kwargs)
    out: dict[str, Any] = {"name": table["name"]}
    for key in ("dt", "substeps", "noise_std"):
        if key in table or (key in described and key in named):
            out[key] = described.get(key, table.get(key))
    if "mjcf_path" in table:
        out["mjcf_path"] = table["mjcf_path"]
    if described.get("params"):
        out["params"] = described["params"]
    return out


def resolve(config: dict[str, Any]) -> dict[str, Any]:
    """Check a scenario (see the module docstring) and fill in every default.

    Raises
    ------
    ScenarioError
        Naming the key path of the first problem: unknown keys, wrong types, NaN or
        infinite numbers, unknown plants, controllers, parameters or kinds, bad shapes.
    """
    config = _check_keys(config, TOP, "")
    seed = int(config.get("seed", 0))
    plant = _plant(config, seed)
    scenario = default_scenario(plant)
    out: dict[str, Any] = {"seed": seed}
    duration = float(config.get("duration", scenario.duration))
    if not duration > 0:
        raise ScenarioError(f"duration: must be > 0 s, got {duration}")
    out["duration"] = duration
    out["plant"] = _resolved_plant(plant, config["plant"])

    x0 = config.get("initial_state", scenario.x0)
    x0 = plant.default_state() if x0 is None else x0
    x0 = np.asarray(x0, float).reshape(-1)
    if x0.shape != (plant.nx,):
        raise ScenarioError(f"initial_state: needs {plant.nx} values "
                            f"({', '.join(plant.state_signal.names)}), got {x0.size}")
    out["initial_state"] = x0.tolist()

    if "reference" in config:
        ref_config = config["reference"]
    elif scenario.reference is None:
        ref_config = Constant(np.zeros(plant.ny)).config()
    elif hasattr(scenario.reference, "config"):
        ref_config = scenario.reference.config()
    else:
        raise ScenarioError(f"{plant.name}'s default reference is not declarative; give a "
                            "[reference] table")
    try:
        reference = reference_from_config(ref_config, "reference")
    except PlantlabError as exc:
        raise ScenarioError(str(exc)) from exc
    if np.asarray(reference(0.0)).shape != (plant.ny,):
        raise ScenarioError(f"reference: needs {plant.ny} values "
                            f"({', '.join(plant.output_signal.names)})")
    out["reference"] = reference.config()

    controller = _check_keys(config.get("controller", {}), CONTROLLER, "controller")
    name = controller.get("name", "baseline")
    if name == "baseline":
        name = getattr(plant, "baseline", None)
        if name is None:
            raise ScenarioError(f"controller.name: {plant.name} declares no baseline; name "
                                "a controller")
    try:
        CONTROLLERS.resolve(name)
    except PlantlabError as exc:
        raise ScenarioError(f"controller.name: {exc}") from exc
    params = {**plant.controller_defaults.get(name, {}), **controller.get("params", {})}
    try:
        make_controller(name, plant, reference, **params)
    except PlantlabError as exc:
        raise ScenarioError(f"controller.params: {exc}") from exc
    out["controller"] = {"name": name, "params": params}

    items = list(config.get("disturbance", []))
    if isinstance(scenario.disturbance, Disturbance):
        items.append({"channel": "dynamics", **scenario.disturbance.config()})
    elif scenario.disturbance is not None:
        raise ScenarioError(f"{plant.name}'s default disturbance is not declarative")
    items = _seed_disturbances(items, seed)
    channels = _channels(items, plant)
    out["disturbance"] = channels.config()

    constraints = []
    for i, item in enumerate(config.get("constraint", [])):
        if isinstance(item, dict) and "name" not in item:
            item = {**item, "name": f"{item.get('signal', 'constraint')}_{i}"}
        try:
            constraints.append(constraint_from_config(item, f"constraint[{i}]").bind(plant))
        except PlantlabError as exc:
            raise ScenarioError(str(exc) if str(exc).startswith("constraint[")
                                else f"constraint[{i}]: {exc}") from exc
    names = [c.name for c in constraints]
    if len(set(names)) != len(names):
        raise ScenarioError(f"constraint: names must differ, got {names}")
    out["constraint"] = [c.config() for c in constraints]
    return _plain(out)


def _channels(items: list[Any], plant: Any) -> Channels:
    try:
        return channels_from_config(items, "disturbance").bind(plant, "disturbance")
    except PlantlabError as exc:
        raise ScenarioError(str(exc) if str(exc).startswith("disturbance")
                            else f"disturbance: {exc}") from exc


# ------------------------------------------------------------------------ running
def run(resolved: dict[str, Any], metadata: dict[str, Any] | None = None,
        progress: bool = False) -> tuple[Trajectory, Any]:
    """Simulate a :func:`resolve` d scenario; return the trajectory and the plant."""
    seed = resolved["seed"]
    plant = _plant(resolved, seed)
    reference = reference_from_config(resolved["reference"])
    controller = make_controller(resolved["controller"]["name"], plant, reference,
                                 **resolved["controller"]["params"])
    channels = _channels(resolved["disturbance"], plant)
    constraints = [constraint_from_config(c) for c in resolved["constraint"]]
    traj = rollout(plant, controller, reference, resolved["duration"],
                   resolved["initial_state"], disturbance=channels, constraints=constraints,
                   progress=progress, metadata={"scenario": resolved, **(metadata or {})})
    return traj, plant


def dumps(resolved: dict[str, Any]) -> str:
    """The resolved scenario as TOML text."""
    header = "# plantlab scenario (resolved: every default filled in; rerun with\n" \
             "# plantlab simulate --config THIS_FILE --out DIR)\n"
    return header + tomli_w.dumps(resolved)
