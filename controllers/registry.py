"""Controllers by name, with each plant's baseline gains and default scenario.

``make_controller(name, plant, **params)`` builds a controller for a plant; the
baseline of each plant is ``BASELINES[plant.name]``. ``scenario(plant)`` gives the
reference and initial state the CLI's ``simulate`` uses when none is given.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from plantlab.controllers.base import Controller, ControllerError
from plantlab.controllers.blf import BLFAdaptiveNN, BLFModelBased
from plantlab.controllers.computed_torque import ComputedTorque, JointPD
from plantlab.controllers.linear import LQR, PID
from plantlab.controllers.playback import Playback
from plantlab.controllers.references import (
    JointTrajectory,
    Reference,
    constant,
    smooth_moves,
    steps,
)
from plantlab.controllers.robot_nn import NNRobotController
from plantlab.plants.base import Plant

#: PID/PD gains per plant (SI units of the plant's signals)
PID_GAINS: dict[str, dict[str, Any]] = {
    # valve volts per metre of position error; derivative on the measured position
    "pneumatic": {"kp": 40.0, "ki": 0.0, "kd": 2.0, "error_index": (0,)},
}

#: LQR weights per plant: (Q diagonal, R diagonal)
LQR_WEIGHTS: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "cartpole": ((1.0, 20.0, 0.5, 0.5), (1e-3,)),
    "helicopter": ((10.0, 1.0, 10.0, 1.0, 1.0, 0.1, 1.0, 0.1), (1.0, 1.0)),
    "omni": ((10.0, 1.0, 10.0, 1.0, 10.0, 1.0), (0.1, 0.1, 0.1)),
    "arm": ((100.0, 100.0, 1.0, 1.0), (1e-3, 1e-3)),
}

BASELINES = {"pneumatic": "pid", "cartpole": "lqr", "arm": "pd", "arm-nominal": "pd",
             "omni": "lqr", "helicopter": "lqr", "helicopter-nominal": "lqr"}


def _pid(plant: Plant, **params: Any) -> Controller:
    if plant.name.startswith("arm"):  # joint-space PD on [q, q'] (controllers.computed_torque)
        return JointPD.from_plant(plant, **params)
    gains = dict(PID_GAINS.get(plant.name, {}))
    gains.update(params)
    if "kp" not in gains:
        raise ControllerError(f"no default PID gains for {plant.name}; pass kp (and ki, kd)")
    gains.setdefault("error_index", tuple(range(plant.nu)))
    return PID(plant.dt, u_min=plant.u_min, u_max=plant.u_max, **gains)


def _lqr(plant: Plant, q: Any = None, r: Any = None) -> LQR:
    q_default, r_default = LQR_WEIGHTS.get(plant.name.removesuffix("-nominal"),
                                           ((1.0,) * plant.nx, (1.0,) * plant.nu))
    q = np.diag(q_default) if q is None else q
    r = np.diag(r_default) if r is None else r
    x_eq = plant.default_state() if plant.name != "arm" else np.zeros(plant.nx)
    if plant.name == "pneumatic":
        raise ControllerError("LQR needs a linear model; the pneumatic baseline is 'pid'")
    if plant.name == "omni" or plant.python_dynamics:
        # omni: rollers and wheels are not in the declared state; python dynamics: no MuJoCo
        return LQR.from_model(plant.nominal, plant.dt, x_eq, np.zeros(plant.nu), q, r)
    return LQR.from_plant(plant, x_eq, np.zeros(plant.nu), q, r)


def _playback(plant: Plant, file: str | None = None, u: Any = None) -> Playback:
    if file is not None:
        with np.load(file, allow_pickle=False) as z:
            return Playback(z["time"], z["u"] if "u" in z.files else z["u_applied"])
    if u is None:
        raise ControllerError("playback needs file=PATH.npz (arrays time, u) or u=VALUES")
    return Playback([0.0], np.broadcast_to(np.asarray(u, float), (1, plant.nu)))


def _nngpc(plant: Plant, model: str | None = None, **params: Any) -> Controller:
    from plantlab.controllers.nngpc import NNGPC
    from plantlab.identification.nnarx import NNARXModel

    if model is None:
        raise ControllerError("nngpc needs model=PATH.npz (an NNARX model from plantlab identify)")
    nnarx = NNARXModel.load(model)
    nnarx.check_compatible(plant=plant.name, dt=plant.dt)
    params.setdefault("u_min", float(plant.u_min[0]))
    params.setdefault("u_max", float(plant.u_max[0]))
    for key in ("N1", "N2", "Nu", "max_iterations", "max_evaluations"):
        if key in params:
            params[key] = int(params[key])
    return NNGPC(nnarx, plant.dt, **params)


def _study_arm(cls: Any) -> Callable[..., Controller]:
    """Factory of an arm tracking controller on SPEC §5's reference ``qd``."""

    def factory(plant: Plant, **params: Any) -> Controller:
        return cls.from_plant(plant, JointTrajectory.study(), **params)

    return factory


_FACTORIES: dict[str, Callable[..., Controller]] = {
    "nngpc": _nngpc,
    "blf-mb": _study_arm(BLFModelBased),
    "blf-nn": _study_arm(BLFAdaptiveNN),
    "computed-torque": _study_arm(ComputedTorque),
    "nn-robot": _study_arm(NNRobotController),
    "pid": _pid,
    "pd": _pid,
    "lqr": _lqr,
    "playback": _playback,
}


def controller_names() -> list[str]:
    """Names of all registered controllers (``baseline`` picks the plant's own)."""
    return ["baseline", *_FACTORIES]


def make_controller(name: str, plant: Plant, **params: Any) -> Controller:
    """Build controller ``name`` for ``plant`` (``"baseline"``: the plant's baseline)."""
    if name == "baseline":
        name = BASELINES[plant.name]
    if name not in _FACTORIES:
        known = ", ".join(controller_names())
        raise ControllerError(f"unknown controller {name!r}; known: {known}")
    try:
        return _FACTORIES[name](plant, **params)
    except TypeError as exc:
        raise ControllerError(f"bad parameters for controller {name}: {exc}") from exc


def scenario(plant: Plant) -> tuple[Reference, np.ndarray]:
    """Default reference and initial state for exercising ``plant`` with its baseline."""
    x0 = plant.default_state()
    if plant.name == "pneumatic":
        return steps([0, 4, 8, 12, 16], [[0.0], [0.05], [-0.05], [0.15], [-0.15]]), x0
    if plant.name.startswith("arm"):
        # the study's task: qd = [sin 0.5t, 2 cos 0.5t], started on the reference
        trajectory = JointTrajectory.study()
        return trajectory, trajectory(0.0)
    if plant.name == "cartpole":
        x0 = np.array([0.0, 0.2, 0.0, 0.0])
    elif plant.name == "omni":
        x0 = np.array([1.0, 0.0, -0.5, 0.0, 0.5, 0.0])
    elif plant.name.startswith("helicopter"):
        x0 = np.array([1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    return constant(np.zeros(plant.ny)), x0


__all__ = ["BASELINES", "controller_names", "make_controller", "scenario", "smooth_moves"]
