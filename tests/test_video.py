"""Videos that explain themselves: the readout, the reference ghost and the plot panel
change the pixels where they should; side-by-side width and captions; cameras."""

from __future__ import annotations

import imageio.v2 as imageio
import numpy as np
import pytest

from plantlab import plants
from plantlab.cli import main
from plantlab.controllers import make_controller
from plantlab.plants.errors import PlantError
from plantlab.plants.rollout import rollout
from plantlab.plants.video import Panel, write_comparison

W, H = 320, 240


def _cartpole_run(reference=None, duration=1.0):
    plant = plants.make("cartpole")
    traj = rollout(plant, make_controller("lqr", plant), reference, duration,
                   [0.0, 0.05, 0.0, 0.0])
    return plant, traj


def _frame(plant, traj, i=10, **options):
    opts = {"reference": False, "readout": False, "plot": False, **options}
    times = np.arange(0.0, traj.time[-1] + traj.dt, 1 / 30)
    panel = Panel(plant, traj, times, W, H, options.get("camera"), opts["reference"],
                  opts["readout"], opts["plot"], None)
    try:
        return panel.frame(i)
    finally:
        panel.close()


def _changed(a, b):
    return np.any(np.abs(a.astype(int) - b.astype(int)) > 8, axis=2)


def test_the_readout_draws_only_in_its_box_at_the_top_left():
    plant, traj = _cartpole_run()
    bare, shown = _frame(plant, traj), _frame(plant, traj, readout=True)
    rows, cols = np.nonzero(_changed(bare, shown))
    assert rows.size > 500  # text and its shaded box
    assert rows.max() < H // 3 and cols.max() < int(0.75 * W)


def test_the_reference_ghost_appears_where_the_reference_puts_the_plant():
    """The cart sits at the origin; a reference 0.4 m to its right draws the ghost cart to
    the right of the frame's centre (the camera follows the cart)."""
    plant, traj = _cartpole_run(reference=[0.4, 0.0, 0.0, 0.0], duration=0.2)
    bare, ghost = _frame(plant, traj, i=1), _frame(plant, traj, i=1, reference=True)
    changed = _changed(bare, ghost)
    rows, cols = np.nonzero(changed)
    assert cols.size > 200
    assert cols.mean() > 0.55 * W
    # at the plant's own configuration the ghost falls onto (and tints) the plant itself
    plant0, at_rest = _cartpole_run(reference=[0.0, 0.05, 0.0, 0.0], duration=0.2)
    same = _changed(_frame(plant0, at_rest, i=0), _frame(plant0, at_rest, i=0, reference=True))
    assert abs(np.nonzero(same)[1].mean() - W / 2) < 0.05 * W


def test_the_plot_panel_shows_the_run_up_to_the_frame_time():
    plant, traj = _cartpole_run()
    early = _frame(plant, traj, i=3, plot=True)
    late = _frame(plant, traj, i=29, plot=True)
    assert early.shape == late.shape == (H, 2 * W, 3)

    def coloured(image):  # the data's lines (blue, orange); axes, grid, text are grey
        part = image[H // 2:, int(1.6 * W):int(1.95 * W)].astype(int)  # the input's axes,
        return int(np.sum(part.max(axis=2) - part.min(axis=2) > 80))  # its later times

    assert coloured(early) == 0 < coloured(late)
    # the axes, ticks and legend are there from the first frame
    assert np.array_equal(early[:, W:][:10], late[:, W:][:10])


def test_side_by_side_width_and_captions(tmp_path):
    plant, first = _cartpole_run()
    _, second = _cartpole_run(reference=[0.3, 0.0, 0.0, 0.0])
    out = write_comparison([(plant, first), (plant, second)], tmp_path / "side.mp4",
                           width=W, height=H, labels=("one", "two"))
    frame = imageio.get_reader(out).get_data(5)
    assert frame.shape == (H, 2 * W, 3)
    strip = frame[-int(0.045 * H):]
    assert strip.mean() < 80 and strip.max() > 180  # a dark caption bar with light text
    with pytest.raises(PlantError, match="2 labels for 1"):
        write_comparison([(plant, first)], tmp_path / "x.mp4", labels=("a", "b"))


def test_cameras_by_name_and_unknown_ones_refused(tmp_path, capsys):
    plant, traj = _cartpole_run()
    assert not np.array_equal(_frame(plant, traj), _frame(plant, traj, camera="main"))
    with pytest.raises(PlantError, match="no camera 'top'.*cameras: main, track"):
        _frame(plant, traj, camera="top")
    traj.save(tmp_path / "run.npz")
    assert main(["video", str(tmp_path / "run.npz"), "--camera", "top", "--out",
                 str(tmp_path / "v.mp4")]) == 2
    assert "no camera 'top'" in capsys.readouterr().err
    assert not (tmp_path / "v.mp4").exists()
    assert main(["simulate", "cartpole", "--duration", "0.2", "--camera", "nope", "--video",
                 str(tmp_path / "s.mp4"), "--out", str(tmp_path / "s")]) == 2
    assert not (tmp_path / "s").exists()


def test_side_by_side_refuses_two_models(tmp_path, capsys):
    _, cart = _cartpole_run(duration=0.2)
    arm = plants.make("arm")
    arm_run = rollout(arm, make_controller("pd", arm), None, 0.2)
    cart.save(tmp_path / "a.npz")
    arm_run.save(tmp_path / "b.npz")
    assert main(["video", str(tmp_path / "a.npz"), str(tmp_path / "b.npz"), "--out",
                 str(tmp_path / "v.mp4")]) == 2
    assert "one model" in capsys.readouterr().err


def test_single_sample_runs_and_pluginless_edge_cases_render(tmp_path):
    plant, traj = _cartpole_run(duration=0.01)  # one sample: one frame
    out = write_comparison([(plant, traj)], tmp_path / "one.mp4", width=100, height=70)
    frame = imageio.get_reader(out).get_data(0)
    assert frame.shape == (64, 96, 3)  # sizes round down to multiples of 8
    with pytest.raises(PlantError, match="finite"):
        write_comparison([(plant, traj)], tmp_path / "x.mp4", fps=float("inf"))
