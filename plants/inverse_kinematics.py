"""Position inverse kinematics on a Pinocchio model, and Cartesian paths as joint references."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from plantlab.plants.errors import PlantError
from plantlab.plants.references import JointSpline
from plantlab.plants.rigid_body import RigidBodyModel

#: IK convergence: end-effector position error (m)
IK_TOLERANCE = 1e-9


def position_ik(model: RigidBodyModel, target: Sequence[float], q0: Sequence[float],
                posture: Sequence[float] | None = None, damping: float = 1e-6,
                posture_gain: float = 0.1, iterations: int = 200) -> np.ndarray:
    """Joints placing the model's frame at ``target`` (m), by damped least squares.

    Each iteration ``dq = J+ e + (I - J+ J) k (posture - q)`` with the damped pseudo-inverse
    ``J+ = J' (J J' + damping I)^-1`` of the 3 x n position Jacobian: the task first, the
    redundant joints pulled toward ``posture`` (default ``q0``) in the exact null space
    (``I - pinv(J) J``, so the pull cannot leak into the task). Joints
    are clipped to the model's position limits.

    Raises
    ------
    PlantError
        If the error is still above :data:`IK_TOLERANCE` after ``iterations`` (target out
        of reach, or blocked by the limits).
    """
    m = model.model
    q = np.asarray(q0, dtype=float).copy()
    rest = q.copy() if posture is None else np.asarray(posture, dtype=float)
    goal = np.asarray(target, dtype=float)
    lower, upper = m.lowerPositionLimit, m.upperPositionLimit
    for _ in range(iterations):
        error = goal - model.frame_position(q)
        if np.linalg.norm(error) < IK_TOLERANCE:
            return q
        jac = model.wrench_jacobian(q)[:3]
        pinv = jac.T @ np.linalg.inv(jac @ jac.T + damping * np.eye(3))
        null = np.eye(m.nv) - np.linalg.pinv(jac) @ jac
        step = pinv @ error + null @ (posture_gain * (rest - q))
        q = np.clip(q + step, lower, upper)
    raise PlantError(f"inverse kinematics: target {goal.round(4).tolist()} not reached "
                     f"(error {np.linalg.norm(error):.2e} m after {iterations} iterations)")


def circle_points(centre: Sequence[float], radius: float, normal: Sequence[float],
                  phases: np.ndarray) -> np.ndarray:
    """Points ``centre + radius (cos phi u + sin phi v)`` of a circle in the plane with
    ``normal`` (``u, v`` an orthonormal basis of it, ``u`` horizontal where possible)."""
    n = np.asarray(normal, dtype=float)
    if not (radius > 0 and np.linalg.norm(n) > 0):
        raise PlantError("circle: radius and normal must be non-zero")
    n = n / np.linalg.norm(n)
    u = np.cross(n, [0.0, 0.0, 1.0])
    if np.linalg.norm(u) < 1e-9:
        u = np.array([1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    return (np.asarray(centre, float) + radius * (np.cos(phases)[:, None] * u
                                                   + np.sin(phases)[:, None] * v))


def cartesian_circle(model: RigidBodyModel, centre: Sequence[float], radius: float,
                     normal: Sequence[float], period: float, q0: Sequence[float],
                     samples: int = 200) -> JointSpline:
    """A joint reference that moves the frame around a circle once per ``period`` (s).

    The circle is sampled at ``samples`` phases, each solved by :func:`position_ik` warm
    started from the previous solution (the first from ``q0``, every one pulled toward the
    first in the null space, so the path closes on itself), and interpolated by a periodic
    cubic spline: the end effector is on the circle at the samples to ``IK_TOLERANCE`` and
    between them within the spline's interpolation error (tested).
    """
    if not (np.isfinite(period) and period > 0) or samples < 8:
        raise PlantError("circle: period must be > 0 and samples >= 8")
    phases = np.linspace(0.0, 2.0 * np.pi, samples + 1)
    points = circle_points(centre, radius, normal, phases[:-1])
    solutions = [position_ik(model, points[0], q0)]
    for point in points[1:]:
        solutions.append(position_ik(model, point, solutions[-1], posture=solutions[0]))
    solutions.append(solutions[0])
    return JointSpline(phases / (2.0 * np.pi) * period, np.array(solutions))
