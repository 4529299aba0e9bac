"""Knee-rehabilitation arm study (SPEC §5): BLF model-based and adaptive NN control, PD,
the two-layer NN robot controller and computed torque, in paper and physics mode.

Task: ``qd = [sin 0.5t, 2 cos 0.5t]`` for 30 s from ``q(0) = [0, 2]``, ``q'(0) = [0.5, 0]``,
with the interaction force ``f(t) = [sin t + 1 + d(t), 2 cos t + 0.5 + d(t)]``,
``d ~ N(0, 1)`` drawn per control sample from the seed. Constraints ``|q| <= kc1 =
[1.17, 2.17]``, ``|q'| <= kc2 = [0.68, 1.18]``; error bounds ``|z1| < ka = [0.17, 0.17]``,
``|z2| < kb = [0.18, 0.18]`` with ``z1 = q - qd``, ``z2 = q' - alpha``,
``alpha = qd' - (ka^2 - z1^2) k1 z1`` and the MB controller's ``k1 = [40, 5]`` used for
every controller (so that ``z2`` means the same for all).

Paper mode runs the plant ``arm-nominal`` (the study's closed-form equations, RK4); physics
mode the MuJoCo arm. Only the MB and computed-torque controllers know ``f`` (a force
sensor); the others treat it as an unknown disturbance, as in the study.

``--robustness`` adds, in physics mode: +30 % payload on link 2, viscous joint friction,
measurement noise and an unmodelled force pulse, one at a time; the controllers keep their
nominal model.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from plantlab.controllers.base import Controller  # noqa: E402
from plantlab.controllers.blf import BLFAdaptiveNN, BLFModelBased  # noqa: E402
from plantlab.controllers.computed_torque import ComputedTorque, JointPD  # noqa: E402
from plantlab.controllers.references import JointTrajectory  # noqa: E402
from plantlab.controllers.robot_nn import NNRobotController  # noqa: E402
from plantlab.plants.base import Plant  # noqa: E402
from plantlab.plants.errors import PlantError  # noqa: E402
from plantlab.plants.rollout import rollout  # noqa: E402
from plantlab.plants.trajectory import Trajectory, atomic_write, write_json  # noqa: E402
from plantlab.plants.video import write_video  # noqa: E402
from tqdm.auto import tqdm  # noqa: E402

from plantlab import plants  # noqa: E402

KC1 = np.array([1.17, 2.17])
KC2 = np.array([0.68, 1.18])
KA = np.array([0.17, 0.17])
KB = np.array([0.18, 0.18])
K1 = np.array([40.0, 5.0])
DURATION = 30.0
X0 = np.array([0.0, 2.0, 0.5, 0.0])
DT = 0.001  # control sample (s): the BLF laws need it (see the module docstring)

PAPER = {
    "finding": "MB and NN control keep |z1| < ka and |z2| < kb and track the reference; "
               "PD violates the constraints",
    "gains": {"mb": {"K1": [40, 5], "K2": [28, 21]},
              "nn": {"K1": [40, 1], "K2": [5, 16], "K3": [70, 19], "sigma": 0.001,
                     "Gamma": [50, 100], "nodes": 256}},
    "parameters": "Table I missing from our copy; SPEC §5's assumed values",
}


@dataclasses.dataclass(frozen=True)
class InteractionForce:
    """``f(t) = [sin t + 1 + d(t), 2 cos t + 0.5 + d(t)] + pulse(t)`` (N).

    ``d`` is one standard-normal draw per control sample (seeded); the optional pulse adds
    ``pulse_force`` during ``[pulse_start, pulse_start + pulse_duration)``.
    """

    dt: float
    seed: int = 0
    duration: float = DURATION
    pulse_force: tuple[float, float] = (0.0, 0.0)
    pulse_start: float = 10.0
    pulse_duration: float = 0.2

    def __post_init__(self) -> None:
        count = int(np.ceil(self.duration / self.dt)) + 2
        object.__setattr__(self, "_d", np.random.default_rng(self.seed).standard_normal(count))

    def __call__(self, t: float) -> np.ndarray:
        d = self._d[min(int(round(t / self.dt)), self._d.size - 1)]
        f = np.array([np.sin(t) + 1.0 + d, 2.0 * np.cos(t) + 0.5 + d])
        if self.pulse_start <= t < self.pulse_start + self.pulse_duration:
            f = f + np.asarray(self.pulse_force)
        return f

    def nominal(self) -> InteractionForce:
        """The same force without the (unmodelled) pulse: what a model-based law knows."""
        return dataclasses.replace(self, pulse_force=(0.0, 0.0))


def make_controllers(model_plant: Plant, trajectory: JointTrajectory,
                     force: Callable[[float], np.ndarray]) -> dict[str, Controller]:
    """The five controllers with the study's / documented default gains.

    ``model_plant`` supplies the model-based laws' Pinocchio model (the nominal arm).
    """
    return {
        "mb": BLFModelBased.from_plant(model_plant, trajectory, force=force),
        "nn": BLFAdaptiveNN.from_plant(model_plant, trajectory),
        "nn_inertia": BLFAdaptiveNN.from_plant(model_plant, trajectory, use_inertia=True),
        "pd": JointPD.from_plant(model_plant),
        "two_layer_nn": NNRobotController.from_plant(model_plant, trajectory),
        "computed_torque": ComputedTorque.from_plant(model_plant, trajectory, force=force),
    }


def errors(traj: Trajectory, trajectory: JointTrajectory) -> tuple[np.ndarray, np.ndarray]:
    """``z1 = q - qd`` and ``z2 = q' - alpha`` per sample (module docstring)."""
    q, v = traj.state[:, :2], traj.state[:, 2:]
    qd = np.array([trajectory.position(t) for t in traj.time])
    vd = np.array([trajectory.velocity(t) for t in traj.time])
    z1 = q - qd
    alpha = vd - (KA**2 - z1**2) * K1 * z1
    return z1, v - alpha


def case_metrics(traj: Trajectory | str, trajectory: JointTrajectory) -> dict[str, Any]:
    """The metrics the issue asks for, per controller (``{"diverged": reason}`` if it did)."""
    if isinstance(traj, str):
        return {"diverged": traj}
    z1, z2 = errors(traj, trajectory)
    q, v = traj.state[:, :2], traj.state[:, 2:]
    outside_state = (np.abs(q) > KC1).any(axis=1) | (np.abs(v) > KC2).any(axis=1)
    outside_error = (np.abs(z1) >= KA).any(axis=1) | (np.abs(z2) >= KB).any(axis=1)
    return {
        "max_abs_z1": np.abs(z1).max(axis=0).tolist(),
        "max_abs_z2": np.abs(z2).max(axis=0).tolist(),
        "rms_z1": np.sqrt((z1**2).mean(axis=0)).tolist(),
        "state_constraint_violations": int(outside_state.sum()),
        "error_bound_violations": int(outside_error.sum()),
        "max_abs_tau": np.abs(traj.u_applied).max(axis=0).tolist(),
        "rms_tau": np.sqrt((traj.u_applied**2).mean(axis=0)).tolist(),
        "saturated_samples": int(traj.saturated.any(axis=1).sum()),
        "solve_ms_median": float(np.median(traj.stats["solve_ms"])),
    }


def simulate(plant: Plant, model_plant: Plant, force: InteractionForce, duration: float,
             progress: bool = False) -> dict[str, Trajectory | str]:
    """Every controller on ``plant`` (fresh controllers, the same force realisation)."""
    trajectory = JointTrajectory.study()
    known = force.nominal()
    out: dict[str, Trajectory | str] = {}
    items = make_controllers(model_plant, trajectory, known).items()
    for name, controller in tqdm(list(items), disable=not progress, desc=plant.name,
                                 unit="controller"):
        try:
            out[name] = rollout(plant, controller, trajectory, duration, X0,
                                disturbance=force,
                                metadata={"experiment": "rehab-arm", "controller_name": name,
                                          "seed": force.seed})
        except PlantError as exc:  # a non-finite torque or a diverged simulation
            out[name] = str(exc)
    return out


def plot_study(runs: dict[str, Trajectory | str], path: Path, title: str) -> Path:
    """q vs qd (+/-kc1 dotted), z1 with +/-ka, z2 with +/-kb and torques per joint.

    The axes are fixed around the bounds, so a diverged controller leaves the frame.
    """
    trajectory = JointTrajectory.study()
    fig, axes = plt.subplots(4, 2, figsize=(12, 11), sharex=True)
    finished = {name: traj for name, traj in runs.items() if isinstance(traj, Trajectory)}
    t = next(iter(finished.values())).time
    qd = np.array([trajectory.position(s) for s in t])
    for j in range(2):
        axes[0, j].plot(t, qd[:, j], "k--", lw=1.2, label="qd")
        for name, traj in finished.items():
            z1, z2 = errors(traj, trajectory)
            axes[0, j].plot(t, traj.state[:, j], lw=1.0, label=name)
            axes[1, j].plot(t, z1[:, j], lw=1.0, label=name)
            axes[2, j].plot(t, z2[:, j], lw=1.0, label=name)
            axes[3, j].plot(t, traj.u_applied[:, j], lw=0.8, label=name)
        for row, bound in ((1, KA[j]), (2, KB[j])):
            for sign in (-1, 1):
                axes[row, j].axhline(sign * bound, color="r", ls=":", lw=1.0)
        for sign in (-1, 1):
            axes[0, j].axhline(sign * KC1[j], color="gray", ls=":", lw=1.0)
        axes[0, j].set_ylim(-1.3 * KC1[j], 1.3 * KC1[j])  # a diverged run leaves the frame
        axes[1, j].set_ylim(-2.5 * KA[j], 2.5 * KA[j])
        axes[2, j].set_ylim(-2.5 * KB[j], 2.5 * KB[j])
        axes[3, j].set_ylim(-25.0, 25.0)
        for row, label in enumerate((f"q{j + 1} (rad)", f"z1{j + 1} (rad)",
                                     f"z2{j + 1} (rad/s)", f"tau{j + 1} (N m)")):
            axes[row, j].set_ylabel(label)
            axes[row, j].grid(alpha=0.3)
        axes[3, j].set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=7, ncol=3)
    fig.suptitle(title)
    fig.tight_layout()
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=100))
    plt.close(fig)
    return path


SAMPLING = {"dt": DT, "substeps": 1}

ROBUSTNESS = {
    "payload_+30%": ({"link2_mass": 0.85 * 1.3}, {}, (0.0, 0.0)),
    "joint_friction": ({"joint_damping": 0.5}, {}, (0.0, 0.0)),
    "measurement_noise": ({}, {"noise_std": (1e-3, 1e-3, 1e-2, 1e-2)}, (0.0, 0.0)),
    "force_pulse": ({}, {}, (20.0, -20.0)),
}


def run(out: Path, quick: bool = False, seed: int = 0, robustness: bool = False,
        video: bool = True) -> dict[str, Any]:
    """Paper and physics mode for every controller (``quick``: 6 s); write outputs."""
    duration = 6.0 if quick else DURATION
    model_plant = plants.make("arm", **SAMPLING)
    force = InteractionForce(DT, seed, duration)
    metrics: dict[str, Any] = {}
    for mode, name in (("paper", "arm-nominal"), ("physics", "arm")):
        runs = simulate(plants.make(name, **SAMPLING), model_plant, force, duration,
                        progress=not quick)
        metrics[mode] = {c: case_metrics(traj, JointTrajectory.study())
                         for c, traj in runs.items()}
        plot_study(runs, out / f"{mode}_mode.png", f"rehab arm, {mode} mode ({name})")
        for c, traj in runs.items():
            if isinstance(traj, Trajectory):
                traj.save(out / f"{mode}_{c}.npz")
        if mode == "physics" and video and isinstance(runs["mb"], Trajectory):
            write_video(model_plant, runs["mb"], out / "arm_mb.mp4", fps=30, width=480,
                        height=480, progress=not quick)
    if robustness:
        metrics["robustness"] = {}
        for case, (params, options, pulse) in ROBUSTNESS.items():
            plant = plants.make("arm", seed=seed, **SAMPLING, **params, **options)
            case_force = dataclasses.replace(force, pulse_force=pulse)
            runs = simulate(plant, model_plant, case_force, duration, progress=not quick)
            metrics["robustness"][case] = {c: case_metrics(traj, JointTrajectory.study())
                                           for c, traj in runs.items()}
        write_json(out / "robustness.json", metrics["robustness"])
    result = {"experiment": "rehab-arm", "mode": "paper+physics", "metrics": metrics,
              "paper": PAPER, "seed": seed}
    write_json(out / "metrics.json", result)
    return result
