"""averaged.npz: the actor-critic's tail-averaged policy.

Iterate averaging (Polyak and Juditsky 1992; "tail averaging" when only the last part of the run is
averaged) evaluates the mean of the parameters a stochastic-gradient learner visited instead
of its last iterate, whose step noise it averages out. The iterates are the learner states
the periodic evaluations kept, and with ``run.average_tail = f > 0`` a seed that has trained
its ``E`` episodes also gets

- ``seed_N/averaged.npz``: the final seed checkpoint with the actor weights theta replaced by
  the mean of the theta of the kept evaluations at episodes ``e > (1 - f) E`` (the critic w,
  the episode count and the generator stay the final learner's: only theta acts in a
  deterministic play);
- ``seed_N/averaged_eval.json``: that policy's deterministic outcome (the stand after the
  episode included when ``task.recovery_time > 0``) and trajectory, the averaged episodes and
  the rule.

The policy mean is linear in theta (``mu = theta^T phi``), so the averaged policy's action at
every state is the mean of the visited policies' actions there. The window is fixed before
the run (``run.average_tail``) and no evaluation result enters it, so unlike ``best.npz`` the
averaged policy is not selected on the number it reports.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hoapcom.app.checkpoints import seed_payload, write_seed_checkpoint
from hoapcom.app.config import RunConfig
from hoapcom.app.run_folder import (
    EVAL_COLUMNS,
    finite_json,
    read_play_record,
    seed_dir,
    write_json_atomic,
)
from hoapcom.app.selections.base import SeedRecord, Selection
from hoapcom.app.selections.best import seed_momentum_stats

AVERAGE_RULE = (
    "actor weights theta averaged (arithmetic mean) over the learner states kept by the "
    "periodic deterministic evaluations (run.eval_every) at episodes e > (1 - "
    "run.average_tail) * E, E the seed's episodes; the final learner's critic, episode count "
    "and generator; played deterministically like the final policy"
)
_EPISODE = EVAL_COLUMNS.index("episode")
OUTCOME_FIELDS = ("momentum", "fell", "jumped", "fell_in_recovery", "foot_tilt_max_deg")


def averaged_path(out: Path, seed: int) -> Path:
    return seed_dir(out, seed) / "averaged.npz"


def averaged_eval_path(out: Path, seed: int) -> Path:
    return seed_dir(out, seed) / "averaged_eval.json"


def tail_applies(config: RunConfig) -> bool:
    """Whether the run keeps a tail-averaged policy (evaluations kept and a tail to average;
    the actor-critic's weights: not a Stable-Baselines3 model's)."""
    return config.eval_every > 0 and config.average_tail > 0.0 and not config.learner.rl


def tail_states(
    evals: Sequence[Sequence[Any]],
    learners: Sequence[dict[str, Any] | None],
    episodes: int,
    fraction: float,
) -> list[dict[str, Any]]:
    """The kept learner states of the evaluations at episodes e > (1 - fraction) * episodes."""
    if len(evals) != len(learners):
        raise ValueError(f"{len(evals)} evaluation rows but {len(learners)} learner states")
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction {fraction!r} must be in (0, 1]")
    first = (1.0 - fraction) * episodes
    picked = []
    for row, state in zip(evals, learners, strict=True):
        if state is None or not first < int(row[_EPISODE]) <= episodes:
            continue
        if int(state["episode"]) != int(row[_EPISODE]):
            raise ValueError(
                f"the evaluation at episode {row[_EPISODE]} kept a learner state of episode "
                f"{state['episode']}"
            )
        picked.append(state)
    return picked


def averaged_state(final: dict[str, Any], states: list[dict[str, Any]]) -> dict[str, Any]:
    """``final`` (a learner state_dict) with theta the mean of the states' theta."""
    if not states:
        raise ValueError("no learner states to average")
    thetas = [np.asarray(s["theta"], dtype=float) for s in states]
    shapes = {t.shape for t in thetas} | {np.asarray(final["theta"]).shape}
    if len(shapes) != 1:
        raise ValueError(f"learner states with different theta shapes {sorted(shapes)}")
    return {**final, "theta": np.mean(thetas, axis=0)}


def write_averaged_eval(
    out: Path,
    config: RunConfig,
    seed: int,
    episode: int,
    averaged: list[int],
    outcome: dict[str, Any] | None,
    trajectory: dict[str, list[Any]] | None,
) -> None:
    """averaged_eval.json: the averaged episodes, the policy's outcome (None: nothing kept)."""
    write_json_atomic(
        averaged_eval_path(out, seed),
        {
            "seed": seed,
            "episode": episode,
            "average_tail": config.average_tail,
            "eval_every": config.eval_every,
            "averaged_episodes": averaged,
            "rule": AVERAGE_RULE,
            "outcome": outcome,
            "trajectory": trajectory,
            **config.play_settings(),
        },
    )


def read_averaged_eval(out: Path, seed: int) -> dict[str, Any] | None:
    path = averaged_eval_path(out, seed)
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return d if isinstance(d, dict) else None


def averaged_eval_done(out: Path, seed: int, episode: int, config: RunConfig) -> bool:
    """Whether averaged_eval.json is there for this episode count and these settings (always
    True when the run keeps no averaged policy)."""
    if not tail_applies(config):
        return True
    d = read_play_record(averaged_eval_path(out, seed), episode, config.play_settings())
    return (
        d is not None
        and d.get("average_tail") == config.average_tail
        and d.get("eval_every") == config.eval_every
    )


def averaged_summary(out: Path, seeds: tuple[int, ...], baseline: float | None) -> dict[str, Any]:
    """summary.json's ``tail_averaged_policy``: per seed; mean, std, ratio if all have one."""
    per_seed: dict[str, Any] = {}
    for s in seeds:
        d = read_averaged_eval(out, s)
        o = None if d is None else d.get("outcome")
        per_seed[str(s)] = (
            None
            if o is None or d is None
            else {
                "averaged_episodes": d.get("averaged_episodes"),
                **{k: o.get(k) for k in OUTCOME_FIELDS},
            }
        )
    got = [v for v in per_seed.values() if v is not None]
    return {
        "rule": AVERAGE_RULE,
        "per_seed": per_seed,
        "seeds_without_averaged_policy": [s for s in seeds if per_seed[str(s)] is None],
        "falls": sum(bool(v["fell"]) for v in got),
        "jumps": sum(bool(v["jumped"]) for v in got),
        **seed_momentum_stats(per_seed, baseline),
    }


class TailAverage(Selection):
    """seed_N/averaged.npz and averaged_eval.json: the tail-averaged policy (module docstring)."""

    name = "averaged"
    summary_key = "tail_averaged_policy"
    plays = True

    def applies(self, config: RunConfig) -> bool:
        return tail_applies(config)

    def done(self, out: Path, config: RunConfig, seed: int, episode: int) -> bool:
        return averaged_eval_done(out, seed, episode, config)

    def write(self, rec: SeedRecord) -> None:
        from hoapcom.learn import ActorCritic

        config, episode = rec.config, rec.episode
        states = tail_states(rec.evals, rec.eval_learners, episode, config.average_tail)
        path = averaged_path(rec.out, rec.seed)
        if not states:  # no evaluation in the tail, or none kept (older checkpoints)
            path.unlink(missing_ok=True)
            write_averaged_eval(rec.out, config, rec.seed, episode, [], None, None)
            return
        avg = averaged_state(rec.learner_state, states)
        o, traj = rec.play(ActorCritic.from_state_dict(avg))
        payload = seed_payload(
            config, rec.seed, avg, rec.rows, rec.evals, rec.eval_learners, rec.wall
        )
        write_seed_checkpoint(path, payload)
        averaged = [int(s["episode"]) for s in states]
        write_averaged_eval(
            rec.out, config, rec.seed, episode, averaged, finite_json(o), finite_json(traj)
        )

    def summary(self, out: Path, seeds: tuple[int, ...], baseline: float | None) -> dict[str, Any]:
        return averaged_summary(out, seeds, baseline)
