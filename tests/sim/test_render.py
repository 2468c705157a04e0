"""Headless rendering (TinyRenderer): frames show the robot and the ball; the snapshot strip."""

from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np
import pybullet as pb
import pytest
from hoapcom.sim.config import TaskConfig
from hoapcom.sim.episode import PunchEnv, run_episode
from hoapcom.sim.policies import HoldPolicy
from hoapcom.sim.render import (
    STRIP_GAP_PX,
    STRIP_LABEL_PX,
    Camera,
    render_rgb,
    snapshot_strip,
    strip_size,
)

W, H = 160, 120


@pytest.fixture(scope="module")
def env() -> PunchEnv:
    e = PunchEnv(TaskConfig(episode_length=3.6))
    yield e
    e.close()


def _limb_blue(img: np.ndarray) -> np.ndarray:
    """Pixels of the robot's blue limbs (the floor's blue squares are much lighter)."""
    r, b = img[..., 0].astype(int), img[..., 2].astype(int)
    return (b > r + 60) & (r < 90)


def _ball_orange(img: np.ndarray) -> np.ndarray:
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return (r > 150) & (r > g + 60) & (b < 80)


def test_render_shape_and_content(env: PunchEnv) -> None:
    env.reset()
    w = env.world
    img = render_rgb(w, W, H)
    assert img.shape == (H, W, 3) and img.dtype == np.uint8
    assert _limb_blue(img).sum() > 300  # the legs and arms are in view
    assert _ball_orange(img).sum() > 50
    # the ball is where the camera model projects it, the torso too
    cam = Camera()
    bp, _ = pb.getBasePositionAndOrientation(env.task.ball.body, physicsClientId=w.client)
    u, v = cam.project(bp, W, H)
    assert _ball_orange(img)[int(v), int(u)]
    tp, _ = pb.getBasePositionAndOrientation(w.body, physicsClientId=w.client)
    u, v = cam.project(tp, W, H)
    assert 0 < u < W and 0 < v < H
    r, g, b = (int(x) for x in img[int(v), int(u)])
    assert max(r, g, b) - min(r, g, b) < 30 and 80 < r < 230  # silver torso
    # the feet stand on the floor, inside the frame
    lf = pb.getLinkState(w.body, w._sole_links[0], physicsClientId=w.client)[4]
    assert 0.5 * H < cam.project(lf, W, H)[1] < H


def test_render_changes_when_the_robot_moves_away(env: PunchEnv) -> None:
    env.reset()
    w = env.world
    before = render_rgb(w, W, H)
    pb.resetBasePositionAndOrientation(
        w.body, [5.0, 0.0, 0.3], [0, 0, 0, 1], physicsClientId=w.client
    )
    try:
        away = render_rgb(w, W, H)
    finally:
        env.reset()
    assert _limb_blue(away).sum() == 0
    assert np.abs(before.astype(int) - away.astype(int)).sum() > 100 * 255
    assert np.array_equal(render_rgb(w, W, H), before)  # reset puts it back, renders repeat


def test_render_rejects_bad_size(env: PunchEnv) -> None:
    with pytest.raises(ValueError, match="positive integers"):
        render_rgb(env.world, 0, H)


def test_snapshot_strip_writes_png_and_leaves_episode_unchanged(env: PunchEnv, tmp_path) -> None:
    _, ref = run_episode(env, HoldPolicy())
    ref_d = ref.to_dict()
    times = (0.3, 1.832, 3.55, 9.0)  # before the policy starts, two inside, after the end
    path = snapshot_strip(env, HoldPolicy(), times, tmp_path / "sub" / "strip.png", W, H)
    assert path == tmp_path / "sub" / "strip.png" and path.is_file()
    png = mpimg.imread(path)
    assert png.shape[:2] == strip_size(len(times), W, H) == (H + STRIP_LABEL_PX, 4 * W + 3 * 4)
    rgb = (png[..., :3] * 255).round().astype(np.uint8)
    for k in range(len(times)):
        x0 = k * (W + STRIP_GAP_PX)
        frame = rgb[STRIP_LABEL_PX:, x0 : x0 + W]
        assert _limb_blue(frame).sum() > 300
        assert (rgb[:STRIP_LABEL_PX, x0 : x0 + W] < 100).any()  # a label above each frame
    # rendering reads the simulation only: the same episode, bit for bit
    out = env.outcome.to_dict()
    assert {k: v for k, v in out.items() if k != "wall_seconds"} == {
        k: v for k, v in ref_d.items() if k != "wall_seconds"
    }
    assert env.disturbance is None  # the render hook is removed


def test_snapshot_strip_rejects_empty_times(env: PunchEnv, tmp_path) -> None:
    with pytest.raises(ValueError, match="times"):
        snapshot_strip(env, HoldPolicy(), [], tmp_path / "x.png")
