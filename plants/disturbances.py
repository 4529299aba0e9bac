"""Composable, seeded disturbance signals and the channels they enter a plant through.

A :class:`Disturbance` is a signal ``d(t, x)`` of ``size`` values: :class:`Impulse`,
:class:`Step`, :class:`Uniform`, :class:`White` (Gaussian), :class:`Brownian`,
:class:`Periodic` and :class:`StateDependent`, combined by ``a + b`` (:class:`Sum`) and
``Mapped(matrix, d)``. Random ones draw one value per ``dt`` from their own seeded
stream, indexed by the sample ``round(t / dt)``: calling one twice at the same time gives
the same value (a controller that is told the disturbance sees what the plant gets), and
:meth:`Disturbance.reset` restarts the stream (from a new seed if given).

:class:`Channels` says where each disturbance enters (safe-control-gym's three channels):

- ``observation``: added to the measurement the controller sees (``ny`` values);
- ``action``: added to the commanded input before the plant saturates it (``nu``);
- ``dynamics``: the plant's own disturbance vector (``nw`` values: generalised forces on
  its declared joints, the arm's end-effector force, the pneumatic load force, ...), or a
  world-frame wrench ``[force, torque]`` on a named MuJoCo body (``body:NAME``, held in
  ``xfrc_applied`` over the sample).

Every disturbance and channel set has a declarative form (:meth:`Disturbance.config`,
:func:`from_config`) for scenario files.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from plantlab.plants.errors import PlantError, kind_and_arguments

CHANNELS = ("observation", "action", "dynamics")


def _vector(value: Any, what: str, size: int | None = None) -> np.ndarray:
    """``value`` as a finite float vector (a scalar broadcast to ``size``)."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PlantError(f"{what} must be numeric, got {value!r}") from exc
    if arr.ndim == 0 and size is not None:
        arr = np.full(size, float(arr))
    arr = arr.reshape(-1) if arr.ndim == 0 else arr
    if arr.ndim != 1 or (size is not None and arr.size != size):
        raise PlantError(f"{what} must be {size or 'a vector of'} values, got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise PlantError(f"{what} must be finite, got {arr.tolist()}")
    return arr


def _seed(value: Any, what: str) -> int:
    """A seed: an integer >= 0 (not a boolean, not a fraction)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise PlantError(f"{what} must be an integer >= 0, got {value!r}")
    return int(value)


def _positive(value: Any, what: str) -> float:
    if isinstance(value, bool):
        raise PlantError(f"{what} must be a positive number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise PlantError(f"{what} must be a positive number, got {value!r}") from exc
    if not (np.isfinite(v) and v > 0):
        raise PlantError(f"{what} must be a positive number, got {value!r}")
    return v


class Disturbance:
    """A signal ``d(t, x)`` of :attr:`size` values (the base of every disturbance)."""

    kind: str = ""
    size: int

    def __call__(self, t: float, x: np.ndarray | None = None) -> np.ndarray:
        """The value at time ``t`` (s), in state ``x`` where it depends on it."""
        raise NotImplementedError

    def reset(self, seed: int | None = None) -> None:
        """Restart the random stream (from ``seed`` where given); no-op when not random."""

    def config(self) -> dict[str, Any]:
        """The declarative form read back by :func:`from_config`."""
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # type: ignore[arg-type]
        return {"kind": self.kind, **{k: _plain(v) for k, v in fields.items()}}

    def __add__(self, other: Disturbance) -> Sum:
        return Sum((self, other))


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Disturbance):
        return value.config()
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


@dataclasses.dataclass(frozen=True, eq=False)
class Impulse(Disturbance):
    """``magnitude`` during ``[time, time + duration)``, zero otherwise (a rectangular
    pulse: its impulse is ``magnitude * duration``)."""

    magnitude: Any
    time: float = 0.0
    duration: float = 0.1
    kind = "impulse"

    def __post_init__(self) -> None:
        object.__setattr__(self, "magnitude", _vector(self.magnitude, "impulse magnitude"))
        object.__setattr__(self, "duration", _positive(self.duration, "impulse duration"))
        object.__setattr__(self, "time", float(_vector(self.time, "impulse time", 1)[0]))
        object.__setattr__(self, "_zero", np.zeros(self.magnitude.size))

    @property
    def size(self) -> int:  # type: ignore[override]
        return self.magnitude.size

    def __call__(self, t: float, x: np.ndarray | None = None) -> np.ndarray:
        return self.magnitude if self.time <= t < self.time + self.duration else self._zero


@dataclasses.dataclass(frozen=True, eq=False)
class Step(Disturbance):
    """``magnitude`` from ``time`` on (a constant when ``time = 0``)."""

    magnitude: Any
    time: float = 0.0
    kind = "step"

    def __post_init__(self) -> None:
        object.__setattr__(self, "magnitude", _vector(self.magnitude, "step magnitude"))
        object.__setattr__(self, "time", float(_vector(self.time, "step time", 1)[0]))
        object.__setattr__(self, "_zero", np.zeros(self.magnitude.size))

    @property
    def size(self) -> int:  # type: ignore[override]
        return self.magnitude.size

    def __call__(self, t: float, x: np.ndarray | None = None) -> np.ndarray:
        return self.magnitude if t >= self.time else self._zero


@dataclasses.dataclass(frozen=True, eq=False)
class Periodic(Disturbance):
    """``sine * sin(omega t) + cosine * cos(omega t) + offset`` (``omega`` in rad/s; any
    phase is a sine and a cosine part)."""

    omega: float
    sine: Any = 0.0
    cosine: Any = 0.0
    offset: Any = 0.0
    kind = "periodic"

    def __post_init__(self) -> None:
        object.__setattr__(self, "omega", _positive(self.omega, "periodic omega"))
        parts = [np.atleast_1d(_vector(getattr(self, k), f"periodic {k}"))
                 for k in ("sine", "cosine", "offset")]
        size = max(p.size for p in parts)
        for key in ("sine", "cosine", "offset"):
            object.__setattr__(self, key, _vector(getattr(self, key), f"periodic {key}", size))

    @property
    def size(self) -> int:  # type: ignore[override]
        return self.sine.size

    def __call__(self, t: float, x: np.ndarray | None = None) -> np.ndarray:
        a = self.omega * t
        return self.sine * np.sin(a) + self.cosine * np.cos(a) + self.offset


class _Random(Disturbance):
    """One draw per ``dt`` from a seeded stream, cached by sample index."""

    dt: float
    seed: int

    def _init_random(self) -> None:
        object.__setattr__(self, "dt", _positive(self.dt, f"{self.kind} dt"))
        object.__setattr__(self, "seed", _seed(self.seed, f"{self.kind} seed"))
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            object.__setattr__(self, "seed", _seed(seed, f"{self.kind} seed"))
        object.__setattr__(self, "_rng", np.random.default_rng(self.seed))
        object.__setattr__(self, "_values", np.empty((0, self.size)))

    def _draw(self, rng: np.random.Generator, count: int) -> np.ndarray:
        raise NotImplementedError

    def _continue(self, draws: np.ndarray) -> np.ndarray:
        """Values from new draws (a running sum continues from the cached ones)."""
        return draws

    def __call__(self, t: float, x: np.ndarray | None = None) -> np.ndarray:
        k = max(0, int(round(t / self.dt)))
        values = self._values
        if k >= len(values):
            more = max(k + 1 - len(values), 256)
            values = np.vstack([values, self._continue(self._draw(self._rng, more))])
            object.__setattr__(self, "_values", values)
        return values[k]


@dataclasses.dataclass(frozen=True, eq=False)
class White(_Random):
    """Gaussian white noise held per ``dt``: ``N(mean, std^2)`` drawn each sample."""

    std: Any
    dt: float
    mean: Any = 0.0
    seed: int = 0
    kind = "white"

    def __post_init__(self) -> None:
        object.__setattr__(self, "std", _vector(self.std, "white std"))
        object.__setattr__(self, "mean", _vector(self.mean, "white mean", self.std.size))
        if np.any(self.std < 0):
            raise PlantError("white std must be >= 0")
        self._init_random()

    @property
    def size(self) -> int:  # type: ignore[override]
        return self.std.size

    def _draw(self, rng: np.random.Generator, count: int) -> np.ndarray:
        return self.mean + self.std * rng.standard_normal((count, self.size))


@dataclasses.dataclass(frozen=True, eq=False)
class Uniform(_Random):
    """Uniform in ``[low, high]``, drawn each ``dt``."""

    low: Any
    high: Any
    dt: float
    seed: int = 0
    kind = "uniform"

    def __post_init__(self) -> None:
        object.__setattr__(self, "low", _vector(self.low, "uniform low"))
        object.__setattr__(self, "high", _vector(self.high, "uniform high", self.low.size))
        if np.any(self.low > self.high):
            raise PlantError("uniform needs low <= high")
        self._init_random()

    @property
    def size(self) -> int:  # type: ignore[override]
        return self.low.size

    def _draw(self, rng: np.random.Generator, count: int) -> np.ndarray:
        return rng.uniform(self.low, self.high, (count, self.size))


@dataclasses.dataclass(frozen=True, eq=False)
class Brownian(_Random):
    """A random walk from 0: ``d_k = d_(k-1) + std sqrt(dt) n_k`` (``std`` per
    square-root second: the Wiener process sampled at ``dt``)."""

    std: Any
    dt: float
    seed: int = 0
    kind = "brownian"

    def __post_init__(self) -> None:
        object.__setattr__(self, "std", _vector(self.std, "brownian std"))
        if np.any(self.std < 0):
            raise PlantError("brownian std must be >= 0")
        self._init_random()

    @property
    def size(self) -> int:  # type: ignore[override]
        return self.std.size

    def _draw(self, rng: np.random.Generator, count: int) -> np.ndarray:
        return self.std * np.sqrt(self.dt) * rng.standard_normal((count, self.size))

    def _continue(self, draws: np.ndarray) -> np.ndarray:
        last = self._values[-1] if len(self._values) else np.zeros(self.size)
        if not len(self._values):
            draws[0] = 0.0  # the walk starts at 0
        return last + np.cumsum(draws, axis=0)


@dataclasses.dataclass(frozen=True, eq=False)
class StateDependent(Disturbance):
    """``gain @ x + offset`` (e.g. an unmodelled stiffness or damping), or
    ``function(t, x)`` (not declarative: it cannot be written to a scenario file)."""

    gain: Any = None
    offset: Any = None
    function: Callable[[float, np.ndarray], Any] | None = None
    kind = "state_dependent"

    def __post_init__(self) -> None:
        if (self.gain is None) == (self.function is None):
            raise PlantError("state_dependent needs a gain matrix or a function, not both")
        if self.gain is not None:
            try:
                gain = np.atleast_2d(np.asarray(self.gain, float))
            except (TypeError, ValueError) as exc:
                raise PlantError(f"state_dependent gain must be a numeric matrix: {exc}") from exc
            if gain.ndim != 2 or not np.all(np.isfinite(gain)):
                raise PlantError("state_dependent gain must be a finite matrix")
            object.__setattr__(self, "gain", gain)
        if self.offset is None and self.gain is not None:
            object.__setattr__(self, "offset", np.zeros(self.gain.shape[0]))
        if self.offset is not None:
            object.__setattr__(self, "offset", _vector(
                self.offset, "state_dependent offset",
                None if self.gain is None else self.gain.shape[0]))

    @property
    def size(self) -> int:  # type: ignore[override]
        return self.gain.shape[0] if self.gain is not None else self.offset.size

    def __call__(self, t: float, x: np.ndarray | None = None) -> np.ndarray:
        if x is None:
            raise PlantError("a state-dependent disturbance needs the state")
        if self.function is not None:
            return _vector(self.function(t, x), "state_dependent function value")
        if x.shape != (self.gain.shape[1],):
            raise PlantError(f"state_dependent gain has {self.gain.shape[1]} columns, the "
                             f"state {x.size} values")
        return self.gain @ x + self.offset

    def config(self) -> dict[str, Any]:
        if self.function is not None:
            raise PlantError("a state_dependent disturbance given as a function is not "
                             "declarative; give a gain matrix to write it to a file")
        return {"kind": self.kind, "gain": self.gain.tolist(), "offset": self.offset.tolist()}


@dataclasses.dataclass(frozen=True, eq=False)
class Sum(Disturbance):
    """The sum of disturbances of one size, in order."""

    terms: tuple[Disturbance, ...]
    kind = "sum"

    def __post_init__(self) -> None:
        terms = tuple(t for d in self.terms for t in (d.terms if isinstance(d, Sum) else (d,)))
        if not terms or len({t.size for t in terms}) != 1:
            raise PlantError(f"a sum needs terms of one size, got {[t.size for t in terms]}")
        object.__setattr__(self, "terms", terms)

    @property
    def size(self) -> int:  # type: ignore[override]
        return self.terms[0].size

    def __call__(self, t: float, x: np.ndarray | None = None) -> np.ndarray:
        value = self.terms[0](t, x)
        for term in self.terms[1:]:
            value = value + term(t, x)
        return value

    def reset(self, seed: int | None = None) -> None:
        """Restart every term; a new ``seed`` gives term ``i`` the seed ``seed + i``."""
        for i, term in enumerate(self.terms):
            term.reset(None if seed is None else seed + i)

    def config(self) -> dict[str, Any]:
        return {"kind": self.kind, "terms": [t.config() for t in self.terms]}


@dataclasses.dataclass(frozen=True, eq=False)
class Mapped(Disturbance):
    """``matrix @ d(t, x)``: e.g. one noise entering several axes at once."""

    matrix: Any
    of: Disturbance
    kind = "mapped"

    def __post_init__(self) -> None:
        try:
            matrix = np.atleast_2d(np.asarray(self.matrix, float))
        except (TypeError, ValueError) as exc:
            raise PlantError(f"mapped matrix must be a numeric matrix: {exc}") from exc
        if matrix.ndim != 2 or matrix.shape[1] != self.of.size or not np.all(
                np.isfinite(matrix)):
            raise PlantError(f"mapped matrix must be finite with {self.of.size} columns, "
                             f"got shape {matrix.shape}")
        object.__setattr__(self, "matrix", matrix)

    @property
    def size(self) -> int:  # type: ignore[override]
        return self.matrix.shape[0]

    def __call__(self, t: float, x: np.ndarray | None = None) -> np.ndarray:
        return self.matrix @ self.of(t, x)

    def reset(self, seed: int | None = None) -> None:
        self.of.reset(seed)


KINDS: dict[str, type[Disturbance]] = {cls.kind: cls for cls in (
    Impulse, Step, Periodic, White, Uniform, Brownian, StateDependent, Sum, Mapped)}


def from_config(config: Any, where: str = "disturbance") -> Disturbance:
    """The disturbance a :meth:`Disturbance.config` dict describes.

    Raises
    ------
    PlantError
        Naming the key path ``where`` for an unknown kind, unknown or missing keys, or bad
        values.
    """
    cls, args = kind_and_arguments(
        config, KINDS, where, "disturbance",
        lambda c: {f.name for f in dataclasses.fields(c)} - {"function"})
    kind = cls.kind
    if kind == "sum":
        terms = args.get("terms")
        if not isinstance(terms, list):
            raise PlantError(f"{where}.terms: a list of disturbances")
        args["terms"] = tuple(from_config(t, f"{where}.terms[{i}]") for i, t in
                              enumerate(terms))
    if kind == "mapped":
        args["of"] = from_config(args.get("of"), f"{where}.of")
    try:
        return cls(**args)
    except (PlantError, TypeError, ValueError) as exc:
        raise PlantError(f"{where}: {exc}") from exc


# ----------------------------------------------------------------------------- channels
@dataclasses.dataclass(frozen=True)
class Injection:
    """One disturbance on one channel (``target``: ``"plant"`` or ``"body:NAME"`` for the
    dynamics channel)."""

    channel: str
    disturbance: Disturbance
    target: str = "plant"

    def __post_init__(self) -> None:
        if self.channel not in CHANNELS:
            raise PlantError(f"channel must be one of {', '.join(CHANNELS)}, got "
                             f"{self.channel!r}")
        if not isinstance(self.disturbance, Disturbance):
            raise PlantError(f"an injection needs a Disturbance, got {self.disturbance!r}")
        if self.target != "plant" and (self.channel != "dynamics"
                                       or not self.target.startswith("body:")):
            raise PlantError(f"target {self.target!r}: only the dynamics channel has targets "
                             "('plant' or 'body:NAME')")

    @property
    def key(self) -> str:
        """Name of its record in a trajectory (``observation``, ``body_pole``, ...)."""
        return self.target.replace("body:", "body_") if self.target != "plant" else (
            self.channel if self.channel != "dynamics" else "dynamics")

    def config(self) -> dict[str, Any]:
        return {"channel": self.channel, "target": self.target, **self.disturbance.config()}


@dataclasses.dataclass
class Sample:
    """Every channel's value for one sample (held over it)."""

    observation: np.ndarray
    action: np.ndarray
    dynamics: np.ndarray
    wrenches: dict[str, np.ndarray]


class Channels:
    """Disturbances on the observation, action and dynamics channels of a plant.

    Parameters
    ----------
    injections : sequence of Injection
        Several on one channel (and target) add up.
    signal : callable, optional
        A plain ``w(t)`` (or constant) on the plant's disturbance vector, as
        :func:`plantlab.plants.rollout.rollout` has always taken; added to the dynamics.
    """

    def __init__(self, injections: Sequence[Injection] = (),
                 signal: Callable[[float], Any] | None = None) -> None:
        self.injections = tuple(injections)
        self.signal = signal
        self._sizes: dict[str, int] | None = None

    def bind(self, plant: Any, where: str = "disturbance") -> Channels:
        """Check every size (and body) against ``plant``; return self. Errors name the
        injection as ``where[i]``."""
        sizes = {"observation": plant.ny, "action": plant.nu, "dynamics": plant.nw}
        for i, inj in enumerate(self.injections):
            need = 6 if inj.target != "plant" else sizes[inj.channel]
            on = "" if inj.target == "plant" else f" on {inj.target}"
            if inj.disturbance.size != need:
                raise PlantError(f"{where}[{i}]: a {inj.channel} disturbance{on} of "
                                 f"{plant.name} needs {need} values, got "
                                 f"{inj.disturbance.size}")
            if inj.target != "plant":
                hold = getattr(plant, "hold_body_wrench", None)
                if hold is None:
                    raise PlantError(f"{where}[{i}]: {plant.name} has no MuJoCo bodies")
                try:
                    hold(inj.target[5:], np.zeros(6))  # checks the body exists
                except PlantError as exc:
                    raise PlantError(f"{where}[{i}].target: {exc}") from exc
        self._sizes = sizes
        self._quiet = Sample(np.zeros(plant.ny), np.zeros(plant.nu), np.zeros(plant.nw), {})
        return self

    def reset(self, seed: int | None = None) -> None:
        """Restart every disturbance; a new ``seed`` gives injection ``i`` ``seed + 1000 i``
        (independent streams)."""
        for i, inj in enumerate(self.injections):
            inj.disturbance.reset(None if seed is None else seed + 1000 * i)

    def sample(self, t: float, x: np.ndarray) -> Sample:
        """Every channel at time ``t`` in state ``x``."""
        sizes = self._sizes
        if sizes is None:
            raise PlantError("bind the channels to a plant first")
        if not self.injections and self.signal is None:
            return self._quiet
        out = {key: np.zeros(n) for key, n in sizes.items()}
        if self.signal is not None:
            w = np.asarray(self.signal(t), float).reshape(-1)
            if w.shape != out["dynamics"].shape:
                raise PlantError(f"the disturbance w(t) must give {sizes['dynamics']} values, "
                                 f"got {w.size} at t={t:.4f} s")
            out["dynamics"] = out["dynamics"] + w
        wrenches: dict[str, np.ndarray] = {}
        for inj in self.injections:
            value = np.asarray(inj.disturbance(t, x), float)
            if inj.target == "plant":
                out[inj.channel] = out[inj.channel] + value
            else:
                body = inj.target[5:]
                wrenches[body] = wrenches.get(body, np.zeros(6)) + value
        return Sample(out["observation"], out["action"], out["dynamics"], wrenches)

    def keys(self) -> list[str]:
        """Names of the per-sample records a rollout keeps (see :attr:`Injection.key`)."""
        return sorted({inj.key for inj in self.injections if inj.key != "dynamics"})

    def config(self) -> list[dict[str, Any]]:
        """Declarative form (a list of tables) for scenario files."""
        if self.signal is not None:
            raise PlantError("a disturbance given as a plain function w(t) is not "
                             "declarative; build it from plantlab.plants.disturbances")
        return [inj.config() for inj in self.injections]


def channels_from_config(items: Any, where: str = "disturbance") -> Channels:
    """:class:`Channels` from a list of tables ``{channel, target?, kind, ...}``."""
    if not isinstance(items, list):
        raise PlantError(f"{where}: expected a list of tables")
    injections = []
    for i, item in enumerate(items):
        path = f"{where}[{i}]"
        if not isinstance(item, dict):
            raise PlantError(f"{path}: expected a table")
        item = dict(item)
        channel = item.pop("channel", None)
        target = item.pop("target", "plant")
        if channel not in CHANNELS:
            raise PlantError(f"{path}.channel: one of {', '.join(CHANNELS)}, got {channel!r}")
        if not isinstance(target, str):
            raise PlantError(f"{path}.target: 'plant' or 'body:NAME', got {target!r}")
        try:
            injections.append(Injection(channel, from_config(item, path), target))
        except PlantError as exc:
            text = str(exc)
            raise PlantError(text if text.startswith(path) else f"{path}: {text}") from exc
    return Channels(injections)


def as_channels(disturbance: Any, plant: Any) -> Channels:
    """What :func:`plantlab.plants.rollout.rollout` was given as a bound :class:`Channels`:
    ``None``, a constant or ``w(t)`` on the plant's disturbance vector, a
    :class:`Disturbance` on it, or a :class:`Channels`."""
    if isinstance(disturbance, Channels):
        return disturbance.bind(plant)
    if isinstance(disturbance, Disturbance):
        return Channels([Injection("dynamics", disturbance)]).bind(plant)
    if disturbance is None:
        return Channels().bind(plant)
    if callable(disturbance):
        return Channels(signal=disturbance).bind(plant)
    return Channels([Injection("dynamics", Step(_vector(
        disturbance, "constant disturbance", plant.nw)))]).bind(plant)
