"""The one seed loop (hoapcom.app.seed_loop) and its best-play callback, driven with synthetic
plays: no simulation, so every number the loop keeps can be checked against its source."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hoapcom.learn import CheckpointError, EpisodicLearner, load_checkpoint

from hoapcom.app.best_play import BestPlayRecord
from hoapcom.app.checkpoints import SeedState, load_seed_state, read_seed_checkpoint
from hoapcom.app.config import RunConfig
from hoapcom.app.episodic_seed import seed_generations
from hoapcom.app.events import GenerationDone, ProgressEvent, SeedStarted
from hoapcom.app.rollouts import Play
from hoapcom.app.run_folder import EVAL_COLUMNS, read_metrics
from hoapcom.app.seed_loop import PlayedPolicy, Step, consume
from hoapcom.app.sources import load_run_config

POP, GENS = 4, 3


def _config(*extra: str) -> RunConfig:
    return load_run_config(
        None,
        [
            "learner.kind='cmaes'",
            f"learner.population={POP}",
            f"run.episodes={POP * GENS}",
            "run.seeds=[0]",
            *extra,
        ],
    )


def _play(theta: np.ndarray) -> Play:
    """A made-up play of theta: momentum from the weights, a fall when their sum is negative."""
    m = float(abs(np.sin(theta).sum())) + 0.01
    fell = float(theta.sum()) < 0.0
    outcome = {
        "momentum": m,
        "fell": fell,
        "jumped": False,
        "hit": True,
        "zmp_margin_min": 0.01,
        "foot_tilt_max_deg": 0.5,
        "foot_slip_max_m": 0.0,
    }
    return Play(outcome, {"t": [0.0, 0.05], "reward": [m, -5.0 if fell else 0.0]}, 0.1)


def _drive(out: Path, config: RunConfig, events: list[ProgressEvent], stop_after: int | None):
    """Run seed 0 sending synthetic plays; every play offered as (theta, play)."""
    seen: list[tuple[np.ndarray, Play, int]] = []
    steps = seed_generations(out, config, 0, events.append)
    batch = next(steps, None)
    gens = 0
    try:
        while batch is not None:
            plays = [_play(np.asarray(th)) for th in batch]
            seen += [(np.asarray(th), p, gens) for th, p in zip(batch, plays, strict=True)]
            gens += 1
            try:
                batch = steps.send(plays)
            except StopIteration:
                batch = None
            if stop_after is not None and gens == stop_after:
                break
    finally:
        steps.close()
    return seen


def _best_by_hand(seen: list[tuple[np.ndarray, Play, int]]) -> tuple[np.ndarray, float]:
    """The largest standing momentum, the earliest on ties, in the order the loop offers them."""
    best: tuple[np.ndarray, float] | None = None
    for theta, play, _ in seen:
        m = play.outcome["momentum"]
        if play.outcome["fell"] or not math.isfinite(m):
            continue
        if best is None or m > best[1]:
            best = (theta, m)
    assert best is not None
    return best


def test_the_loop_checkpoints_tables_and_the_best_play_of_every_generation(tmp_path: Path) -> None:
    config, out = _config(), tmp_path / "run"
    events: list[ProgressEvent] = []
    seen = _drive(out, config, events, None)
    assert len(seen) == GENS * (1 + POP)
    assert isinstance(events[0], SeedStarted) and events[0].episodes_done == 0
    gens = [e for e in events if isinstance(e, GenerationDone)]
    assert [e.generation for e in gens] == [1, 2, 3]
    assert [e.episodes for e in gens] == [POP, 2 * POP, 3 * POP]
    # the falls counted per generation are the candidates' (the mean's play is not one)
    for g, e in enumerate(gens):
        cands = seen[g * (1 + POP) + 1 : (g + 1) * (1 + POP)]
        assert e.falls == sum(bool(p.outcome["fell"]) for _, p, _ in cands)
    ck = read_seed_checkpoint(out / "seed_0" / "checkpoint.npz")
    theta, m = _best_by_hand(seen)
    assert ck.payload["best_play"]["theta"].tobytes() == theta.tobytes()
    assert ck.payload["best_play"]["row"][EVAL_COLUMNS.index("momentum")] == m
    # the live tables are the checkpoint's: every candidate once, every mean once
    metrics = read_metrics(out / "seed_0" / "metrics.csv")
    assert [r["episode"] for r in metrics] == list(range(GENS * POP))
    assert [r["momentum"] for r in metrics] == pytest.approx(
        [p.outcome["momentum"] for i, (_, p, _) in enumerate(seen) if i % (1 + POP)]
    )
    evals = read_metrics(out / "seed_0" / "evals.csv")
    assert [r["episode"] for r in evals] == [0, POP, 2 * POP]
    assert len(ck.payload["metrics"]["rows"]) == GENS * POP


def test_a_resumed_seed_keeps_its_best_play_and_continues_bit_for_bit(tmp_path: Path) -> None:
    config = _config()
    _drive(tmp_path / "whole", config, [], None)
    first = _drive(tmp_path / "cut", config, [], stop_after=2)
    events: list[ProgressEvent] = []
    rest = _drive(tmp_path / "cut", config, events, None)
    assert isinstance(events[0], SeedStarted) and events[0].episodes_done == 2 * POP
    assert len(first) == 2 * (1 + POP) and len(rest) == 1 + POP
    a = load_checkpoint(tmp_path / "whole" / "seed_0" / "checkpoint.npz")
    b = load_checkpoint(tmp_path / "cut" / "seed_0" / "checkpoint.npz")
    assert a["learner"]["theta"].tobytes() == b["learner"]["theta"].tobytes()
    assert a["best_play"]["theta"].tobytes() == b["best_play"]["theta"].tobytes()
    assert a["best_play"]["row"] == b["best_play"]["row"]
    assert a["metrics"] == b["metrics"] and a["evals"]["rows"] == b["evals"]["rows"]


def _row(momentum: float | None, fell: int = 0, jumped: int = 0) -> list[Any]:
    cells = {"momentum": momentum, "fell": fell, "jumped": jumped}
    return [cells.get(c) for c in EVAL_COLUMNS]


def test_the_best_play_record_keeps_the_first_largest_standing_momentum() -> None:
    rec = BestPlayRecord()
    assert rec.state() is None
    offers = [
        PlayedPolicy(np.array([0.0]), _row(0.05), "mean"),
        PlayedPolicy(np.array([1.0]), _row(0.09, fell=1), "candidate"),  # fell: not kept
        PlayedPolicy(np.array([2.0]), _row(0.08, jumped=1), "candidate"),  # jumped
        PlayedPolicy(np.array([3.0]), _row(None), "candidate"),  # not measured
        PlayedPolicy(np.array([4.0]), _row(float("nan")), "candidate"),
        PlayedPolicy(np.array([5.0]), _row(0.07), "candidate"),  # the best
        PlayedPolicy(np.array([6.0]), _row(0.07), "mean"),  # a tie: the earlier stays
    ]
    step = Step(rows=[], evals=[], wall=0.0, events=[], index=1, plays=offers)
    rec.on_step(step)
    state = rec.state()
    assert state is not None and state["theta"].tolist() == [5.0] and state["what"] == "candidate"
    again = BestPlayRecord.from_checkpoint({"best_play": state})
    assert again.best is not None and again.best.momentum == 0.07
    assert BestPlayRecord.from_checkpoint({}).best is None


def test_a_checkpoint_of_another_learner_kind_is_refused_with_the_fix(tmp_path: Path) -> None:
    config = _config()
    _drive(tmp_path / "run", config, [], stop_after=1)

    class NotThisKind:
        pass

    class Strategy:
        def new_learner(self, config: RunConfig, seed: int) -> Any:
            raise AssertionError("a checkpoint is there")

        def restore(self, path: Path, state: SeedState) -> None:
            raise AssertionError("refused before")

    with pytest.raises(CheckpointError, match="holds a .*, not a NotThisKind: delete"):
        load_seed_state(tmp_path / "run", config, 0, Strategy(), NotThisKind)  # type: ignore[arg-type]
    st = load_seed_state(
        tmp_path / "run",
        config,
        0,
        type("Keep", (), {"restore": lambda self, p, s: None})(),  # type: ignore[arg-type]
        EpisodicLearner,
    )
    assert st.episodes == POP and len(st.rows) == POP and len(st.evals) == 1


def test_consume_refuses_a_seed_that_asks_for_plays(tmp_path: Path) -> None:
    steps = seed_generations(tmp_path / "run", _config(), 0, lambda e: None)
    with pytest.raises(RuntimeError, match="in-process seed asked for a batch of 5 plays"):
        consume(steps)
