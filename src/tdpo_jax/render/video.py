"""Frames and files of a recorded `Episode`: which steps become video frames, the frames
themselves (matplotlib's planar drawing or MuJoCo's renderer), the video and the frame strip.

Videos are written by imageio: .mp4 through imageio-ffmpeg's bundled ffmpeg (H.264), .gif by
Pillow. MuJoCo's renderer needs an OpenGL backend (`MUJOCO_GL=egl` on a machine with a GPU and
EGL, `MUJOCO_GL=osmesa` for software rendering); without one `mujoco_frames` raises a
RuntimeError that says so.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from tdpo_jax.render.drawing import Episode, painter

VIDEO_SUFFIXES = (".mp4", ".gif")


def check_video(
    path: str | Path | None, fps: float, slowdown: float = 1.0, recorded_rate: float | None = None
) -> None:
    """Raises a ValueError for settings no video can be made with: a suffix other than
    VIDEO_SUFFIXES, fps or slowdown ≤ 0, a .gif fps that does not divide 100 (GIF frame delays
    are whole centiseconds, so it would play at the wrong speed), or more frames per simulated
    second (fps·slowdown) than `recorded_rate` states were recorded per second."""
    if path is not None and Path(path).suffix not in VIDEO_SUFFIXES:
        raise ValueError(f"video {str(path)!r}: the suffix must be one of {VIDEO_SUFFIXES}")
    if fps <= 0 or slowdown <= 0:
        raise ValueError(f"fps and slowdown must be > 0, got {fps}, {slowdown}")
    if path is not None and Path(path).suffix == ".gif" and 100 % fps:
        raise ValueError(f"a .gif needs an fps that divides 100 (50, 25, 20, ...), got {fps}")
    if recorded_rate is not None and fps * slowdown > recorded_rate * (1 + 1e-9):
        raise ValueError(
            f"fps × slowdown = {fps * slowdown:g} frames per simulated second, but the episode "
            f"has only {recorded_rate:g} recorded states per second; lower --fps or --slowdown"
        )


def frame_indices(time: np.ndarray, fps: float, slowdown: float = 1.0) -> np.ndarray:
    """Recorded steps shown at `fps` video frames per second, `slowdown` times slower than
    real time: the step nearest to each t_j = t_0 + j/(fps·slowdown) up to the last step.

    Raises:
      ValueError: fps·slowdown asks for more frames per simulated second than were recorded.
    """
    dt = float(time[1] - time[0]) if len(time) > 1 else 1.0 / (fps * slowdown)
    check_video(None, fps, slowdown, recorded_rate=1.0 / dt)
    targets = np.arange(time[0], time[-1] + 0.5 * dt, 1.0 / (fps * slowdown))
    return np.clip(np.round((targets - time[0]) / dt).astype(int), 0, len(time) - 1)


def drawn_frames(
    episode: Episode, indices: Iterable[int], width: int, height: int
) -> Iterator[np.ndarray]:
    """RGB frames [height, width, 3] uint8 of the planar drawing at the recorded `indices`."""
    fig = Figure(figsize=(width / 100, height / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    paint = painter(fig.add_axes((0, 0, 1, 1)), episode)
    for i in indices:
        paint(int(i))
        canvas.draw()
        yield np.asarray(canvas.buffer_rgba())[..., :3].copy()


def write_video(frames: Iterable[np.ndarray], path: str | Path, fps: int) -> Path:
    """Writes `frames` as .mp4 (H.264 through imageio-ffmpeg) or .gif (Pillow, looping).

    Raises:
      ValueError: settings that `check_video` refuses.
    """
    import imageio.v2 as imageio

    path = Path(path)
    check_video(path, fps)
    if path.suffix == ".gif":
        writer = imageio.get_writer(path, mode="I", duration=1000 // fps, loop=0)
    else:
        writer = imageio.get_writer(path, fps=fps, macro_block_size=2)
    path.parent.mkdir(parents=True, exist_ok=True)
    with writer:
        for frame in frames:
            writer.append_data(frame)
    return path


def save_strip(episode: Episode, times: Iterable[float], path: str | Path) -> Path:
    """A row of drawings at the recorded steps nearest to `times` (s), above the heights of
    the hip and foot (leg) or θ (pendulum) over the whole episode with those times marked."""
    times = list(times)
    indices = [int(np.argmin(np.abs(episode.time - t))) for t in times]
    fig = Figure(figsize=(1.9 * len(times), 4.6), dpi=110)
    grid = fig.add_gridspec(2, len(times), height_ratios=(2.2, 1.0))
    for column, i in enumerate(indices):
        ax = fig.add_subplot(grid[0, column])
        painter(ax, episode)(i)
        for text in ax.texts:
            text.set_fontsize(7)
    trace = fig.add_subplot(grid[1, :])
    s = episode.signals
    if episode.kind == "leg":
        trace.plot(episode.time, s["hip_z"], label="hip z")
        trace.plot(episode.time, s["foot_z"], label="foot z")
        trace.set_ylabel("height (m)")
    else:
        trace.plot(episode.time, s["theta"] - np.pi, label="θ − π")
        trace.set_ylabel("angle (rad)")
    for i in indices:
        trace.axvline(episode.time[i], color="0.5", lw=0.8, ls=":")
    trace.set_xlabel("time (s)")
    trace.legend(loc="upper right", fontsize=8)
    trace.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig).print_figure(path, dpi=110)
    return path


def strip_times(time: np.ndarray, count: int = 8) -> list[float]:
    """`count` evenly spaced times from the first to the last recorded state."""
    return list(np.linspace(time[0], time[-1], count))


def mujoco_frames(
    mj_model: Any, episode: Episode, indices: Iterable[int], width: int, height: int
) -> Iterator[np.ndarray]:
    """RGB frames of MuJoCo's own renderer: the leg's MjModel posed at each recorded step
    (qpos = slider height, hip and knee angles; kinematics only), seen along +y.

    Raises:
      ValueError: not a leg episode, or a size beyond the model's offscreen buffer.
      RuntimeError: no OpenGL backend (the message says which MUJOCO_GL to set).
    """
    import mujoco

    if episode.kind != "leg":
        raise ValueError(f"MuJoCo's renderer draws the leg only, not a {episode.kind} episode")
    try:
        renderer = mujoco.Renderer(mj_model, height, width)
    except ValueError:
        raise
    except Exception as error:  # mujoco.FatalError, ImportError: no usable OpenGL
        raise RuntimeError(
            f"MuJoCo's renderer found no OpenGL backend ({error}). Set MUJOCO_GL=egl on a "
            "machine with a GPU and EGL, or MUJOCO_GL=osmesa for software rendering, before "
            "starting Python; or draw with --renderer matplotlib, which needs no OpenGL"
        ) from error
    data = mujoco.MjData(mj_model)
    address = [int(mj_model.joint(j).qposadr[0]) for j in ("slider", "hip", "knee")]
    camera = mujoco.MjvCamera()
    top = float(np.max(episode.signals["hip_z"])) + 0.1
    camera.lookat[:] = (0.0, -0.05, 0.5 * top)
    camera.distance, camera.azimuth, camera.elevation = 1.3 * top + 0.2, 90.0, -5.0
    s = episode.signals
    with renderer:
        for i in indices:
            data.qpos[address] = (s["hip_z"][i], s["theta_hip"][i], s["theta_knee"][i])
            mujoco.mj_kinematics(mj_model, data)
            renderer.update_scene(data, camera)
            yield renderer.render().copy()
