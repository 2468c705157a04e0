"""A video of a played episode: the punch and the stand after it, rendered headless.

:class:`FrameGrabber` is a recorder (:mod:`hoapcom.sim.trace`): attached to an episode it
renders a frame with PyBullet's TinyRenderer (:func:`hoapcom.sim.render.render_rgb`) at the
first monitoring tick at or after each frame time ``t_first + k / fps``, from the first tick the
episode shows (``task.policy_start``) to its last (the end of the stand, or the fall), and draws
the time and the ball's momentum on it. Rendering only reads the world, so the episode is the same,
bit for bit, as one played without a video. :func:`write_video` encodes frames as MP4 (H.264)
and :func:`write_gif` as a small looping GIF; :func:`side_by_side` puts two plays in one frame.

The encoding uses ``imageio`` with ``imageio-ffmpeg`` (``pip install "hoapcom[video]"``).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from hoapcom.sim.errors import SimError
from hoapcom.sim.records import MonitorRecord, TickRecord
from hoapcom.sim.render import Camera, render_rgb

from hoapcom.files import atomic_path

if TYPE_CHECKING:
    from hoapcom.sim.episode import PunchEnv

__all__ = [
    "FrameGrabber",
    "VideoError",
    "expected_frame_count",
    "side_by_side",
    "write_gif",
    "write_video",
]

VIDEO_EXTRA = 'pip install "hoapcom[video]"'
#: the text band above the frame [px] and its colours
LABEL_BAND_PX = 34
_TEXT_RGB = (20, 20, 20)
_BAND_RGB = (255, 255, 255)


class VideoError(SimError):
    """A video cannot be made: bad frame settings, nothing recorded or the encoder missing."""


#: frames per second at most: a frame is taken at a monitoring tick, and those are 10 ms apart
MAX_FPS = 100.0


def expected_frame_count(t_first: float, t_last: float, fps: float) -> int:
    """Frames a :class:`FrameGrabber` takes for monitoring ticks from ``t_first`` to ``t_last``
    [s]: one at ``t_first`` and one every ``1 / fps`` s up to ``t_last``."""
    return int(math.floor((t_last - t_first) * fps + 1e-6)) + 1


@dataclass
class FrameGrabber:
    """Renders a frame every ``1 / fps`` s of the episode (a :class:`~hoapcom.sim.trace.Recorder`).

    Each frame carries a band above it with ``label`` (which policy), the time it shows and the
    ball's momentum then (``ball_mass`` x its speed, kg m/s). ``frames`` holds the labelled
    frames (H, W, 3) uint8 and ``times`` the times [s] they show.
    """

    fps: float = 30.0
    width: int = 320
    height: int = 320
    camera: Camera | None = None
    label: str = ""
    ball_mass: float = 0.1  # kg
    shadow: bool = True  # TinyRenderer's shadow pass: about half of a frame's cost
    frames: list[np.ndarray] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    _t_first: float | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.fps, (int, float)) and math.isfinite(self.fps) and self.fps > 0):
            raise VideoError(
                f"fps must be a positive number of frames per second, got {self.fps!r}"
            )
        if not (1.0 <= self.fps <= MAX_FPS):
            raise VideoError(
                f"fps must be between 1 and {MAX_FPS:g} (the robot is measured every 10 ms), "
                f"got {self.fps}"
            )
        for name in ("width", "height"):
            v = getattr(self, name)
            if not (isinstance(v, int) and 16 <= v <= 4096 and v % 2 == 0):
                raise VideoError(f"{name} must be an even number of pixels in 16-4096, got {v!r}")

    def on_tick(self, env: PunchEnv, record: TickRecord) -> None:
        """Nothing: frames are taken at monitoring ticks."""

    def on_monitor(self, env: PunchEnv, record: MonitorRecord) -> None:
        """Render a frame if ``record.t`` reached the next frame time."""
        if self._t_first is None:
            self._t_first = record.t
        due = self._t_first + len(self.frames) / self.fps
        if record.t < due - 1e-6:
            return
        momentum = self.ball_mass * float(np.linalg.norm(record.ball_velocity))
        img = render_rgb(env.world, self.width, self.height, self.camera, shadow=self.shadow)
        text = f"t = {record.t:5.2f} s    ball {momentum:.3f} kg m/s"
        self.frames.append(_with_band(img, [self.label, text] if self.label else [text]))
        self.times.append(record.t)


@functools.lru_cache(maxsize=4)
def _font(size: int):  # type: ignore[no-untyped-def]
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: the bitmap font, one size
        return ImageFont.load_default()


def _with_band(img: np.ndarray, lines: Sequence[str]) -> np.ndarray:
    """``img`` with a white band above it holding ``lines`` of text (Pillow)."""
    from PIL import Image, ImageDraw

    h, w = img.shape[:2]
    canvas = Image.new("RGB", (w, h + LABEL_BAND_PX), _BAND_RGB)
    canvas.paste(Image.fromarray(img), (0, LABEL_BAND_PX))
    draw = ImageDraw.Draw(canvas)
    font = _font(13)
    y = 2 if len(lines) > 1 else 10
    for line in lines:
        draw.text((6, y), line, fill=_TEXT_RGB, font=font)
        y += 16
    return np.asarray(canvas, dtype=np.uint8)


def side_by_side(left: Sequence[np.ndarray], right: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Two frame sequences in one frame each, left and right, with a 4 px white gap; the
    shorter sequence (a fall ends an episode early) holds its last frame."""
    if not left or not right:
        raise VideoError("side_by_side: both sequences need at least one frame")
    if left[0].shape != right[0].shape:
        raise VideoError(
            f"side_by_side: frames of different sizes {left[0].shape} and {right[0].shape}"
        )
    n = max(len(left), len(right))
    gap = np.full((left[0].shape[0], 4, 3), 255, dtype=np.uint8)
    return [
        np.hstack([left[min(k, len(left) - 1)], gap, right[min(k, len(right) - 1)]])
        for k in range(n)
    ]


def _imageio():  # type: ignore[no-untyped-def]
    try:
        import imageio.v2 as iio
    except ImportError:
        raise VideoError(f"a video needs imageio and imageio-ffmpeg: {VIDEO_EXTRA}") from None
    return iio


def _check_frames(frames: Sequence[np.ndarray]) -> None:
    if not frames:
        raise VideoError("no frames to write: record an episode with a FrameGrabber first")


def write_video(frames: Sequence[np.ndarray], path: str | Path, fps: float) -> Path:
    """Encode ``frames`` as an H.264 MP4 at ``fps`` frames per second; returns the path.

    Written to a temporary file first: nothing half-written is left under ``path``."""
    _check_frames(frames)
    iio = _imageio()
    try:
        import imageio_ffmpeg  # noqa: F401  (the ffmpeg binary imageio's writer uses)
    except ImportError:
        raise VideoError(f"an MP4 needs imageio-ffmpeg: {VIDEO_EXTRA}") from None
    path = Path(path)
    with (
        atomic_path(path) as tmp,
        iio.get_writer(
            tmp,
            format="FFMPEG",
            mode="I",
            fps=fps,
            codec="libx264",
            quality=7,
            pixelformat="yuv420p",
            macro_block_size=2,
            ffmpeg_log_level="error",
        ) as writer,
    ):
        for f in frames:
            writer.append_data(f)
    return path


def write_gif(
    frames: Sequence[np.ndarray], path: str | Path, fps: float, every: int = 1, scale: float = 1.0
) -> Path:
    """A looping GIF of every ``every``-th frame (``fps / every`` per second), scaled by
    ``scale`` (0 < scale <= 1) to keep the file small; returns the path."""
    _check_frames(frames)
    if not (isinstance(every, int) and every >= 1):
        raise VideoError(f"every must be a positive integer, got {every!r}")
    if not (0.0 < scale <= 1.0):
        raise VideoError(f"scale must be in (0, 1], got {scale!r}")
    from PIL import Image

    iio = _imageio()
    picked = list(frames[::every])
    if scale != 1.0:
        h, w = picked[0].shape[:2]
        size = (max(2, int(round(w * scale))), max(2, int(round(h * scale))))
        lanczos = Image.Resampling.LANCZOS
        picked = [np.asarray(Image.fromarray(f).resize(size, lanczos)) for f in picked]
    path = Path(path)
    with atomic_path(path) as tmp:
        iio.mimwrite(tmp, picked, format="GIF", duration=1000.0 * every / fps, loop=0)
    return path
