"""hoapcom.best_policy: the best standing periodic evaluation, kept as seed_N/best.npz.

The selection is checked on hand-made rows; on the real (shortened) sim, best.npz is checked
against an independent run trained for exactly that many episodes (bit for bit) and against
``python -m hoapcom.evaluate`` playing it (the same momentum), and it survives an interruption.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from hoapcom.learn import CheckpointError, load_checkpoint, save_checkpoint

from hoapcom.app import train
from hoapcom.app.checkpoints import read_seed_checkpoint
from hoapcom.app.evaluate_cli import main as evaluate_main
from hoapcom.app.run_folder import EVAL_COLUMNS
from hoapcom.app.selections.best import BEST_SELECTION, best_summary, select_best, write_best_eval

from .test_train import ToyEnv, _assert_same_learner, _rows, _short_config, _stop_after_third


def _row(episode: int, momentum: float | None, fell: int = 0, jumped: int = 0) -> list[Any]:
    cells = {"seed": 0, "episode": episode, "momentum": momentum, "fell": fell, "jumped": jumped}
    return [cells.get(c) for c in EVAL_COLUMNS]


STATE: dict[str, Any] = {"episode": 0}  # select_best only asks whether a state was kept


# ------------------------------------------------------------------------------ the rule
def test_the_largest_momentum_that_stood_is_selected() -> None:
    rows = [_row(1, 0.05), _row(2, 0.09, fell=1), _row(3, 0.08, jumped=1), _row(4, 0.07)]
    assert select_best(rows, [STATE] * 4) == 3  # 0.09 fell, 0.08 jumped
    assert select_best(rows[:3], [STATE] * 3) == 0


def test_a_tie_keeps_the_earliest_and_unkept_or_empty_rows_are_skipped() -> None:
    rows = [_row(1, 0.06), _row(2, 0.06), _row(3, None), _row(4, 0.2)]
    assert select_best(rows, [STATE] * 4) == 3
    assert select_best(rows, [STATE, STATE, STATE, None]) == 0  # 0.2 was not kept: a tie
    assert select_best(rows, [None, STATE, STATE, None]) == 1
    assert select_best([_row(1, 0.1, fell=1)], [STATE]) is None
    assert select_best([], []) is None
    with pytest.raises(ValueError, match="2 evaluation rows but 1 learner states"):
        select_best(rows[:2], [STATE])


def test_the_summary_block_needs_every_seed(tmp_path: Path) -> None:
    for s in (0, 1):
        (tmp_path / f"seed_{s}").mkdir()
    write_best_eval(tmp_path, 0, _row(4, 0.08), 3)
    write_best_eval(tmp_path, 1, None, 3)
    b = best_summary(tmp_path, (0, 1), 0.04)
    assert b["per_seed"]["0"]["momentum"] == 0.08 and b["per_seed"]["1"] is None
    assert b["seeds_without_best_policy"] == [1]
    assert b["momentum_mean"] is None and b["ratio"] is None  # not a mean over the survivors
    write_best_eval(tmp_path, 1, _row(2, 0.06), 3)
    b = best_summary(tmp_path, (0, 1), 0.04)
    assert b["momentum_mean"] == pytest.approx(0.07) and b["momentum_std"] == pytest.approx(0.01)
    assert b["ratio"] == pytest.approx(1.75) and b["selection"] == BEST_SELECTION


# ------------------------------------------------------------------------------ the real sim
@pytest.fixture(scope="module")
def run_e(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """4 short episodes of seed 0 with a deterministic evaluation after each, evaluated."""
    out = tmp_path_factory.mktemp("best") / "E"
    train.run_training(_short_config("run.eval_every=1"), out, progress=False, figures=False)
    return out


def test_best_is_the_top_standing_row_of_evals_csv_and_in_the_summary(run_e: Path) -> None:
    evals = _rows(run_e / "seed_0" / "evals.csv", drop=())
    standing = [r for r in evals if r["fell"] == "0" and r["jumped"] == "0" and r["momentum"]]
    assert len(standing) == 4  # the short task stands: every row is a candidate
    top = max(standing, key=lambda r: float(r["momentum"]))
    best = json.loads((run_e / "seed_0" / "best_eval.json").read_text())
    assert best["episode"] == int(top["episode"]) and best["evaluations_considered"] == 4
    assert best["evaluation"]["momentum"] == float(top["momentum"])
    s = json.loads((run_e / "summary.json").read_text())
    b = s["best_evaluated_policy"]
    assert b["per_seed"]["0"]["episode"] == best["episode"]
    assert b["momentum_mean"] == best["evaluation"]["momentum"] >= s["learned_momentum_mean"]
    assert b["ratio"] == pytest.approx(b["momentum_mean"] / s["baseline_momentum"], rel=1e-12)


def test_best_npz_is_the_checkpoint_of_a_run_of_that_length(run_e: Path, tmp_path: Path) -> None:
    """An independent run trained for exactly the selected episodes has the same learner."""
    best = json.loads((run_e / "seed_0" / "best_eval.json").read_text())
    e = best["episode"]
    ck = read_seed_checkpoint(run_e / "seed_0" / "best.npz")
    assert ck.episode == e and len(ck.payload["metrics"]["rows"]) == e
    short = tmp_path / "S"
    train.run_training(
        _short_config(f"run.episodes={e}"), short, progress=False, evaluate=False, figures=False
    )
    _assert_same_learner(
        ck.learner_state, load_checkpoint(short / "seed_0" / "checkpoint.npz")["learner"]
    )
    # and python -m hoapcom.evaluate plays it to the momentum the periodic evaluation measured
    assert (
        evaluate_main(
            ["--policy", str(run_e / "seed_0" / "best.npz"), "--out", str(tmp_path / "ev")]
        )
        == 0
    )
    played = json.loads((tmp_path / "ev" / "summary.json").read_text())
    assert played["momentum"] == best["evaluation"]["momentum"]


def test_an_interrupted_run_keeps_the_same_best(run_e: Path, tmp_path: Path) -> None:
    cut = tmp_path / "C"
    cfg = _short_config("run.eval_every=1")
    with pytest.raises(KeyboardInterrupt):
        train.run_training(cfg, cut, progress=False, evaluate=False, on_episode=_stop_after_third)
    assert not (cut / "seed_0" / "best_eval.json").exists()  # written when the seed is done
    train.run_training(cfg, cut, resume=True, progress=False, evaluate=False)
    a = read_seed_checkpoint(cut / "seed_0" / "best.npz")
    b = read_seed_checkpoint(run_e / "seed_0" / "best.npz")
    _assert_same_learner(a.learner_state, b.learner_state)
    no_wall = EVAL_COLUMNS.index("wall_seconds")
    assert [r[:no_wall] for r in a.payload["evals"]["rows"]] == [
        r[:no_wall] for r in b.payload["evals"]["rows"]
    ]
    ja = json.loads((cut / "seed_0" / "best_eval.json").read_text())
    jb = json.loads((run_e / "seed_0" / "best_eval.json").read_text())
    assert ja["episode"] == jb["episode"]
    assert ja["evaluation"]["momentum"] == jb["evaluation"]["momentum"]


# ------------------------------------------------------------------------------ old checkpoints
def test_a_checkpoint_without_kept_learners_resumes_and_selects_only_later_rows(
    tmp_path: Path,
) -> None:
    """Checkpoints of the older format kept no learner per evaluation: those rows cannot win.

    Except the last one when it is at the checkpoint's own episode: that is the saved learner.
    """
    out = tmp_path / "old"
    cfg = _short_config("run.eval_every=1")
    toy = lambda c: ToyEnv()  # noqa: E731
    with pytest.raises(KeyboardInterrupt):
        train.run_training(
            cfg, out, progress=False, evaluate=False, env_factory=toy, on_episode=_stop_after_third
        )
    path = out / "seed_0" / "checkpoint.npz"
    payload = load_checkpoint(path)
    assert len(payload["eval_learners"]) == 2
    del payload["eval_learners"]
    save_checkpoint(path, payload)
    train.run_training(cfg, out, resume=True, progress=False, evaluate=False, env_factory=toy)
    best = json.loads((out / "seed_0" / "best_eval.json").read_text())
    # the evaluation at the checkpoint's own episode (2) played the checkpointed learner
    assert best["evaluations_considered"] == 3 and best["episode"] in (2, 3, 4)
    ck = load_checkpoint(path)
    assert ck["eval_learners"][0] is None
    assert [d["episode"] for d in ck["eval_learners"][1:]] == [2, 3, 4]
    _assert_same_learner(ck["eval_learners"][1], payload["learner"])

    payload = load_checkpoint(path)
    payload["eval_learners"] = payload["eval_learners"][:3]
    save_checkpoint(path, payload)
    with pytest.raises(train.RunFailed) as ei:
        train.run_training(
            cfg,
            out,
            resume=True,
            resume_overrides=lambda c: c.replace(episodes=5),
            progress=False,
            evaluate=False,
            env_factory=toy,
        )
    (f,) = ei.value.failures
    assert f.kind == "checkpoint" and "3 kept learner states for 4 evaluations" in f.message
    assert CheckpointError.__name__ == f.error_type
