"""Constraints on a plant's state, input or output: ``A v <= b``, boxes among them.

A :class:`Constraint` is evaluated once per sample by
:func:`plantlab.plants.rollout.rollout` (and the environments) on the state at the
sample's start, the input the plant applied over it and the noise-free output; its
*excess* ``max(A v - b)`` is recorded per sample in the trajectory (``constraints[name]``;
``> 0`` is a violation, by that much). Declarative form: :meth:`Constraint.config`,
:func:`from_config`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from plantlab.plants.errors import PlantError

SIGNALS = ("state", "input", "output")


@dataclasses.dataclass(frozen=True, eq=False)
class Constraint:
    """``a @ v <= b`` on one signal of a plant.

    Parameters
    ----------
    signal : {"state", "input", "output"}
        The vector ``v``: the declared state, the applied input or the noise-free output.
    a : array_like, shape (k, n)
    b : array_like, shape (k,)
    name : str
        Its name in trajectories and metrics.
    """

    signal: str
    a: Any
    b: Any
    name: str = ""
    #: ``(lower, upper)`` where it was made by :meth:`box` (its file form)
    bounds: tuple[Any, Any] | None = None

    def __post_init__(self) -> None:
        if self.signal not in SIGNALS:
            raise PlantError(f"constraint signal must be one of {', '.join(SIGNALS)}, got "
                             f"{self.signal!r}")
        a = np.atleast_2d(np.asarray(self.a, float))
        b = np.asarray(self.b, float).reshape(-1)
        if a.ndim != 2 or b.shape != (a.shape[0],) or not a.size:
            raise PlantError(f"constraint {self.name or self.signal}: a must be (k, n) and b "
                             f"(k,), got {a.shape} and {b.shape}")
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise PlantError(f"constraint {self.name or self.signal}: a and b must be finite")
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "name", self.name or self.signal)

    @classmethod
    def box(cls, signal: str, lower: Any = -np.inf, upper: Any = np.inf, size: int | None = None,
            name: str = "") -> Constraint:
        """``lower <= v <= upper`` (infinite bounds give no row; scalars need ``size``)."""
        lo, hi = (np.asarray(v, float).reshape(-1) for v in (lower, upper))
        n = size if size is not None else max(lo.size, hi.size)
        try:
            lo, hi = np.broadcast_to(lo, (n,)), np.broadcast_to(hi, (n,))
        except ValueError as exc:
            raise PlantError(f"box {name or signal}: lower and upper need {n} values") from exc
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi):
            raise PlantError(f"box {name or signal}: needs lower <= upper")
        eye = np.eye(n)
        rows = [(eye[i], hi[i]) for i in range(n) if np.isfinite(hi[i])]
        rows += [(-eye[i], -lo[i]) for i in range(n) if np.isfinite(lo[i])]
        if not rows:
            raise PlantError(f"box {name or signal}: no finite bound")
        return cls(signal, np.array([r[0] for r in rows]), np.array([r[1] for r in rows]),
                   name, (lo.tolist(), hi.tolist()))

    @property
    def size(self) -> int:
        """Length of the constrained vector."""
        return self.a.shape[1]

    def excess(self, v: np.ndarray) -> float:
        """``max(a @ v - b)``: ``<= 0`` when ``v`` satisfies the constraint."""
        return float(np.max(self.a @ v - self.b))

    def bind(self, plant: Any) -> Constraint:
        """Check the vector length against ``plant``; return self."""
        need = {"state": plant.nx, "input": plant.nu, "output": plant.ny}[self.signal]
        if self.size != need:
            raise PlantError(f"{plant.name}: constraint {self.name} has {self.size} columns, "
                             f"the {self.signal} {need} values")
        return self

    def config(self) -> dict[str, Any]:
        """The file form: ``lower``/``upper`` for a box with finite bounds, else ``a``/``b``
        (a scenario file holds no infinities)."""
        out: dict[str, Any] = {"name": self.name, "signal": self.signal}
        if self.bounds is not None and all(np.all(np.isfinite(v)) for v in self.bounds):
            return {**out, "lower": list(self.bounds[0]), "upper": list(self.bounds[1])}
        return {**out, "a": self.a.tolist(), "b": self.b.tolist()}


def from_config(config: Any, where: str = "constraint") -> Constraint:
    """A constraint from ``{signal, a, b, name?}`` or ``{signal, lower?, upper?, name?}``
    (a box; scalars are broadcast to the plant's signal only with ``size``).

    Raises
    ------
    PlantError
        Naming the key path ``where`` for unknown keys or bad values.
    """
    if not isinstance(config, dict):
        raise PlantError(f"{where}: expected a table")
    linear, box = {"a", "b"}, {"lower", "upper", "size"}
    known = {"signal", "name"} | linear | box
    unknown = sorted(set(config) - known)
    if unknown:
        raise PlantError(f"{where}.{unknown[0]}: unknown key (known: {', '.join(sorted(known))})")
    if not isinstance(config.get("name", ""), str):
        raise PlantError(f"{where}.name: a string, got {config['name']!r}")
    if config.get("signal") not in SIGNALS:
        raise PlantError(f"{where}.signal: one of {', '.join(SIGNALS)}, got "
                         f"{config.get('signal')!r}")
    try:
        if set(config) & linear:
            if set(config) & box or not linear <= set(config):
                raise PlantError("give a and b, or lower/upper")
            return Constraint(config["signal"], config["a"], config["b"], config.get("name", ""))
        return Constraint.box(config["signal"], config.get("lower", -np.inf),
                              config.get("upper", np.inf), config.get("size"),
                              config.get("name", ""))
    except (PlantError, TypeError, ValueError) as exc:
        raise PlantError(f"{where}: {exc}") from exc


def unique_names(constraints: Any) -> tuple[Constraint, ...]:
    """The constraints as a tuple, refusing two of one name (they share a record)."""
    found = tuple(constraints or ())
    names = [c.name for c in found]
    if len(set(names)) != len(names):
        raise PlantError(f"constraint names must differ, got {names}")
    return found
