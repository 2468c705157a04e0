"""hoapcom.summary on a committed run folder: it rebuilds the committed summary.json, and the
falls after the last learning step (the stand) are counted from the rows' step counts."""

from __future__ import annotations

import csv
import json

import pytest

from hoapcom.app.config import RunConfig
from hoapcom.app.summary import build_summary

from ..conftest import REPO

# session 10's control: the demonstration learnt with the 1 s stand counted; 131 of its 400
# training episodes fell, all but one of them after the 80th (last) learning step
RUN = REPO / "docs" / "results" / "ftfit_stand"
NEW_KEYS = {  # added after the folder was written (session 11)
    "best_evaluated_policy",
    "fall_or_jump_after_last_step_share",
    "fall_or_jump_after_last_step_share_definition",
    "tail_averaged_policy",  # session 12
    # with the episodic learners
    "learner",
    "evaluation_episodes",
    "training_episodes_per_minute",
    "episodes_to_ratio",
    "episodes_to_ratio_definition",
    "final_policy_foot_tilt_max_deg",
    "final_policy_rule",
    "final_policy_paper_rule",
}


@pytest.fixture(scope="module")
def rebuilt() -> dict:
    config = RunConfig.from_dict(json.loads((RUN / "config.json").read_text()))
    return build_summary(RUN, config)


def test_the_committed_summary_is_rebuilt(rebuilt: dict) -> None:
    committed = json.loads((RUN / "summary.json").read_text())
    assert set(rebuilt) - set(committed) == NEW_KEYS
    for key, value in committed.items():
        if key != "machine":  # the machine that rebuilds it
            assert rebuilt[key] == value, key
    assert rebuilt["learner"] == "actor_critic"
    # no periodic evaluations in this run: only the final one (at 200 episodes) can count
    for seed in ("0", "1"):
        final = json.loads((RUN / f"seed_{seed}" / "final_eval.json").read_text())["outcome"]
        at_2x = final["momentum"] >= 2.0 * rebuilt["baseline_momentum"] and not final["fell"]
        assert rebuilt["episodes_to_ratio"]["2.0"][seed] == (200 if at_2x else None)


def test_falls_after_the_last_learning_step(rebuilt: dict) -> None:
    with (RUN / "metrics.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    falls = [r for r in rows if r["fell"] == "1" or r["jumped"] == "1"]
    late = [r for r in falls if r["n_steps"] == "80"]  # (4.5 s - 0.5 s) / 50 ms
    assert (len(rows), len(falls), len(late)) == (400, 131, 130)
    assert rebuilt["fall_or_jump_after_last_step_share"] == 130 / 400
    assert rebuilt["fall_or_jump_share"] == 131 / 400
    # no evaluation kept its learner in session 10: no best policy, and no mean over none
    best = rebuilt["best_evaluated_policy"]
    assert best["per_seed"] == {"0": None, "1": None} and best["momentum_mean"] is None
    avg = rebuilt["tail_averaged_policy"]  # nor a tail-averaged one
    assert avg["seeds_without_averaged_policy"] == [0, 1] and avg["ratio"] is None


def test_the_printed_summary_fills_every_number(rebuilt: dict, capsys) -> None:
    from hoapcom.app.summary import print_summary

    print_summary(rebuilt, RUN)
    text = capsys.readouterr().out
    assert "{" not in text and "}" not in text  # no unformatted field
    assert (
        f"{rebuilt['learned_momentum_mean']:.4f} +- {rebuilt['learned_momentum_std']:.4f}" in text
    )
    assert "(32.5% after the last learning step);  final policies: 0 falls, 0 jumps" in text
    assert "best standing evaluation n/a" in text and "none for seeds [0, 1]" in text
