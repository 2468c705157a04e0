"""hoapcom.summary on the committed default run (CMA-ES from zero, 5 seeds): it rebuilds the
committed summary.json from the run's files, and its shares and milestones match an independent
count over metrics.csv and evals.csv."""

from __future__ import annotations

import csv
import json

import pytest

from hoapcom.app.config import RunConfig
from hoapcom.app.summary import build_summary

from ..conftest import REPO

RUN = REPO / "docs" / "results" / "repro"
WALL_KEYS = {"machine"}  # the machine that rebuilds it


@pytest.fixture(scope="module")
def rebuilt() -> dict:
    config = RunConfig.from_dict(json.loads((RUN / "config.json").read_text()))
    return build_summary(RUN, config)


def _rows(path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_the_committed_summary_is_rebuilt(rebuilt: dict) -> None:
    committed = json.loads((RUN / "summary.json").read_text())
    assert set(rebuilt) == set(committed)
    for key, value in committed.items():
        if key not in WALL_KEYS:
            assert rebuilt[key] == value, key
    assert rebuilt["learner"] == "cmaes"


def test_the_shares_are_the_rows_counted(rebuilt: dict) -> None:
    rows = _rows(RUN / "metrics.csv")
    config = json.loads((RUN / "config.json").read_text())
    population = config["learner"]["population"]
    whole = -(-rebuilt["episodes"] // population) * population  # whole generations: 63 x 16
    assert len(rows) == rebuilt["training_episodes_total"] == len(config["run"]["seeds"]) * whole
    falls = sum(r["fell"] == "1" or r["jumped"] == "1" for r in rows)
    assert rebuilt["fall_or_jump_share"] == pytest.approx(falls / len(rows))
    assert 0.0 < rebuilt["fall_or_jump_share"] < 1.0


def test_the_milestones_are_the_first_standing_plays_at_that_ratio(rebuilt: dict) -> None:
    base = rebuilt["baseline_momentum"]
    for seed, at in rebuilt["episodes_to_ratio"]["2.0"].items():
        plays = [
            r
            for r in _rows(RUN / f"seed_{seed}" / "evals.csv")
            if r["fell"] == "0" and r["jumped"] == "0" and float(r["momentum"]) >= 2.0 * base
        ]
        first = int(plays[0]["episode"]) if plays else None
        assert at == first, seed


def test_the_printed_summary_fills_every_number(rebuilt: dict, capsys) -> None:
    from hoapcom.app.summary import print_summary

    print_summary(rebuilt, RUN)
    text = capsys.readouterr().out
    assert "{" not in text and "}" not in text  # no unformatted field
    assert (
        f"{rebuilt['learned_momentum_mean']:.4f} +- {rebuilt['learned_momentum_std']:.4f}" in text
    )
    assert f"ratio {rebuilt['best_evaluated_policy']['ratio']:.2f}" in text
    # a run trained under the ZMP rule says so in its rule line; one without it does not
    assert "ZMP within" not in text
    rule = dict(rebuilt["final_policy_rule"], min_zmp_margin=0.005)
    print_summary(dict(rebuilt, final_policy_rule=rule), RUN)
    assert "heel lift > 2 deg is a fall, ZMP within 5 mm of the edge is a fall;" in (
        capsys.readouterr().out
    )


def test_another_tasks_summary_and_figures_go_without_the_papers_numbers(
    rebuilt: dict, capsys, tmp_path, monkeypatch
) -> None:
    import json
    import shutil

    from hoapcom.app import figures
    from hoapcom.app.summary import print_summary

    print_summary(rebuilt, RUN)
    assert "(paper 0.037)" in capsys.readouterr().out
    # every line that can carry a paper's number: the actor-critic's converge line too
    print_summary(dict(rebuilt, learner="actor_critic", paper=None), RUN)
    text = capsys.readouterr().out
    assert "episodes to converge" in text
    assert "paper 0." not in text and "(paper" not in text
    assert f"ratio                    {rebuilt['ratio']:.2f}\n" in text
    # the run's figures draw the paper's momenta for the punch only
    drawn = []

    def record(*args, paper=figures.PAPER_MOMENTA, score=None, **kwargs):
        drawn.append((paper, score))
        return tmp_path / "x.png"

    monkeypatch.setattr(figures, "plot_policy_curve", record)
    monkeypatch.setattr(figures, "plot_policy_map", lambda *a, **k: tmp_path / "m.png")
    monkeypatch.setattr(figures, "_both", lambda png: [png])
    for kind in ("punch", "bag"):
        run = tmp_path / kind
        shutil.copytree(RUN, run)
        config = json.loads((run / "config.json").read_text())
        config.setdefault("task", {})["kind"] = kind
        (run / "config.json").write_text(json.dumps(config))
        figures.make_run_figures(run)
    # and label the score as the task's
    assert drawn == [(figures.PAPER_MOMENTA, "ball momentum"), (None, "bag swing momentum")]


def test_another_tasks_committed_summary_is_rebuilt_without_the_papers_numbers(
    rebuilt: dict,
) -> None:
    from hoapcom.app.task_reference import task_kind

    bag = REPO / "docs" / "results" / "bag"
    config = json.loads((bag / "config.json").read_text())
    assert task_kind(config) == "bag" and task_kind({}) == "punch"
    again = build_summary(bag, RunConfig.from_dict(config))
    committed = json.loads((bag / "summary.json").read_text())
    assert set(again) == set(committed)
    for key, value in committed.items():
        if key not in WALL_KEYS:
            assert again[key] == value, key
    assert again["paper"] is None and rebuilt["paper"]["ratio"] == 2.3
