"""Seed checkpoints of a training run: ``seed_N/checkpoint.npz`` (and best.npz, averaged.npz),
read and written here and nowhere else.

A seed checkpoint is a :func:`hoapcom.learn.save_checkpoint` payload (pickle-free ``.npz``)::

    kind, version        "hoapcom.train.seed", 1
    seed, episode        the seed, the training episodes behind the learner
    learner              the learner's state_dict() (actor-critic, PGPE or CMA-ES)
    run                  the RunConfig it was trained with (RunConfig.to_dict())
    metrics, evals       the seed's metrics.csv and evals.csv tables ({"columns", "rows"})
    eval_learners        the actor-critic's learner state of each evaluation (or None)
    best_play            an episodic learner's best standing play so far (or None)
    train_wall_seconds   wall time of the training so far
    written              when

The seed loop keeps a training seed's part of it as a :class:`SeedState`, read with
:func:`load_seed_state` (or fresh, with the checks that no checkpoint went missing) and
written with :func:`save_seed_state`; the resume checks (:func:`check_checkpoint`,
:func:`read_init_source`) are here too.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from hoapcom.app.config import LATER_FIELDS, USER_ERRORS, RunConfig
from hoapcom.app.run_folder import (
    EVAL_COLUMNS,
    METRICS_COLUMNS,
    RunFolder,
    checkpoint_path,
    seed_dir,
    table_rows,
)
from hoapcom.learn import (
    ActorCritic,
    CheckpointError,
    DeterministicPolicy,
    EpisodicLearner,
    LearnError,
    episodic_learner_from_state,
    load_checkpoint,
    save_checkpoint,
)

CHECKPOINT_KIND = "hoapcom.train.seed"
CHECKPOINT_VERSION = 1


@dataclass
class SeedCheckpoint:
    """A training checkpoint of one seed, read and checked."""

    path: Path
    seed: int
    episode: int  # episodes completed
    config: RunConfig  # the run configuration it was trained with
    learner_state: dict[str, Any]
    payload: dict[str, Any]

    def learner(self) -> ActorCritic | EpisodicLearner:
        """The learner with its saved parameters and generator (of its ``learner.kind``)."""
        if self.config.learner.episodic:
            return episodic_learner_from_state(self.config.learner, self.learner_state)
        if self.config.learner.rl:
            from hoapcom.app.sb3_state import Sb3Learner

            return Sb3Learner.from_state_dict(self.learner_state)  # type: ignore[return-value]
        return ActorCritic.from_state_dict(self.learner_state)

    def policy(self) -> ActorCritic | DeterministicPolicy:
        """What the checkpoint plays deterministically: anything with ``mean_action(state)``.

        The actor-critic itself (its ``mean_action``), or an episodic learner's mean (or the
        selected play's weights in best.npz) as a :class:`hoapcom.learn.DeterministicPolicy`.
        """
        if self.config.learner.rl:  # a Stable-Baselines3 model (the [rl] extra)
            from hoapcom.app.sb3_state import policy_from_state

            return policy_from_state(self.config, self.learner_state)  # type: ignore[return-value]
        if not self.config.learner.episodic:
            return ActorCritic.from_state_dict(self.learner_state)
        theta = np.asarray(self.learner_state.get("theta"))
        try:
            return DeterministicPolicy(self.config.learner, theta, episode=self.episode)
        except LearnError as exc:
            raise CheckpointError(f"{self.path}: its policy weights are unusable ({exc})") from None


def read_seed_checkpoint(path: str | os.PathLike[str]) -> SeedCheckpoint:
    """Load and check a checkpoint written by ``hoapcom.train``; CheckpointError if unusable."""
    path = Path(path)
    payload = load_checkpoint(path)
    if not isinstance(payload, dict) or payload.get("kind") != CHECKPOINT_KIND:
        raise CheckpointError(
            f"{path} is a learn checkpoint but not a hoapcom.train seed checkpoint (kind "
            f"{payload.get('kind') if isinstance(payload, dict) else None!r}): give the "
            "seed_N/checkpoint.npz of a training run"
        )
    if payload.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(
            f"{path} has training-checkpoint version {payload.get('version')!r}; this code reads "
            f"{CHECKPOINT_VERSION}: use the matching hoapcom version"
        )
    try:
        config = RunConfig.from_dict(payload["run"], where=f"{path} (run config)")
        seed = int(payload["seed"])
        episode = int(payload["episode"])
        learner_state = payload["learner"]
    except (KeyError, TypeError, ValueError, *USER_ERRORS) as exc:  # type: ignore[misc]
        raise CheckpointError(
            f"checkpoint {path} is incomplete or corrupt ({exc}): delete it and resume from "
            "scratch for that seed, or restore it from a backup"
        ) from None
    if not isinstance(learner_state, dict) or learner_state.get("episode") != episode:
        raise CheckpointError(
            f"checkpoint {path} is inconsistent (learner state does not match episode "
            f"{episode}): delete it and retrain that seed, or restore it from a backup"
        )
    return SeedCheckpoint(path, seed, episode, config, learner_state, payload)


def seed_payload(
    config: RunConfig,
    seed: int,
    learner_state: dict[str, Any],
    rows: list[list[Any]],
    evals: list[list[Any]],
    eval_learners: list[dict[str, Any] | None],
    wall: float,
    best_play: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """A seed checkpoint's payload (the module docstring lists the keys)."""
    payload = {
        "kind": CHECKPOINT_KIND,
        "version": CHECKPOINT_VERSION,
        "seed": seed,
        "episode": learner_state["episode"],
        "learner": learner_state,
        "run": config.to_dict(),
        "metrics": {"columns": list(METRICS_COLUMNS), "rows": rows},
        "evals": {"columns": list(EVAL_COLUMNS), "rows": evals},
        "eval_learners": eval_learners,
        "train_wall_seconds": wall,
        "written": datetime.now().isoformat(timespec="seconds"),
    }
    if best_play is not None:
        payload["best_play"] = best_play
    return payload


def write_seed_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    """Write a seed payload atomically (refused, nothing written, if a number is non-finite)."""
    save_checkpoint(path, payload)


@dataclass
class SeedState:
    """What a seed checkpoint holds besides the run config and the callbacks' states."""

    learner: Any  # an ActorCritic or an EpisodicLearner
    rows: list[list[Any]] = field(default_factory=list)  # metrics.csv rows
    evals: list[list[Any]] = field(default_factory=list)  # evals.csv rows
    wall: float = 0.0  # training wall time [s]
    eval_learners: list[dict[str, Any] | None] = field(default_factory=list)  # actor-critic
    payload: dict[str, Any] = field(default_factory=dict)  # the checkpoint read (fresh: {})

    @property
    def episodes(self) -> int:
        """Training episodes played so far."""
        learner = self.learner
        return int(learner.episode if hasattr(learner, "episode") else learner.episodes)


class Restorer(Protocol):
    """What :func:`load_seed_state` asks of a learner kind (a
    :class:`hoapcom.app.seed_loop.SeedStrategy` is one)."""

    def new_learner(self, config: RunConfig, seed: int) -> Any:
        """A fresh learner for the seed."""

    def restore(self, path: Path, state: SeedState) -> None:
        """Check a read checkpoint's tables against its learner and keep what the kind needs
        of it; a CheckpointError names the file and the fix."""


def load_seed_state(
    out: Path, config: RunConfig, seed: int, strategy: Restorer, learner_type: type
) -> SeedState:
    """The seed's state from its checkpoint, or a fresh one (none written yet)."""
    path = checkpoint_path(out, seed)
    if not path.exists():
        check_missing_checkpoint(out, config, seed)
        return SeedState(strategy.new_learner(config, seed))
    ck = read_seed_checkpoint(path)
    check_checkpoint(ck, config, seed)
    learner = ck.learner()
    if not isinstance(learner, learner_type):
        raise CheckpointError(
            f"checkpoint {path} holds a {type(learner).__name__}, not a {learner_type.__name__}: "
            f"delete {path.parent} to retrain seed {seed}, or resume with its own config"
        )
    try:
        state = SeedState(
            learner,
            table_rows(ck.payload["metrics"], METRICS_COLUMNS),
            table_rows(ck.payload["evals"], EVAL_COLUMNS),
            float(ck.payload["train_wall_seconds"]),
            payload=ck.payload,
        )
        strategy.restore(path, state)
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(
            f"checkpoint {path} cannot be read ({exc!r}): delete {path.parent} to retrain seed "
            f"{seed}, or restore the file"
        ) from None
    return state


def save_seed_state(
    out: Path, config: RunConfig, seed: int, state: SeedState, kept: dict[str, Any]
) -> None:
    """Write the seed's checkpoint: its state and, under their keys, what its callbacks keep
    (a None is not written)."""
    payload = seed_payload(
        config,
        seed,
        state.learner.state_dict(),
        state.rows,
        state.evals,
        state.eval_learners,
        state.wall,
    )
    payload.update({k: v for k, v in kept.items() if v is not None})
    write_seed_checkpoint(checkpoint_path(out, seed), payload)


def check_checkpoint(ck: SeedCheckpoint, config: RunConfig, seed: int) -> None:
    """The checkpoint must belong to this seed and this run's learning configuration."""
    if ck.seed != seed:
        raise CheckpointError(
            f"{ck.path} belongs to seed {ck.seed}, not seed {seed}: restore the right file or "
            f"delete {ck.path.parent} to retrain seed {seed}"
        )
    diffs = config.result_differences(ck.config)
    later = [d for d in diffs if d in LATER_FIELDS]
    if later:
        # The restart settings may change while the seed has made no restart and has not
        # trained past the new one (its generations so far are then those of a run with the
        # new settings).
        learner = ck.learner()
        done = getattr(learner, "restarts", [])
        at = config.learner.restart_generation
        if done:
            raise CheckpointError(
                f"{ck.path} was trained with a different configuration ({', '.join(later)}) and "
                f"has already restarted at generation {done[0]}: resume with the run's own "
                "restart settings, or train into a new --out folder"
            )
        if at and learner.generation > at:
            raise CheckpointError(
                f"{ck.path}: learner.restart_episodes = {config.learner.restart_episodes} lies "
                f"before the {ck.episode} episodes seed {ck.seed} has trained: a restart can "
                f"only be added at {ck.episode} episodes or later"
            )
        diffs = [d for d in diffs if d not in LATER_FIELDS]
    if diffs:
        raise CheckpointError(
            f"{ck.path} was trained with a different configuration ({', '.join(diffs)}): "
            "resume with the run's own config.json, or train into a new --out folder"
        )
    if ck.episode > config.episodes_to_train:
        raise CheckpointError(
            f"seed {seed} has already trained {ck.episode} episodes, more than run.episodes = "
            f"{config.episodes}: resume with --episodes {ck.episode} or more"
        )


def check_missing_checkpoint(out: Path, config: RunConfig, seed: int) -> None:
    """No checkpoint: fine unless the seed's log shows it should have written one."""
    log = RunFolder(out).seed(seed).metrics_csv
    if not log.is_file():
        return
    with log.open() as f:
        n = max(0, sum(1 for _ in f) - 1)
    # an episodic learner checkpoints every generation, the actor-critic every checkpoint_every,
    # a Stable-Baselines3 baseline before the rows of each step are written
    every = config.checkpoint_every
    if config.learner.episodic:
        every = config.learner.population
    elif config.learner.rl:
        every = 0
    if n > every:
        raise CheckpointError(
            f"{checkpoint_path(out, seed)} is missing although {log} shows {n} episodes: "
            f"restore the checkpoint, or delete {seed_dir(out, seed)} to retrain seed {seed} "
            "from scratch"
        )


def read_init_source(config: RunConfig, seed: int) -> SeedCheckpoint:
    """The checkpoint ``run.init_from`` and ``run.init_policy`` name for ``seed``, checked
    (CheckpointError if unusable).

    Its learner must have the same basis and the same CoM-x scaling: the weights mean
    something else under other features.
    """
    folder = Path(config.init_from)
    path = seed_dir(folder, seed) / config.init_policy
    if not path.is_file():
        if not folder.is_dir():
            what = "no such folder"
        elif config.init_policy != "checkpoint.npz" and checkpoint_path(folder, seed).is_file():
            what = (
                f"no {path.relative_to(folder)} there (that run has no {config.init_policy}: "
                'it needs run.eval_every > 0; run.init_policy = "checkpoint.npz" starts from '
                "its final policy)"
            )
        else:
            what = f"no {path.relative_to(folder)} there"
        raise CheckpointError(
            f"run.init_from = {config.init_from!r}: {what}. Give the folder of a finished "
            f'training run that has seed {seed}, or run.init_from = "" to start from zero'
        )
    src = read_seed_checkpoint(path)
    diffs = config.feature_differences(src.config)
    if diffs:
        raise CheckpointError(
            f"run.init_from: {path} was trained with other features ({', '.join(diffs)}); its "
            "weights mean something else here. Use the source run's values for these fields"
        )
    return src
