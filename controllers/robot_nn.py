"""Two-layer neural-net robot tracking controller (Lewis, Yesildirek & Liu 1996).

F. L. Lewis, A. Yesildirek, K. Liu, "Multilayer neural-net robot controller with
guaranteed tracking performance", IEEE Trans. Neural Networks 7(2), 1996; and Lewis,
Jagannathan & Yesildirek, *Neural Network Control of Robot Manipulators and Nonlinear
Systems* (1999), ch. 4. No model of the robot (no ``M, C, G``) is used.

With ``e = qd - q`` and the filtered error ``r = e' + Lambda e`` the robot
``M q'' + C q' + G = tau - tau_d`` has the error dynamics ``M r' = -C r + f(x) - tau +
tau_d`` where the unknown ``f(x) = M (qd'' + Lambda e') + C (qd' + Lambda e) + G`` is
approximated by a two-layer network ``W' sigma(V' x)``. The control is

``tau = W' sigma(V' x) + Kv r - v``, ``v = -Kz (|Z|_F + Z_M) r``, ``Z = blockdiag(W, V)``

and the weights follow the tuning laws (Theorem 1 of the paper, as implemented here)

``W' = F sigma r' - F sigma' V' x r' - kappa F |r| W``
``V' = G x (sigma'^T W r)' - kappa G |r| V``

with ``x = [1, e, e', qd, qd', qd'']`` (the leading 1 carries the hidden thresholds),
``sigma = [1, s(V' x)]`` (the leading 1 carries the output thresholds), ``s`` the
logistic sigmoid and ``sigma' = d sigma / d(V' x) = [0; diag(s (1 - s))]``, of shape
``(L + 1, L)``. (The overview seeds print the second law's ``sigma'^T`` as
``sigma''``: a transpose lost in extraction; only the transpose makes the shapes agree,
and it is the back-propagated gradient, see :func:`tuning_laws`.) The last terms are
the e-modification that keeps the weights bounded without persistent excitation.

Following the python-control idea of an adaptive controller as a dynamic system whose
states are its adaptive weights, ``(W, V)`` are the controller's state: each sample the
control uses the current weights, then the weights take one explicit-Euler step of
length ``dt`` of :func:`tuning_laws` with ``x`` and ``r`` held (zero-order hold, like
the input). Euler is adequate: with ``x`` and ``r`` held the W-law is affine in ``W``,
its only stiffness ``kappa |r| F`` (``dt kappa |r| F`` is about 3e-3 on the study task),
and the V-law depends on ``V`` through the bounded ``sigma'``; on the study task one
sample changes ``|W|_F`` by a median 0.2% (at most 4%, on noise kicks of ``r``). As ``r``
is known only at the samples, a higher-order rule for the weights alone would not be
more accurate.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from plantlab.controllers.base import ControllerError
from plantlab.controllers.computed_torque import (
    JointTracking,
    TimeSignal,
    gain_matrix,
    trajectory_acceleration,
)
from plantlab.plants.base import Plant

#: default gains for the rehabilitation arm (SPEC §5), measured on its 30 s study task:
#: ``Kv r`` is close to the arm's PD baseline (``Kv = Kd = (10, 2)``, ``Kv Lambda =
#: (100, 20)`` against ``Kp = (100, 30)``);
#: ``Kv2`` is capped by the 5 ms sample (``dt Kv2 max eig M^-1 = 0.54``; ``Kv2 = 10``
#: diverges); ``Lambda = 5`` raises the learned error by 50%, ``F = 10`` by 45% and
#: ``F = 50`` lowers it 30% but pushes q' past the study's limits; the V-law barely
#: matters here (``G = 1`` or ``V0 = 0`` change little); the robust gain
#: ``Kz (|Z|_F + Z_M)`` is about 0.23 N m s/rad with ``Z_M = 20`` (|W| settles near 3.3).
ARM_NN_GAINS: dict[str, Any] = {
    "lam": (10.0, 10.0),
    "kv": (10.0, 2.0),
    "f_gain": 20.0,
    "g_gain": 10.0,
    "kappa": 0.1,
    "kz": 0.01,
    "z_max": 20.0,
    "hidden": 10,
}


def sigmoid(z: np.ndarray) -> np.ndarray:
    """Logistic function ``1 / (1 + exp(-z))``, written with ``tanh`` (no overflow)."""
    return 0.5 * (1.0 + np.tanh(0.5 * z))


def hidden_layer(v: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hidden-layer output ``sigma = [1, s(V' x)]`` and the diagonal of ``sigma'``.

    Parameters
    ----------
    v : ndarray, shape (N + 1, L)
        Input-layer weights (first row: thresholds).
    x : ndarray, shape (N + 1,)
        Network input with a leading 1.

    Returns
    -------
    sigma : ndarray, shape (L + 1,)
    slope : ndarray, shape (L,)
        ``s (1 - s)``: ``sigma' = [0; diag(slope)]`` is the Jacobian of ``sigma`` with
        respect to ``V' x``.
    """
    s = sigmoid(v.T @ x)
    return np.r_[1.0, s], s * (1.0 - s)


def tuning_laws(w: np.ndarray, v: np.ndarray, x: np.ndarray, r: np.ndarray, f_gain: np.ndarray,
                g_gain: np.ndarray, kappa: float) -> tuple[np.ndarray, np.ndarray]:
    """Weight derivatives ``(W', V')`` of Lewis, Yesildirek & Liu's Theorem 1.

    ``W' = F (sigma - sigma' V' x) r' - kappa F |r| W`` and
    ``V' = G x (sigma'^T W r)' - kappa G |r| V``. ``x (sigma'^T W r)'`` is the gradient
    of ``r' W' sigma(V' x)`` with respect to ``V`` (back-propagation of ``r`` through
    the output layer); ``sigma - sigma' V' x`` is the Taylor remainder of ``sigma``.

    Parameters
    ----------
    w : ndarray, shape (L + 1, n)
    v : ndarray, shape (N + 1, L)
    x : ndarray, shape (N + 1,)
    r : ndarray, shape (n,)
        Filtered tracking error.
    f_gain : ndarray, shape (L + 1, L + 1)
    g_gain : ndarray, shape (N + 1, N + 1)
    kappa : float
        e-modification gain.
    """
    sigma, slope = hidden_layer(v, x)
    leak = kappa * np.linalg.norm(r)
    taylor = sigma - np.r_[0.0, slope * (v.T @ x)]
    w_dot = f_gain @ (np.outer(taylor, r) - leak * w)
    back = slope * (w[1:] @ r)  # sigma'^T W r
    v_dot = g_gain @ (np.outer(x, back) - leak * v)
    return w_dot, v_dot


class NNRobotController(JointTracking):
    """Lewis, Yesildirek & Liu's two-layer NN robot controller (see the module docstring).

    Parameters
    ----------
    n : int
        Number of joints.
    dt : float
        Sample time (s): the Euler step of the weight dynamics.
    lam : float or array_like
        ``Lambda`` of ``r = e' + Lambda e`` (positive definite), 1/s.
    kv : float or array_like
        PD gain on ``r`` (positive definite), N m s/rad.
    f_gain, g_gain : float or array_like
        Learning rates ``F`` ((L+1) x (L+1)) and ``G`` ((5n+1) x (5n+1)), positive definite.
    kappa : float
        e-modification gain (>= 0).
    kz : float
        Robust-term gain (>= 0).
    z_max : float
        ``Z_M``, the assumed bound on the ideal weights' Frobenius norm (>= 0).
    hidden : int
        Hidden units ``L``.
    v_scale : float
        Initial ``V`` is uniform in ``[-v_scale, v_scale]`` (Lewis: random ``V``, so the
        hidden units differ); ``W`` starts at zero, so the first torque is pure
        ``Kv r - v``.
    seed : int
        Seed of the initial ``V``.
    acceleration : callable, optional
        ``qd''(t)``, the last block of the network input (zero without it).

    Notes
    -----
    Per-step :attr:`stats`: ``e_norm``, ``e_rate_norm``, ``r_norm`` (``|r|``),
    ``w_norm`` and ``v_norm`` (Frobenius norms of the weights used for the step) and
    ``robust_gain`` (``Kz (|Z|_F + Z_M)``).
    """

    name = "nn-robot"

    def __init__(
        self,
        n: int,
        dt: float,
        lam: Any = ARM_NN_GAINS["lam"],
        kv: Any = ARM_NN_GAINS["kv"],
        f_gain: Any = ARM_NN_GAINS["f_gain"],
        g_gain: Any = ARM_NN_GAINS["g_gain"],
        kappa: float = ARM_NN_GAINS["kappa"],
        kz: float = ARM_NN_GAINS["kz"],
        z_max: float = ARM_NN_GAINS["z_max"],
        hidden: int = ARM_NN_GAINS["hidden"],
        v_scale: float = 0.5,
        seed: int = 0,
        acceleration: TimeSignal | None = None,
    ) -> None:
        super().__init__(n, acceleration)
        if not (np.isfinite(dt) and dt > 0):
            raise ControllerError(f"dt must be > 0, got {dt!r}")
        if int(hidden) != hidden or hidden < 1:
            raise ControllerError(f"hidden must be an integer >= 1, got {hidden!r}")
        scalars = {"kappa": kappa, "kz": kz, "z_max": z_max, "v_scale": v_scale}
        for what, value in scalars.items():
            if not (np.isfinite(value) and value >= 0):
                raise ControllerError(f"{what} must be finite and >= 0, got {value!r}")
        self.dt = float(dt)
        self.hidden = int(hidden)
        self.inputs = 5 * self.n + 1
        self.lam = gain_matrix(lam, self.n, "Lambda")
        self.kv = gain_matrix(kv, self.n, "Kv")
        self.f_gain = gain_matrix(f_gain, self.hidden + 1, "F")
        self.g_gain = gain_matrix(g_gain, self.inputs, "G")
        self.kappa, self.kz, self.z_max, self.v_scale = (float(s) for s in scalars.values())
        self.seed = int(seed)
        rng = np.random.default_rng(self.seed)
        self._v0 = rng.uniform(-self.v_scale, self.v_scale, (self.inputs, self.hidden))
        self.reset()

    @classmethod
    def from_plant(cls, plant: Plant, reference: Any = None, **kwargs: Any
                   ) -> NNRobotController:
        """The controller for ``plant`` at its sample time, fed the reference's qd''."""
        return cls(cls._joints(plant), plant.dt,
                   acceleration=trajectory_acceleration(reference), **kwargs)

    def reset(self) -> None:
        """Weights back to ``W = 0`` and the seeded initial ``V``."""
        self.w = np.zeros((self.hidden + 1, self.n))
        self.v = self._v0.copy()

    @property
    def weights(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the current ``(W, V)``: the controller's state."""
        return self.w.copy(), self.v.copy()

    def _compute(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        s = self._errors(t, y, r)
        filtered = s.error_rate + self.lam @ s.error
        x = np.r_[1.0, s.error, s.error_rate, s.desired, s.desired_rate,
                  s.desired_acceleration]
        sigma, _ = hidden_layer(self.v, x)
        w_norm, v_norm = np.linalg.norm(self.w), np.linalg.norm(self.v)
        robust_gain = self.kz * (np.hypot(w_norm, v_norm) + self.z_max)
        tau = self.w.T @ sigma + self.kv @ filtered + robust_gain * filtered
        w_dot, v_dot = tuning_laws(self.w, self.v, x, filtered, self.f_gain, self.g_gain,
                                   self.kappa)
        self.w += self.dt * w_dot
        self.v += self.dt * v_dot
        self.stats.update(r_norm=float(np.linalg.norm(filtered)), w_norm=float(w_norm),
                          v_norm=float(v_norm), robust_gain=float(robust_gain))
        return tau

    def describe(self) -> dict[str, Any]:
        return {"controller": self.name, "lambda": self.lam.tolist(), "kv": self.kv.tolist(),
                "f_gain": self.f_gain.tolist(), "g_gain": self.g_gain.tolist(),
                "kappa": self.kappa, "kz": self.kz, "z_max": self.z_max,
                "hidden": self.hidden, "v_scale": self.v_scale, "seed": self.seed}
