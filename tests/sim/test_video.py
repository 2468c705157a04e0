"""Videos of a play (hoapcom.sim.video): frame count, content, encoding, the episode unchanged."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from hoapcom.sim.config import TaskConfig
from hoapcom.sim.episode import PunchEnv, run_episode
from hoapcom.sim.policies import HoldPolicy, parse_policy
from hoapcom.sim.render import Camera
from hoapcom.sim.trace import record_episode
from hoapcom.sim.video import (
    LABEL_BAND_PX,
    FrameGrabber,
    VideoError,
    expected_frame_count,
    side_by_side,
    write_gif,
    write_video,
)

iio = pytest.importorskip("imageio.v3", reason='the video extra: pip install "hoapcom[video]"')

W, H = 160, 120
FPS = 20.0


@pytest.fixture(scope="module")
def env() -> PunchEnv:
    e = PunchEnv(TaskConfig(episode_length=3.9, recovery_time=0.2))
    yield e
    e.close()


@pytest.fixture(scope="module")
def filmed(env: PunchEnv):
    plain = run_episode(env, HoldPolicy())
    grab = FrameGrabber(fps=FPS, width=W, height=H, label="hold")
    rec = record_episode(env, HoldPolicy(), (grab,))
    return plain, rec, grab


def _orange(img: np.ndarray) -> np.ndarray:
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return (r > 150) & (r > g + 60) & (b < 80)


def test_the_video_has_the_stated_frame_count_and_leaves_the_episode(filmed) -> None:
    (tr, out), rec, grab = filmed
    m = rec.trace.monitors
    n = expected_frame_count(m[0].t, m[-1].t, FPS)
    assert len(grab.frames) == n == len(grab.times)
    assert n == int((4.1 - 0.51) * FPS) + 1  # 0.51 s (the first monitoring tick) to 4.1 s
    # one frame every 1/fps s, each at the first monitoring tick at or after its time
    np.testing.assert_allclose(np.diff(grab.times), 1.0 / FPS, atol=0.0101)
    assert rec.transitions == tr and rec.outcome.momentum == out.momentum


def test_the_frames_show_the_robot_and_the_ball_where_they_are(filmed, env: PunchEnv) -> None:
    _, rec, grab = filmed
    first, last = grab.frames[0], grab.frames[-1]
    assert first.shape == (H + LABEL_BAND_PX, W, 3) and first.dtype == np.uint8
    assert first[LABEL_BAND_PX:].std() > 20  # not blank
    # the frames differ: the arm punched and the ball flew
    assert np.abs(first.astype(int) - last.astype(int)).sum() > 1000 * 3
    # the ball and the torso are where the camera model projects the recorded positions
    cam = Camera()
    for k in (0, len(grab.frames) // 2):
        t = grab.times[k]
        mon = next(m for m in rec.trace.monitors if m.t == t)
        img = grab.frames[k][LABEL_BAND_PX:]
        u, v = cam.project(mon.ball, W, H)
        assert _orange(img)[int(v), int(u)], (k, t)
        u, v = cam.project(mon.base_position, W, H)
        r, g, b = (int(x) for x in img[int(v), int(u)])
        assert max(r, g, b) - min(r, g, b) < 30 and 80 < r < 230  # the silver torso
    # the band carries the time and the momentum: dark text pixels on white
    band = first[:LABEL_BAND_PX]
    assert (band < 100).any() and (band == 255).mean() > 0.5


def test_mp4_and_gif_decode_to_the_frames(filmed, tmp_path) -> None:
    _, _, grab = filmed
    mp4 = write_video(grab.frames, tmp_path / "v.mp4", FPS)
    frames = iio.imread(mp4, plugin="pyav") if _has("av") else _ffmpeg_frames(mp4)
    assert len(frames) == len(grab.frames)
    assert frames[0].shape == grab.frames[0].shape
    # lossy, but close to the rendered frame
    assert np.abs(frames[-1].astype(int) - grab.frames[-1].astype(int)).mean() < 8
    gif = write_gif(grab.frames, tmp_path / "v.gif", FPS, every=3, scale=0.5)
    g = iio.imread(gif, index=None)
    assert g.shape[0] == len(grab.frames[::3])
    assert g.shape[1:3] == ((H + LABEL_BAND_PX) // 2, W // 2)


def _has(mod: str) -> bool:
    try:
        __import__(mod)
    except ImportError:
        return False
    return True


def _ffmpeg_frames(path) -> list[np.ndarray]:
    import imageio.v2 as iio2

    with iio2.get_reader(path, format="FFMPEG") as r:
        return [np.asarray(f) for f in r]


def test_side_by_side_holds_the_shorter_play_on_its_last_frame() -> None:
    a = [np.full((4, 6, 3), k, np.uint8) for k in range(3)]
    b = [np.full((4, 6, 3), 100 + k, np.uint8) for k in range(5)]
    s = side_by_side(a, b)
    assert len(s) == 5 and s[0].shape == (4, 16, 3)
    assert (s[4][:, :6] == 2).all() and (s[4][:, 10:] == 104).all() and (s[4][:, 6:10] == 255).all()
    with pytest.raises(VideoError, match="different sizes"):
        side_by_side(a, [np.zeros((5, 6, 3), np.uint8)])
    with pytest.raises(VideoError, match="at least one frame"):
        side_by_side([], b)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"fps": 0}, "positive"),
        ({"fps": 150.0}, "between 1 and 100"),
        ({"width": 15}, "even number"),
        ({"height": 101}, "even number"),
    ],
)
def test_bad_frame_settings_are_refused(kw, match) -> None:
    with pytest.raises(VideoError, match=match):
        FrameGrabber(**kw)


def test_nothing_to_write_and_bad_gif_settings_are_refused(tmp_path) -> None:
    with pytest.raises(VideoError, match="no frames"):
        write_video([], tmp_path / "x.mp4", 30)
    f = [np.zeros((4, 4, 3), np.uint8)]
    with pytest.raises(VideoError, match="every"):
        write_gif(f, tmp_path / "x.gif", 30, every=0)
    with pytest.raises(VideoError, match="scale"):
        write_gif(f, tmp_path / "x.gif", 30, scale=1.5)


def test_a_missing_encoder_names_the_extra(monkeypatch, tmp_path) -> None:
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    with pytest.raises(VideoError, match=r'pip install "hoapcom\[video\]"'):
        write_video([np.zeros((4, 4, 3), np.uint8)], tmp_path / "x.mp4", 30)
    monkeypatch.setitem(sys.modules, "imageio.v2", None)
    with pytest.raises(VideoError, match=r'pip install "hoapcom\[video\]"'):
        write_gif([np.zeros((4, 4, 3), np.uint8)], tmp_path / "x.gif", 30)


def test_a_constant_policy_films_too(env: PunchEnv) -> None:
    grab = FrameGrabber(fps=5.0, width=W, height=H)
    rec = record_episode(env, parse_policy("constant:0.01@3.0-3.5"), (grab,))
    m = rec.trace.monitors
    assert len(grab.frames) == expected_frame_count(m[0].t, m[-1].t, 5.0)
