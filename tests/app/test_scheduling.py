"""The seeds of an episodic run share one pool of plays: all seeds' generations in flight at
once give the bits of the seeds in turn, with one or two workers; the executors' batches
(submit / next_batch) come back whole and in their own order."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hoapcom.learn import load_checkpoint

from hoapcom.app import train
from hoapcom.app.config import RunConfig
from hoapcom.app.rollouts import InProcessExecutor, ProcessExecutor
from hoapcom.app.sources import load_run_config

from .test_train import ToyEnv

SEEDS = (0, 1, 2)
GENS = 3
POP = 4


def toy_env(config: RunConfig) -> ToyEnv:
    """A picklable env factory (spawned workers import it by name)."""
    return ToyEnv()


def _config() -> RunConfig:
    return load_run_config(
        None,
        [
            "learner.kind='cmaes'",
            f"learner.population={POP}",
            f"run.episodes={POP * GENS}",
            f"run.seeds={list(SEEDS)}",
            "run.snapshot_times=[]",
        ],
    )


def _learner_bits(out: Path) -> dict[int, bytes]:
    bits = {}
    for s in SEEDS:
        st = load_checkpoint(out / f"seed_{s}" / "checkpoint.npz")["learner"]
        assert st["generation"] == GENS
        bits[s] = st["theta"].tobytes() + st["state"]["returns"].tobytes()
    return bits


def _metrics(out: Path, seed: int) -> list[str]:
    return (out / f"seed_{seed}" / "metrics.csv").read_text().splitlines()


def _no_wall(lines: list[str]) -> list[str]:
    return [ln.rsplit(",", 1)[0] for ln in lines]  # the last column is the wall time


@pytest.fixture(scope="module")
def in_turn(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("in_turn")
    _run(out, workers=1, at_once=1)
    return out


def _run(out: Path, workers: int, at_once: int | None, **kw: object) -> None:
    train.run_training(
        _config(),
        out,
        workers=workers,
        progress=False,
        figures=False,
        env_factory=toy_env,
        seeds_at_once=at_once,
        **kw,  # type: ignore[arg-type]
    )


@pytest.mark.parametrize("workers", [1, 2])
def test_seeds_in_flight_together_give_the_bits_of_the_seeds_in_turn(
    in_turn: Path, tmp_path: Path, workers: int
) -> None:
    out = tmp_path / "together"
    _run(out, workers=workers, at_once=None)
    assert _learner_bits(out) == _learner_bits(in_turn)
    for s in SEEDS:
        assert _no_wall(_metrics(out, s)) == _no_wall(_metrics(in_turn, s))
        for name in ("final_eval.json", "best_eval.json"):
            assert (out / f"seed_{s}" / name).is_file()


def test_the_seeds_interleave(tmp_path: Path) -> None:
    """With every seed in flight, each seed's generation 1 is played before any seed's 2."""
    order: list[tuple[int, int]] = []
    _run(tmp_path / "r", 1, None, on_episode=lambda s, g: order.append((s, g)))
    assert [g for _, g in order] == sorted(g for _, g in order)
    assert order[: len(SEEDS)] == [(s, 1) for s in SEEDS]
    in_turn: list[tuple[int, int]] = []
    _run(tmp_path / "t", 1, 1, on_episode=lambda s, g: in_turn.append((s, g)))
    assert in_turn == [(s, g) for s in SEEDS for g in range(1, GENS + 1)]


@pytest.mark.parametrize("kind", ["in_process", "processes"])
def test_batches_in_flight_come_back_whole_and_in_order(kind: str) -> None:
    config = _config()
    ex = (
        InProcessExecutor(config, toy_env)
        if kind == "in_process"
        else ProcessExecutor(config, 2, toy_env)
    )
    rng = np.random.default_rng(0)
    batches = [[rng.normal(0, 0.1, 100) for _ in range(n)] for n in (3, 1, 5, 2)]
    try:
        solo = [ex.play(b) for b in batches]  # one at a time
        tickets = [ex.submit(b) for b in batches]
        got: dict[int, list] = {}
        while len(got) < len(tickets):
            t, plays = ex.next_batch()
            assert not isinstance(plays, BaseException)
            got[t] = plays
        for t, want in zip(tickets, solo, strict=True):
            assert [p.outcome for p in got[t]] == [p.outcome for p in want]  # ToyEnv: no wall
            assert [p.trajectory for p in got[t]] == [p.trajectory for p in want]
        # play() of one batch while others are in flight leaves theirs queued
        first = ex.submit(batches[0])
        assert [p.outcome for p in ex.play(batches[2])] == [p.outcome for p in solo[2]]
        t, plays = ex.next_batch()
        assert t == first and [p.outcome for p in plays] == [p.outcome for p in solo[0]]
        with pytest.raises(RuntimeError, match="no batch in flight"):
            ex.next_batch()
    finally:
        ex.close()


@pytest.mark.parametrize(
    ("change", "named"),
    [("learner.t_support=2.0", "learner.t_support"), ("world.merge_fixed_links=true", "world")],
)
def test_a_resume_with_another_basis_support_or_world_is_refused(
    tmp_path: Path, change: str, named: str
) -> None:
    from hoapcom.app.config import RunConfigError

    out = tmp_path / "r"
    train.run_training(
        _config().replace(seeds=(0,)), out, progress=False, figures=False, env_factory=toy_env
    )

    def changed(c: RunConfig) -> RunConfig:
        key, value = change.split("=")
        section, field = key.split(".")
        extra = {"normalized": False} if field == "t_support" else {}
        part = getattr(c, section).replace(**{field: json.loads(value)}, **extra)
        return c.replace(**{section: part})

    with pytest.raises(RunConfigError, match=named):
        train.run_training(
            _config(),
            out,
            resume=True,
            resume_overrides=changed,
            progress=False,
            env_factory=toy_env,
        )


def test_a_run_folder_written_before_the_support_setting_resumes_bit_for_bit(
    tmp_path: Path,
) -> None:
    """config.json of an earlier run has no learner.t_support: it reads as 0 (no support),
    the physics and the learner of then, and the run continues to the bits of one sitting."""
    config = _config().replace(seeds=(0,))
    whole = tmp_path / "whole"
    train.run_training(config, whole, progress=False, figures=False, env_factory=toy_env)
    part = tmp_path / "part"
    train.run_training(
        config.replace(episodes=POP), part, progress=False, figures=False, env_factory=toy_env
    )
    cfg_path = part / "config.json"
    d = json.loads(cfg_path.read_text())
    del d["learner"]["t_support"]
    cfg_path.write_text(json.dumps(d))
    train.run_training(
        config,
        part,
        resume=True,
        resume_overrides=lambda c: c.replace(episodes=POP * GENS),
        progress=False,
        figures=False,
        env_factory=toy_env,
    )
    a = load_checkpoint(whole / "seed_0" / "checkpoint.npz")["learner"]
    b = load_checkpoint(part / "seed_0" / "checkpoint.npz")["learner"]
    assert a["theta"].tobytes() == b["theta"].tobytes()
    assert a["state"]["returns"].tobytes() == b["state"]["returns"].tobytes()
