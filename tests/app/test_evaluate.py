"""python -m hoapcom.evaluate: summary.json of a hold run, snapshots, and bad input."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hoapcom.app.evaluate import format_outcome
from hoapcom.app.evaluate_cli import main
from hoapcom.app.run_folder import SUMMARY_KEYS

SHORT = ["task.punch_start=1.0", "task.episode_length=1.6", "task.reward_time_offset=0.5"]


def _args(*extra: str) -> list[str]:
    out: list[str] = []
    for s in SHORT:
        out += ["--set", s]
    return out + list(extra)


def test_hold_writes_summary_with_the_required_keys(tmp_path: Path, capsys: Any) -> None:
    assert main(_args("--policy", "hold", "--out", str(tmp_path))) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    for key in SUMMARY_KEYS:
        assert key in s, key
    assert set(SUMMARY_KEYS) >= {"momentum", "fell", "jumped", "zmp_margin_min"}
    assert 0.03 < s["momentum"] < 0.045  # the ball is hit (paper's hold: 0.037 kg m/s)
    assert s["fell"] is False and s["jumped"] is False
    assert s["zmp_margin_min"] > 0.0 and s["foot_tilt_max_deg"] < 1.0
    assert s["foot_slip_max_m"] < 1e-3
    assert s["sim_seconds"] == pytest.approx(1.6) and s["wall_seconds"] > 0.0
    assert s["policy"] == "hold" and s["config"]["task"]["episode_length"] == 1.6
    assert len(s["trajectory"]["t"]) == 22 and set(s["trajectory"]["action"]) == {None}
    printed = capsys.readouterr().out
    assert "ball momentum" in printed and f"{s['momentum']:.4f}" in printed
    assert "(paper: hold 0.037" in printed
    # another task's evaluation goes without the paper's numbers
    from hoapcom.app.evaluate import format_outcome

    s["config"]["task"]["kind"] = "bag"
    text = format_outcome(s)
    assert f"  bag swing momentum {s['momentum']:.4f} kg m/s\n" in text and "paper" not in text


def test_snapshots_write_a_png_strip(tmp_path: Path) -> None:
    pytest.importorskip("hoapcom.sim.render")
    args = _args("--set", "run.snapshot_times=[1.2, 1.5]", "--snapshots")
    assert main([*args, "--policy", "constant:0.02", "--out", str(tmp_path)]) == 0
    data = (tmp_path / "snapshots.png").read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((tmp_path / "summary.json").read_text())["snapshots"] == "snapshots.png"


def test_snapshots_without_a_renderer_is_a_clear_error(
    tmp_path: Path, capsys: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "hoapcom.sim.render", None)  # import fails
    args = _args("--set", "run.snapshot_times=[1.2]", "--snapshots")
    code = main([*args, "--policy", "hold", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and "snapshot_strip" in err and "without --snapshots" in err
    assert not (tmp_path / "summary.json").exists()
    monkeypatch.undo()
    code = main(_args("--policy", "hold", "--out", str(tmp_path), "--snapshots"))
    err = capsys.readouterr().err
    assert code == 2 and "none of run.snapshot_times" in err  # before any simulation


@pytest.mark.parametrize(
    ("policy", "code", "words"),
    [
        ("sprint", 2, ["neither 'hold'", "checkpoint"]),
        ("constant:fast", 2, ["constant:0.05"]),
        ("missing.npz", 3, ["no checkpoint at", "missing.npz"]),
    ],
)
def test_bad_policy_is_a_clear_error(
    tmp_path: Path, capsys: Any, policy: str, code: int, words: list[str]
) -> None:
    assert main(["--policy", policy, "--out", str(tmp_path / "o")]) == code
    err = capsys.readouterr().err
    for w in words:
        assert w in err
    assert "Traceback" not in err


def test_corrupt_or_foreign_checkpoint_is_a_clear_error(tmp_path: Path, capsys: Any) -> None:
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    assert main(["--policy", str(bad), "--out", str(tmp_path / "o")]) == 3
    assert "corrupt" in capsys.readouterr().err
    from hoapcom.learn import save_checkpoint

    foreign = save_checkpoint(tmp_path / "foreign.npz", {"theta": np.zeros(3)})
    assert main(["--policy", str(foreign), "--out", str(tmp_path / "o")]) == 3
    assert "not a hoapcom.train seed checkpoint" in capsys.readouterr().err
    assert main(["--policy", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "is a folder" in capsys.readouterr().err


def test_the_printout_says_when_the_fall_came_in_the_stand() -> None:
    stand = format_outcome({"fell": True, "jumped": False, "fell_in_recovery": True})
    episode = format_outcome({"fell": True, "jumped": False, "fell_in_recovery": False})
    assert "fell / jumped      True / False  (in the stand after the episode)" in stand
    assert "in the stand" not in episode and "fell / jumped      True / False" in episode


@pytest.mark.parametrize("marker", ["config.json", "sittings.jsonl", "metrics.csv", "seed_0"])
def test_out_may_not_be_a_training_run(tmp_path: Path, capsys: Any, marker: str) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "summary.json").write_text('{"ratio": 2.0}')
    (run / marker).mkdir() if marker == "seed_0" else (run / marker).write_text("{}")
    assert main(_args("--policy", "hold", "--out", str(run))) == 2
    err = capsys.readouterr().err
    assert "training run's folder" in err and str(run / "eval") in err
    assert (run / "summary.json").read_text() == '{"ratio": 2.0}'  # untouched


def test_an_evaluation_is_replaced_only_when_asked(tmp_path: Path, capsys: Any) -> None:
    out = tmp_path / "ev"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    assert main(_args("--policy", "hold", "--out", str(out))) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert (out / "summary.json").read_text() == "{}"
    assert main(_args("--policy", "hold", "--out", str(out), "--overwrite")) == 0
    assert json.loads((out / "summary.json").read_text())["policy"] == "hold"
    (tmp_path / "file").write_text("x")
    assert main(_args("--policy", "hold", "--out", str(tmp_path / "file"))) == 2
    assert "is a file" in capsys.readouterr().err


def test_an_unwritable_out_is_a_clear_error(tmp_path: Path, capsys: Any) -> None:
    (tmp_path / "file").write_text("x")
    assert main(_args("--policy", "hold", "--out", str(tmp_path / "file" / "sub"))) == 3
    err = capsys.readouterr().err
    assert "cannot write to --out" in err and "Traceback" not in err
