"""Off-screen MP4s that explain themselves (``MUJOCO_GL=egl`` when there is no display).

Each frame of a trajectory shows the scene from the plant's camera (or any camera of the
model) with the **reference** drawn into MuJoCo's scene as a translucent ghost of the plant
at the reference configuration (:meth:`plantlab.plants.base.Plant.reference_qpos`: the
pneumatic set-point, the cart-pole's upright, the omni robot's and the helicopter's
targets, the arm's desired pose), an **on-screen readout** (time, controller, the plant's key
signals with units: :attr:`plantlab.plants.base.Plant.readout`) and optionally a **plot
panel** beside it (the main output against its reference and the first input, drawn up to
the frame's time: the figure is drawn once with and once without its data, and each frame
copies the data's past).
:func:`write_comparison` puts several trajectories of one model side by side, labelled and
time-aligned. Files are written under a temporary name and renamed when complete.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import imageio.v2 as imageio
import mujoco
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from plantlab.plants.base import Plant
from plantlab.plants.errors import PlantError
from plantlab.plants.progress import progress as progress_bar
from plantlab.plants.trajectory import Trajectory

GHOST_RGBA = (0.35, 0.95, 0.45, 0.35)
"""Colour of the reference ghost (translucent green)."""


def positions_at(traj: Trajectory, times: np.ndarray) -> np.ndarray:
    """MuJoCo ``qpos`` at ``times``, linearly interpolated (shape (F, nq)); past the end the
    last sample's."""
    qpos = np.vstack([traj.qpos, traj.qpos[-1:]])
    t = np.append(traj.time, traj.time[-1] + traj.dt)
    return np.stack([np.interp(times, t, qpos[:, j]) for j in range(qpos.shape[1])], axis=1)


def camera_id(plant: Plant, camera: str | None) -> int:
    """The id of ``camera`` (default: the plant's own) in the plant's model.

    Raises
    ------
    PlantError
        For a camera the model does not have (the message lists those it has).
    """
    name = camera or plant.camera
    i = mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_CAMERA, name)
    if i < 0:
        names = [plant.model.camera(j).name for j in range(plant.model.ncam)]
        raise PlantError(f"{plant.name} has no camera {name!r} (cameras: {', '.join(names)})")
    return i


def _number(value: float) -> str:
    """Three decimals for readable magnitudes, three significant digits otherwise."""
    if not np.isfinite(value):
        return str(value)
    return f"{value:+.3f}" if 1e-3 <= abs(value) < 1e4 or value == 0 else (
        f"{value:+.3g}" if abs(value) >= 1e4 else "+0.000" if value >= 0 else "-0.000")


def _font(size: int) -> ImageFont.ImageFont:
    return ImageFont.load_default(size=size)


class _Text:
    """Text as a grey-level mask from cached glyphs (a readout's digits change every frame;
    Pillow renders each character once)."""

    def __init__(self, size: int) -> None:
        self.font = _font(size)
        self.height = int(1.3 * size)
        self._glyphs: dict[str, np.ndarray] = {}
        self._lines: dict[str, np.ndarray] = {}

    def _glyph(self, ch: str) -> np.ndarray:
        glyph = self._glyphs.get(ch)
        if glyph is None:
            width = max(1, int(np.ceil(self.font.getlength(ch))))
            image = Image.new("L", (width, self.height), 0)
            ImageDraw.Draw(image).text((0, 0), ch, font=self.font, fill=240)
            glyph = self._glyphs[ch] = np.asarray(image)
        return glyph

    def mask(self, text: str) -> np.ndarray:
        """``(height, width)`` uint8 mask of one line."""
        line = self._lines.get(text)
        if line is None:
            if len(self._lines) > 1024:
                self._lines.clear()
            line = self._lines[text] = np.hstack([self._glyph(c) for c in text or " "])
        return line

    def draw(self, image: np.ndarray, lines: list[str], x: int = 6, y: int = 4,
             colour: tuple[int, int, int] | None = None) -> None:
        """Darken the box the lines need and write them (light grey, or ``colour``)."""
        masks = [self.mask(t) for t in lines]
        h = min(image.shape[0], y + self.height * len(masks) + 4)
        w = min(image.shape[1], x + max(m.shape[1] for m in masks) + 6)
        box = image[:h, :w]
        np.right_shift(box, 1, out=box)
        for i, m in enumerate(masks):
            top = y + self.height * i
            sub = box[top:top + m.shape[0], x:x + m.shape[1]]
            m = m[:sub.shape[0], :sub.shape[1], None]
            if colour is None:
                np.maximum(sub, m, out=sub)
            else:
                sub[:] = np.where(m > 64, np.asarray(colour, np.uint8), sub)


class _Readout:
    """Time, controller and key signals drawn in a box at the frame's top left."""

    def __init__(self, plant: Plant, traj: Trajectory, label: str, height: int) -> None:
        self.traj, self.label = traj, label
        self.text = _Text(max(11, height // 32))
        outputs, inputs = plant.output_signal, plant.input_signal
        names = plant.readout or (*outputs.names[:2], inputs.names[0])
        self.items = []
        for name in names:
            if name in outputs.names:
                j = outputs.names.index(name)
                self.items.append((name, "output", j, outputs.units[j]))
            elif name in inputs.names:
                j = inputs.names.index(name)
                self.items.append((name, "u_applied", j, inputs.units[j]))
            else:
                raise PlantError(f"{plant.name}: readout signal {name!r} is no output or input")
        self.tracking = bool(np.any(traj.reference != traj.reference[0])
                             or np.any(traj.reference[0] != 0))

    def lines(self, k: int, t: float) -> list[str]:
        out = [f"t = {t:6.2f} s   {self.label}"]
        for name, field, j, unit in self.items:
            value = getattr(self.traj, field)[k, j]
            text = f"{name} = {_number(value)} {unit}".rstrip()
            if field == "output" and self.tracking:
                text += f"  (ref {_number(self.traj.reference[k, j])})"
            out.append(text)
        return out

    def draw(self, frame: np.ndarray, k: int, t: float) -> None:
        """Draw onto the frame's top-left corner."""
        self.text.draw(frame, self.lines(k, t))


class _PlotPanel:
    """The main output against its reference and the main input (the first of each in the
    plant's readout), up to the frame's time."""

    def __init__(self, plant: Plant, traj: Trajectory, width: int, height: int) -> None:
        from plantlab.plants.figures import plt

        dpi = 100
        fig, (ax_y, ax_u) = plt.subplots(2, 1, figsize=(width / dpi, height / dpi), dpi=dpi,
                                         sharex=True)
        out, inp = plant.output_signal, plant.input_signal
        shown = plant.readout or ()
        j = next((out.names.index(n) for n in shown if n in out.names), 0)
        m = next((inp.names.index(n) for n in shown if n in inp.names), 0)
        data = [*ax_y.plot(traj.time, traj.reference[:, j], "k--", lw=1.0, label="reference"),
                *ax_y.plot(traj.time, traj.output[:, j], lw=1.4, label=out.names[j])]
        ax_y.set_ylabel(f"{out.names[j]} ({out.units[j]})", fontsize=8)
        ax_y.legend(fontsize=7, loc="upper right")
        data += ax_u.step(traj.time, traj.u_applied[:, m], where="post", lw=1.0,
                          color="tab:orange")
        ax_u.set_ylabel(f"{inp.names[m]} ({inp.units[m]})", fontsize=8)
        ax_u.set_xlabel("time (s)", fontsize=8)
        for ax in (ax_y, ax_u):
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.canvas.draw()
        self.full = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        for line in data:  # the same figure without the data: axes, ticks, legend
            line.set_visible(False)
        fig.canvas.draw()
        self.background = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        self.axes = []
        for ax in (ax_y, ax_u):
            x0, y0, x1, y1 = ax.bbox.extents
            rows = slice(int(height - y1) + 1, int(height - y0))
            self.axes.append((ax.transData, rows, int(x0) + 1, int(x1)))
        plt.close(fig)

    def draw(self, t: float) -> np.ndarray:
        """The axes with the data up to ``t`` and a cursor at ``t``."""
        image = self.background.copy()
        for transform, rows, left, right in self.axes:
            x = int(np.clip(transform.transform((t, 0.0))[0], left, right))
            image[rows, left:x] = self.full[rows, left:x]
            image[rows, x] = (200, 40, 40)  # the cursor
        return image


class Panel:
    """One trajectory's frames (scene, ghost, readout, optional plot beside it)."""

    def __init__(self, plant: Plant, traj: Trajectory, times: np.ndarray, width: int,
                 height: int, camera: str | None, reference: bool, readout: bool,
                 plot: bool, label: str | None) -> None:
        if not isinstance(getattr(plant, "model", None), mujoco.MjModel):
            raise PlantError(f"{plant.name} has no MuJoCo model to render")
        if traj.qpos.shape[1] != plant.model.nq:
            raise PlantError(f"the trajectory holds {traj.qpos.shape[1]} positions, "
                             f"{plant.name}'s model {plant.model.nq}")
        model = plant.model
        self.plant, self.traj = plant, traj
        self.camera = camera_id(plant, camera)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        self.renderer = mujoco.Renderer(model, height, width)
        self.data, self.ghost = mujoco.MjData(model), mujoco.MjData(model)
        self.qpos = positions_at(traj, times)
        self.samples = np.minimum((times / traj.dt + 1e-9).astype(int), len(traj) - 1)
        self.reference = reference and plant.reference_qpos(traj.reference[0]) is not None
        self._ghost_cache: dict[bytes, np.ndarray] = {}
        self.option, self.perturb = mujoco.MjvOption(), mujoco.MjvPerturb()
        name = label or traj.metadata.get("controller", {}).get("controller", "")
        self.readout = _Readout(plant, traj, name, height) if readout else None
        self.plot = _PlotPanel(plant, traj, width, height) if plot else None
        self.times = times

    def _ghost_qpos(self, k: int) -> np.ndarray:
        r = self.traj.reference[k]
        key = r.tobytes()
        if key not in self._ghost_cache:
            self._ghost_cache[key] = self.plant.reference_qpos(r)
        return self._ghost_cache[key]

    def frame(self, i: int) -> np.ndarray:
        model, k = self.plant.model, int(self.samples[i])
        self.data.qpos[:] = self.qpos[i]
        mujoco.mj_forward(model, self.data)
        self.renderer.update_scene(self.data, camera=self.camera)
        ghost = self._ghost_qpos(k) if self.reference else None
        if ghost is not None:
            self.ghost.qpos[:] = ghost
            mujoco.mj_kinematics(model, self.ghost)
            scene = self.renderer.scene
            first = scene.ngeom
            mujoco.mjv_addGeoms(model, self.ghost, self.option, self.perturb,
                                mujoco.mjtCatBit.mjCAT_DYNAMIC, scene)
            for j in range(first, scene.ngeom):
                scene.geoms[j].rgba[:] = GHOST_RGBA
        image = self.renderer.render()
        if self.readout is not None:
            self.readout.draw(image, k, float(self.times[i]))
        if self.plot is not None:
            image = np.hstack([image, self.plot.draw(float(self.times[i]))])
        return image

    def close(self) -> None:
        self.renderer.close()


def _label(image: np.ndarray, text: str, writer: _Text) -> None:
    """A caption along the bottom edge."""
    strip = image[-(writer.height + 4):]
    strip[:] = (12, 16, 28)
    writer.draw(strip, [text], y=2, colour=(250, 220, 120))


def write_comparison(
    runs: Sequence[tuple[Plant, Trajectory]],
    path: str | Path,
    fps: float = 30.0,
    width: int = 640,
    height: int = 480,
    progress: bool = False,
    camera: str | None = None,
    reference: bool = True,
    readout: bool = True,
    plot: bool = False,
    labels: Sequence[str] | None = None,
) -> Path:
    """Render the trajectories side by side (one ``width x height`` panel each, both rounded
    down to a multiple of 8 pixels; time-aligned over the longest run, a shorter one holds
    its last frame) into an H.264 MP4.

    ``runs`` pairs each trajectory with a plant of its model (paper and physics mode of one
    MJCF may be mixed). ``labels`` caption the panels (default: controller and plant name).

    Raises
    ------
    PlantError
        For no runs, a bad path or size, a camera a model lacks, or a trajectory that does
        not belong to its plant's model.
    """
    if not runs:
        raise PlantError("nothing to render: give at least one trajectory")
    if not (np.isfinite(fps) and fps > 0) or width < 16 or height < 16:
        raise PlantError("fps must be a finite number > 0 and the frame at least 16 x 16 "
                         "pixels")
    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise PlantError(f"video path must end in .mp4, got {path}")
    if labels is not None and len(labels) != len(runs):
        raise PlantError(f"{len(labels)} labels for {len(runs)} trajectories")
    width, height = 8 * (width // 8), 8 * (height // 8)  # the H.264 writer's macro blocks
    duration = max(t.time[-1] + t.dt for _, t in runs)
    times = np.arange(0.0, duration, 1.0 / fps)
    captions = labels or ([f"{t.metadata.get('controller', {}).get('controller', '?')} "
                           f"({p.name})" for p, t in runs] if len(runs) > 1 else [None])
    panels = [Panel(p, t, times, width, height, camera, reference, readout, plot,
                     labels[i] if labels else None) for i, (p, t) in enumerate(runs)]
    caption_text = _Text(max(11, height // 30))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.mp4")
    try:
        with imageio.get_writer(tmp, fps=fps, codec="libx264", quality=7,
                                macro_block_size=8, ffmpeg_log_level="error",
                                pixelformat="yuv420p") as writer:
            for i in progress_bar(range(len(times)), enabled=progress, desc="render",
                                  unit="frame"):
                images = []
                for panel, caption in zip(panels, captions, strict=True):
                    image = panel.frame(i)
                    if caption:
                        _label(image, caption, caption_text)
                    images.append(image)
                writer.append_data(np.hstack(images))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
        for panel in panels:
            panel.close()
    return path


def write_video(plant: Plant, traj: Trajectory, path: str | Path, fps: float = 30.0,
                width: int = 640, height: int = 480, progress: bool = False,
                camera: str | None = None, reference: bool = True, readout: bool = True,
                plot: bool = False) -> Path:
    """Render ``traj`` of ``plant`` to an H.264 MP4 (:func:`write_comparison` of one run);
    return the path written."""
    return write_comparison([(plant, traj)], path, fps, width, height, progress, camera,
                            reference, readout, plot)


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
        self._camera = camera_id(plant, None)
        self._renderer = mujoco.Renderer(model, height, width)

    def render(self) -> np.ndarray:
        """The current frame, ``(height, width, 3)`` uint8 RGB."""
        self._renderer.update_scene(self.plant.data, camera=self._camera)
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
