"""hoapcom.train: reproducible runs, bit-identical resume, the run folder, and every bad input.

The real-sim runs use a shortened task (the punch at 1.0 s instead of 3.5 s, episodes of 1.6 s:
22 learning steps, ~1.3 s of wall time each) so the suite stays short; the punch still hits the
ball, so rewards, and hence the learner's updates, are non-zero. Full-length runs are marked slow.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hoapcom.learn import load_checkpoint, save_checkpoint
from hoapcom.sim.episode import Outcome

from hoapcom.app import train, train_cli
from hoapcom.app.checkpoints import read_seed_checkpoint
from hoapcom.app.config import RunConfig
from hoapcom.app.evaluate_cli import main as evaluate_main
from hoapcom.app.sources import load_run_config

from .test_run_folder import FIRST_EVAL_COLUMNS

REPO = Path(__file__).resolve().parents[2]
SHORT = [
    "task.punch_start=1.0",
    "task.episode_length=1.6",
    "task.reward_time_offset=0.5",
    "run.snapshot_times=[]",
    "run.checkpoint_every=2",
]
K = 4  # episodes of the short runs


def _short_config(*extra: str) -> RunConfig:
    return load_run_config(None, [*SHORT, f"run.episodes={K}", "run.seeds=[0]", *extra])


def _cli_args(out: Path, *extra: str) -> list[str]:
    args = ["--out", str(out), "--no-progress", "--workers", "1", "--preset", "paper"]
    for s in SHORT:
        args += ["--set", s]
    return args + list(extra)


def _rows(path: Path, drop: tuple[str, ...] = ("wall_seconds",)) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return [{k: v for k, v in r.items() if k not in drop} for r in csv.DictReader(f)]


def _learner_state(out: Path, seed: int = 0) -> dict[str, Any]:
    return load_checkpoint(out / f"seed_{seed}" / "checkpoint.npz")["learner"]


def _assert_same_learner(a: dict[str, Any], b: dict[str, Any]) -> None:
    assert a["episode"] == b["episode"]
    assert a["theta"].tobytes() == b["theta"].tobytes()  # bit for bit
    assert a["w"].tobytes() == b["w"].tobytes()
    assert a["rng"] == b["rng"]


def _stop_after_third(seed: int, episode: int) -> None:
    """on_episode hook: Ctrl-C after the checkpoint at 2 episodes and one more episode."""
    if episode == 2:
        raise KeyboardInterrupt


@pytest.fixture(scope="module")
def run_a(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The reference: K episodes of seed 0 through the CLI, with evaluation and figures."""
    out = tmp_path_factory.mktemp("train") / "A"
    code = train_cli.main(_cli_args(out, "--episodes", str(K), "--seeds", "0"))
    assert code == 0
    return out


# ------------------------------------------------------------------------------ the run folder
def test_cli_run_writes_config_metrics_checkpoint_summary_and_figures(run_a: Path) -> None:
    cfg = RunConfig.from_dict(json.loads((run_a / "config.json").read_text()))
    assert cfg == _short_config()
    rows = _rows(run_a / "metrics.csv", drop=())
    assert [int(r["episode"]) for r in rows] == list(range(K))
    for col in ("seed", "episode", "return", "momentum", "fell", "jumped", "wall_seconds"):
        assert col in rows[0]
    assert all(r["fell"] == "0" and r["jumped"] == "0" for r in rows)
    # exploration may lean the fist into the held ball so that it is not released in time
    # (tests/sim/test_ball_release.py); a hit always moves the ball, no hit leaves it at rest
    assert sum(r["hit"] == "1" for r in rows) >= K // 2
    assert all((float(r["momentum"]) > 0.0) == (r["hit"] == "1") for r in rows)
    assert len({r["return"] for r in rows}) == K  # exploration: every episode differs
    assert (run_a / "seed_0" / "metrics.csv").read_text() == (run_a / "metrics.csv").read_text()

    ck = read_seed_checkpoint(run_a / "seed_0" / "checkpoint.npz")
    assert ck.episode == K and ck.seed == 0
    theta = ck.learner_state["theta"]
    assert np.isfinite(theta).all() and np.abs(theta).max() > 0.0  # it learned something

    s = json.loads((run_a / "summary.json").read_text())
    for key in (
        "baseline_momentum",
        "learned_momentum_mean",
        "learned_momentum_std",
        "ratio",
        "episodes_to_converge",
        "fall_share",
        "jump_share",
        "fall_or_jump_share",
        "wall_seconds",
    ):
        assert key in s, key
    base = json.loads((run_a / "baseline.json").read_text())["outcome"]
    final = json.loads((run_a / "seed_0" / "final_eval.json").read_text())
    assert s["baseline_momentum"] == base["momentum"] and 0.03 < base["momentum"] < 0.045
    assert s["learned_momentum_mean"] == final["outcome"]["momentum"]
    assert s["learned_momentum_std"] == 0.0  # one seed
    assert s["ratio"] == pytest.approx(final["outcome"]["momentum"] / base["momentum"], rel=1e-12)
    assert s["fall_or_jump_share"] == 0.0 and s["training_episodes_total"] == K
    assert final["episode"] == K and len(final["trajectory"]["t"]) == 22
    for png in ("learning_curve.png", "policy_map_seed0.png"):
        data = (run_a / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
        assert (run_a / png).with_suffix(".pdf").read_bytes()[:5] == b"%PDF-"


def test_same_seed_twice_is_bit_identical(run_a: Path, tmp_path: Path) -> None:
    out = tmp_path / "B"
    train.run_training(_short_config(), out, progress=False, evaluate=False)
    _assert_same_learner(_learner_state(out), _learner_state(run_a))
    assert _rows(out / "metrics.csv") == _rows(run_a / "metrics.csv")


def test_interrupted_then_resumed_equals_uninterrupted(run_a: Path, tmp_path: Path) -> None:
    out = tmp_path / "C"
    with pytest.raises(KeyboardInterrupt):
        train.run_training(_short_config(), out, progress=False, on_episode=_stop_after_third)
    assert read_seed_checkpoint(out / "seed_0" / "checkpoint.npz").episode == 2
    assert len(_rows(out / "seed_0" / "metrics.csv")) == 3  # the third is not checkpointed
    assert not (out / "summary.json").exists()

    summary = train.run_training(_short_config(), out, resume=True, progress=False, figures=False)
    _assert_same_learner(_learner_state(out), _learner_state(run_a))
    assert _rows(out / "metrics.csv") == _rows(run_a / "metrics.csv")
    ref = json.loads((run_a / "summary.json").read_text())
    assert summary["learned_momentum_mean"] == ref["learned_momentum_mean"]
    assert summary["baseline_momentum"] == ref["baseline_momentum"]
    assert summary["sittings"] == 2


def test_resume_inside_a_sigma_decay_equals_the_uninterrupted_run(
    run_a: Path, tmp_path: Path
) -> None:
    """The decay's episode counter survives the checkpoint: sigma_k and alpha_theta_k go on."""
    decay = ("learner.sigma_final=0.005", f"learner.sigma_decay_episodes={K}")
    whole = tmp_path / "whole"
    train.run_training(_short_config(*decay), whole, progress=False, evaluate=False)
    # the decay is on: the same seed without it learns other weights
    assert _learner_state(whole)["theta"].tobytes() != _learner_state(run_a)["theta"].tobytes()

    cut = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        train.run_training(
            _short_config(*decay), cut, progress=False, evaluate=False, on_episode=_stop_after_third
        )
    assert read_seed_checkpoint(cut / "seed_0" / "checkpoint.npz").episode == 2
    train.run_training(_short_config(*decay), cut, resume=True, progress=False, evaluate=False)
    _assert_same_learner(_learner_state(cut), _learner_state(whole))
    assert _rows(cut / "metrics.csv") == _rows(whole / "metrics.csv")


def test_periodic_evaluation_does_not_change_the_learning(run_a: Path, tmp_path: Path) -> None:
    """run.eval_every adds deterministic episodes to evals.csv and leaves training bit-identical."""
    out = tmp_path / "E"
    train.run_training(_short_config("run.eval_every=2"), out, progress=False, evaluate=False)
    _assert_same_learner(_learner_state(out), _learner_state(run_a))
    assert _rows(out / "metrics.csv") == _rows(run_a / "metrics.csv")
    evals = _rows(out / "seed_0" / "evals.csv", drop=())
    assert [(r["seed"], r["episode"]) for r in evals] == [("0", "2"), ("0", "4")]
    # the last one is the policy the final evaluation plays, deterministically
    final = json.loads((run_a / "seed_0" / "final_eval.json").read_text())["outcome"]
    assert float(evals[-1]["momentum"]) == final["momentum"]
    for col in ("zmp_margin_min", "foot_tilt_max_deg", "foot_slip_max_m"):
        assert float(evals[-1][col]) == final[col]
    assert evals[-1]["hit"] == str(int(final["hit"]))


@pytest.mark.slow
def test_resume_from_a_checkpoint_with_the_old_eval_columns(tmp_path: Path) -> None:
    """A checkpoint written before evals.csv had balance columns resumes with empty cells there."""
    cfg = _short_config("run.eval_every=2")
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    train.run_training(cfg, whole, progress=False, evaluate=False)
    with pytest.raises(KeyboardInterrupt):
        train.run_training(cfg, cut, progress=False, evaluate=False, on_episode=_stop_after_third)
    ck_path = cut / "seed_0" / "checkpoint.npz"
    payload = load_checkpoint(ck_path)
    table = payload["evals"]
    keep = [list(table["columns"]).index(c) for c in FIRST_EVAL_COLUMNS]
    payload["evals"] = {
        "columns": list(FIRST_EVAL_COLUMNS),
        "rows": [[r[i] for i in keep] for r in table["rows"]],
    }
    save_checkpoint(ck_path, payload)

    train.run_training(cfg, cut, resume=True, progress=False, evaluate=False)
    _assert_same_learner(_learner_state(cut), _learner_state(whole))
    got = _rows(cut / "seed_0" / "evals.csv", drop=("wall_seconds",))
    ref = _rows(whole / "seed_0" / "evals.csv", drop=("wall_seconds",))
    assert list(got[0]) == list(ref[0])  # the current header
    assert got[1] == ref[1]  # played after the resume: every column
    blank = ("hit", "zmp_margin_min", "foot_tilt_max_deg", "foot_slip_max_m")
    assert {c: got[0][c] for c in blank} == dict.fromkeys(blank, "")
    assert {c: v for c, v in got[0].items() if c not in blank} == {
        c: v for c, v in ref[0].items() if c not in blank
    }
    assert ref[0]["foot_tilt_max_deg"] != ""


def test_two_workers_match_the_in_process_run(run_a: Path, tmp_path: Path) -> None:
    out = tmp_path / "W"
    cfg = _short_config("run.seeds=[0, 1]", "run.episodes=2")
    train.run_training(cfg, out, workers=2, progress=False, evaluate=False)
    rows = _rows(out / "metrics.csv")
    assert [(r["seed"], r["episode"]) for r in rows] == [
        ("0", "0"),
        ("0", "1"),
        ("1", "0"),
        ("1", "1"),
    ]
    assert rows[:2] == _rows(run_a / "metrics.csv")[:2]  # seed 0 in a spawned process
    assert rows[2]["return"] != rows[0]["return"]  # seed 1 explores differently


def test_evaluate_a_checkpoint_reproduces_the_final_evaluation(run_a: Path, tmp_path: Path) -> None:
    code = evaluate_main(
        ["--policy", str(run_a / "seed_0" / "checkpoint.npz"), "--out", str(tmp_path / "ev")]
    )
    assert code == 0
    s = json.loads((tmp_path / "ev" / "summary.json").read_text())
    final = json.loads((run_a / "seed_0" / "final_eval.json").read_text())
    assert s["momentum"] == final["outcome"]["momentum"]
    assert s["trajectory"]["action"] == final["trajectory"]["action"]
    assert (tmp_path / "ev" / "policy_map.png").is_file()


def test_init_from_starts_each_seed_from_the_source_weights(run_a: Path, tmp_path: Path) -> None:
    """A second phase (other sigma, actor frozen: eta 0) starts from A's weights: A's policy."""
    from hoapcom.app.actor_critic_seed import new_actor_critic

    phase2 = ("--set", "learner.sigma=0.01", "--set", "learner.eta=0")
    cfg = _short_config(f"run.init_from={json.dumps(str(run_a))}", "learner.sigma=0.01")
    learner = new_actor_critic(cfg, 0)
    a = _learner_state(run_a)
    assert learner.episode == 0 and learner.config.sigma == 0.01
    assert learner.theta.tobytes() == a["theta"].tobytes()
    assert learner.w.tobytes() == a["w"].tobytes()
    out = tmp_path / "B"
    args = _cli_args(out, "--episodes", "1", "--seeds", "0", "--init-from", str(run_a), *phase2)
    assert train_cli.main(args) == 0
    assert json.loads((out / "config.json").read_text())["run"]["init_from"] == str(run_a)
    b_state = _learner_state(out)
    assert b_state["theta"].tobytes() == a["theta"].tobytes()  # eta 0: the actor did not move
    assert not np.array_equal(b_state["w"], a["w"])  # ... and the critic did learn
    b = json.loads((out / "seed_0" / "final_eval.json").read_text())["outcome"]
    ref = json.loads((run_a / "seed_0" / "final_eval.json").read_text())["outcome"]
    assert b["momentum"] == ref["momentum"]  # A's policy, not zero's
    base = json.loads((run_a / "baseline.json").read_text())["outcome"]["momentum"]
    assert abs(ref["momentum"] - base) > 1e-4  # A's policy is not the zero policy's outcome


# ------------------------------------------------------------------------------ bad input
def _main_err(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = train_cli.main(args)
    err = capsys.readouterr().err
    return code, err


def test_unknown_config_field_is_a_clear_error(tmp_path: Path, capsys: Any) -> None:
    code, err = _main_err(_cli_args(tmp_path / "x", "--set", "learner.etaa=0.1"), capsys)
    assert code == 2
    assert "unknown field 'etaa' in [learner]" in err and "alpha_v, eta" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()  # nothing written


def test_out_of_range_value_is_a_clear_error(tmp_path: Path, capsys: Any) -> None:
    code, err = _main_err(_cli_args(tmp_path / "x", "--set", "learner.beta=1.5"), capsys)
    assert code == 2 and "LearnerConfig.beta = 1.5" in err and ">= 0 and < 1" in err
    code, err = _main_err(_cli_args(tmp_path / "x", "--episodes", "0"), capsys)
    assert code == 2 and "episodes = 0" in err
    code, err = _main_err(_cli_args(tmp_path / "x", "--workers", "0"), capsys)
    assert code == 2 and "--workers 0" in err
    assert "Traceback" not in err


def test_missing_run_or_checkpoint_is_a_clear_error(
    run_a: Path, tmp_path: Path, capsys: Any
) -> None:
    code, err = _main_err(["--resume", str(tmp_path / "empty"), "--no-progress"], capsys)
    assert code == 3 and "nothing to resume" in err
    assert not (tmp_path / "empty").exists()
    run = tmp_path / "R"
    shutil.copytree(run_a, run)
    (run / "seed_0" / "checkpoint.npz").unlink()
    code, err = _main_err(["--resume", str(run), "--no-progress"], capsys)
    assert code == 3 and "checkpoint.npz is missing" in err and "shows 4 episodes" in err
    code, err = _main_err(_cli_args(run_a), capsys)  # a fresh run into an existing run folder
    assert code == 3 and "already holds a run" in err and "--resume" in err


def test_init_from_a_missing_or_mismatched_source_is_a_clear_error(
    run_a: Path, tmp_path: Path, capsys: Any
) -> None:
    missing = tmp_path / "nowhere"
    code, err = _main_err(_cli_args(tmp_path / "x", "--init-from", str(missing)), capsys)
    assert code == 3 and "run.init_from" in err and "no such folder" in err
    code, err = _main_err(
        _cli_args(tmp_path / "y", "--init-from", str(run_a), "--seeds", "0,1"), capsys
    )
    assert code == 3 and "seed_1" in err and "seed 1" in err
    code, err = _main_err(
        _cli_args(tmp_path / "z", "--init-from", str(run_a), "--set", "learner.n_basis_x=5"),
        capsys,
    )
    assert code == 3 and "learner.n_basis_x" in err and "other features" in err
    assert not (tmp_path / "z" / "config.json").exists()  # refused before anything ran


def test_corrupt_checkpoint_is_a_clear_error(run_a: Path, tmp_path: Path, capsys: Any) -> None:
    run = tmp_path / "R"
    shutil.copytree(run_a, run)
    ck = run / "seed_0" / "checkpoint.npz"
    ck.write_bytes(ck.read_bytes()[:300])  # truncated, as by a crash of a non-atomic writer
    code, err = _main_err(["--resume", str(run), "--no-progress"], capsys)
    assert code == 3 and "corrupt" in err and "checkpoint.npz" in err
    assert "Traceback" not in err


def test_resume_with_another_learning_config_is_refused(
    run_a: Path, tmp_path: Path, capsys: Any
) -> None:
    run = tmp_path / "R"
    shutil.copytree(run_a, run)
    code, err = _main_err(["--resume", str(run), "--set", "learner.eta=0.1"], capsys)
    assert code == 2 and "learner.eta" in err and "new run" in err


def test_a_run_of_one_task_is_not_resumed_as_another(
    run_a: Path, tmp_path: Path, capsys: Any
) -> None:
    run = tmp_path / "R"
    shutil.copytree(run_a, run)
    before = (run / "config.json").read_text()
    other = "task.kind=tests.sim.test_task:Reach"
    code, err = _main_err(["--resume", str(run), "--set", other], capsys)
    assert code == 2 and "holds a run of the task 'punch'" in err and "another --out" in err
    assert (run / "config.json").read_text() == before
    code, err = _main_err(["--resume", str(run), "--set", "task.kind=box"], capsys)
    assert code == 2 and re.search(r"known: (\w+, )*punch\b", err)


def test_resume_to_fewer_episodes_than_trained_is_refused(
    run_a: Path, tmp_path: Path, capsys: Any
) -> None:
    run = tmp_path / "R"
    shutil.copytree(run_a, run)
    before = (run / "config.json").read_text()
    code, err = _main_err(["--resume", str(run), "--episodes", "2"], capsys)
    assert code == 3 and "already trained 4 episodes" in err and "--episodes 4" in err
    assert (run / "config.json").read_text() == before  # a refused resume changes nothing


def test_resume_with_a_subset_of_the_seeds_is_refused(
    run_a: Path, tmp_path: Path, capsys: Any
) -> None:
    """A resume may add seeds, never drop them: the summary would silently cover fewer."""
    run = tmp_path / "R"
    shutil.copytree(run_a, run)
    seeds = json.loads((run / "config.json").read_text())["run"]["seeds"]
    before = {f: (run / f).read_text() for f in ("config.json", "metrics.csv", "summary.json")}
    code, err = _main_err(["--resume", str(run), "--seeds", str(seeds[-1] + 7)], capsys)
    assert code == 2 and "would drop seeds" in err and "run.seeds" in err
    assert f"--seeds {','.join(map(str, seeds))},{seeds[-1] + 7}" in err
    assert {f: (run / f).read_text() for f in before} == before


def test_figures_rebuild_from_the_run_folder(run_a: Path, tmp_path: Path) -> None:
    from hoapcom.app import figures

    run = tmp_path / "R"
    shutil.copytree(run_a, run)
    for fig in [*run.glob("*.png"), *run.glob("*.pdf")]:
        fig.unlink()
    assert figures.main([str(run)]) == 0
    stems = {"learning_curve", "policy_map_seed0"}
    assert {p.name for p in run.glob("*.png")} == {f"{s}.png" for s in stems}
    assert {p.name for p in run.glob("*.pdf")} == {f"{s}.pdf" for s in stems}  # the same stems
    assert figures.main([str(tmp_path / "nothing")]) == 2


def test_learning_curve_marks_only_the_seeds_it_draws(
    run_a: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A seed folder from an earlier sitting (not in metrics.csv) gets no end-of-curve marker."""
    from hoapcom.app import figures

    run = tmp_path / "R"
    shutil.copytree(run_a, run)
    (run / "seed_7").mkdir()
    old = {"seed": 7, "episode": 1, "outcome": {"momentum": 0.5}}
    (run / "seed_7" / "final_eval.json").write_text(json.dumps(old))
    seen: dict[str, Any] = {}

    def record(rows: Any, path: Path, **kw: Any) -> Path:
        seen.update(kw)
        return Path(path)

    monkeypatch.setattr(figures, "plot_learning_curve", record)
    figures.make_run_figures(run)
    final = json.loads((run / "seed_0" / "final_eval.json").read_text())["outcome"]["momentum"]
    assert seen["learned"] == {0: final}


def test_moving_average_and_episodes_to_converge() -> None:
    from hoapcom.app.analysis import episodes_to_converge, moving_average

    np.testing.assert_allclose(moving_average([1, 2, 3, 4, 5], 2), [1, 1.5, 2.5, 3.5, 4.5])
    np.testing.assert_allclose(moving_average([1, np.nan, 3], 3), [1, 1, 2])
    # a step from 0.037 to 0.085 at episode 100 (0-based), window 10: the moving average
    # covers 95 % of the rise once 10 * 0.95 = 9.5 -> 10 episodes of the new level are in
    curve = np.r_[np.full(100, 0.037), np.full(200, 0.085)]
    assert episodes_to_converge(curve, window=10, fraction=0.95) == 110
    ramp = np.linspace(0.0, 1.0, 1001)  # a linear rise: 95 % of the way near the end
    e = episodes_to_converge(ramp, window=1, fraction=0.95)
    assert e is not None and abs(e - 951) <= 1
    assert episodes_to_converge(np.full(60, 0.04), window=50) is None  # nothing learned
    assert episodes_to_converge([], window=50) is None


def test_convergence_of_a_run_is_that_of_its_mean_curve_and_of_each_seed() -> None:
    from hoapcom.app.analysis import convergence, episodes_to_converge, moving_average

    a = np.r_[np.full(100, 0.037), np.full(200, 0.085)]  # converges at 110 (window 10)
    b = np.r_[np.full(150, 0.037), np.full(160, 0.085)]  # longer: the mean is cut to 300
    conv = convergence({"0": a, "1": b}, window=10, fraction=0.95)
    assert conv.per_seed == {"0": 110, "1": 160}
    mean = 0.5 * (a + b[:300])
    assert conv.episodes == episodes_to_converge(mean, 10, 0.95) == 160
    last = 0.5 * (moving_average(a, 10)[-1] + moving_average(b, 10)[-1])
    assert conv.last_window_mean == pytest.approx(last)
    empty = convergence({}, window=10)
    assert empty.episodes is None and empty.per_seed == {} and empty.last_window_mean is None


class ToyEnv:
    """A tiny deterministic stand-in for PunchEnv: the CoM x integrates the action.

    The reward is NaN at step 5 of episode ``nan_episode`` (0-based).
    """

    def __init__(self, nan_episode: int | None = None) -> None:
        self.nan_episode = nan_episode
        self.episodes = -1
        self.outcome = Outcome()

    def reset(self, seed: int | None = None) -> np.ndarray:
        self.episodes += 1
        self.x, self.t, self.k = 0.0, 0.5, 0
        self.outcome = Outcome()
        return np.array([self.x, self.t])

    def step(self, action: float | None) -> tuple[np.ndarray, float, bool, dict[str, Any]]:
        self.x += 0.05 * (0.0 if action is None else action)
        self.t += 0.05
        self.k += 1
        r = 1.0 + 100.0 * self.x
        if self.episodes == self.nan_episode and self.k == 5:
            r = math.nan
        done = self.k >= 10
        if done:
            self.outcome.momentum = 0.1 * self.x
            self.outcome.sim_seconds = self.t
        return np.array([self.x, self.t]), r, done, {}

    def close(self) -> None:
        pass


def test_nan_in_the_learner_is_a_divergence_and_keeps_the_checkpoint(tmp_path: Path) -> None:
    out = tmp_path / "N"
    cfg = _short_config("run.episodes=6")
    with pytest.raises(train.RunFailed) as ei:
        train.run_training(
            cfg, out, progress=False, evaluate=False, env_factory=lambda c: ToyEnv(nan_episode=3)
        )
    (f,) = ei.value.failures
    assert f.seed == 0 and f.kind == "divergence" and f.error_type == "DivergenceError"
    assert "non-finite reward (episode 3, step 4)" in f.message
    assert "checkpoint.npz" in f.message and "intact" in f.message
    assert ei.value.exit_code == 4
    ck = out / "seed_0" / "checkpoint.npz"
    before = hashlib.sha256(ck.read_bytes()).hexdigest()
    good = read_seed_checkpoint(ck)
    assert good.episode == 2 and np.isfinite(good.learner_state["theta"]).all()
    assert np.abs(good.learner_state["theta"]).max() > 0.0
    assert len(_rows(out / "seed_0" / "metrics.csv")) == 3  # episode 3 never finished
    # A clean toy run passes the same checkpoint state: the NaN run wrote nothing after it.
    ref = tmp_path / "ref"
    train.run_training(
        cfg.replace(episodes=2), ref, progress=False, evaluate=False, env_factory=lambda c: ToyEnv()
    )
    _assert_same_learner(_learner_state(ref), good.learner_state)
    assert hashlib.sha256(ck.read_bytes()).hexdigest() == before


def test_a_non_finite_eval_outcome_is_an_empty_cell_and_the_checkpoint_is_written(
    tmp_path: Path,
) -> None:
    """The toy env never measures a ZMP (zmp_margin_min stays inf): evals.csv leaves it empty.

    Outcome.to_dict turns the inf into None; the checkpoint, which refuses non-finite numbers,
    is still written.
    """
    out = tmp_path / "T"
    cfg = _short_config("run.episodes=4", "run.eval_every=2")
    train.run_training(cfg, out, progress=False, evaluate=False, env_factory=lambda c: ToyEnv())
    evals = _rows(out / "seed_0" / "evals.csv", drop=())
    assert [r["episode"] for r in evals] == ["2", "4"]
    assert all(r["zmp_margin_min"] == "" and r["momentum"] != "" for r in evals)
    assert read_seed_checkpoint(out / "seed_0" / "checkpoint.npz").episode == 4


# ------------------------------------------------------------------------------ slow
def _spawn_train(args: list[str]) -> subprocess.Popen[str]:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    return subprocess.Popen(
        [sys.executable, "-m", "hoapcom.train", *args],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_killed_cli_run_resumes_to_the_uninterrupted_result(
    run_a: Path, tmp_path: Path, sig: signal.Signals
) -> None:
    out = tmp_path / "K"
    args = _cli_args(out, "--episodes", str(K), "--seeds", "0", "--no-figures")
    proc = _spawn_train(args)
    ck = out / "seed_0" / "checkpoint.npz"
    deadline = time.monotonic() + 120
    while not ck.exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.1)
    assert ck.exists()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    if proc.returncode == 0:
        pytest.skip("the run finished before the signal arrived")
    assert proc.returncode == 130, err
    assert "--resume" in err and "Traceback" not in err
    assert train_cli.main(["--resume", str(out), "--no-progress", "--workers", "1"]) == 0
    _assert_same_learner(_learner_state(out), _learner_state(run_a))
    assert _rows(out / "metrics.csv") == _rows(run_a / "metrics.csv")


@pytest.mark.slow
def test_ten_full_length_episodes_are_bit_identical_across_two_runs(tmp_path: Path) -> None:
    cfg = load_run_config(None, ["run.episodes=10", "run.seeds=[0]", "run.checkpoint_every=5"])
    for name in ("a", "b"):
        train.run_training(cfg, tmp_path / name, progress=False, evaluate=False)
    _assert_same_learner(_learner_state(tmp_path / "a"), _learner_state(tmp_path / "b"))
    rows = _rows(tmp_path / "a" / "metrics.csv")
    assert len(rows) == 10 and rows == _rows(tmp_path / "b" / "metrics.csv")
    assert any(float(r["return"]) != 0.0 for r in rows)


def test_paper_defaults_reproduce_the_committed_reproduction(tmp_path: Path) -> None:
    """Regression: seed 0 under the defaults replays the first episodes of docs/results/paper.

    Any change to the sim, the stack or the learner that alters the paper's path shows here; a
    deliberate one must re-run the reproduction. On the kind of CPU the run was made on the
    rows are the same bit for bit; another CPU takes other SIMD paths in its libraries (numpy's
    AVX-512 exp and log, for one, differ from the scalar ones in the last bit on a few per cent
    of inputs), so there the floats must agree to 1e-9 relative (an AVX-512 machine: 2e-11)
    and the integers exactly.
    """
    n = 3
    cfg = load_run_config(None, [f"run.episodes={n}", "run.seeds=[0]", "run.snapshot_times=[]"])
    train.run_training(cfg, tmp_path / "a", progress=False, evaluate=False)
    merged = _rows(REPO / "docs" / "results" / "paper" / "metrics.csv")
    committed = [r for r in merged if r["seed"] == "0"][:n]
    rows = _rows(tmp_path / "a" / "metrics.csv")
    if rows == committed:
        return
    assert [r.keys() for r in rows] == [r.keys() for r in committed]
    for got, want in zip(rows, committed, strict=True):
        for k, v in want.items():
            if v.lstrip("-").isdigit():
                assert got[k] == v, k
            else:
                assert float(got[k]) == pytest.approx(float(v), rel=1e-9, abs=1e-15), k
