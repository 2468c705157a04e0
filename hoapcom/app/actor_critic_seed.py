"""One seed of the paper's actor-critic: episodes, checkpoints, evaluations.

:func:`train_actor_critic_seed` trains one seed from its checkpoint to ``run.episodes``
(logging every episode, checkpointing atomically every ``run.checkpoint_every``), plays the
deterministic policy every ``run.eval_every`` episodes if asked, evaluates the final policy
into ``seed_N/final_eval.json`` and hands the seed to the run's selections
(:mod:`hoapcom.app.selections`). Every episode is played by the one episode loop
(:func:`hoapcom.app.rollouts.play`), the learner updating online through
:class:`hoapcom.app.adapters.ExploringPolicy`.
"""

from __future__ import annotations

import csv
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hoapcom.app.adapters import ExploringPolicy, LearnedPolicy, make_scaler
from hoapcom.app.checkpoints import (
    check_checkpoint,
    check_missing_checkpoint,
    read_init_source,
    read_seed_checkpoint,
    seed_payload,
    write_seed_checkpoint,
)
from hoapcom.app.config import RunConfig
from hoapcom.app.events import EpisodeDone, Report, SeedStarted
from hoapcom.app.rollouts import play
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
from hoapcom.learn import ActorCritic, CheckpointError, DivergenceError


def new_actor_critic(config: RunConfig, seed: int) -> ActorCritic:
    """A fresh learner for the seed: its generator from the seed, weights from run.init_from."""
    learner = ActorCritic(config.learner, np.random.default_rng(seed))
    if config.init_from:
        src = read_init_source(config, seed)
        learner.warm_start(src.learner_state["theta"], src.learner_state["w"])
    return learner


@dataclass
class SeedState:
    """What a seed checkpoint holds besides the run config."""

    learner: ActorCritic
    rows: list[list[Any]]  # metrics.csv rows
    evals: list[list[Any]]  # evals.csv rows
    eval_learners: list[dict[str, Any] | None]  # the learner state of each eval row, if kept
    wall: float  # training wall time [s]


def load_seed_state(out: Path, config: RunConfig, seed: int) -> SeedState:
    """The seed's state from its checkpoint (or a fresh one)."""
    path = checkpoint_path(out, seed)
    if not path.exists():
        check_missing_checkpoint(out, config, seed)
        return SeedState(new_actor_critic(config, seed), [], [], [], 0.0)
    ck = read_seed_checkpoint(path)
    check_checkpoint(ck, config, seed)
    try:
        learner = ck.learner()
        assert isinstance(learner, ActorCritic)
        rows = table_rows(ck.payload["metrics"], METRICS_COLUMNS)
        evals = table_rows(ck.payload["evals"], EVAL_COLUMNS)
        # checkpoints written before 2026-12-14 kept no learner states for their evaluations,
        # except that an evaluation at the checkpoint's own episode played this very learner
        kept = ck.payload.get("eval_learners")
        if kept is None:
            kept = [None] * len(evals)
            if evals and evals[-1][EVAL_COLUMNS.index("episode")] == ck.episode:
                kept[-1] = learner.state_dict()
        eval_learners = [d if isinstance(d, dict) else None for d in kept]
        wall = float(ck.payload["train_wall_seconds"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(
            f"checkpoint {path} cannot be read ({exc!r}): delete {path.parent} to retrain seed "
            f"{seed}, or restore the file"
        ) from None
    if len(rows) != ck.episode or (rows and rows[-1][1] != ck.episode - 1):
        raise CheckpointError(
            f"checkpoint {path} is inconsistent ({len(rows)} metrics rows for {ck.episode} "
            f"episodes): delete {path.parent} to retrain seed {seed}"
        )
    if len(eval_learners) != len(evals):
        raise CheckpointError(
            f"checkpoint {path} is inconsistent ({len(eval_learners)} kept learner states for "
            f"{len(evals)} evaluations): delete {path.parent} to retrain seed {seed}"
        )
    return SeedState(learner, rows, evals, eval_learners, wall)


def _save(out: Path, config: RunConfig, seed: int, st: SeedState) -> None:
    payload = seed_payload(
        config, seed, st.learner.state_dict(), st.rows, st.evals, st.eval_learners, st.wall
    )
    write_seed_checkpoint(checkpoint_path(out, seed), payload)


def final_eval_done(out: Path, config: RunConfig, seed: int, episode: int) -> bool:
    """Whether final_eval.json is there for this episode count and these settings."""
    path = RunFolder(out).seed(seed).final_eval_json
    return read_play_record(path, episode, config.play_settings()) is not None


def seed_done(out: Path, config: RunConfig, seed: int, episode: int) -> bool:
    """Whether the final evaluation and every selection are written for this episode count."""
    return final_eval_done(out, config, seed, episode) and selections_done(
        out, config, seed, episode
    )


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
    sdir = seed_dir(out, seed)
    sdir.mkdir(parents=True, exist_ok=True)
    with flock(sdir / ".lock", f"seed folder {sdir}", wait_s=60.0):
        st = load_seed_state(out, config, seed)
        learner, rows, evals = st.learner, st.rows, st.evals
        # The live logs restart from the checkpoint: rows after it are replayed identically.
        own = RunFolder(out).seed(seed)
        log_path, eval_path = own.metrics_csv, own.evals_csv
        write_text_atomic(log_path, csv_text(METRICS_COLUMNS, rows))
        if config.eval_every:
            write_text_atomic(eval_path, csv_text(EVAL_COLUMNS, evals))
        report(SeedStarted(seed, learner.episode))
        if learner.episode >= config.episodes and (
            not evaluate or seed_done(out, config, seed, learner.episode)
        ):
            return
        env = make_env(config)
        scaler = make_scaler(config)

        def play_deterministic(policy: Any) -> tuple[dict[str, Any], dict[str, list[Any]]]:
            return play(env, LearnedPolicy(policy, scaler))

        try:
            with log_path.open("a", newline="") as log:
                writer = csv.writer(log, lineterminator="\n")
                while learner.episode < config.episodes:
                    if parent_pid is not None and os.getppid() != parent_pid:
                        return  # the parent died (kill -9): stop, the checkpoint is on disk
                    idx = learner.episode
                    t0 = time.perf_counter()
                    explorer = ExploringPolicy(learner, scaler)
                    learner.begin_episode()
                    try:
                        outcome, traj = play(env, explorer, explorer.observe)
                    except DivergenceError:
                        learner.abort_episode()
                        raise
                    dt = time.perf_counter() - t0
                    st.wall += dt
                    outcome = finite_json(outcome)  # a non-finite value: an empty cell
                    ret, n_steps = explorer.episode_return, len(traj["t"])
                    row = metrics_row(seed, idx, ret, n_steps, outcome, dt)
                    rows.append(row)
                    writer.writerow([fmt_cell(v) for v in row])
                    log.flush()
                    if config.eval_every and (idx + 1) % config.eval_every == 0:
                        t1 = time.perf_counter()
                        o, tr = play_deterministic(learner)
                        evals.append(
                            eval_row(seed, idx + 1, sum(tr["reward"]), o, time.perf_counter() - t1)
                        )
                        st.eval_learners.append(learner.state_dict())
                        with eval_path.open("a", newline="") as ef:
                            csv.writer(ef, lineterminator="\n").writerow(
                                [fmt_cell(v) for v in evals[-1]]
                            )
                    if (idx + 1) % config.checkpoint_every == 0 or idx + 1 == config.episodes:
                        _save(out, config, seed, st)
                    report(
                        EpisodeDone(
                            seed, idx, outcome.get("momentum"), ret, bool(row[4]), bool(row[5])
                        )
                    )
                    if on_episode is not None:
                        on_episode(seed, idx)
            if evaluate and not final_eval_done(out, config, seed, learner.episode):
                o, traj = play_deterministic(learner)
                record = {
                    "seed": seed,
                    "episode": learner.episode,
                    "outcome": o,
                    "trajectory": traj,
                    "state_x_range_m": list(config.state_x_range_m),
                    **config.play_settings(),
                }
                write_json_atomic(own.final_eval_json, finite_json(record))
            rec = SeedRecord(
                out,
                config,
                seed,
                learner.state_dict(),
                rows,
                evals,
                st.wall,
                play_deterministic,
                eval_learners=st.eval_learners,
            )
            write_selections(rec, evaluate)
        finally:
            env.close()
