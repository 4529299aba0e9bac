"""Reference signals ``r(t)``: constants, step series and ruckig-smoothed moves."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import ruckig

from plantlab.plants.errors import PlantError

Reference = Callable[[float], np.ndarray]


def constant(value: Sequence[float]) -> Reference:
    """``r(t) = value``."""
    v = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(v)):
        raise PlantError("reference must be finite")
    return lambda t: v


def steps(times: Sequence[float], values: Sequence[Sequence[float]]) -> Reference:
    """Piecewise-constant reference: ``values[i]`` from ``times[i]`` (``times[0] = 0``)."""
    times_arr = np.asarray(times, dtype=float)
    vals = np.atleast_2d(np.asarray(values, dtype=float))
    if vals.shape[0] == 1 and times_arr.size > 1:
        vals = vals.T
    if times_arr.size != vals.shape[0] or times_arr[0] != 0 or np.any(np.diff(times_arr) <= 0):
        raise PlantError("steps: times must start at 0, increase, and match values")
    if not np.all(np.isfinite(vals)):
        raise PlantError("steps: values must be finite")

    def r(t: float) -> np.ndarray:
        return vals[np.searchsorted(times_arr, t, side="right") - 1]

    return r


def smooth_moves(
    times: Sequence[float],
    targets: Sequence[float],
    max_velocity: float,
    max_acceleration: float,
    max_jerk: float,
    with_rate: bool = False,
) -> Reference:
    """Scalar moves to ``targets[i]`` starting at ``times[i]``, jerk-limited by ruckig.

    Each move starts from the previous target at rest and ends at rest (time-optimal
    under the limits); ``with_rate=True`` returns ``[position, velocity]``.
    """
    times_arr = np.asarray(times, dtype=float)
    goals = np.asarray(targets, dtype=float)
    if times_arr.size != goals.size or times_arr.size == 0 or np.any(np.diff(times_arr) <= 0):
        raise PlantError("smooth_moves: times must increase and match targets")
    if min(max_velocity, max_acceleration, max_jerk) <= 0:
        raise PlantError("smooth_moves: limits must be > 0")
    otg = ruckig.Ruckig(1)
    segments = []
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
        segments.append(traj)
        start = goal

    def r(t: float) -> np.ndarray:
        i = int(np.searchsorted(times_arr, t, side="right") - 1)
        if i <= 0:
            pos, vel = goals[0], 0.0
        else:
            seg = segments[i - 1]
            p, v, _ = seg.at_time(min(t - times_arr[i], seg.duration))
            pos, vel = p[0], v[0]
        return np.array([pos, vel]) if with_rate else np.array([pos])

    return r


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
