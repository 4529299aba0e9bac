"""Off-screen MP4 rendering of a trajectory (``MUJOCO_GL=egl`` when there is no display)."""

from __future__ import annotations

import os
from pathlib import Path

import imageio.v2 as imageio
import mujoco
import numpy as np

from plantlab.plants.base import Plant
from plantlab.plants.errors import PlantError
from plantlab.plants.progress import progress as progress_bar
from plantlab.plants.trajectory import Trajectory


def frame_positions(traj: Trajectory, fps: float) -> np.ndarray:
    """MuJoCo ``qpos`` at each video frame time, linearly interpolated (shape (F, nq))."""
    t_end = traj.time[-1] + traj.dt
    frames = np.arange(0.0, t_end, 1.0 / fps)
    qpos = np.vstack([traj.qpos, traj.qpos[-1:]])
    times = np.append(traj.time, t_end)
    return np.stack([np.interp(frames, times, qpos[:, j]) for j in range(qpos.shape[1])], axis=1)


def write_video(
    plant: Plant,
    traj: Trajectory,
    path: str | Path,
    fps: float = 30.0,
    width: int = 640,
    height: int = 480,
    progress: bool = False,
) -> Path:
    """Render ``traj`` of ``plant`` from its ``main`` camera to an H.264 MP4.

    The file is written beside ``path`` under a temporary name and renamed when complete.
    Returns the path written.
    """
    if fps <= 0 or width < 16 or height < 16:
        raise PlantError("fps must be > 0 and the frame at least 16 x 16 pixels")
    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise PlantError(f"video path must end in .mp4, got {path}")
    path.parent.mkdir(parents=True, exist_ok=True)
    model = plant.model
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    data = mujoco.MjData(model)
    positions = frame_positions(traj, fps)
    tmp = path.with_name(f".{path.stem}.tmp.mp4")
    with mujoco.Renderer(model, height, width) as renderer, imageio.get_writer(
        tmp, fps=fps, codec="libx264", quality=7, macro_block_size=8,
        ffmpeg_log_level="error", pixelformat="yuv420p",
    ) as writer:
        for qpos in progress_bar(positions, enabled=progress, desc="render", unit="frame"):
            data.qpos[:] = qpos
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=plant.camera)
            writer.append_data(renderer.render())
    os.replace(tmp, path)
    return path


class FrameRenderer:
    """Off-screen frames of a MuJoCo plant's current state from its camera.

    Raises
    ------
    PlantError
        For a plant without a MuJoCo model, or a frame smaller than 16 x 16 pixels.
    """

    def __init__(self, plant: Plant, width: int = 320, height: int = 240) -> None:
        model = getattr(plant, "model", None)
        if not isinstance(model, mujoco.MjModel):
            raise PlantError(f"{plant.name} has no MuJoCo model to render")
        if width < 16 or height < 16:
            raise PlantError("the frame must be at least 16 x 16 pixels")
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        self.plant = plant
        self._renderer = mujoco.Renderer(model, height, width)

    def render(self) -> np.ndarray:
        """The current frame, ``(height, width, 3)`` uint8 RGB."""
        self._renderer.update_scene(self.plant.data, camera=self.plant.camera)
        return self._renderer.render()

    def close(self) -> None:
        """Free the renderer's GL context."""
        self._renderer.close()


def render_rate(plant: Plant, width: int, height: int, frames: int = 100) -> float:
    """Frames per second of off-screen rendering (scene update + render) at a size."""
    import time

    model = plant.model
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    with mujoco.Renderer(model, height, width) as renderer:
        renderer.update_scene(plant.data, camera=plant.camera)
        renderer.render()
        start = time.perf_counter()
        for _ in range(frames):
            renderer.update_scene(plant.data, camera=plant.camera)
            renderer.render()
        return frames / (time.perf_counter() - start)
