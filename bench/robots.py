"""Robot-arm speed: plant steps, rigid-body terms and the computed-torque loop per robot.

Run ``python -m plantlab.bench.robots [--quick] [--json]`` or ``plantlab bench --suite
robots``. Per robot of :data:`plantlab.plants.robots.ROBOTS`:

- ``steps_per_s``: ``Plant.step`` (zero torque) vs a bare ``mujoco.mj_step`` loop on the
  same model; ``floor_steps_per_s``: the least a Python step function does (see
  :func:`plantlab.bench.common.step_rows`) vs the same loop.
- ``pinocchio_terms_us``: one evaluation of ``M, C, G`` by Pinocchio (CRBA, the Coriolis
  matrix, the generalised gravity) vs MuJoCo's own ``M`` and ``C q' + G``
  (``mj_fwdPosition`` + ``mj_fwdVelocity`` + ``mj_fullM``), per call, at random states.
- ``realtime_factor[computed-torque, 1 kHz]``: simulated / wall time of a closed-loop
  ``rollout`` of computed torque (Pinocchio terms) on the waypoint task at the robots'
  1 kHz sample vs the 20x target, and
- ``realtime_factor[minimal loop]``: the same law on the same reference in a bare loop
  (``mj_step``, CRBA, RNEA; no checks, records or statistics), vs ``rollout``: what the
  library's per-sample bookkeeping costs.

- ``blf_nn_us[per-joint]``: one step of the adaptive RBF-NN barrier law
  (:class:`plantlab.controllers.blf.BLFAdaptiveNN`, ``16 n`` nodes) on the robot's moves
  at the task's states, vs the same law in the 2-link study's ``"full"`` layout (the 256
  corners of ``{-1, 1}^8``) on the 2-link arm; the full layout on an n-joint robot would
  need ``2^(4n)`` nodes (2^24 on the UR5) and is refused beyond 12 input dimensions.

The ratio column is value / peer value.
"""

from __future__ import annotations

import functools
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin

from plantlab import plants
from plantlab.bench.common import best, emit, row, step_rows
from plantlab.bench.common import parser as bench_parser
from plantlab.controllers.blf import BLFAdaptiveNN
from plantlab.plants.robots import ROBOTS
from plantlab.plants.rollout import rollout
from plantlab.studies import robot_arms as study

RTF_TARGET = 20.0


def bench_robot(name: str, quick: bool) -> list[dict[str, Any]]:
    """The five rows of one robot."""
    repeats = 2 if quick else 5
    plant = plants.make(name)
    samples = 500 if quick else 3000
    rows = step_rows(name, plant, samples, repeats)

    body, m, d = plant.rigid_body, plant.model, plant.data
    rng = np.random.default_rng(0)
    states = [(rng.uniform(-1, 1, plant.nu), rng.uniform(-1, 1, plant.nu))
              for _ in range(200 if quick else 1000)]
    full = np.zeros((plant.nu, plant.nu))

    def pinocchio_terms() -> None:
        for q, v in states:
            pin.crba(body.model, body.data, q)
            pin.computeCoriolisMatrix(body.model, body.data, q, v)
            pin.computeGeneralizedGravity(body.model, body.data, q)

    def mujoco_terms() -> None:
        for q, v in states:
            d.qpos[:], d.qvel[:] = q, v
            mujoco.mj_fwdPosition(m, d)
            mujoco.mj_fwdVelocity(m, d)
            mujoco.mj_fullM(m, d, full)

    per_call = 1e6 / len(states)
    rows.append(row(f"{name}/pinocchio_terms_us", per_call * best(pinocchio_terms, repeats),
                    "us", "MuJoCo mj_fullM + qfrc_bias", per_call * best(mujoco_terms, repeats)))

    reference = study.moves_task(plant)
    duration = 1.0 if quick else min(4.0, reference.duration)
    controller = study.make_controllers(plant, reference, ("computed_torque",))[
        "computed_torque"]
    x0 = study.start_state(reference)
    wall = best(lambda: rollout(plant, controller, reference, duration, x0),
                 1 if quick else 3)
    rtf = duration / wall
    rows.append(row(f"{name}/realtime_factor[computed-torque, 1 kHz]", rtf, "x",
                    "target", RTF_TARGET))
    blf = study.make_controllers(plant, reference, ("blf_nn",))["blf_nn"]
    rows.append(row(f"{name}/blf_nn_us[per-joint, {blf.centres.shape[0] * plant.nu} nodes]",
                    _controller_us(blf, reference, plant.dt, samples, repeats), "us",
                    "2-link arm, full layout (256 nodes)", _full_layout_us(samples, repeats)))
    minimal = duration / best(lambda: _minimal_loop(plant, controller, reference, x0,
                                                     duration), 1 if quick else 3)
    rows.append(row(f"{name}/realtime_factor[minimal loop]", minimal, "x", "rollout", rtf))
    return rows


def _controller_us(controller: Any, reference: Any, dt: float, samples: int,
                   repeats: int) -> float:
    """Best time (us) of one ``compute`` on the reference's own states (a tracked task)."""
    times = [k * dt for k in range(samples)]
    signals = [np.asarray(reference(t), float) for t in times]

    def steps() -> None:
        controller.reset()
        for t, r in zip(times, signals, strict=True):
            controller.compute(t, r, r)

    return 1e6 * best(steps, repeats) / samples


@functools.cache
def _full_layout_us(samples: int, repeats: int) -> float:
    """:func:`_controller_us` of the 2-link study's adaptive BLF law (full layout)."""
    from plantlab.studies import rehab_arm

    arm = plants.make("arm-nominal")
    law = BLFAdaptiveNN.from_plant(arm, rehab_arm.TASK)
    return _controller_us(law, rehab_arm.TASK, arm.dt, samples, repeats)


def _minimal_loop(plant: Any, controller: Any, reference: Any, x0: np.ndarray,
                  duration: float) -> None:
    """Computed torque with ``controller``'s gains on ``reference`` in the barest loop (the
    same law: the model's damping, saturation at the effort limits)."""
    m, d, body = plant.model, plant.data, plant.rigid_body
    n, kp, kd = plant.nu, np.diag(controller.kp), np.diag(controller.kd)
    damping, (lo, hi) = body.model.damping, (plant.u_min, plant.u_max)
    upper, zero = np.triu(np.ones((n, n), dtype=bool)), np.zeros(n)
    mujoco.mj_resetData(m, d)
    d.qpos[:], d.qvel[:] = x0[:n], x0[n:]
    for k in range(int(round(duration / plant.dt))):
        t = k * plant.dt
        q, v = d.qpos.copy(), d.qvel.copy()
        mass = pin.crba(body.model, body.data, q)
        command = (reference.acceleration(t) + kd * (reference.velocity(t) - v)
                   + kp * (reference.position(t) - q))
        d.ctrl[:] = np.clip(np.where(upper, mass, mass.T) @ command
                            + pin.rnea(body.model, body.data, q, v, zero) + damping * v, lo, hi)
        mujoco.mj_step(m, d)


def run(quick: bool = False) -> list[dict[str, Any]]:
    """All robots' rows (the UR5 and the double pendulum only with ``quick``)."""
    names = ("ur5", "double-pendulum") if quick else tuple(ROBOTS)
    return [r for name in names for r in bench_robot(name, quick)]


def main() -> None:
    args = bench_parser(__doc__, "fewer samples, two robots").parse_args()
    emit(run(args.quick), args.json)


if __name__ == "__main__":
    main()
