"""hoapcom.tail_average: the tail-averaged policy, kept as seed_N/averaged.npz.

The window and the mean are checked on hand-made states; on the real (shortened) sim, the
averaged theta is recomputed from the checkpoint's kept learners, ``python -m hoapcom.evaluate``
replays averaged.npz to the momentum the run recorded, the learning is bit-identical with the
average off, and a finished run without the averaged policy gets it on --resume.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hoapcom.learn import load_checkpoint

from hoapcom.app import train, train_cli
from hoapcom.app.checkpoints import read_seed_checkpoint
from hoapcom.app.config import RunConfig, RunConfigError
from hoapcom.app.evaluate_cli import main as evaluate_main
from hoapcom.app.run_folder import EVAL_COLUMNS
from hoapcom.app.selections.averaged import (
    AVERAGE_RULE,
    averaged_state,
    averaged_summary,
    tail_states,
    write_averaged_eval,
)

from .test_train import _assert_same_learner, _short_config


def _row(episode: int) -> list[Any]:
    return [episode if c == "episode" else None for c in EVAL_COLUMNS]


def _state(episode: int, theta: list[float]) -> dict[str, Any]:
    return {"episode": episode, "theta": np.array(theta), "w": np.zeros(len(theta)), "rng": None}


# ------------------------------------------------------------------------------ the window
def test_the_tail_is_the_evaluations_after_the_fraction() -> None:
    rows = [_row(e) for e in (25, 50, 75, 100)]
    states = [_state(e, [e, -e]) for e in (25, 50, 75, 100)]
    eps = lambda f: [s["episode"] for s in tail_states(rows, states, 100, f)]  # noqa: E731
    assert eps(0.5) == [75, 100]  # e > 50: the evaluation at the midpoint is not in
    assert eps(0.51) == [50, 75, 100]
    assert eps(1.0) == [25, 50, 75, 100]
    assert eps(0.1) == [100]
    assert eps(0.01) == [100]  # e > 99
    assert tail_states(rows[:3], states[:3], 100, 0.1) == []  # no evaluation in the tail
    kept = [None, states[1], None, states[3]]  # unkept states are skipped
    assert [s["episode"] for s in tail_states(rows, kept, 100, 1.0)] == [50, 100]
    with pytest.raises(ValueError, match="4 evaluation rows but 3 learner states"):
        tail_states(rows, states[:3], 100, 0.5)
    with pytest.raises(ValueError, match="fraction 0.0"):
        tail_states(rows, states, 100, 0.0)
    with pytest.raises(ValueError, match="episode 100 kept a learner state of episode 75"):
        tail_states(rows, [*states[:3], states[2]], 100, 0.5)


def test_the_average_is_the_mean_theta_with_the_final_rest() -> None:
    final = {**_state(100, [9.0, 9.0]), "w": np.array([1.0, 2.0]), "rng": {"s": 1}}
    avg = averaged_state(final, [_state(75, [1.0, 4.0]), _state(100, [3.0, -2.0])])
    assert avg["theta"].tolist() == [2.0, 1.0]
    assert avg["w"] is final["w"] and avg["episode"] == 100 and avg["rng"] == {"s": 1}
    assert final["theta"].tolist() == [9.0, 9.0]  # not changed in place
    with pytest.raises(ValueError, match="no learner states"):
        averaged_state(final, [])
    with pytest.raises(ValueError, match="different theta shapes"):
        averaged_state(final, [_state(75, [1.0, 2.0, 3.0])])


def test_the_config_field_is_checked() -> None:
    assert RunConfig.from_dict({"run": {"average_tail": 1}}).average_tail == 1.0
    for bad in (-0.1, 1.5, float("nan"), True, "half"):
        with pytest.raises(RunConfigError, match=r"RunConfig\.average_tail = .* >= 0 and <= 1"):
            RunConfig.from_dict({"run": {"average_tail": bad}})


def test_the_summary_block_needs_every_seed(tmp_path: Path) -> None:
    cfg = _short_config("run.eval_every=1", "run.seeds=[0, 1]")
    for s in (0, 1):
        (tmp_path / f"seed_{s}").mkdir()
    o = {"momentum": 0.08, "fell": False, "jumped": False, "foot_tilt_max_deg": 1.0}
    write_averaged_eval(tmp_path, cfg, 0, 4, [3, 4], o, None)
    write_averaged_eval(tmp_path, cfg, 1, 4, [], None, None)  # nothing kept in the tail
    b = averaged_summary(tmp_path, (0, 1), 0.04)
    assert b["per_seed"]["0"]["averaged_episodes"] == [3, 4] and b["per_seed"]["1"] is None
    assert b["seeds_without_averaged_policy"] == [1] and b["momentum_mean"] is None
    write_averaged_eval(tmp_path, cfg, 1, 4, [4], {**o, "momentum": 0.06, "fell": True}, None)
    b = averaged_summary(tmp_path, (0, 1), 0.04)
    assert b["momentum_mean"] == pytest.approx(0.07) and b["momentum_std"] == pytest.approx(0.01)
    assert b["ratio"] == pytest.approx(1.75) and b["falls"] == 1 and b["jumps"] == 0
    assert b["rule"] == AVERAGE_RULE


# ------------------------------------------------------------------------------ the real sim
@pytest.fixture(scope="module")
def run_t(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """4 short episodes of seed 0, an evaluation after each, the last half averaged."""
    out = tmp_path_factory.mktemp("tail") / "T"
    train.run_training(_short_config("run.eval_every=1"), out, progress=False, figures=False)
    return out


def test_averaged_npz_holds_the_mean_of_the_kept_thetas(run_t: Path, tmp_path: Path) -> None:
    final = load_checkpoint(run_t / "seed_0" / "checkpoint.npz")
    kept = {d["episode"]: d for d in final["eval_learners"]}
    assert sorted(kept) == [1, 2, 3, 4]
    ck = read_seed_checkpoint(run_t / "seed_0" / "averaged.npz")
    want = (kept[3]["theta"] + kept[4]["theta"]) / 2.0  # e > (1 - 0.5) * 4
    np.testing.assert_allclose(ck.learner_state["theta"], want, rtol=0, atol=1e-15)
    assert not np.array_equal(kept[3]["theta"], kept[4]["theta"])  # a real average
    assert ck.learner_state["w"].tobytes() == final["learner"]["w"].tobytes()
    assert ck.episode == 4 and ck.payload["metrics"] == final["metrics"]
    d = json.loads((run_t / "seed_0" / "averaged_eval.json").read_text())
    assert d["averaged_episodes"] == [3, 4] and d["average_tail"] == 0.5
    # python -m hoapcom.evaluate plays it to the momentum the run recorded
    ev = tmp_path / "ev"
    assert (
        evaluate_main(["--policy", str(run_t / "seed_0" / "averaged.npz"), "--out", str(ev)]) == 0
    )
    played = json.loads((ev / "summary.json").read_text())
    assert played["momentum"] == d["outcome"]["momentum"]
    s = json.loads((run_t / "summary.json").read_text())["tail_averaged_policy"]
    assert s["per_seed"]["0"]["momentum"] == d["outcome"]["momentum"] == s["momentum_mean"]
    assert s["ratio"] == pytest.approx(s["momentum_mean"] / played_baseline(run_t), rel=1e-12)


def played_baseline(out: Path) -> float:
    return float(json.loads((out / "summary.json").read_text())["baseline_momentum"])


def test_the_average_does_not_change_the_learning(run_t: Path, tmp_path: Path) -> None:
    off = tmp_path / "off"
    train.run_training(
        _short_config("run.eval_every=1", "run.average_tail=0"), off, progress=False, figures=False
    )
    _assert_same_learner(
        load_checkpoint(off / "seed_0" / "checkpoint.npz")["learner"],
        load_checkpoint(run_t / "seed_0" / "checkpoint.npz")["learner"],
    )
    assert not (off / "seed_0" / "averaged.npz").exists()
    a = json.loads((off / "seed_0" / "final_eval.json").read_text())["outcome"]
    b = json.loads((run_t / "seed_0" / "final_eval.json").read_text())["outcome"]
    assert a["momentum"] == b["momentum"]  # the extra play after it changes nothing
    assert json.loads((off / "summary.json").read_text())["tail_averaged_policy"] is None


def _resume_with_tail(out: Path, cfg: RunConfig, tail: float) -> None:
    train.run_training(
        cfg,
        out,
        resume=True,
        resume_overrides=lambda c: c.replace(average_tail=tail),
        progress=False,
        figures=False,
    )


@pytest.mark.slow
def test_a_finished_run_gets_its_average_on_resume(run_t: Path, tmp_path: Path) -> None:
    """A run finished without the averaged policy (or with another tail) gets it on --resume,
    without training: the checkpoint is not rewritten."""
    out = tmp_path / "R"
    cfg = _short_config("run.eval_every=1", "run.average_tail=0")
    train.run_training(cfg, out, progress=False, figures=False)
    ckpt = out / "seed_0" / "checkpoint.npz"
    before = ckpt.read_bytes()
    _resume_with_tail(out, cfg, 0.5)
    assert ckpt.read_bytes() == before
    a = read_seed_checkpoint(out / "seed_0" / "averaged.npz").learner_state
    b = read_seed_checkpoint(run_t / "seed_0" / "averaged.npz").learner_state
    _assert_same_learner(a, b)
    got = json.loads((out / "seed_0" / "averaged_eval.json").read_text())
    ref = json.loads((run_t / "seed_0" / "averaged_eval.json").read_text())
    assert got["outcome"]["momentum"] == ref["outcome"]["momentum"]
    # another tail on a later resume replaces it: all four evaluations
    _resume_with_tail(out, cfg, 1.0)
    got = json.loads((out / "seed_0" / "averaged_eval.json").read_text())
    assert got["averaged_episodes"] == [1, 2, 3, 4] and got["average_tail"] == 1.0
    s = json.loads((out / "summary.json").read_text())["tail_averaged_policy"]
    assert s["per_seed"]["0"]["averaged_episodes"] == [1, 2, 3, 4]


# ------------------------------------------------------------------------------ a next phase
def test_a_second_phase_starts_from_the_averaged_policy(run_t: Path, tmp_path: Path) -> None:
    """run.init_policy = "averaged.npz": the next phase's learner starts from the mean theta."""
    from hoapcom.app.actor_critic_seed import new_actor_critic

    src = json.dumps(str(run_t))
    learner = new_actor_critic(
        _short_config(f"run.init_from={src}", 'run.init_policy="averaged.npz"'), 0
    )
    avg = read_seed_checkpoint(run_t / "seed_0" / "averaged.npz").learner_state
    assert learner.episode == 0 and learner.theta.tobytes() == avg["theta"].tobytes()
    final = new_actor_critic(_short_config(f"run.init_from={src}"), 0)  # the default: final
    assert not np.array_equal(final.theta, learner.theta)
    with pytest.raises(RunConfigError, match=r"init_policy = 'last.npz'.*averaged\.npz"):
        _short_config('run.init_policy="last.npz"')


def test_a_source_without_the_averaged_policy_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "plain"  # trained without evaluations: no averaged.npz
    train.run_training(_short_config("run.episodes=1"), src, progress=False, figures=False)
    args = ["--out", str(tmp_path / "x"), "--no-progress", "--preset", "paper"]
    args += ["--init-from", str(src)]
    for s in ("run.episodes=1", "run.seeds=[0]", 'run.init_policy="averaged.npz"'):
        args += ["--set", s]
    assert train_cli.main(args) == 3
    err = capsys.readouterr().err
    assert "no seed_0/averaged.npz there" in err and "run.eval_every > 0" in err
    assert "Traceback" not in err
