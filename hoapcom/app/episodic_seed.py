"""One seed of an episodic learner (PGPE, CMA-ES): generations of candidates, played in batches.

Each generation the learner proposes ``learner.population`` weight vectors; they are played,
together with the current mean (the deterministic policy), as one batch, in order, and the
candidates' returns are told to the learner. :func:`seed_generations` is that loop as a
generator: it yields each generation's batch and is sent its plays, so the driver
(:func:`hoapcom.app.jobs.run_episodic`) can keep the batches of all seeds in flight on one
rollout executor (:mod:`hoapcom.app.rollouts`) while every seed still sees its own plays in
order. Every generation ends with an atomic checkpoint, so a resume repeats at most the
generation that was interrupted and continues bit for bit. :func:`evaluate_seed` then plays
the final mean and the selections. The run folder gets the same files as an actor-critic
seed:

- ``seed_N/metrics.csv``: one row per candidate episode (the training episodes);
- ``seed_N/evals.csv``: one row per generation, the mean policy played before the update,
  its ``episode`` the number of training episodes that produced it;
- ``seed_N/checkpoint.npz``: learner state (with its generator), both tables, wall time;
- ``seed_N/final_eval.json``: the final mean played under the run's rules, and, if those
  differ from the paper's, under the paper's own rule too (``paper_rule``);
- with ``learner.restart_episodes`` (CMA-ES), the strategy restarts once, before the first
  generation past that many episodes, around the best standing play so far (a local search);
  the restart is part of the learner's checkpoint;
- ``seed_N/best.npz`` and ``best_eval.json``: the best standing play of the whole training,
  candidate or mean (:data:`hoapcom.app.selections.BEST_PLAY_SELECTION`), as a seed checkpoint
  whose policy weights are that play's; ``python -m hoapcom.evaluate --policy`` replays it.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Callable, Generator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hoapcom.app import robust
from hoapcom.app.checkpoints import (
    check_checkpoint,
    check_missing_checkpoint,
    read_init_source,
    read_seed_checkpoint,
    seed_payload,
    write_seed_checkpoint,
)
from hoapcom.app.config import RunConfig
from hoapcom.app.events import GenerationDone, Report, SeedStarted
from hoapcom.app.rollouts import Entry, InProcessExecutor, Play, RolloutExecutor
from hoapcom.app.run_folder import (
    EVAL_COLUMNS,
    METRICS_COLUMNS,
    RunFolder,
    checkpoint_path,
    csv_text,
    eval_row,
    finite_json,
    flock,
    fmt_cell,
    metrics_row,
    read_play_record,
    seed_dir,
    table_rows,
    write_json_atomic,
    write_text_atomic,
)
from hoapcom.app.selections import SeedRecord, selections_done, write_selections
from hoapcom.learn import CheckpointError, EpisodicLearner, make_episodic_learner

#: the paper's own rule for an episode: no stand after it, no heel-lift fall
PAPER_RULE = {"recovery_time": 0.0, "max_foot_tilt_deg": 0.0}


def paper_rule_config(config: RunConfig) -> RunConfig | None:
    """config with the paper's episode rule, or None if config already plays by it."""
    task = config.task
    if all(getattr(task, k) == v for k, v in PAPER_RULE.items()):
        return None
    return config.replace(task=task.replace(**PAPER_RULE))


def training_config(config: RunConfig) -> RunConfig:
    """The rules the candidates are played by: the run's, or, with a tilt constraint
    (``learner.tilt_constraint_deg > 0``), the run's without the heel rule, so that a candidate
    that tilts a sole past it plays on and its return and tilt stay informative."""
    if config.learner.tilt_constraint_deg > 0.0 and config.task.max_foot_tilt_deg != 0.0:
        return config.replace(task=config.task.replace(max_foot_tilt_deg=0.0))
    return config


def judged(config: RunConfig, play: Play) -> Play:
    """play as the run's heel rule judges it: played without that rule (a tilt-constrained
    run), a sole tilted past ``task.max_foot_tilt_deg`` marks it fallen (its momentum and
    return stay as played)."""
    limit = config.task.max_foot_tilt_deg
    tilt = play.outcome.get("foot_tilt_max_deg")
    played_by_the_rule = not config.learner.tilt_constraint_deg or not limit
    if played_by_the_rule or tilt is None or tilt <= limit:
        return play
    return dataclasses.replace(play, outcome={**play.outcome, "fell": True})


def _new_learner(config: RunConfig, seed: int) -> EpisodicLearner:
    theta0 = None
    if config.init_from:
        src = read_init_source(config, seed)
        theta0 = np.asarray(src.learner_state["theta"], dtype=float)
    return make_episodic_learner(config.learner, np.random.default_rng(seed), theta0)


@dataclass
class BestPlay:
    """The best standing play so far: its weights and its evals.csv-style row."""

    theta: np.ndarray
    row: list[Any]  # EVAL_COLUMNS; episode = the play's training-episode index
    what: str  # "candidate" or "mean"

    @property
    def momentum(self) -> float:
        return float(self.row[EVAL_COLUMNS.index("momentum")])

    def to_payload(self) -> dict[str, Any]:
        return {"theta": self.theta, "row": self.row, "what": self.what}

    @classmethod
    def from_payload(cls, d: Any) -> BestPlay | None:
        if d is None:
            return None
        return cls(np.asarray(d["theta"], dtype=float), list(d["row"]), str(d["what"]))


def _better(best: BestPlay | None, theta: np.ndarray, row: list[Any], what: str) -> BestPlay | None:
    """best, or the play (theta, row) if it stood and has a larger momentum (earliest on ties)."""
    m = row[EVAL_COLUMNS.index("momentum")]
    fell = row[EVAL_COLUMNS.index("fell")] or row[EVAL_COLUMNS.index("jumped")]
    if m is None or fell or not math.isfinite(float(m)):
        return best
    if best is not None and float(m) <= best.momentum:
        return best
    return BestPlay(np.array(theta, dtype=float), list(row), what)


def _load(
    out: Path, config: RunConfig, seed: int
) -> tuple[EpisodicLearner, list, list, float, BestPlay | None]:
    """(learner, metrics rows, eval rows, wall, best play) from the seed's checkpoint, or fresh."""
    path = checkpoint_path(out, seed)
    if not path.exists():
        check_missing_checkpoint(out, config, seed)
        return _new_learner(config, seed), [], [], 0.0, None
    ck = read_seed_checkpoint(path)
    check_checkpoint(ck, config, seed)
    learner = ck.learner()
    assert isinstance(learner, EpisodicLearner)
    try:
        rows = table_rows(ck.payload["metrics"], METRICS_COLUMNS)
        evals = table_rows(ck.payload["evals"], EVAL_COLUMNS)
        wall = float(ck.payload["train_wall_seconds"])
        best = BestPlay.from_payload(ck.payload.get("best_play"))
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(
            f"checkpoint {path} cannot be read ({exc!r}): delete {path.parent} to retrain seed "
            f"{seed}, or restore the file"
        ) from None
    if len(rows) != learner.episodes or len(evals) != learner.generation:
        raise CheckpointError(
            f"checkpoint {path} is inconsistent ({len(rows)} metrics rows and {len(evals)} "
            f"evaluations for {learner.generation} generations of {learner.population}): "
            f"delete {path.parent} to retrain seed {seed}"
        )
    return learner, rows, evals, wall, best


def _eval_row(seed: int, episode: int, play: Play) -> list[Any]:
    return eval_row(seed, episode, play.episode_return, play.outcome, play.wall_seconds)


def _append(path: Path, rows: list[list[Any]]) -> None:
    with path.open("a", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        for r in rows:
            w.writerow([fmt_cell(v) for v in r])


def final_eval_done(out: Path, config: RunConfig, seed: int, episode: int) -> bool:
    """Whether final_eval.json is there for this episode count and these settings."""
    path = RunFolder(out).seed(seed).final_eval_json
    d = read_play_record(path, episode, config.play_settings())
    return d is not None and (paper_rule_config(config) is None or "paper_rule" in d)


def seed_done(out: Path, config: RunConfig, seed: int, episode: int) -> bool:
    """Whether the final evaluation and every selection are written for this episode count."""
    return final_eval_done(out, config, seed, episode) and selections_done(
        out, config, seed, episode
    )


def _final_eval(
    out: Path,
    config: RunConfig,
    seed: int,
    learner: EpisodicLearner,
    executor: RolloutExecutor,
    env_factory: Callable[[RunConfig], Any] | None,
) -> None:
    """The final mean under the run's rules (on the executor) and under the paper's."""
    theta = np.array(learner.theta)
    play = executor.play([theta])[0]
    record: dict[str, Any] = {
        "seed": seed,
        "episode": learner.episodes,
        "outcome": play.outcome,
        "trajectory": play.trajectory,
        "state_x_range_m": list(config.state_x_range_m),
        **config.play_settings(),
    }
    paper = paper_rule_config(config)
    if paper is not None:
        ex = InProcessExecutor(paper, env_factory)
        try:
            p = ex.play([theta])[0]
        finally:
            ex.close()
        record["paper_rule"] = {
            "task_changes": dict(PAPER_RULE),
            "outcome": p.outcome,
            "trajectory": p.trajectory,
        }
    write_json_atomic(RunFolder(out).seed(seed).final_eval_json, finite_json(record))


#: a seed's training as a generator: yields a generation's weight vectors (the mean first,
#: then the candidates, each in every world of a robust generation), is sent their plays in the
#: same order
SeedSteps = Generator[list[Entry], list[Play], None]


def seed_generations(
    out: Path,
    config: RunConfig,
    seed: int,
    report: Report,
    *,
    workers: int = 1,
    on_generation: Callable[[int, int], None] | None = None,
) -> SeedSteps:
    """Train seed ``seed`` to ``config.generations`` generations, one batch per generation.

    Yields each generation's weight vectors, the current mean first and then the learner's
    candidates, and expects their :class:`Play` s sent back in that order; an error sent in
    (``throw``) ends the seed where its batch was asked for. ``report`` gets a
    :class:`~hoapcom.app.events.SeedStarted` and, per generation, a
    :class:`~hoapcom.app.events.GenerationDone`; ``on_generation(seed, generation)`` is called
    after each checkpoint (tests). The seed folder stays locked until the generator ends or is
    closed. A seed's ``train_wall_seconds`` grows by its plays' summed time over ``workers``:
    its share of the run's wall time, whatever the other seeds do meanwhile.
    """
    sdir = seed_dir(out, seed)
    sdir.mkdir(parents=True, exist_ok=True)
    with flock(sdir / ".lock", f"seed folder {sdir}", wait_s=60.0):
        learner, rows, evals, wall, best = _load(out, config, seed)
        own = RunFolder(out).seed(seed)
        log_path, eval_path, worlds_path = own.metrics_csv, own.evals_csv, own.worlds_csv
        write_text_atomic(log_path, csv_text(METRICS_COLUMNS, rows))
        write_text_atomic(eval_path, csv_text(EVAL_COLUMNS, evals))
        robust.keep_rows(worlds_path, learner.episodes)
        report(SeedStarted(seed, learner.episodes))
        restart_at = config.learner.restart_generation
        while learner.generation < config.generations:
            if (
                restart_at
                and learner.generation == restart_at
                and restart_at not in learner.restarts
            ):
                # the local phase: around the best standing play so far (else the mean)
                around = learner.theta if best is None else best.theta
                learner.restart(np.array(around), config.learner.restart_sigma_factor)
            candidates = learner.ask()
            e0 = learner.episodes
            mean_theta = np.array(learner.theta)
            draws = (
                robust.generation_worlds(config, seed, learner.generation)
                if robust.active(config, e0)
                else []
            )
            batch: list[Entry] = [mean_theta, *(robust.entries(candidates, draws) or candidates)]
            plays = yield batch
            if len(plays) != len(batch):  # pragma: no cover - a driver bug
                raise RuntimeError(f"seed {seed}: {len(plays)} plays for {len(batch)}")
            played = plays
            if draws:  # the candidates' scores over their worlds; the mean's nominal play
                scored, world_rows = robust.score(config, seed, e0, plays[1:], draws)
                robust.append_rows(worlds_path, world_rows)
                plays = [plays[0], *scored]  # type: ignore[list-item]
            returns = [p.episode_return for p in plays]
            if learner.constrained:
                limit = config.learner.tilt_constraint_deg
                g = [float(p.outcome["foot_tilt_max_deg"]) - limit for p in plays]
                learner.tell(returns[1:], g[1:], mean=(returns[0], g[0]))
            else:
                learner.tell(returns[1:])
            plays = [judged(config, p) for p in plays]
            mean, cand = plays[0], plays[1:]
            new_rows = [
                metrics_row(seed, e0 + i, p.episode_return, p.n_steps, p.outcome, p.wall_seconds)
                for i, p in enumerate(cand)
            ]
            new_eval = _eval_row(seed, e0, mean)
            best = _better(best, mean_theta, new_eval, "mean")
            for i, p in enumerate(cand if not draws else []):  # a robust score is not one play
                best = _better(best, candidates[i], _eval_row(seed, e0 + i, p), "candidate")
            rows += new_rows
            evals.append(new_eval)
            wall += sum(p.wall_seconds for p in played) / max(1, workers)
            payload = seed_payload(
                config,
                seed,
                learner.state_dict(),
                rows,
                evals,
                [],
                wall,
                best_play=None if best is None else best.to_payload(),
            )
            write_seed_checkpoint(checkpoint_path(out, seed), payload)
            _append(log_path, new_rows)
            _append(eval_path, [new_eval])
            falls = sum(bool(p.outcome.get("fell") or p.outcome.get("jumped")) for p in cand)
            report(
                GenerationDone(
                    seed=seed,
                    generation=learner.generation,
                    episodes=learner.episodes,
                    population=learner.population,
                    mean_outcome=mean.outcome,
                    falls=falls,
                )
            )
            if on_generation is not None:
                on_generation(seed, learner.generation)


def evaluate_seed(
    out: Path,
    config: RunConfig,
    seed: int,
    executor: RolloutExecutor,
    env_factory: Callable[[RunConfig], Any] | None = None,
) -> None:
    """The final evaluation and the selections of a trained seed (from its checkpoint), played
    on ``executor`` when it plays by the run's own rules, else in this process."""
    sdir = seed_dir(out, seed)
    with flock(sdir / ".lock", f"seed folder {sdir}", wait_s=60.0):
        learner, rows, evals, wall, best = _load(out, config, seed)
        # the reported plays follow the run's own rules (the candidates' may differ)
        same_rules = training_config(config) is config
        rules = executor if same_rules else InProcessExecutor(config, env_factory)
        try:
            _evaluate(out, config, seed, learner, rows, evals, wall, best, rules, env_factory)
        finally:
            if rules is not executor:
                rules.close()


def _evaluate(
    out: Path,
    config: RunConfig,
    seed: int,
    learner: EpisodicLearner,
    rows: list,
    evals: list,
    wall: float,
    best: BestPlay | None,
    executor: RolloutExecutor,
    env_factory: Callable[[RunConfig], Any] | None,
) -> None:
    """The final mean's evaluation and the selections, played on ``executor``."""
    if not final_eval_done(out, config, seed, learner.episodes):
        _final_eval(out, config, seed, learner, executor, env_factory)

    def play_deterministic(policy: Any) -> tuple[dict[str, Any], dict[str, list[Any]]]:
        p = executor.play([np.asarray(policy.theta)])[0]
        return p.outcome, p.trajectory

    rec = SeedRecord(
        out,
        config,
        seed,
        learner.state_dict(),
        rows,
        evals,
        wall,
        play_deterministic,
        best_play=None if best is None else best.to_payload(),
    )
    write_selections(rec)
