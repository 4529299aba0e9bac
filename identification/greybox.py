"""Grey-box identification: the physical parameters of a plant's MJCF model fitted to
measured data with MuJoCo's system-identification toolbox (``mujoco.sysid``).

The toolbox supplies the parameters (:class:`mujoco.sysid.Parameter`), the residual
(measured against predicted ``qpos`` and ``qvel`` by ``mujoco.rollout``), the bounded
Levenberg-Marquardt of ``mujoco.minimize`` and the confidence intervals
(:func:`mujoco.sysid.calculate_intervals`). This module adds what is plant-specific: the
candidate model is the plant class itself built with the candidate parameters (its
``Params`` and ``_edit_spec``, so a derived quantity such as the pole's inertia follows its
mass), the recorded data come from :class:`~plantlab.plants.base.Plant` runs, and each
plant has a default parameter set and excitation.

Data: ``segments`` short open-loop runs of a "rig" (the plant with secretly changed
parameters), each from a known initial state (a rig is homed before a run: the default
setups start at rest at a random configuration), under a seeded random input (levels held
for random times within a share of the input limits) at the plant's sample time; ``qpos``
and ``qvel`` are measured at every sample with the rig's measurement noise. The known
start matters: a noisy measured start biases every estimate beyond its interval (the
intervals assume noise on the measurements only). Short segments keep a model whose
parameters are still wrong close to the data the residual compares it with.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from plantlab.identification.errors import IdentificationError
from plantlab.identification.excitation import aprbs
from plantlab.plants.base import Plant
from plantlab.plants.registry import plant_class


@dataclasses.dataclass(frozen=True)
class GreyBoxSetup:
    """A plant's default grey-box problem.

    Attributes
    ----------
    parameters : tuple of str
        ``Params`` fields fitted by default.
    x0 : tuple of float
        Centre of the segments' initial states (the declared state).
    x0_spread : tuple of float
        Half-widths of the uniform initial states about ``x0``.
    input_share : float
        Share of the input limits the excitation uses.
    hold : tuple of float
        Shortest and longest hold of an excitation level (s).
    """

    parameters: tuple[str, ...]
    x0: tuple[float, ...]
    x0_spread: tuple[float, ...]
    input_share: float
    hold: tuple[float, float]


#: plants with a default grey-box problem
SETUPS: dict[str, GreyBoxSetup] = {
    # from rest, pole hanging down (stable), swinging under cart pushes of up to 30 N
    "cartpole": GreyBoxSetup(("cart_mass", "pole_mass", "cart_damping", "pole_damping"),
                             (0.0, np.pi, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), 0.03, (0.1, 0.5)),
}


@dataclasses.dataclass(frozen=True)
class Segment:
    """One measured open-loop run: the known start, inputs held per sample and the rig's
    measurements.

    ``qpos`` and ``qvel`` have one row per sample time ``t = k dt``, ``k = 0..len(inputs)``
    (row 0: the start, measured), ``inputs`` one row per sample; ``qpos0`` and ``qvel0``
    are the start the rig was set to.
    """

    dt: float
    substeps: int
    qpos0: np.ndarray
    qvel0: np.ndarray
    inputs: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray


@dataclasses.dataclass(frozen=True)
class GreyBoxResult:
    """Estimates with 95 % confidence half-widths (``interval``: per channel and segment
    noise, :func:`robust_interval`; ``pooled_interval``: ``mujoco.sysid``'s), the start
    values and the normalised residual's RMS."""

    plant: str
    names: tuple[str, ...]
    start: np.ndarray
    estimate: np.ndarray
    interval: np.ndarray
    pooled_interval: np.ndarray
    residual_rms: float

    def table(self, truth: dict[str, float] | None = None) -> list[dict[str, float | str]]:
        """One row per parameter (``truth``: the rig's values, where known)."""
        rows = []
        for name, start, value, half in zip(self.names, self.start, self.estimate,
                                            self.interval, strict=True):
            row: dict[str, float | str] = {"parameter": name, "start": float(start),
                                           "estimate": float(value),
                                           "interval_95": float(half)}
            row["sysid_interval_95"] = float(self.pooled_interval[len(rows)])
            if truth is not None and name in truth:
                row["truth"] = float(truth[name])
                row["within_interval"] = str(abs(value - truth[name]) <= half)
            rows.append(row)
        return rows


def record(rig: Plant, segments: int, duration: float, setup: GreyBoxSetup,
           seed: int = 0) -> list[Segment]:
    """``segments`` runs of ``duration`` s of ``rig`` under the setup's excitation.

    Raises
    ------
    IdentificationError
        For too few segments or samples.
    """
    samples = int(round(duration / rig.dt))
    if segments < 1 or samples < 2:
        raise IdentificationError("grey-box data needs >= 1 segment of >= 2 samples")
    rng = np.random.default_rng(seed)
    lo, hi = setup.input_share * rig.u_min, setup.input_share * rig.u_max
    out = []
    for k in range(segments):
        x0 = np.asarray(setup.x0) + rng.uniform(-1, 1, rig.nx) * np.asarray(setup.x0_spread)
        inputs = np.column_stack([
            aprbs(samples, rig.dt, lo[j], hi[j], *setup.hold, seed=seed * 1000 + k * rig.nu + j)
            for j in range(rig.nu)])
        rig.reset(x0)
        qpos, qvel = [rig.data.qpos.copy()], [rig.data.qvel.copy()]
        for u in inputs:
            rig.step(u)
            qpos.append(rig.data.qpos.copy())
            qvel.append(rig.data.qvel.copy())
        noise = rig.noise_std.max(initial=0.0)
        qpos, qvel = np.array(qpos), np.array(qvel)
        out.append(Segment(rig.dt, rig.substeps, qpos[0].copy(), qvel[0].copy(), inputs,
                           qpos + noise * rng.standard_normal(qpos.shape),
                           qvel + noise * rng.standard_normal(qvel.shape)))
    return out


def fit(plant: str, data: Sequence[Segment], parameters: Sequence[str] | None = None,
        start: dict[str, float] | None = None, bounds: tuple[float, float] = (0.2, 5.0),
        max_iterations: int = 100) -> GreyBoxResult:
    """Fit ``parameters`` of ``plant``'s model to ``data`` with ``mujoco.sysid``.

    Parameters
    ----------
    plant : str
        Registered plant name (a MuJoCo plant without Python-integrated states).
    data : sequence of Segment
        Measured segments (:func:`record`).
    parameters : sequence of str, optional
        ``Params`` fields to fit (default: the plant's :data:`SETUPS` entry).
    start : dict, optional
        Start values (default: the nominal ``Params``).
    bounds : (float, float)
        Search box as multiples of the start value; a start of 0 (a damping) gets
        ``[0, bounds[1]]`` in its own units.
    max_iterations : int
        Levenberg-Marquardt iterations.

    Raises
    ------
    IdentificationError
        For a plant or parameter that cannot be fitted, or no data.
    """
    from mujoco import sysid

    cls = plant_class(plant)
    if cls.python_dynamics:
        raise IdentificationError(f"{plant}: its states are not all MuJoCo's; the grey-box "
                                  "fit replays the data in mujoco.rollout")
    names = tuple(parameters or _setup(plant).parameters)
    nominal = cls.Params()
    fields = {f.name for f in dataclasses.fields(nominal)}
    unknown = sorted(set(names) - fields)
    if unknown:
        raise IdentificationError(f"{plant}: unknown parameter(s) {', '.join(unknown)}; "
                                  f"known: {', '.join(sorted(fields))}")
    if not data:
        raise IdentificationError("grey-box fit needs at least one segment")
    first = {**{n: float(getattr(nominal, n)) for n in names}, **(start or {})}
    params = sysid.ParameterDict()
    for name in names:
        value = first[name]
        low, high = (bounds[0] * value, bounds[1] * value) if value > 0 else (0.0, bounds[1])
        params.add(sysid.Parameter(name, nominal=value, min_value=low, max_value=high))
    dt, substeps = data[0].dt, data[0].substeps

    def build(p: Any, spec: mujoco.MjSpec | None = None) -> mujoco.MjModel:
        return cls(dt=dt, substeps=substeps, **{n: float(p[n].value[0]) for n in names}).model

    model = build(params)
    joints = [model.joint(j).name for j in range(model.njnt)]
    observed = [f"{j}_qpos" for j in joints] + [f"{j}_qvel" for j in joints]
    reference = cls(dt=dt, substeps=substeps)
    h = model.opt.timestep
    initial, controls, measured = [], [], []
    for seg in data:
        ctrl = np.repeat(np.array([reference.control_vector(u) for u in seg.inputs]),
                         seg.substeps, axis=0)
        steps = np.arange(len(ctrl) + 1) * h
        initial.append(sysid.create_initial_state(model, seg.qpos0, seg.qvel0))
        controls.append(sysid.TimeSeries(steps[:-1], ctrl))
        times = np.arange(len(seg.qpos)) * seg.dt
        measured.append(sysid.TimeSeries.from_names(
            times, np.hstack([seg.qpos, seg.qvel]), model, observed))
    sequences = sysid.ModelSequences(plant, reference.spec, [f"segment_{k}" for k in
                                                            range(len(data))],
                                     initial, controls, measured,
                                     allow_missing_sensors=True)  # qpos/qvel, no sensors
    residual_fn = sysid.build_residual_fn(models_sequences=[sequences], build_model=build)
    start_vector = params.as_vector().copy()
    estimate, result = sysid.optimize(params, residual_fn, optimizer="mujoco", verbose=False,
                                      max_iters=max_iterations)
    x = estimate.as_vector()
    residuals = residual_fn(x, estimate)[0]
    _, pooled = sysid.calculate_intervals(residuals, result.jac)
    stacked = np.concatenate(residuals)
    return GreyBoxResult(plant, names, start_vector, x.copy(),
                         robust_interval(stacked, result.jac, len(data), len(observed)),
                         np.asarray(pooled), float(np.sqrt(np.mean(stacked**2))))


def robust_interval(residual: np.ndarray, jac: np.ndarray, segments: int, channels: int,
                    z: float = 1.959964) -> np.ndarray:
    """95 % half-widths of the least-squares estimate with one noise variance per channel
    and segment (the sandwich ``(J'J)^-1 J' S J (J'J)^-1``).

    ``mujoco.sysid`` divides each channel of each segment by its measured signal's norm,
    so channels carry different noise after normalisation; its
    :func:`~mujoco.sysid.calculate_intervals` pools one variance over all of them, which
    gave intervals about 2x too narrow on the cart-pole (11 of 16 truths inside at 95 %).
    The residual is ordered segment, time, channel (``mujoco.sysid``'s layout).
    """
    r = residual.reshape(segments, -1, channels)
    j = jac.reshape(segments, r.shape[1], channels, -1)
    variance = r.var(axis=1, keepdims=True)[..., None]  # per segment and channel
    jtj_inv = np.linalg.pinv(jac.T @ jac)
    meat = np.einsum("stcp,stcq->pq", j * variance, j)
    return z * np.sqrt(np.diag(jtj_inv @ meat @ jtj_inv))


def _setup(plant: str) -> GreyBoxSetup:
    if plant not in SETUPS:
        raise IdentificationError(f"{plant}: no default grey-box problem (plants with one: "
                                  f"{', '.join(SETUPS)})")
    return SETUPS[plant]
