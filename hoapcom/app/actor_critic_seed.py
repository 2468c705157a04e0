"""One seed of the paper's actor-critic: episodes, checkpoints, evaluations.

:class:`ActorCriticStrategy` is the actor-critic's part of the one seed loop
(:mod:`hoapcom.app.seed_loop`): a step is one episode, played in this process by the one
episode loop (:func:`hoapcom.app.rollouts.play`), the learner updating online through
:class:`hoapcom.app.adapters.ExploringPolicy`; every ``run.eval_every`` episodes the step also
plays the deterministic policy, and the checkpoint is written every ``run.checkpoint_every``
episodes and at the last. :func:`train_actor_critic_seed` trains a seed that way, evaluates
the final policy into ``seed_N/final_eval.json`` and hands the seed to the run's selections
(:mod:`hoapcom.app.selections`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Generator
from pathlib import Path
from typing import Any

import numpy as np

from hoapcom.app.adapters import ExploringPolicy, LearnedPolicy, make_scaler
from hoapcom.app.checkpoints import SeedState, read_init_source
from hoapcom.app.config import RunConfig
from hoapcom.app.events import Report
from hoapcom.app.in_process_seed import episode_done, train_in_process
from hoapcom.app.rollouts import Entry, Play, play
from hoapcom.app.run_folder import EVAL_COLUMNS, eval_row, finite_json, metrics_row
from hoapcom.app.seed_loop import Step
from hoapcom.app.seed_loop import seed_done as loop_seed_done
from hoapcom.learn import ActorCritic, CheckpointError, DivergenceError

PlayedEpisode = tuple[dict[str, Any], dict[str, list[Any]]]


def new_actor_critic(config: RunConfig, seed: int) -> ActorCritic:
    """A fresh learner for the seed: its generator from the seed, weights from run.init_from."""
    learner = ActorCritic(config.learner, np.random.default_rng(seed))
    if config.init_from:
        src = read_init_source(config, seed)
        learner.warm_start(src.learner_state["theta"], src.learner_state["w"])
    return learner


class ActorCriticStrategy:
    """The actor-critic's part of the seed loop
    (:class:`hoapcom.app.seed_loop.SeedStrategy`): a step is one episode, played here."""

    def __init__(self, config: RunConfig, seed: int, make_env: Callable[[RunConfig], Any]):
        self.config, self.seed, self.make_env = config, seed, make_env
        self.env: Any = None  # built at the first play
        self.scaler = make_scaler(config)
        self.steps = 0  # episodes trained by this strategy

    def new_learner(self, config: RunConfig, seed: int) -> ActorCritic:
        return new_actor_critic(config, seed)

    def restore(self, path: Path, state: SeedState) -> None:
        learner, evals, episode = state.learner, state.evals, state.episodes
        # checkpoints written before 2026-12-14 kept no learner states for their evaluations,
        # except that an evaluation at the checkpoint's own episode played this very learner
        kept = state.payload.get("eval_learners")
        if kept is None:
            kept = [None] * len(evals)
            if evals and evals[-1][EVAL_COLUMNS.index("episode")] == episode:
                kept[-1] = learner.state_dict()
        state.eval_learners = [d if isinstance(d, dict) else None for d in kept]
        rows = state.rows
        if len(rows) != episode or (rows and rows[-1][1] != episode - 1):
            raise CheckpointError(
                f"checkpoint {path} is inconsistent ({len(rows)} metrics rows for {episode} "
                f"episodes): delete {path.parent} to retrain seed {self.seed}"
            )
        if len(state.eval_learners) != len(evals):
            raise CheckpointError(
                f"checkpoint {path} is inconsistent ({len(state.eval_learners)} kept learner "
                f"states for {len(evals)} evaluations): delete {path.parent} to retrain seed "
                f"{self.seed}"
            )

    def done(self, state: SeedState) -> bool:
        return bool(state.learner.episode >= self.config.episodes)

    def checkpoint_due(self, state: SeedState, step: Step) -> bool:
        done = state.learner.episode
        return done % self.config.checkpoint_every == 0 or done == self.config.episodes

    def play_deterministic(self, policy: Any) -> PlayedEpisode:
        """The policy played without exploration."""
        if self.env is None:
            self.env = self.make_env(self.config)
        return play(self.env, LearnedPolicy(policy, self.scaler))

    def close(self) -> None:
        if self.env is not None:
            self.env.close()
            self.env = None

    def step(self, state: SeedState) -> Generator[list[Entry], list[Play], Step]:
        yield from ()  # plays in this process: no batch for a driver
        self.steps += 1
        if self.env is None:
            self.env = self.make_env(self.config)
        config, seed, learner = self.config, self.seed, state.learner
        idx = learner.episode
        t0 = time.perf_counter()
        explorer = ExploringPolicy(learner, self.scaler)
        learner.begin_episode()
        try:
            outcome, traj = play(self.env, explorer, explorer.observe)
        except DivergenceError:
            learner.abort_episode()
            raise
        dt = time.perf_counter() - t0
        outcome = finite_json(outcome)  # a non-finite value: an empty cell
        ret = explorer.episode_return
        row = metrics_row(seed, idx, ret, len(traj["t"]), outcome, dt)
        evals, kept = [], []
        if config.eval_every and (idx + 1) % config.eval_every == 0:
            t1 = time.perf_counter()
            o, tr = self.play_deterministic(learner)
            evals.append(eval_row(seed, idx + 1, sum(tr["reward"]), o, time.perf_counter() - t1))
            kept.append(learner.state_dict())
        return Step(
            rows=[row],
            evals=evals,
            wall=dt,
            events=[episode_done(row)],
            index=idx,
            eval_learners=kept,
        )


def seed_done(out: Path, config: RunConfig, seed: int, episode: int) -> bool:
    """Whether the final evaluation and every selection are written for this episode count."""
    return loop_seed_done(out, config, seed, episode)


def train_actor_critic_seed(
    out: Path,
    config: RunConfig,
    seed: int,
    make_env: Callable[[RunConfig], Any],
    report: Report,
    *,
    evaluate: bool = True,
    parent_pid: int | None = None,
    on_episode: Callable[[int, int], None] | None = None,
) -> None:
    """Train seed ``seed`` to ``config.episodes`` from its checkpoint, then evaluate it.

    ``report`` gets a :class:`~hoapcom.app.events.SeedStarted` and, per episode, an
    :class:`~hoapcom.app.events.EpisodeDone`. ``parent_pid``: stop (the checkpoint is on disk) when
    that process is gone. ``on_episode(seed, episode)`` is called after each episode (tests).
    """
    train_in_process(
        out,
        config,
        seed,
        ActorCriticStrategy(config, seed, make_env),
        report,
        learner_type=ActorCritic,
        final_policy=lambda st: st.learner,
        evaluate=evaluate,
        parent_pid=parent_pid,
        on_step=on_episode,
    )
