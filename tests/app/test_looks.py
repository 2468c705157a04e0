"""python -m hoapcom.evaluate --video --versus --html --traces for every policy kind."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import matplotlib.image as mpimg
import pytest
from hoapcom.sim.video import expected_frame_count

from hoapcom.app.evaluate_cli import main
from hoapcom.app.looks import GIF_EVERY, LookError, LookRequest, policy_label

pytest.importorskip("imageio_ffmpeg", reason='the video extra: pip install "hoapcom[video]"')
pytest.importorskip("meshcat", reason='the viewer extra: pip install "hoapcom[viewer]"')

ROOT = Path(__file__).resolve().parents[2]
RUN = ROOT / "docs" / "results" / "repro" / "seed_0"
SHORT = ["--set", "task.punch_start=1.0", "--set", "task.episode_length=1.6"]
SHORT += ["--set", "task.reward_time_offset=0.5", "--set", "task.recovery_time=0.2"]


def _check_looks(out: Path, s: dict[str, Any], stem: str, fps: float) -> None:
    for name in (*s[stem], *s["replay"], *s["traces"]):
        assert (out / name).stat().st_size > 1000, name
    first = s["trajectory"]["t"][0]
    # frames from the first monitoring tick after the episode's start to the stand's end
    n = s[f"{stem}_frames"]
    # (sim_seconds counts the stand after the episode)
    assert n == expected_frame_count(first + 0.01, s["sim_seconds"], fps)
    assert s[f"{stem}_fps"] == fps
    png = mpimg.imread(out / "traces.png")
    assert png.shape[:2] == (3300, 2400)  # 8 x 11 in at 300 dpi


def test_a_constant_policy_against_hold(tmp_path: Path, capsys: Any) -> None:
    args = ["--policy", "constant:0.02@0.7-1.2", "--out", str(tmp_path), *SHORT]
    args += ["--video", "--versus", "hold", "--html", "--traces", "--fps", "10"]
    assert main(args) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    _check_looks(tmp_path, s, "versus", 10.0)
    assert s["versus"] == ["versus.mp4", "versus.gif"] and "video" not in s
    import imageio.v3 as iio

    gif = iio.imread(tmp_path / "versus.gif", index=None)
    assert gif.shape[0] == len(range(0, s["versus_frames"], GIF_EVERY))
    assert gif.shape[2] > 1.7 * gif.shape[1]  # two frames side by side (and the label band)
    printed = capsys.readouterr().out
    assert "wrote" in printed and "versus.mp4" in printed and "replay.html" in printed


def _learned(tmp_path: Path, name: str) -> None:
    out = tmp_path / "e"
    args = ["--policy", str(RUN / name), "--out", str(out), "--video", "--html", "--traces"]
    assert main([*args, "--fps", "5", "--label", "the default, seed 0"]) == 0
    s = json.loads((out / "summary.json").read_text())
    _check_looks(out, s, "video", 5.0)
    evaluated = "final_eval.json" if name == "checkpoint.npz" else "best_eval.json"
    final = json.loads((RUN / evaluated).read_text())
    committed = final["outcome"] if "outcome" in final else final["evaluation"]
    assert s["momentum"] == committed["momentum"]  # the committed play, replayed exactly
    assert "the default, seed 0" in (out / "replay.html").read_text(encoding="utf-8")[:2000]


def test_the_final_policy_of_a_committed_run(tmp_path: Path) -> None:
    _learned(tmp_path, "checkpoint.npz")


@pytest.mark.slow
def test_the_best_play_of_a_committed_run(tmp_path: Path) -> None:
    _learned(tmp_path, "best.npz")


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--versus", "hold"], "--versus POLICY needs --video"),
        (["--video", "--fps", "0"], "--fps 0: give 1-100"),
        (["--traces", "--fps", "500"], "--fps 500: give 1-100"),
        (["--video", "--versus", "constant:abc"], "constant"),
    ],
)
def test_bad_look_requests_are_refused(tmp_path: Path, capsys: Any, extra, message) -> None:
    args = ["--policy", "hold", "--out", str(tmp_path / "e"), *SHORT, *extra]
    assert main(args) == 2
    assert message in capsys.readouterr().err


def test_labels_name_the_policy() -> None:
    assert policy_label("hold", None) == "hold (the CoM held)"
    assert policy_label("constant:0.05", None) == "constant 0.05 m/s"
    assert policy_label("constant:0.05@3.0-4.0", None) == "constant 0.05 m/s, 3.0-4.0"
    with pytest.raises(LookError, match="1-100"):
        LookRequest(video=True, fps=0.5).check()


def test_a_folder_in_the_way_or_a_full_disk_leaves_no_half_written_file(
    tmp_path: Path, capsys: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "e"
    (out / "video.mp4").mkdir(parents=True)  # a folder where the video goes
    args = ["--policy", "hold", "--out", str(out), *SHORT, "--video", "--fps", "5"]
    assert main(args) == 3
    assert "cannot write to --out" in capsys.readouterr().err
    assert (out / "video.mp4").is_dir() and not list(out.glob(".video*"))

    import imageio.v2 as iio2

    real = iio2.get_writer

    class Full:
        def __init__(self, *a: Any, **k: Any) -> None:
            self.w = real(*a, **k)

        def __enter__(self) -> Full:
            return self

        def __exit__(self, *exc: Any) -> None:
            self.w.close()

        def append_data(self, frame: Any) -> None:
            raise OSError(28, "No space left on device")

    monkeypatch.setattr(iio2, "get_writer", Full)
    out2 = tmp_path / "f"
    assert main(["--policy", "hold", "--out", str(out2), *SHORT, "--video", "--fps", "5"]) == 3
    assert "No space left on device" in capsys.readouterr().err
    assert not (out2 / "video.mp4").exists() and not list(out2.glob(".video*"))
