"""tools/stand_check.py end to end: a learned policy played with the stand after the episode."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hoapcom.sim.episode import run_episode

from hoapcom.app.adapters import LearnedPolicy, build_env, make_scaler
from hoapcom.app.checkpoints import read_seed_checkpoint

from .conftest import REPO

# The paper protocol's seed 0: its final policy ends the episode with the CoM slowing down.
CHECKPOINT = REPO / "docs" / "results" / "repro" / "seed_0" / "checkpoint.npz"


def _tool(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "tools/stand_check.py", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
    )


def test_a_line_per_seed_with_the_episode_unchanged(tmp_path: Path) -> None:
    run = tmp_path / "run"
    (run / "seed_0").mkdir(parents=True)
    shutil.copy(CHECKPOINT, run / "seed_0" / "checkpoint.npz")
    out = tmp_path / "stand.jsonl"
    res = _tool(str(out), str(run), "--recovery", "0.5")
    assert res.returncode == 0, res.stderr
    (row,) = [json.loads(line) for line in out.read_text().splitlines()]
    # the same policy in the paper's episode, played here without the tool
    ckpt = read_seed_checkpoint(CHECKPOINT)
    env = build_env(ckpt.config)
    try:
        transitions, plain = run_episode(
            env, LearnedPolicy(ckpt.learner(), make_scaler(ckpt.config))
        )
        x_end = float(env.state()[0])
    finally:
        env.close()
    assert row["seed"] == 0 and row["episode"] == ckpt.episode and row["recovery_time"] == 0.5
    assert row["momentum"] == plain.momentum  # the stand comes after the ball speed is read
    assert row["com_x_end_m"] == x_end
    v = (x_end - transitions[-1].com_x) / ckpt.config.task.learning_dt
    assert row["com_vx_end_m_s"] == pytest.approx(v)
    assert row["capture_point_end_m"] == pytest.approx(x_end + v / math.sqrt(9.81 / env.com0[2]))
    assert row["stands"] and not row["fell_in_recovery"] and not row["fell_in_episode"]
    assert row["end_seconds"] == pytest.approx(ckpt.config.task.episode_length + 0.5)
    assert row["capture_point_end_m"] < row["toe_edge_m"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--recovery", "0"], "--recovery"),
        (["--set", "learner.eta=1"], "learner"),
        (["--set", "sim.nope=1"], "nope"),
    ],
)
def test_bad_input_is_a_clear_error(tmp_path: Path, args: list[str], message: str) -> None:
    run = tmp_path / "run"
    (run / "seed_0").mkdir(parents=True)
    shutil.copy(CHECKPOINT, run / "seed_0" / "checkpoint.npz")
    res = _tool(str(tmp_path / "o.jsonl"), str(run), *args)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert message in res.stderr
    assert not (tmp_path / "o.jsonl").exists()


def test_a_config_file_that_changes_the_learner_is_refused(tmp_path: Path) -> None:
    run = tmp_path / "run"
    (run / "seed_0").mkdir(parents=True)
    shutil.copy(CHECKPOINT, run / "seed_0" / "checkpoint.npz")
    toml = tmp_path / "c.toml"
    toml.write_text("[learner]\neta = 1.0\n")
    res = _tool(str(tmp_path / "o.jsonl"), str(run), "--config", str(toml))
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "[learner]" in res.stderr and not (tmp_path / "o.jsonl").exists()


def test_a_folder_without_checkpoints_is_a_clear_error(tmp_path: Path) -> None:
    res = _tool(str(tmp_path / "o.jsonl"), str(tmp_path))
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "no seed_N/checkpoint.npz" in res.stderr


def test_best_npz_is_played_with_checkpoint_best(tmp_path: Path) -> None:
    """--checkpoint best.npz plays seed_N/best.npz, and says so when a seed has none."""
    run = tmp_path / "run"
    (run / "seed_0").mkdir(parents=True)
    shutil.copy(CHECKPOINT, run / "seed_0" / "checkpoint.npz")
    res = _tool(str(tmp_path / "o.jsonl"), str(run), "--checkpoint", "best.npz")
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "no seed_N/best.npz" in res.stderr and "run.eval_every" in res.stderr
    (run / "seed_0" / "checkpoint.npz").rename(run / "seed_0" / "best.npz")
    out = tmp_path / "stand.jsonl"
    res = _tool(str(out), str(run), "--checkpoint", "best.npz", "--recovery", "0.5")
    assert res.returncode == 0, res.stderr
    (row,) = [json.loads(line) for line in out.read_text().splitlines()]
    assert row["checkpoint"] == "best.npz"
    assert row["episode"] == read_seed_checkpoint(CHECKPOINT).episode
