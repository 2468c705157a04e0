"""The deep-RL baselines (learner.kind = ppo | sac): run folder, bit-exact resume, bad input.

Runs where the ``[rl]`` extra (Stable-Baselines3, torch) is installed and skips elsewhere (CI
installs no torch); the refusals without the extra run everywhere. The runs use the shortened
task of test_train (episodes of 22 learning steps, the ball hit after the 12th) with actions
within 0.01 m/s (no falls) and chunks of 40 steps, so the first checkpoint falls after the hit
of the second episode and, for SAC, inside its uniform warm-up: a resume has to replay both.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hoapcom.learn import load_checkpoint

from hoapcom.app import train
from hoapcom.app.checkpoints import read_seed_checkpoint
from hoapcom.app.config import RunConfig
from hoapcom.app.errors import MissingExtraError
from hoapcom.app.sources import load_run_config
from hoapcom.errors import ConfigError

SHORT = [
    "task.punch_start=1.0",
    "task.episode_length=1.6",
    "task.reward_time_offset=0.5",
    "run.snapshot_times=[]",
    "run.seeds=[0]",
    "learner.t_low=0.5",
    "learner.t_high=1.6",
    "learner.action_low=-0.01",
    "learner.action_high=0.01",
]
K = 5  # episodes: 110 steps, chunks of 40
CHUNK = {"ppo": ["learner.rl_n_steps=40", "learner.rl_batch_size=20"],
         "sac": ["learner.rl_chunk_steps=40", "learner.rl_learning_starts=60",
                 "learner.rl_batch_size=16", "learner.rl_net_arch=[16, 16]"]}  # fmt: skip


def _config(kind: str, *extra: str) -> RunConfig:
    return load_run_config(
        None, [*SHORT, f"learner.kind={kind}", *CHUNK[kind], f"run.episodes={K}", *extra]
    )


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return [{k: v for k, v in r.items() if k != "wall_seconds"} for r in csv.DictReader(f)]


class _StopAfterFirstChunk:
    """on_episode hook: Ctrl-C after the first chunk's checkpoint (inside an episode)."""

    def __call__(self, seed: int, episodes: int) -> None:
        raise KeyboardInterrupt


def _same(a: Any, b: Any, where: str = "") -> None:
    """Nested checkpoint values equal bit for bit (arrays by their bytes and dtype)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), where
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            _same(a[k], b[k], f"{where}/{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{where}[{i}]")
    else:
        assert a == b, where


@pytest.fixture(scope="module")
def sb3() -> Any:
    return pytest.importorskip(
        "stable_baselines3", reason='needs the [rl] extra: pip install "hoapcom[rl]"'
    )


@pytest.fixture(scope="module", params=["ppo", "sac"])
def reference(
    request: pytest.FixtureRequest, sb3: Any, tmp_path_factory: pytest.TempPathFactory
) -> tuple[str, Path]:
    kind = request.param
    out = tmp_path_factory.mktemp(kind) / "A"
    train.run_training(_config(kind, "run.eval_every=2"), out, progress=False, figures=False)
    return kind, out


def test_a_run_writes_the_folder_of_every_learner(reference: tuple[str, Path]) -> None:
    kind, out = reference
    rows = _rows(out / "seed_0" / "metrics.csv")
    assert [int(r["episode"]) for r in rows] == list(range(K))
    assert {int(r["n_steps"]) for r in rows} == {22} and {r["fell"] for r in rows} == {"0"}
    evals = _rows(out / "seed_0" / "evals.csv")
    done = [int(r["episode"]) for r in evals]  # chunk ends past a multiple of 2, and the last
    pairs = zip(done, done[1:], strict=False)
    assert done[-1] == K and all(a // 2 < b // 2 or b == K for a, b in pairs)
    ck = read_seed_checkpoint(out / "seed_0" / "checkpoint.npz")
    assert ck.episode == K and ck.config.learner.kind == kind
    summary = (out / "summary.json").read_text()
    assert f'"learner": "{kind}"' in summary


def test_the_final_evaluation_is_the_models_deterministic_gym_rollout(
    reference: tuple[str, Path],
) -> None:
    """The policy played through the episode loop (LearnedPolicy) is the model's
    ``predict(deterministic=True)`` on the Gym env: the same actions, the same momentum."""
    import json

    from hoapcom.app.sb3_env import make_gym_env

    kind, out = reference
    ck = read_seed_checkpoint(out / "seed_0" / "checkpoint.npz")
    policy = ck.policy()
    env = make_gym_env(ck.config)
    obs, _ = env.reset()
    actions, done, info = [], False, {}
    while not done:
        a, _ = policy.model.predict(obs, deterministic=True)
        actions.append(float(np.clip(a[0], -1, 1)) * ck.config.learner.action_high)
        obs, _, done, _, info = env.step(a)
    env.close()
    final = json.loads((out / "seed_0" / "final_eval.json").read_text())
    assert final["trajectory"]["action"] == pytest.approx(actions, abs=1e-6)
    assert final["outcome"]["momentum"] == pytest.approx(info["outcome"]["momentum"], abs=1e-9)


def test_interrupted_inside_an_episode_then_resumed_equals_uninterrupted(
    reference: tuple[str, Path], tmp_path: Path
) -> None:
    """Stopped after the first chunk (inside the second episode, after its hit; SAC inside its
    warm-up), resumed in a new process: every table and every part of the learner state (weights,
    optimisers, counters, all four generators, the replay buffer) equals the uninterrupted run's."""
    import json
    import subprocess

    kind, ref = reference
    out = tmp_path / "B"
    config = _config(kind, "run.eval_every=2")
    with pytest.raises(KeyboardInterrupt):
        train.run_training(config, out, progress=False, on_episode=_StopAfterFirstChunk())
    mid = load_checkpoint(out / "seed_0" / "checkpoint.npz")["learner"]
    assert mid["episode"] == 1 and len(mid["actions"]) == 18  # 40 = 22 + 18 steps
    assert mid["partial_return"] != 0.0  # the ball is hit in the part replayed
    if kind == "sac":
        assert mid["counters"]["num_timesteps"] < 60  # still in the uniform warm-up
    code = subprocess.run(
        [sys.executable, "-m", "hoapcom.train", "--resume", str(out), "--no-progress",
         "--no-figures", "--workers", "1"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert code.returncode == 0, code.stderr[-2000:]
    for table in ("metrics.csv", "evals.csv"):
        assert _rows(out / "seed_0" / table) == _rows(ref / "seed_0" / table)
    a = load_checkpoint(out / "seed_0" / "checkpoint.npz")["learner"]
    b = load_checkpoint(ref / "seed_0" / "checkpoint.npz")["learner"]
    _same(a, b)
    fa = json.loads((out / "seed_0" / "final_eval.json").read_text())
    fb = json.loads((ref / "seed_0" / "final_eval.json").read_text())
    assert fa["trajectory"] == fb["trajectory"]


def test_a_finished_run_extends_with_more_episodes(
    reference: tuple[str, Path], tmp_path: Path
) -> None:
    """A finished run resumed with a larger budget continues from its final state (the step
    SB3 stopped in completed), its first rows unchanged."""
    import shutil

    kind, ref = reference
    out = tmp_path / "X"
    shutil.copytree(ref, out)
    summary = train.run_training(
        _config(kind, "run.eval_every=2"),
        out,
        resume=True,
        progress=False,
        figures=False,
        resume_overrides=lambda c: c.replace(episodes=K + 2),
    )
    rows = _rows(out / "seed_0" / "metrics.csv")
    assert len(rows) == K + 2 and rows[:K] == _rows(ref / "seed_0" / "metrics.csv")
    assert summary["training_episodes_total"] == K + 2


def test_a_resume_with_another_algorithm_is_refused(
    reference: tuple[str, Path], tmp_path: Path
) -> None:
    import shutil

    from hoapcom.learn import CheckpointError

    from hoapcom.app.checkpoints import check_checkpoint

    kind, ref = reference
    out = tmp_path / "C"
    shutil.copytree(ref, out)
    other = "sac" if kind == "ppo" else "ppo"
    with pytest.raises(ConfigError, match="learner.kind") as err:
        train.run_training(
            _config(kind),
            out,
            resume=True,
            progress=False,
            resume_overrides=lambda c: c.replace(learner=c.learner.replace(kind=other)),
        )
    assert "different learning configuration" in str(err.value)
    # the checkpoint itself is refused by a run of the other kind too
    ck = read_seed_checkpoint(out / "seed_0" / "checkpoint.npz")
    with pytest.raises(CheckpointError):
        check_checkpoint(ck, _config(other), 0)


# ------------------------------------------------------------------- everywhere, no extra needed
def test_a_missing_extra_is_refused_with_the_pip_command(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # import fails
    out = tmp_path / "D"
    with pytest.raises(MissingExtraError, match=r'pip install "hoapcom\[rl\]"'):
        train.run_training(_config("ppo"), out, progress=False)
    assert not out.exists()  # refused before anything was written


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["learner.kind=dqn"], "actor_critic.*ppo.*sac"),
        (["learner.kind=ppo", "learner.action_low=-0.2"], "action_low"),
        (["learner.kind=ppo", "run.init_from=elsewhere"], "init_from"),
        (["learner.kind=ppo", "learner.rl_n_steps=4"], "rl_n_steps"),
        (["learner.kind=ppo", "run.episodes=0"], "episodes"),
        (["learner.kind=ppo", "learner.rl_batch_size=1"], "rl_batch_size"),
        (["learner.kind=sac", "learner.action_high=1.5", "learner.action_low=-1.5"], "action_high"),
    ],
)
def test_bad_baseline_settings_are_refused_naming_the_field(extra: list[str], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        load_run_config(None, [*SHORT, *extra])


def test_evaluate_and_compare_take_a_baseline_run(
    reference: tuple[str, Path], tmp_path: Path
) -> None:
    """``python -m hoapcom.evaluate --policy`` replays the final policy; ``hoapcom.compare``
    gives the run a row and a training-episode curve."""
    import json

    from hoapcom.app.compare import write_comparison
    from hoapcom.app.evaluate_cli import main as evaluate_main

    kind, ref = reference
    ck = ref / "seed_0" / "checkpoint.npz"
    assert evaluate_main(["--policy", str(ck), "--out", str(tmp_path / "E")]) == 0
    played = json.loads((tmp_path / "E" / "summary.json").read_text())
    final = json.loads((ref / "seed_0" / "final_eval.json").read_text())
    assert played["trajectory"]["action"] == final["trajectory"]["action"]
    assert played["momentum"] == final["outcome"]["momentum"]
    (row,) = write_comparison(tmp_path / "cmp", [ref])
    assert row["learner"] == kind and row["basis"].startswith("MLP")
    assert row["episodes_per_seed"] == K
    assert (tmp_path / "cmp" / "learning_curves.png").is_file()


def test_an_env_factory_is_refused_for_a_baseline(sb3: Any, tmp_path: Path) -> None:
    from hoapcom.app.config import RunConfigError

    out = tmp_path / "F"
    with pytest.raises(RunConfigError, match="env_factory"):
        train.run_training(_config("ppo"), out, progress=False, env_factory=lambda c: None)
    assert not out.exists()


def test_a_missing_checkpoint_beside_written_rows_is_refused(
    reference: tuple[str, Path], tmp_path: Path
) -> None:
    """Rows are written after their step's checkpoint: rows without one mean it was lost."""
    import shutil

    from hoapcom.learn import CheckpointError

    kind, ref = reference
    out = tmp_path / "M"
    shutil.copytree(ref, out)
    (out / "seed_0" / "checkpoint.npz").unlink()
    with pytest.raises(CheckpointError, match="missing"):
        train.run_training(_config(kind), out, resume=True, progress=False)
