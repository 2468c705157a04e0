"""One seed of an episodic learner (PGPE, CMA-ES): generations of candidates, played in batches.

Each generation the learner proposes ``learner.population`` weight vectors; they are played,
together with the current mean (the deterministic policy), as one batch, in order, and the
candidates' returns are told to the learner: :class:`EpisodicStrategy` is that generation as
a step of the one seed loop (:mod:`hoapcom.app.seed_loop`), and :func:`seed_generations` runs
it. The loop is a generator: it yields each generation's batch and is sent its plays, so the
driver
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
  candidate or mean, kept by the loop's callback :class:`hoapcom.app.best_play.BestPlayRecord`
  and written by :data:`hoapcom.app.selections.BEST_PLAY_SELECTION` as a seed checkpoint
  whose policy weights are that play's; ``python -m hoapcom.evaluate --policy`` replays it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Generator
from pathlib import Path
from typing import Any

import numpy as np

from hoapcom.app import robust
from hoapcom.app.best_play import BestPlayRecord
from hoapcom.app.checkpoints import SeedState, load_seed_state, read_init_source
from hoapcom.app.config import RunConfig
from hoapcom.app.events import GenerationDone, Report
from hoapcom.app.rollouts import Entry, InProcessExecutor, Play, RolloutExecutor
from hoapcom.app.run_folder import RunFolder, eval_row, metrics_row
from hoapcom.app.seed_loop import (
    Batches,
    PlayedPolicy,
    SeedCallback,
    Step,
    finish_seed,
    run_seed,
    seed_folder,
)
from hoapcom.app.seed_loop import seed_done as loop_seed_done
from hoapcom.learn import CheckpointError, EpisodicLearner, make_episodic_learner
from hoapcom.sim.config import TaskConfig

#: the paper's own rule for an episode: no stand after it, no heel-lift fall, none of the
#: training-only rules (the ZMP rule)
PAPER_RULE = {"recovery_time": 0.0, "max_foot_tilt_deg": 0.0, **TaskConfig.TRAINING_ONLY}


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


def _eval_row(seed: int, episode: int, play: Play) -> list[Any]:
    return eval_row(seed, episode, play.episode_return, play.outcome, play.wall_seconds)


def _load(out: Path, config: RunConfig, seed: int) -> SeedState:
    """The seed's state from its checkpoint (the best play in its payload)."""
    return load_seed_state(out, config, seed, EpisodicStrategy(out, config, seed), EpisodicLearner)


def seed_done(out: Path, config: RunConfig, seed: int, episode: int) -> bool:
    """Whether the final evaluation and every selection are written for this episode count."""
    return loop_seed_done(
        out, config, seed, episode, paper_rule=paper_rule_config(config) is not None
    )


class EpisodicStrategy:
    """An episodic learner's part of the seed loop (:class:`hoapcom.app.seed_loop.SeedStrategy`):
    a step is one generation, the mean and the candidates played as one batch; the checkpoint
    is written after every generation."""

    def __init__(self, out: Path, config: RunConfig, seed: int, workers: int = 1) -> None:
        self.out, self.config, self.seed, self.workers = out, config, seed, workers
        self.best = BestPlayRecord()

    def new_learner(self, config: RunConfig, seed: int) -> EpisodicLearner:
        return _new_learner(config, seed)

    def restore(self, path: Path, state: SeedState) -> None:
        learner = state.learner
        self.best = BestPlayRecord.from_checkpoint(state.payload)
        if len(state.rows) != learner.episodes or len(state.evals) != learner.generation:
            raise CheckpointError(
                f"checkpoint {path} is inconsistent ({len(state.rows)} metrics rows and "
                f"{len(state.evals)} evaluations for {learner.generation} generations of "
                f"{learner.population}): delete {path.parent} to retrain seed {self.seed}"
            )

    def done(self, state: SeedState) -> bool:
        return bool(state.learner.generation >= self.config.generations)

    def checkpoint_due(self, state: SeedState, step: Step) -> bool:
        return True

    def step(self, state: SeedState) -> Generator[list[Entry], list[Play], Step]:
        config, seed, learner = self.config, self.seed, state.learner
        restart_at = config.learner.restart_generation
        if restart_at and learner.generation == restart_at and restart_at not in learner.restarts:
            # the local phase: around the best standing play so far (else the mean)
            best = self.best.best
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
            robust.append_rows(RunFolder(self.out).seed(seed).worlds_csv, world_rows)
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
        new_eval = _eval_row(seed, e0, mean)
        known = [PlayedPolicy(mean_theta, new_eval, "mean")]
        if not draws:  # a robust score is not one play
            known += [
                PlayedPolicy(candidates[i], _eval_row(seed, e0 + i, p), "candidate")
                for i, p in enumerate(cand)
            ]
        falls = sum(bool(p.outcome.get("fell") or p.outcome.get("jumped")) for p in cand)
        return Step(
            rows=[
                metrics_row(seed, e0 + i, p.episode_return, p.n_steps, p.outcome, p.wall_seconds)
                for i, p in enumerate(cand)
            ],
            evals=[new_eval],
            wall=sum(p.wall_seconds for p in played) / max(1, self.workers),
            events=[
                GenerationDone(
                    seed=seed,
                    generation=learner.generation,
                    episodes=learner.episodes,
                    population=learner.population,
                    mean_outcome=mean.outcome,
                    falls=falls,
                )
            ],
            index=learner.generation,
            plays=known,
        )


def seed_generations(
    out: Path,
    config: RunConfig,
    seed: int,
    report: Report,
    *,
    workers: int = 1,
    on_generation: Callable[[int, int], None] | None = None,
) -> Batches:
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
    strategy = EpisodicStrategy(out, config, seed, workers)
    worlds = RunFolder(out).seed(seed).worlds_csv

    def callbacks(state: SeedState) -> list[SeedCallback]:
        robust.keep_rows(worlds, state.learner.episodes)
        return [strategy.best]

    return run_seed(
        out,
        config,
        seed,
        strategy,
        report,
        learner_type=EpisodicLearner,
        callbacks=callbacks,
        on_step=on_generation,
    )


def evaluate_seed(
    out: Path,
    config: RunConfig,
    seed: int,
    executor: RolloutExecutor,
    env_factory: Callable[[RunConfig], Any] | None = None,
) -> None:
    """The final evaluation and the selections of a trained seed (from its checkpoint), played
    on ``executor`` when it plays by the run's own rules, else in this process."""
    paper = paper_rule_config(config)
    # the reported plays follow the run's own rules (the candidates' may differ)
    same_rules = training_config(config) is config
    with seed_folder(out, seed):
        st = _load(out, config, seed)
        rules = executor if same_rules else InProcessExecutor(config, env_factory)
        # the paper's rule: played in this process (the env is built at its first play)
        paper_rules = None if paper is None else InProcessExecutor(paper, env_factory)

        def play_deterministic(policy: Any) -> tuple[dict[str, Any], dict[str, list[Any]]]:
            p = rules.play([np.asarray(policy.theta)])[0]
            return p.outcome, p.trajectory

        def play_paper_rule(policy: Any) -> dict[str, Any]:
            assert paper_rules is not None
            p = paper_rules.play([np.asarray(policy.theta)])[0]
            return {
                "task_changes": dict(PAPER_RULE),
                "outcome": p.outcome,
                "trajectory": p.trajectory,
            }

        try:
            finish_seed(
                out,
                config,
                seed,
                st,
                play_deterministic,
                final_policy=st.learner,
                paper_rule=None if paper_rules is None else play_paper_rule,
                best_play=BestPlayRecord.from_checkpoint(st.payload).state(),
            )
        finally:
            if rules is not executor:
                rules.close()
            if paper_rules is not None:
                paper_rules.close()
