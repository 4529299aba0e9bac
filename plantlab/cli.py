"""The ``plantlab`` command line (contract in DESIGN.md).

Exit code 0 on success, 2 on bad input with a one-line reason on stderr; a failed
command leaves no partial output.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from plantlab import plants  # sets MUJOCO_GL before mujoco is imported anywhere
from plantlab.controllers import controller_names, make_controller
from plantlab.controllers.registry import scenario
from plantlab.experiments.output import staged_output
from plantlab.experiments.registry import ROBUSTNESS, experiment_names, run_experiment
from plantlab.plants.plotting import plot_response
from plantlab.plants.rollout import rollout
from plantlab.plants.trajectory import Trajectory, write_json
from plantlab.plants.video import write_video

SUITES = ("plants", "identification", "nngpc", "adp", "enmpc")


class UsageError(ValueError):
    """Bad command-line input."""


def _value(text: str) -> Any:
    """Parse ``1.5``, ``1,2,3`` (a list) or leave a string (a path)."""
    parts = text.split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        return text
    if any(math.isnan(v) or math.isinf(v) for v in values):
        raise UsageError(f"value {text!r} is not finite")
    return values[0] if len(values) == 1 else values


def parse_settings(items: list[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split ``key=value`` items into plant and ``ctrl.``-prefixed controller settings."""
    plant_kw: dict[str, Any] = {}
    ctrl_kw: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise UsageError(f"--set expects key=value, got {item!r}")
        value = _value(text)
        if key.startswith("ctrl."):
            ctrl_kw[key[5:]] = value
        else:
            if key == "substeps":
                value = int(value)
            plant_kw[key] = value
    return plant_kw, ctrl_kw


def cmd_list(args: argparse.Namespace) -> None:
    listing = {"plants": plants.plant_names(), "controllers": controller_names(),
               "experiments": experiment_names()}
    if args.json:
        print(json.dumps(listing))
    else:
        for key, names in listing.items():
            print(f"{key}: {', '.join(names)}")


def cmd_simulate(args: argparse.Namespace) -> None:
    plant_kw, ctrl_kw = parse_settings(args.set or [])
    if args.video and not args.video.endswith(".mp4"):
        raise UsageError(f"--video must name an .mp4 file, got {args.video!r}")
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise UsageError(f"--duration must be a positive number of seconds, got {args.duration}")
    plant = plants.make(args.plant, seed=args.seed, **plant_kw)
    controller = make_controller(args.controller, plant, **ctrl_kw)
    reference, x0 = scenario(plant)
    traj = rollout(plant, controller, reference, args.duration, x0,
                   metadata={"seed": args.seed, "command": sys.argv[1:]})
    with staged_output(args.out) as tmp:
        traj.save(tmp / "trajectory.npz")
        plot_response(traj, tmp / "response.png")
        write_json(tmp / "metrics.json", _trajectory_metrics(traj))
        if args.video:
            video = Path(args.video)
            write_video(plant, traj, video, fps=args.fps)
    print(f"wrote {Path(args.out) / 'trajectory.npz'}"
          + (f" and {args.video}" if args.video else ""))


def _trajectory_metrics(traj: Trajectory) -> dict[str, Any]:
    """Tracking errors, input use and solve times of a simulate run."""
    err = traj.output - traj.reference
    names = traj.metadata["plant"]["outputs"]
    solve = traj.stats.get("solve_ms")
    return {
        "plant": traj.metadata["plant"]["plant"],
        "controller": traj.metadata["controller"]["controller"],
        "duration_s": traj.metadata["duration"],
        "rms_error": dict(zip(names, np.sqrt((err**2).mean(axis=0)).tolist(), strict=True)),
        "max_abs_error": dict(zip(names, np.abs(err).max(axis=0).tolist(), strict=True)),
        "final_error": dict(zip(names, err[-1].tolist(), strict=True)),
        "max_abs_input": np.abs(traj.u_applied).max(axis=0).tolist(),
        "saturated_samples": int(traj.saturated.any(axis=1).sum()),
        "solve_ms_median": None if solve is None else float(np.median(solve)),
    }


def cmd_identify(args: argparse.Namespace) -> None:
    from plantlab.experiments.identify import identify
    from plantlab.identification.nnarx import Lags

    lags = Lags.parse(args.lags)
    sweep = tuple(int(v) for v in args.sweep.split(",")) if args.sweep else ()
    if args.samples < 1 or args.hidden < 1 or args.restarts < 1:
        raise UsageError("--samples, --hidden and --restarts must be >= 1")
    with staged_output(args.out) as tmp:
        result = identify(args.plant, tmp, samples=args.samples, hidden=args.hidden, lags=lags,
                          restarts=args.restarts, seed=args.seed, sweep=sweep)
    keys = ("one_step_nrmse", "k_step_nrmse", "simulation_nrmse")
    print(json.dumps({k: result.metrics[k] for k in keys}, indent=2))
    print(f"wrote {args.out}: model.npz, validation.json, datasets and figures")


def cmd_video(args: argparse.Namespace) -> None:
    traj = Trajectory.load(args.trajectory)
    meta = traj.metadata["plant"]
    plant = plants.make(meta["plant"], dt=meta["dt"], substeps=meta["substeps"], **{
        k: v for k, v in meta["params"].items()})
    if not args.out.endswith(".mp4"):
        raise UsageError(f"--out must name an .mp4 file, got {args.out!r}")
    write_video(plant, traj, args.out, fps=args.fps, width=args.width, height=args.height,
                progress=True)
    print(f"wrote {args.out}")


def cmd_run(args: argparse.Namespace) -> None:
    if args.experiment not in experiment_names():
        raise UsageError(f"unknown experiment {args.experiment!r}; known: "
                         f"{', '.join(experiment_names())}")
    robustness = getattr(args, "robustness", False)
    if robustness and args.experiment not in ROBUSTNESS:
        raise UsageError(f"experiment {args.experiment} has no --robustness study")
    with staged_output(args.out) as tmp:
        result = run_experiment(args.experiment, tmp, quick=args.quick, seed=args.seed,
                                robustness=robustness)
    print(json.dumps(result["metrics"], indent=2))


def cmd_demo(args: argparse.Namespace) -> None:
    args.experiment = "pneumatic-nngpc"
    print("plantlab demo: the pneumatic servo study (SPEC §1): excite the MuJoCo plant, "
          "identify NNARX(4,4,1), drive it with NN predictive control")
    cmd_run(args)
    print(f"outputs in {args.out}: metrics.json, closed_loop.png (Fig. 3), training_data.png "
          "(Fig. 2), validation.png, hidden_sweep.png, model.npz, datasets, pneumatic.mp4")


def cmd_bench(args: argparse.Namespace) -> None:
    from plantlab.bench import run_suites

    unknown = sorted(set(args.plant or []) - set(plants.plant_names()))
    if unknown:
        raise UsageError(f"unknown plant(s) {', '.join(unknown)}")
    run_suites(args.suite or list(SUITES), quick=args.quick, as_json=args.json,
               plants=args.plant)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="plantlab", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("list", help="plants, controllers and experiments")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("simulate", help="closed-loop run of a plant with a controller")
    p.add_argument("plant")
    p.add_argument("--controller", default="baseline")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="plant parameter (e.g. load_mass=12) or ctrl.NAME=VALUE")
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--video", metavar="FILE.mp4")
    p.add_argument("--fps", type=float, default=30.0)
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("identify", help="excite a plant, fit an NNARX model, validate it")
    p.add_argument("plant")
    p.add_argument("--samples", type=int, default=3000, help="per dataset (train, validation)")
    p.add_argument("--hidden", type=int, default=12)
    p.add_argument("--lags", default="4,4,1", help="n,m,d")
    p.add_argument("--restarts", type=int, default=5)
    p.add_argument("--sweep", help="hidden-unit counts to compare, e.g. 2,4,6,8,12,16")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_identify)

    p = sub.add_parser("video", help="render a saved trajectory to MP4")
    p.add_argument("trajectory")
    p.add_argument("--out", required=True)
    p.add_argument("--fps", type=float, default=30.0)
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.set_defaults(func=cmd_video)

    p = sub.add_parser("run", help="run a registered experiment")
    p.add_argument("experiment")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--robustness", action="store_true",
                   help="add the robustness study (rehab-arm)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("demo", help="the main job")
    p.add_argument("--out", default="runs/demo")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("bench", help="speed benchmarks (table or --json)")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--json", action="store_true")
    p.add_argument("--suite", action="append", choices=SUITES,
                   help="only these suites (default: all)")
    p.add_argument("--plant", action="append", help="plants suite: only these plants")
    p.set_defaults(func=cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed its reason
        return 2 if exc.code else 0
    try:
        args.func(args)
    except (ValueError, FileNotFoundError, KeyError) as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"plantlab {args.command}: error: {reason}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
