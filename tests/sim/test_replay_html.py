"""The 3D replay (hoapcom.sim.replay): one offline HTML file with the animation; in Chromium."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
from hoapcom.sim.config import TaskConfig
from hoapcom.sim.episode import PunchEnv
from hoapcom.sim.policies import HoldPolicy
from hoapcom.sim.replay import ReplayError, replay_html, replay_poses
from hoapcom.sim.trace import record_episode

pytest.importorskip("meshcat", reason='the viewer extra: pip install "hoapcom[viewer]"')
FPS = 10.0


@pytest.fixture(scope="module")
def played():
    env = PunchEnv(TaskConfig(episode_length=3.9))
    rec = record_episode(env, HoldPolicy())
    robot = env.robot
    env.close()
    return rec, robot


@pytest.fixture(scope="module")
def html_file(played, tmp_path_factory):
    rec, robot = played
    return replay_html(
        rec, robot, tmp_path_factory.mktemp("r") / "replay.html", fps=FPS, title="hold"
    )


def test_the_poses_are_the_recorded_ones_at_the_frame_rate(played) -> None:
    rec, robot = played
    poses = replay_poses(rec, FPS)
    mons = rec.trace.monitors
    assert len(poses) == int((mons[-1].t - mons[0].t) * FPS + 1e-6) + 1
    t, q, ball = poses[5]
    m = next(m for m in mons if m.t == t)
    np.testing.assert_array_equal(q[7:], m.q)
    np.testing.assert_array_equal(q[:3], m.base_position)
    np.testing.assert_array_equal(ball, m.ball)
    assert q.shape == (robot.model.nq,)


def test_the_file_is_self_contained_with_an_animation(html_file, played) -> None:
    text = html_file.read_text(encoding="utf-8")
    assert "<title>hold</title>" in text
    assert "MeshCat.Viewer" in text and len(text) > 500_000  # the viewer's JavaScript inlined
    assert not re.search(r"<script[^>]+src=", text)  # nothing fetched: it opens offline
    assert "set_animation" in text or "animation" in text


def test_bad_input_is_refused(played, tmp_path, monkeypatch) -> None:
    rec, robot = played
    with pytest.raises(ReplayError, match="between 1 and 100"):
        replay_poses(rec, 0.0)
    monkeypatch.setitem(sys.modules, "meshcat", None)
    with pytest.raises(ReplayError, match=r'pip install "hoapcom\[viewer\]"'):
        replay_html(rec, robot, tmp_path / "x.html")


def chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def screenshot(url: str, png, size: str = "800,600", wait_ms: int = 3000) -> np.ndarray:
    """A headless Chromium screenshot of ``url`` (software GL) as an RGB array."""
    import matplotlib.image as mpimg

    cmd = [
        chromium(),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--use-gl=swiftshader",
        "--enable-unsafe-swiftshader",
        f"--window-size={size}",
        f"--virtual-time-budget={wait_ms}",
        f"--screenshot={png}",
        url,
    ]
    subprocess.run(cmd, check=True, capture_output=True, timeout=120)
    img = mpimg.imread(png)
    return (np.asarray(img)[..., :3] * 255).astype(np.uint8)


@pytest.mark.slow
@pytest.mark.skipif(chromium() is None, reason="Chromium is absent (apt install chromium)")
def test_the_replay_loads_in_chromium_and_shows_the_robot(html_file, tmp_path) -> None:
    img = screenshot(html_file.as_uri(), tmp_path / "shot.png")
    r, g, b = (img[..., k].astype(int) for k in range(3))
    body = (r > 170) & (g > 170) & (b > 170) & (np.abs(r - b) < 25)  # the robot's light shapes
    ball = (r > 180) & (r > g + 60) & (b < 90)  # the orange ball
    sky = b > r + 40  # meshcat's blue background
    assert sky.mean() > 0.3, "the page did not render the scene"
    assert body.sum() > 2000, json.dumps({"body": int(body.sum())})
    assert ball.sum() > 200
