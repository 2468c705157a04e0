"""A seed whose steps play in this process, trained and finished: the actor-critic, PPO, SAC.

:func:`train_in_process` runs the one seed loop (:func:`hoapcom.app.seed_loop.run_seed`) of
such a strategy to its episodes, stops when the parent process is gone, then writes the final
evaluation and hands the seed to the run's selections.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hoapcom.app.checkpoints import SeedState, load_seed_state
from hoapcom.app.config import RunConfig
from hoapcom.app.events import EpisodeDone, Report
from hoapcom.app.run_folder import METRICS_COLUMNS
from hoapcom.app.seed_loop import (
    consume,
    finish_seed,
    run_seed,
    seed_done,
    seed_folder,
)

__all__ = ["episode_done", "train_in_process"]


def episode_done(row: list[Any]) -> EpisodeDone:
    """The progress event of one training episode, from its metrics.csv row."""
    cell = dict(zip(METRICS_COLUMNS, row, strict=True))
    return EpisodeDone(
        int(cell["seed"]),
        int(cell["episode"]),
        cell["momentum"],
        float(cell["return"]),
        bool(cell["fell"]),
        bool(cell["jumped"]),
    )


def train_in_process(
    out: Path,
    config: RunConfig,
    seed: int,
    strategy: Any,
    report: Report,
    *,
    learner_type: type,
    final_policy: Callable[[SeedState], Any],
    evaluate: bool = True,
    parent_pid: int | None = None,
    on_step: Callable[[int, int], None] | None = None,
) -> None:
    """Train a seed whose steps play in this process (the actor-critic, the SB3 baselines) to
    its episodes from its checkpoint, then write its final evaluation and selections.

    ``strategy`` is a :class:`SeedStrategy` with ``steps`` (steps it took),
    ``play_deterministic(policy)`` and ``close()``; ``final_policy(state)`` is the policy
    final_eval.json plays. ``parent_pid``: stop (the checkpoint is on disk) when that process is
    gone. ``on_step(seed, step.index)`` is called after each step (tests).
    """
    orphaned = None if parent_pid is None else (lambda: os.getppid() != parent_pid)
    try:
        consume(
            run_seed(
                out,
                config,
                seed,
                strategy,
                report,
                learner_type=learner_type,
                live_evals=bool(config.eval_every),
                stop=orphaned,
                on_step=on_step,
            )
        )
        if orphaned is not None and orphaned():
            return  # the parent died (kill -9): stop, the checkpoint is on disk
        with seed_folder(out, seed):
            st = load_seed_state(out, config, seed, strategy, learner_type)
            if not strategy.done(st):
                return
            if seed_done(out, config, seed, st.episodes) if evaluate else not strategy.steps:
                return  # evaluated before (without evaluate: nothing new to hand on)
            finish_seed(
                out,
                config,
                seed,
                st,
                strategy.play_deterministic,
                final_policy=final_policy(st),
                evaluate=evaluate,
            )
    finally:
        strategy.close()
