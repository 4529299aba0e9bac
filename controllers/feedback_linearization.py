"""Feedback-linearisation baselines of SPEC §2 (pendulum, omni robot, planar helicopter).

Each law cancels the nominal model's nonlinearity and imposes linear error dynamics whose
gains are documented in the class; they are the document's comparison baselines.

- :class:`PendulumFL`: ``u = (v - f2(x)) / g2(x)``, ``v = -k1 x1 - k2 x2`` on the study's
  reduced pendulum model ``[theta, theta']``.
- :class:`OmniFL`: the velocity rows of the omni robot's input matrix are inverted,
  ``u = G_v(x)^-1 (v - f_v(x))``, ``v_i = -kp q_i - kd q_i'`` per axis (x, y, yaw).
- :class:`HelicopterFL`: the position outputs have relative degree 4; with
  ``X = [p, p', p'', p''']`` per axis (``p = x, y``) the attitude accelerations enter
  ``p''''`` through the decoupling matrix ``D = g [[c_phi c_theta, -s_phi s_theta],
  [0, -c_phi]]``; ``[theta'', phi''] = D^-1 (v - a(x))``, ``v = -K X`` per axis, and the
  torques are ``I * accelerations``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.base import Controller, ControllerError
from plants.nominal import ControlAffineModel


def _check_gains(gains: Any, n: int, what: str) -> np.ndarray:
    arr = np.asarray(gains, dtype=float).reshape(-1)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ControllerError(f"{what} needs {n} positive gains, got {gains!r}")
    return arr


class _ModelFL(Controller):
    """Shared: the measured plant state mapped to the nominal model's state."""

    def __init__(self, model: ControlAffineModel) -> None:
        super().__init__()
        self.model = model

    def _compute(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        x = np.asarray(self.model.from_plant_state(y), float)
        return self.law(x - np.asarray(self.model.from_plant_state(r), float), x)

    def law(self, error: np.ndarray, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class PendulumFL(_ModelFL):
    """``u = (v - f2) / g2`` with ``v = -k1 e1 - k2 e2`` (default poles at -3, -3)."""

    name = "fl-pendulum"

    def __init__(self, model: ControlAffineModel, gains: Any = (9.0, 6.0)) -> None:
        super().__init__(model)
        self.gains = _check_gains(gains, 2, "PendulumFL")

    def law(self, error: np.ndarray, x: np.ndarray) -> np.ndarray:
        g2 = self.model.g(x)[1, 0]
        if abs(g2) < 1e-9:
            raise ControllerError("pendulum FL is singular at cos(theta) = 0")
        return np.array([(-self.gains @ error - self.model.f(x)[1]) / g2])

    def describe(self) -> dict[str, Any]:
        return {"controller": self.name, "gains": self.gains.tolist()}


class OmniFL(_ModelFL):
    """Inverse of the omni robot's velocity input rows, PD per axis (default kp 1, kd 2)."""

    name = "fl-omni"
    velocity_rows = (1, 3, 5)

    def __init__(self, model: ControlAffineModel, kp: float = 1.0, kd: float = 2.0) -> None:
        super().__init__(model)
        self.kp, self.kd = _check_gains([kp, kd], 2, "OmniFL")

    def law(self, error: np.ndarray, x: np.ndarray) -> np.ndarray:
        rows = list(self.velocity_rows)
        v = -self.kp * error[[0, 2, 4]] - self.kd * error[[1, 3, 5]]
        return np.linalg.solve(self.model.g(x)[rows], v - self.model.f(x)[rows])

    def describe(self) -> dict[str, Any]:
        return {"controller": self.name, "kp": self.kp, "kd": self.kd}


class HelicopterFL(_ModelFL):
    """Dynamic inversion of the 4th-order position chains (default poles all at -2).

    ``gravity`` is the model's thrust acceleration ``T/m``, ``inertia`` the pitch and roll
    inertias that turn the commanded attitude accelerations into torques.
    """

    name = "fl-helicopter"

    def __init__(self, model: ControlAffineModel, gravity: float, inertia: Any,
                 gains: Any = (16.0, 32.0, 24.0, 8.0)) -> None:
        super().__init__(model)
        self.gravity = float(gravity)
        self.inertia = _check_gains(inertia, 2, "HelicopterFL inertia")
        self.gains = _check_gains(gains, 4, "HelicopterFL")

    def chains(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``X_x, X_y`` (position, rate, acceleration, jerk) and the drift ``a`` of
        ``[x'''', y'''']`` at zero attitude acceleration."""
        g = self.gravity
        th, dth, ph, dph = x[4], x[5], x[6], x[7]
        st, ct, sp, cp = np.sin(th), np.cos(th), np.sin(ph), np.cos(ph)
        chain_x = np.array([x[0], x[1], g * cp * st, g * (ct * cp * dth - sp * st * dph)])
        chain_y = np.array([x[2], x[3], -g * sp, -g * cp * dph])
        drift = np.array([g * (-st * cp * (dth**2 + dph**2) - 2 * ct * sp * dth * dph),
                          g * sp * dph**2])
        return chain_x, chain_y, drift

    def law(self, error: np.ndarray, x: np.ndarray) -> np.ndarray:
        chain_x, chain_y, drift = self.chains(x)
        chain_x[:2], chain_y[:2] = error[[0, 1]], error[[2, 3]]
        v = -np.array([self.gains @ chain_x, self.gains @ chain_y])
        th, ph = x[4], x[6]
        d = self.gravity * np.array([[np.cos(ph) * np.cos(th), -np.sin(ph) * np.sin(th)],
                                     [0.0, -np.cos(ph)]])
        if abs(np.linalg.det(d)) < 1e-9:
            raise ControllerError("helicopter FL is singular (cos(phi) cos(theta) = 0)")
        return self.inertia * np.linalg.solve(d, v - drift)

    def describe(self) -> dict[str, Any]:
        return {"controller": self.name, "gains": self.gains.tolist(),
                "inertia": self.inertia.tolist()}
