"""Reference signals ``r(t)``: constants, step series, ruckig-smoothed moves and joint
sinusoids, each with a declarative form (``config()``, :func:`from_config`) for scenario
files."""

from __future__ import annotations

import bisect
import inspect
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import ruckig

from plantlab.plants.errors import PlantError, kind_and_arguments

Reference = Callable[[float], np.ndarray]


class Constant:
    """``r(t) = value``."""

    kind = "constant"

    def __init__(self, value: Sequence[float]) -> None:
        self.value = np.asarray(value, dtype=float)
        if self.value.ndim > 1 or not np.all(np.isfinite(self.value)):
            raise PlantError("a constant reference must be a finite vector")
        self.value = self.value.reshape(-1)

    def __call__(self, t: float) -> np.ndarray:
        return self.value

    def config(self) -> dict[str, Any]:
        return {"kind": self.kind, "value": self.value.tolist()}


class Steps:
    """Piecewise-constant reference: ``values[i]`` from ``times[i]`` (``times[0] = 0``)."""

    kind = "steps"

    def __init__(self, times: Sequence[float], values: Sequence[Sequence[float]]) -> None:
        times_arr = np.asarray(times, dtype=float)
        vals = np.atleast_2d(np.asarray(values, dtype=float))
        if vals.shape[0] == 1 and times_arr.size > 1:
            vals = vals.T
        if (times_arr.ndim != 1 or times_arr.size != vals.shape[0] or times_arr[0] != 0
                or np.any(np.diff(times_arr) <= 0)):
            raise PlantError("steps: times must start at 0, increase, and match values")
        if not np.all(np.isfinite(vals)):
            raise PlantError("steps: values must be finite")
        self.times, self.values = times_arr, vals

    def __call__(self, t: float) -> np.ndarray:
        return self.values[np.searchsorted(self.times, t, side="right") - 1]

    def config(self) -> dict[str, Any]:
        return {"kind": self.kind, "times": self.times.tolist(), "values": self.values.tolist()}


class SmoothMoves:
    """Scalar moves to ``targets[i]`` starting at ``times[i]``, jerk-limited by ruckig.

    Each move starts from the previous target at rest and ends at rest (time-optimal
    under the limits); ``with_rate=True`` returns ``[position, velocity]``.
    """

    kind = "smooth_moves"

    def __init__(self, times: Sequence[float], targets: Sequence[float], max_velocity: float,
                 max_acceleration: float, max_jerk: float, with_rate: bool = False) -> None:
        times_arr = np.asarray(times, dtype=float)
        goals = np.asarray(targets, dtype=float)
        if (times_arr.size != goals.size or times_arr.size == 0
                or np.any(np.diff(times_arr) <= 0)):
            raise PlantError("smooth_moves: times must increase and match targets")
        limits = (max_velocity, max_acceleration, max_jerk)
        if not all(np.isfinite(v) and v > 0 for v in limits) or not np.all(np.isfinite(goals)):
            raise PlantError("smooth_moves: limits must be finite and > 0, targets finite")
        if not isinstance(with_rate, bool):
            raise PlantError(f"smooth_moves: with_rate must be true or false, got {with_rate!r}")
        if times_arr.ndim != 1:
            raise PlantError("smooth_moves: times must be a list of numbers")
        self.times, self.targets = times_arr, goals
        self.max_velocity, self.max_acceleration, self.max_jerk = (float(v) for v in limits)
        self.with_rate = bool(with_rate)
        otg = ruckig.Ruckig(1)
        self._segments = []
        start = goals[0]
        for goal in goals[1:]:
            inp = ruckig.InputParameter(1)
            inp.current_position, inp.target_position = [start], [goal]
            inp.current_velocity = inp.current_acceleration = [0.0]
            inp.target_velocity = inp.target_acceleration = [0.0]
            inp.max_velocity, inp.max_acceleration = [max_velocity], [max_acceleration]
            inp.max_jerk = [max_jerk]
            traj = ruckig.Trajectory(1)
            result = otg.calculate(inp, traj)
            if result not in (ruckig.Result.Working, ruckig.Result.Finished):
                raise PlantError(f"ruckig failed: {result}")
            self._segments.append(traj)
            start = goal

    def __call__(self, t: float) -> np.ndarray:
        i = int(np.searchsorted(self.times, t, side="right") - 1)
        if i <= 0:
            pos, vel = self.targets[0], 0.0
        else:
            seg = self._segments[i - 1]
            p, v, _ = seg.at_time(min(t - self.times[i], seg.duration))
            pos, vel = p[0], v[0]
        return np.array([pos, vel]) if self.with_rate else np.array([pos])

    def config(self) -> dict[str, Any]:
        return {"kind": self.kind, "times": self.times.tolist(),
                "targets": self.targets.tolist(), "max_velocity": self.max_velocity,
                "max_acceleration": self.max_acceleration, "max_jerk": self.max_jerk,
                "with_rate": self.with_rate}


def constant(value: Sequence[float]) -> Constant:
    """``r(t) = value``."""
    return Constant(value)


def steps(times: Sequence[float], values: Sequence[Sequence[float]]) -> Steps:
    """Piecewise-constant reference: ``values[i]`` from ``times[i]`` (``times[0] = 0``)."""
    return Steps(times, values)


def smooth_moves(times: Sequence[float], targets: Sequence[float], max_velocity: float,
                 max_acceleration: float, max_jerk: float, with_rate: bool = False
                 ) -> SmoothMoves:
    """:class:`SmoothMoves` (jerk-limited moves by ruckig)."""
    return SmoothMoves(times, targets, max_velocity, max_acceleration, max_jerk, with_rate)


class JointTrajectory:
    """A desired joint trajectory ``qd(t)`` with its first two derivatives.

    Calling it gives the rollout reference ``[qd(t), qd'(t)]`` (the shape of a joint-space
    plant's outputs); controllers that need feedforward use :meth:`acceleration`.
    Sinusoids ``qd_i = offset_i + amplitude_i sin(omega_i t + phase_i)``.
    """

    def __init__(self, amplitude: Sequence[float], omega: Sequence[float],
                 phase: Sequence[float], offset: Sequence[float] | None = None) -> None:
        self.amplitude = np.asarray(amplitude, dtype=float)
        self.omega = np.broadcast_to(np.asarray(omega, dtype=float), self.amplitude.shape)
        self.phase = np.broadcast_to(np.asarray(phase, dtype=float), self.amplitude.shape)
        self.offset = np.zeros_like(self.amplitude) if offset is None else np.asarray(
            offset, dtype=float)
        values = (self.amplitude, self.omega, self.phase, self.offset)
        if not all(np.all(np.isfinite(v)) for v in values):
            raise PlantError("trajectory parameters must be finite")

    def position(self, t: float) -> np.ndarray:
        return self.offset + self.amplitude * np.sin(self.omega * t + self.phase)

    def velocity(self, t: float) -> np.ndarray:
        return self.amplitude * self.omega * np.cos(self.omega * t + self.phase)

    def acceleration(self, t: float) -> np.ndarray:
        return -self.amplitude * self.omega**2 * np.sin(self.omega * t + self.phase)

    def __call__(self, t: float) -> np.ndarray:
        return np.concatenate([self.position(t), self.velocity(t)])

    kind = "joint_trajectory"

    def config(self) -> dict[str, Any]:
        return {"kind": self.kind, "amplitude": self.amplitude.tolist(),
                "omega": self.omega.tolist(), "phase": self.phase.tolist(),
                "offset": self.offset.tolist()}


class _JointReference:
    """A joint trajectory given by ``position``, ``velocity``, ``acceleration`` (each of
    length ``n``); calling it gives the rollout reference ``[qd, qd']``."""

    def position(self, t: float) -> np.ndarray:
        raise NotImplementedError

    def velocity(self, t: float) -> np.ndarray:
        raise NotImplementedError

    def acceleration(self, t: float) -> np.ndarray:
        raise NotImplementedError

    def __call__(self, t: float) -> np.ndarray:
        return np.concatenate([self.position(t), self.velocity(t)])


class JointMoves(_JointReference):
    """Rest-to-rest joint moves through ``waypoints``, all joints synchronised, limited in
    velocity, acceleration and jerk (per joint) by ruckig.

    One ruckig trajectory per segment (ruckig's own waypoint mode needs its cloud
    service): segment ``i`` starts at waypoint ``i`` at rest after ``dwell`` seconds and
    ends at waypoint ``i + 1`` at rest, time-optimal for the slowest joint, the others
    stretched to the same duration (ruckig's time synchronisation). Before the first move
    and after the last the reference holds the waypoint.

    Parameters
    ----------
    waypoints : array_like, shape (m, n)
        Joint positions (m >= 2).
    max_velocity, max_acceleration, max_jerk : float or array_like, shape (n,)
        Limits per joint (rad/s, rad/s^2, rad/s^3).
    dwell : float
        Rest (s) at each waypoint before moving on.
    """

    kind = "joint_moves"

    def __init__(self, waypoints: Sequence[Sequence[float]], max_velocity: Any,
                 max_acceleration: Any, max_jerk: Any, dwell: float = 0.5) -> None:
        points = np.asarray(waypoints, dtype=float)
        if points.ndim != 2 or points.shape[0] < 2 or not np.all(np.isfinite(points)):
            raise PlantError("joint_moves: waypoints must be a finite (m >= 2, n) array")
        n = points.shape[1]
        limits = []
        for what, value in (("max_velocity", max_velocity),
                            ("max_acceleration", max_acceleration), ("max_jerk", max_jerk)):
            try:
                vec = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
            except ValueError as exc:
                raise PlantError(f"joint_moves: {what} must be a scalar or {n} values") from exc
            if not np.all(np.isfinite(vec) & (vec > 0)):
                raise PlantError(f"joint_moves: {what} must be finite and > 0")
            limits.append(vec)
        if not (np.isfinite(dwell) and dwell >= 0):
            raise PlantError("joint_moves: dwell must be >= 0")
        self.waypoints, self.dwell = points, float(dwell)
        self.max_velocity, self.max_acceleration, self.max_jerk = limits
        otg = ruckig.Ruckig(n)
        self._segments, self._starts = [], []
        start = self.dwell
        for a, b in zip(points[:-1], points[1:], strict=True):
            inp = ruckig.InputParameter(n)
            inp.current_position, inp.target_position = a.tolist(), b.tolist()
            inp.current_velocity = inp.current_acceleration = [0.0] * n
            inp.target_velocity = inp.target_acceleration = [0.0] * n
            inp.max_velocity = self.max_velocity.tolist()
            inp.max_acceleration = self.max_acceleration.tolist()
            inp.max_jerk = self.max_jerk.tolist()
            traj = ruckig.Trajectory(n)
            result = otg.calculate(inp, traj)
            if result not in (ruckig.Result.Working, ruckig.Result.Finished):
                raise PlantError(f"ruckig failed: {result}")
            self._segments.append(traj)
            self._starts.append(start)
            start += traj.duration + self.dwell
        self.duration = start
        """Time (s) at which the last dwell ends."""
        self._last_time: float | None = None
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray] = ()

    def _sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(qd, qd', qd'')`` at ``t``; the last sample is kept, as a control step asks
        for all three (and the reference) at the same time."""
        if t == self._last_time:
            return self._last
        i = bisect.bisect_right(self._starts, t) - 1
        if i < 0:
            n = self.waypoints.shape[1]
            sample = self.waypoints[0].copy(), np.zeros(n), np.zeros(n)
        else:
            seg = self._segments[i]
            p, v, a = seg.at_time(min(t - self._starts[i], seg.duration))
            sample = np.array(p), np.array(v), np.array(a)
        for part in sample:  # shared by the callers of this sample
            part.flags.writeable = False
        self._last_time, self._last = t, sample
        return sample

    def position(self, t: float) -> np.ndarray:
        return self._sample(t)[0]

    def velocity(self, t: float) -> np.ndarray:
        return self._sample(t)[1]

    def acceleration(self, t: float) -> np.ndarray:
        return self._sample(t)[2]

    def segment_durations(self) -> list[float]:
        """Duration (s) of each move (every joint's, synchronised)."""
        return [seg.duration for seg in self._segments]

    def config(self) -> dict[str, Any]:
        return {"kind": self.kind, "waypoints": self.waypoints.tolist(),
                "max_velocity": self.max_velocity.tolist(),
                "max_acceleration": self.max_acceleration.tolist(),
                "max_jerk": self.max_jerk.tolist(), "dwell": self.dwell}


class JointSpline(_JointReference):
    """A periodic joint trajectory through samples ``positions[k]`` at ``times[k]``
    (``scipy.interpolate.CubicSpline``, periodic: continuous ``qd, qd', qd''``).

    The last sample must equal the first (one period, ``times[-1] - times[0]``).
    """

    kind = "joint_spline"

    def __init__(self, times: Sequence[float], positions: Sequence[Sequence[float]]) -> None:
        from scipy.interpolate import CubicSpline

        t = np.asarray(times, dtype=float)
        q = np.asarray(positions, dtype=float)
        if (t.ndim != 1 or q.ndim != 2 or q.shape[0] != t.size or t.size < 4
                or np.any(np.diff(t) <= 0) or not np.all(np.isfinite(q))):
            raise PlantError("joint_spline: times must increase and match >= 4 finite samples")
        if not np.allclose(q[0], q[-1], rtol=0, atol=1e-9):
            raise PlantError("joint_spline: the last sample must equal the first (periodic)")
        self.times, self.positions = t, q
        self._spline = CubicSpline(t, q, bc_type="periodic")
        self.period = float(t[-1] - t[0])

    def _at(self, t: float, order: int) -> np.ndarray:
        return self._spline(self.times[0] + (t - self.times[0]) % self.period, order)

    def position(self, t: float) -> np.ndarray:
        return self._at(t, 0)

    def velocity(self, t: float) -> np.ndarray:
        return self._at(t, 1)

    def acceleration(self, t: float) -> np.ndarray:
        return self._at(t, 2)

    def config(self) -> dict[str, Any]:
        return {"kind": self.kind, "times": self.times.tolist(),
                "positions": self.positions.tolist()}


KINDS: dict[str, type] = {cls.kind: cls for cls in (Constant, Steps, SmoothMoves,
                                                     JointTrajectory, JointMoves,
                                                     JointSpline)}


def from_config(config: Any, where: str = "reference") -> Reference:
    """The reference a ``config()`` table describes (errors name the key path ``where``)."""
    cls, args = kind_and_arguments(config, KINDS, where, "reference",
                                   lambda c: inspect.signature(c).parameters)
    try:
        return cls(**args)
    except (PlantError, TypeError, ValueError) as exc:
        raise PlantError(f"{where}: {exc}") from exc
