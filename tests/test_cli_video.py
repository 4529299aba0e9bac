"""The plantlab CLI (happy paths, exit 2 on bad input) and MP4 output."""

from __future__ import annotations

import json

import imageio.v2 as imageio
import numpy as np
import pytest

from plantlab import plants
from plantlab.cli import main
from plantlab.controllers import make_controller
from plantlab.plants.rollout import rollout
from plantlab.plants.video import write_video


def test_list_json(capsys):
    assert main(["list", "--json"]) == 0
    listing = json.loads(capsys.readouterr().out)
    assert set(listing) == {"plants", "controllers", "experiments"}
    assert set(plants.plant_names()) <= set(listing["plants"])


@pytest.mark.parametrize("plant", ["cartpole", "pneumatic", "arm"])
def test_simulate_writes_outputs(tmp_path, plant):
    out = tmp_path / "run"
    video = tmp_path / "run.mp4"
    assert main(["simulate", plant, "--duration", "2", "--seed", "1", "--out", str(out),
                 "--video", str(video)]) == 0
    assert {p.name for p in out.iterdir()} >= {"trajectory.npz", "metrics.json", "response.png"}
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["plant"] == plant
    assert video.stat().st_size > 1000


def test_simulate_with_settings(tmp_path):
    out = tmp_path / "run"
    assert main(["simulate", "cartpole", "--controller", "lqr", "--set", "pole_mass=2.5",
                 "--set", "ctrl.r=0.01", "--duration", "1", "--out", str(out)]) == 0
    meta = json.loads((out / "trajectory.json").read_text())
    assert meta["plant"]["params"]["pole_mass"] == 2.5


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "teapot", "--out", "OUT"],
        ["simulate", "cartpole", "--controller", "fuzzy", "--out", "OUT"],
        ["simulate", "cartpole", "--set", "pole_mass=nan", "--out", "OUT"],
        ["simulate", "cartpole", "--set", "no_such=1", "--out", "OUT"],
        ["simulate", "cartpole", "--set", "novalue", "--out", "OUT"],
        ["simulate", "cartpole", "--duration", "-1", "--out", "OUT"],
        ["simulate", "cartpole", "--duration", "inf", "--out", "OUT"],
        ["simulate", "cartpole", "--video", "x.gif", "--out", "OUT"],
        ["run", "no-such-experiment", "--out", "OUT"],
        ["video", "missing.npz", "--out", "OUT.mp4"],
        ["simulate"],
    ],
)
def test_bad_input_exits_2_without_output(tmp_path, capsys, argv):
    out = tmp_path / "out"
    argv = [a.replace("OUT", str(out)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err and "Traceback" not in err
    assert not out.exists() and not list(tmp_path.glob(".*"))


def test_run_and_video_commands(tmp_path, capsys):
    out = tmp_path / "exp"
    assert main(["run", "cartpole-lqr", "--quick", "--out", str(out)]) == 0
    result = json.loads((out / "metrics.json").read_text())
    assert result["experiment"] == "cartpole-lqr" and result["mode"] == "physics"
    assert result["metrics"]["final_abs_pole_angle_rad"] < 0.05
    assert (out / "cartpole.mp4").exists() and (out / "response.png").exists()
    video = tmp_path / "again.mp4"
    assert main(["video", str(out / "trajectory.npz"), "--out", str(video), "--width", "320",
                 "--height", "240"]) == 0
    assert video.exists()


def test_bench_command(capsys):
    assert main(["bench", "--quick", "--json", "--suite", "plants", "--plant", "cartpole"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {r["name"].split("/")[1].split("[")[0] for r in rows} == {
        "steps_per_s", "realtime_factor", "render_fps_320x240", "render_fps_640x480",
        "batch_speedup_2v1"}
    assert all(set(r) == {"name", "value", "unit", "peer", "peer_value"} for r in rows)
    assert main(["bench", "--plant", "teapot"]) == 2


def test_video_is_valid_mp4_with_non_blank_frames(tmp_path):
    p = plants.make("cartpole")
    traj = rollout(p, make_controller("lqr", p), None, 2.0, [0, 0.3, 0, 0])
    path = write_video(p, traj, tmp_path / "cp.mp4", fps=30, width=320, height=240)
    with open(path, "rb") as f:
        assert f.read(12)[4:8] == b"ftyp"  # ISO base media (MP4) container
    reader = imageio.get_reader(path)
    frames = [frame for frame in reader]
    reader.close()
    assert len(frames) >= 50 and frames[0].shape == (240, 320, 3)
    first, last = frames[0].astype(float), frames[-1].astype(float)
    assert first.std() > 5.0  # not a blank image
    assert np.abs(first - last).mean() > 0.1  # the pole moved


def test_video_rejects_bad_arguments(tmp_path):
    p = plants.make("cartpole")
    traj = rollout(p, make_controller("lqr", p), None, 0.2)
    with pytest.raises(ValueError):
        write_video(p, traj, tmp_path / "x.avi")
    with pytest.raises(ValueError):
        write_video(p, traj, tmp_path / "x.mp4", fps=0)
