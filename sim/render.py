"""Headless rendering of the punch world with PyBullet's TinyRenderer (CPU, no display needed).

:func:`render_rgb` draws the robot, the ball and the floor from the robot's right side (the
punching arm faces the camera, the punch goes left to right in the image). :func:`snapshot_strip`
plays one episode with a policy and saves a labelled PNG strip of frames at given times, by
default the paper's Fig. 6 times.

Rendering reads the simulation and never changes its dynamics: it only sets the bodies' visual
colours (once per world) and calls ``getCameraImage``, so an episode with snapshots is the same
episode, bit for bit, as one without.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pybullet as pb
from hoapcom.sim.policies import Policy

if TYPE_CHECKING:
    from hoapcom.sim.episode import PunchEnv
    from hoapcom.sim.world import World

__all__ = ["FIG6_TIMES", "Camera", "render_rgb", "snapshot_strip"]

#: s, the times of the paper's Fig. 6 snapshots
FIG6_TIMES: tuple[float, ...] = (1.832, 2.868, 3.492, 3.705, 3.858)

# RGBA colours: HOAP-2 is a blue and silver robot; the ball is orange so it stands out
ROBOT_BODY_RGBA = (0.72, 0.74, 0.78, 1.0)  # torso, head, waist, shoulders, hands
ROBOT_LIMB_RGBA = (0.16, 0.32, 0.66, 1.0)  # thighs, shanks, upper arms, forearms
ROBOT_SOLE_RGBA = (0.15, 0.15, 0.15, 1.0)  # feet and soles
BALL_RGBA = (1.0, 0.45, 0.05, 1.0)
_LIMB_WORDS = ("thigh", "shank", "upper_arm", "forearm")
_SOLE_WORDS = ("foot", "sole", "ankle")

# label band above each frame of a strip, and gap between frames [px]
STRIP_LABEL_PX = 28
STRIP_GAP_PX = 4


@dataclass(frozen=True)
class Camera:
    """A pinhole camera looking at ``target`` (3,) m, world frame.

    ``azimuth_deg`` turns the camera about the vertical: 0 puts it on the robot's right side
    (-y), looking along +y, so that +x (forward, the punch) points right in the image and the
    punching arm is nearest the camera; 90 puts it in front of the robot (+x) looking back.
    ``elevation_deg`` > 0 looks down. ``fov_deg`` is the vertical field of view. The defaults
    frame the whole standing robot (0.49 m tall) and the ball, with the floor in view.
    """

    target: tuple[float, float, float] = (0.07, 0.0, 0.235)  # m: mid-height, between robot and ball
    distance: float = 1.05  # m
    azimuth_deg: float = 0.0
    elevation_deg: float = 6.0
    fov_deg: float = 34.0
    near: float = 0.05  # m
    far: float = 6.0  # m

    def eye(self) -> np.ndarray:
        """(3,) m, world: the camera position."""
        az, el = math.radians(self.azimuth_deg), math.radians(self.elevation_deg)
        d = np.array([math.sin(az) * math.cos(el), -math.cos(az) * math.cos(el), math.sin(el)])
        return np.asarray(self.target, float) + self.distance * d

    def view_matrix(self) -> list[float]:
        """PyBullet's 16-element column-major view matrix."""
        return list(pb.computeViewMatrix(self.eye().tolist(), list(self.target), [0.0, 0.0, 1.0]))

    def projection_matrix(self, width: int, height: int) -> list[float]:
        """PyBullet's 16-element column-major projection matrix for a width x height image."""
        return list(
            pb.computeProjectionMatrixFOV(self.fov_deg, width / height, self.near, self.far)
        )

    def project(self, point: Sequence[float], width: int, height: int) -> tuple[float, float]:
        """Pixel coordinates (column u, row v) of a world point (3,) m in a rendered image."""
        V = np.array(self.view_matrix()).reshape(4, 4).T
        P = np.array(self.projection_matrix(width, height)).reshape(4, 4).T
        clip = P @ V @ np.array([*point, 1.0])
        ndc = clip[:3] / clip[3]
        return (ndc[0] + 1.0) * 0.5 * width, (1.0 - ndc[1]) * 0.5 * height


_coloured: weakref.WeakKeyDictionary[World, int] = weakref.WeakKeyDictionary()


def _colour(world: World) -> None:
    """Give the robot and the task's objects their colours (visual only; once per world and
    client)."""
    c = world.client
    if _coloured.get(world) == c:
        return
    for link in range(-1, pb.getNumJoints(world.body, physicsClientId=c)):
        name = world.link_names[link]
        if any(w in name for w in _SOLE_WORDS):
            rgba = ROBOT_SOLE_RGBA
        elif any(w in name for w in _LIMB_WORDS):
            rgba = ROBOT_LIMB_RGBA
        else:
            rgba = ROBOT_BODY_RGBA
        pb.changeVisualShape(world.body, link, rgbaColor=rgba, physicsClientId=c)
    for obj in world.objects:  # the task's objects (the punch's ball)
        pb.changeVisualShape(obj.body, -1, rgbaColor=BALL_RGBA, physicsClientId=c)
    _coloured[world] = c


def render_rgb(
    world: World,
    width: int = 320,
    height: int = 320,
    camera: Camera | None = None,
    shadow: bool = True,
) -> np.ndarray:
    """Render the world's current state: (height, width, 3) uint8 RGB, headless.

    Uses PyBullet's TinyRenderer (``ER_TINY_RENDERER``), which works in ``DIRECT`` mode without a
    display or OpenGL. ``camera`` defaults to :class:`Camera()` (side view from the robot's right).
    A 320 x 320 frame takes a few tens of milliseconds.
    """
    if not (isinstance(width, int) and isinstance(height, int) and width > 0 and height > 0):
        raise ValueError(f"width and height must be positive integers (px), got {width}, {height}")
    if world.client is None or not pb.isConnected(world.client):
        raise RuntimeError("render_rgb: the world's PyBullet client is closed")
    cam = camera or Camera()
    _colour(world)
    _, _, rgba, _, _ = pb.getCameraImage(
        width,
        height,
        viewMatrix=cam.view_matrix(),
        projectionMatrix=cam.projection_matrix(width, height),
        shadow=int(shadow),
        lightDirection=[0.25, -1.0, 2.0],  # from above and the camera side: shadows fall behind
        lightAmbientCoeff=0.55,
        lightDiffuseCoeff=0.45,
        lightSpecularCoeff=0.05,
        renderer=pb.ER_TINY_RENDERER,
        flags=pb.ER_NO_SEGMENTATION_MASK,
        physicsClientId=world.client,
    )
    img = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
    return np.ascontiguousarray(img[:, :, :3])


def strip_size(n_frames: int, width: int, height: int) -> tuple[int, int]:
    """(height, width) px of the PNG :func:`snapshot_strip` writes for ``n_frames`` frames."""
    return height + STRIP_LABEL_PX, n_frames * width + (n_frames - 1) * STRIP_GAP_PX


def _save_strip(frames: list[np.ndarray], labels: list[str], path: Path) -> None:
    """Frames side by side on white, each with its label above; exact pixel size (strip_size)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    h, w = frames[0].shape[:2]
    H, W = strip_size(len(frames), w, h)
    canvas_img = np.full((H, W, 3), 255, dtype=np.uint8)
    for k, f in enumerate(frames):
        x0 = k * (w + STRIP_GAP_PX)
        canvas_img[STRIP_LABEL_PX:, x0 : x0 + w] = f
    dpi = 100
    fig = Figure(figsize=(W / dpi, H / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    fig.figimage(canvas_img, 0, 0, origin="upper")
    for k, label in enumerate(labels):
        xc = (k * (w + STRIP_GAP_PX) + 0.5 * w) / W
        fig.text(xc, 1.0 - 0.5 * STRIP_LABEL_PX / H, label, ha="center", va="center", fontsize=12)
    canvas.draw()
    out = np.asarray(canvas.buffer_rgba())[:, :, :3]
    # Agg rounds the figure size to whole pixels: pad or crop to the exact size
    final = np.full((H, W, 3), 255, dtype=np.uint8)
    hh, ww = min(H, out.shape[0]), min(W, out.shape[1])
    final[:hh, :ww] = out[:hh, :ww]
    import matplotlib.image as mpimg

    path.parent.mkdir(parents=True, exist_ok=True)
    mpimg.imsave(path, final, format="png")


def snapshot_strip(
    env: PunchEnv,
    policy: Policy,
    times: Sequence[float] = FIG6_TIMES,
    path: str | Path = "snapshots.png",
    width: int = 320,
    height: int = 320,
    camera: Camera | None = None,
) -> Path:
    """Play one episode of ``env`` with ``policy`` and save frames at ``times`` [s] as a PNG strip.

    ``policy`` is a callable ``(com_x [m], t [s]) -> target CoM x velocity [m/s] or None`` (see
    :mod:`hoapcom.sim.policies`). Each frame is rendered at the control tick nearest its time (1 ms
    resolution with the default ``control_dt``) and labelled with the time it shows. Episodes
    start from a snapshot at ``t = policy_start`` (0.5 s), so a time before that is rendered at
    ``policy_start``; a time after the episode ended (its end time, or a fall or jump) is
    rendered at the last state. Such frames are labelled "t = <shown> s (asked <t>)". Returns
    the path; the PNG is ``strip_size(len(times), width, height)`` pixels.
    """
    times = [float(t) for t in times]
    if not times or not all(math.isfinite(t) for t in times):
        raise ValueError(f"times must be a non-empty list of finite seconds, got {times!r}")
    path = Path(path)
    order = sorted(range(len(times)), key=lambda i: times[i])
    frames: list[np.ndarray | None] = [None] * len(times)
    shown = [math.nan] * len(times)
    half_tick = 0.5 * env.control_dt
    nxt = 0  # index into ``order`` of the next frame to take

    def take_due(t_now: float) -> None:
        nonlocal nxt
        while nxt < len(order) and t_now >= times[order[nxt]] - half_tick:
            i = order[nxt]
            frames[i] = render_rgb(env.world, width, height, camera)
            shown[i] = t_now
            nxt += 1

    state = env.reset()
    take_due(env.t)
    # Frames between the 50 ms steps: PunchEnv calls its ``disturbance`` hook with (t, world)
    # before every control tick, when the world shows time t; render there (chaining any
    # disturbance already set), so each frame is within half a control tick of its time.
    user_hook = env.disturbance

    def render_hook(t: float, world: World) -> None:
        take_due(t)
        if user_hook is not None:
            user_hook(t, world)

    env.disturbance = render_hook
    try:
        done = False
        while not done:
            action = policy(float(state[0]), float(state[1]))
            state, _, done, _ = env.step(action)
            take_due(env.t)
    finally:
        env.disturbance = user_hook
    for i in order[nxt:]:  # asked for after the episode ended
        frames[i] = render_rgb(env.world, width, height, camera)
        shown[i] = env.t
    labels = []
    for t_ask, t_shown in zip(times, shown, strict=True):
        label = f"t = {t_shown:.3f} s"
        if abs(t_shown - t_ask) > half_tick + 1e-9:
            label += f" (asked {t_ask:.3f})"
        labels.append(label)
    _save_strip([f for f in frames if f is not None], labels, path)
    return path
