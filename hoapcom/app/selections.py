"""Post-hoc selections a run keeps beside each seed's final policy: best.npz and averaged.npz.

A selection is a hook (:class:`Selection`): when a seed has trained its last episode, the
seed's loop hands every selection that applies to the run a :class:`SeedRecord` (the seed's
tables, its kept plays, a way to play a policy), the selection writes its files, and
``summary.json`` gets its entry from :meth:`Selection.summary`. A new selection is a class here
and an entry in :data:`SELECTIONS`; the training loops and the summary need no change.

**best.npz** (:class:`BestPolicy`), the best standing play of a seed:

- the actor-critic (with ``run.eval_every > 0``): every periodic evaluation keeps the learner
  state it played (``eval_learners`` in the seed checkpoint, one entry per ``evals.csv`` row);
  the selection is the evaluation that neither fell nor jumped (with ``sim.recovery_time > 0``
  the stand after the episode counts) with the largest ball momentum, the earliest on a tie,
  and ``best.npz`` is the seed checkpoint at that episode, exactly the one the run would have
  written there;
- an episodic learner: every candidate and every generation's mean is a deterministic play;
  the seed's loop keeps the best standing one (:data:`BEST_PLAY_SELECTION`), and ``best.npz``
  is the final seed checkpoint with that play's weights as its policy;
- ``seed_N/best_eval.json``: the selected play's row and the rule (the episode is null when no
  play stood; then there is no ``best.npz``).

This is the "keep the best model" of periodic evaluation (Stable-Baselines3's EvalCallback),
and for an optimiser of a deterministic objective its best point (``cma``'s ``xbest``). The
selection looks at the very play it reports (the simulation is deterministic, so the selected
policy does reach that momentum when replayed): it is the best of several, not a held-out
estimate. ``python -m hoapcom.evaluate --policy seed_N/best.npz`` plays it; a next phase
starts from it with ``run.init_from = RUN`` and ``run.init_policy = "best.npz"``.

**averaged.npz** (:class:`TailAverage`), the actor-critic's tail-averaged policy: iterate
averaging (Polyak and Juditsky 1992; "tail averaging" when only the last part of the run is
averaged) evaluates the mean of the parameters a stochastic-gradient learner visited instead
of its last iterate, whose step noise it averages out. The iterates are the learner states
the periodic evaluations kept, and with ``run.average_tail = f > 0`` a seed that has trained
its ``E`` episodes also gets

- ``seed_N/averaged.npz``: the final seed checkpoint with the actor weights theta replaced by
  the mean of the theta of the kept evaluations at episodes ``e > (1 - f) E`` (the critic w,
  the episode count and the generator stay the final learner's: only theta acts in a
  deterministic play);
- ``seed_N/averaged_eval.json``: that policy's deterministic outcome (the stand after the
  episode included when ``sim.recovery_time > 0``) and trajectory, the averaged episodes and
  the rule.

The policy mean is linear in theta (``mu = theta^T phi``), so the averaged policy's action at
every state is the mean of the visited policies' actions there. The window is fixed before
the run (``run.average_tail``) and no evaluation result enters it, so unlike ``best.npz`` the
averaged policy is not selected on the number it reports.
"""

from __future__ import annotations

import json
import math
import statistics
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from hoapcom.app.checkpoints import seed_payload, write_seed_checkpoint
from hoapcom.app.config import RunConfig
from hoapcom.app.run_folder import (
    EVAL_COLUMNS,
    METRICS_COLUMNS,
    finite_json,
    read_play_record,
    seed_dir,
    write_json_atomic,
)

#: plays a policy (anything with mean_action) on the seed's env: (outcome, trajectory)
PlayFn = Callable[[Any], tuple[dict[str, Any], dict[str, list[Any]]]]


@dataclass
class SeedRecord:
    """What a seed's loop hands the selections when the seed has trained its last episode."""

    out: Path
    config: RunConfig
    seed: int
    learner_state: dict[str, Any]  # the final learner's state_dict()
    rows: list[list[Any]]  # metrics.csv rows
    evals: list[list[Any]]  # evals.csv rows
    wall: float  # training wall time [s]
    play: PlayFn  # plays a policy deterministically on the seed's env
    eval_learners: list[dict[str, Any] | None] = field(default_factory=list)  # actor-critic
    best_play: dict[str, Any] | None = None  # episodic: {"theta", "row", "what"}

    @property
    def episode(self) -> int:
        return int(self.learner_state["episode"])


class Selection:
    """A post-hoc selection: the files it writes per seed and its summary.json entry."""

    name: ClassVar[str]
    summary_key: ClassVar[str]
    plays: ClassVar[bool]  # whether write() plays an episode (skipped by evaluate=False runs)

    def applies(self, config: RunConfig) -> bool:
        """Whether a run with this configuration keeps it."""
        raise NotImplementedError

    def done(self, out: Path, config: RunConfig, seed: int, episode: int) -> bool:
        """Whether the seed's files are there for this episode count (nothing to write)."""
        raise NotImplementedError

    def write(self, rec: SeedRecord) -> None:
        """Write the seed's files."""
        raise NotImplementedError

    def summary(self, out: Path, seeds: tuple[int, ...], baseline: float | None) -> dict[str, Any]:
        """The run's summary.json entry."""
        raise NotImplementedError


BEST_SELECTION = (
    "the periodic deterministic evaluation (run.eval_every) with the largest ball momentum "
    "among those that neither fell nor jumped (the stand after the episode included when "
    "sim.recovery_time > 0); the earliest on a tie; only evaluations whose learner state was "
    "kept (checkpoints written before session 11 kept none, except the evaluation at their "
    "own episode, which played the checkpointed learner)"
)
#: the selection of an episodic learner's best.npz (hoapcom.episodic_seed)
BEST_PLAY_SELECTION = (
    "the deterministic play of the training (every candidate and every generation's mean) with "
    "the largest ball momentum among those that neither fell nor jumped (the stand after the "
    "episode included when sim.recovery_time > 0, a heel lift above sim.max_foot_tilt_deg a "
    "fall); the earliest on a tie. The simulation is deterministic: best.npz replays that play "
    "bit for bit"
)
_MOMENTUM, _FELL, _JUMPED = (EVAL_COLUMNS.index(c) for c in ("momentum", "fell", "jumped"))
_EPISODE = EVAL_COLUMNS.index("episode")
_WALL = METRICS_COLUMNS.index("wall_seconds")


def best_path(out: Path, seed: int) -> Path:
    return seed_dir(out, seed) / "best.npz"


def best_eval_path(out: Path, seed: int) -> Path:
    return seed_dir(out, seed) / "best_eval.json"


def select_best(evals: list[list[Any]], learners: list[dict[str, Any] | None]) -> int | None:
    """Index of the best standing evaluation row (see :data:`BEST_SELECTION`), or None."""
    if len(evals) != len(learners):
        raise ValueError(f"{len(evals)} evaluation rows but {len(learners)} learner states")
    best: int | None = None
    for i, (row, state) in enumerate(zip(evals, learners, strict=True)):
        m = row[_MOMENTUM]
        if state is None or m is None or not math.isfinite(float(m)):
            continue
        if int(row[_FELL] or 0) or int(row[_JUMPED] or 0):
            continue
        if best is None or float(m) > float(evals[best][_MOMENTUM]):
            best = i
    return best


def best_parts(
    rows: list[list[Any]],
    evals: list[list[Any]],
    learners: list[dict[str, Any] | None],
    index: int,
) -> dict[str, Any]:
    """The pieces of the seed checkpoint at the episode of evaluation ``index``, as keyword
    arguments of the seed worker's payload (learner_state, rows, evals, eval_learners, wall)."""
    state = learners[index]
    assert state is not None
    episode = int(state["episode"])
    if int(evals[index][_EPISODE]) != episode or len(rows) < episode:
        raise ValueError(
            f"evaluation {index} (episode {evals[index][_EPISODE]}) does not match its learner "
            f"state (episode {episode}) or the {len(rows)} metrics rows"
        )
    return {
        "learner_state": state,
        "rows": rows[:episode],
        "evals": evals[: index + 1],
        "eval_learners": learners[: index + 1],
        "wall": float(sum(float(r[_WALL]) for r in rows[:episode])),
    }


def eval_row_dict(row: list[Any]) -> dict[str, Any]:
    return dict(zip(EVAL_COLUMNS, row, strict=True))


def write_best_eval(
    out: Path,
    seed: int,
    row: list[Any] | None,
    n_candidates: int,
    selection: str = BEST_SELECTION,
    **extra: Any,
) -> None:
    """best_eval.json: the selected evaluation row (or none) and the rule."""
    write_json_atomic(
        best_eval_path(out, seed),
        {
            "seed": seed,
            "episode": None if row is None else int(row[_EPISODE]),
            "evaluation": None if row is None else eval_row_dict(row),
            "evaluations_considered": n_candidates,
            "selection": selection,
            **extra,
        },
    )


def read_best_eval(out: Path, seed: int) -> dict[str, Any] | None:
    path = best_eval_path(out, seed)
    if not path.is_file():
        return None
    d = json.loads(path.read_text())
    return d if isinstance(d, dict) else None


def best_summary(out: Path, seeds: tuple[int, ...], baseline: float | None) -> dict[str, Any]:
    """summary.json's ``best_evaluated_policy``: per seed; mean, std, ratio if all have one."""
    per_seed: dict[str, Any] = {}
    selection = BEST_SELECTION
    for s in seeds:
        d = read_best_eval(out, s)
        selection = selection if d is None else d.get("selection", selection)
        ev = None if d is None else d.get("evaluation")
        per_seed[str(s)] = (
            None
            if ev is None
            else {
                k: ev.get(k)
                for k in ("episode", "momentum", "foot_tilt_max_deg", "zmp_margin_min", "hit")
            }
        )
    return {
        "selection": selection,
        "per_seed": per_seed,
        # no evaluation stood, or none kept its learner (checkpoints from before session 11)
        "seeds_without_best_policy": [s for s in seeds if per_seed[str(s)] is None],
        **seed_momentum_stats(per_seed, baseline),
    }


def seed_momentum_stats(per_seed: dict[str, Any], baseline: float | None) -> dict[str, Any]:
    """momentum_mean, momentum_std (population) and ratio over the seeds' ``momentum``; all
    None unless every seed has an entry (never a mean over the survivors)."""
    moms = [float(v["momentum"]) for v in per_seed.values() if v is not None]
    complete = len(moms) == len(per_seed) and bool(moms)
    mean = statistics.fmean(moms) if complete else None
    return {
        "momentum_mean": mean,
        "momentum_std": (statistics.pstdev(moms) if len(moms) > 1 else 0.0) if complete else None,
        "ratio": mean / baseline if mean is not None and baseline else None,
    }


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
    """Whether the run keeps a tail-averaged policy (evaluations kept and a tail to average)."""
    return config.eval_every > 0 and config.average_tail > 0.0


def tail_states(
    evals: list[list[Any]],
    learners: list[dict[str, Any] | None],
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
            "sim": config.sim_dict(),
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
    d = read_play_record(averaged_eval_path(out, seed), episode, config.sim_dict())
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


# ------------------------------------------------------------------------------ the hooks
class BestPolicy(Selection):
    """seed_N/best.npz and best_eval.json: the best standing play (module docstring)."""

    name = "best"
    summary_key = "best_evaluated_policy"
    plays = False

    def applies(self, config: RunConfig) -> bool:
        return config.eval_every > 0 or config.learner.episodic

    def done(self, out: Path, config: RunConfig, seed: int, episode: int) -> bool:
        d = read_best_eval(out, seed)
        return d is not None and d.get("episodes") == episode

    def write(self, rec: SeedRecord) -> None:
        if rec.config.learner.episodic:
            self._write_episodic(rec)
        else:
            self._write_evaluated(rec)

    def _write_evaluated(self, rec: SeedRecord) -> None:
        i = select_best(rec.evals, rec.eval_learners)
        path = best_path(rec.out, rec.seed)
        if i is None:
            path.unlink(missing_ok=True)  # a stale one, e.g. from before a change of eval_every
        else:
            parts = best_parts(rec.rows, rec.evals, rec.eval_learners, i)
            write_seed_checkpoint(path, seed_payload(rec.config, rec.seed, **parts))
        n = sum(s is not None for s in rec.eval_learners)
        write_best_eval(
            rec.out, rec.seed, None if i is None else rec.evals[i], n, episodes=rec.episode
        )

    def _write_episodic(self, rec: SeedRecord) -> None:
        path = best_path(rec.out, rec.seed)
        n_plays = len(rec.rows) + len(rec.evals)
        best = rec.best_play
        if best is None:
            path.unlink(missing_ok=True)
            write_best_eval(
                rec.out, rec.seed, None, n_plays, BEST_PLAY_SELECTION, episodes=rec.episode
            )
            return
        state = {**rec.learner_state, "theta": np.asarray(best["theta"], dtype=float)}
        payload = seed_payload(
            rec.config, rec.seed, state, rec.rows, rec.evals, [], rec.wall, best_play=best
        )
        write_seed_checkpoint(path, payload)
        write_best_eval(
            rec.out,
            rec.seed,
            best["row"],
            n_plays,
            BEST_PLAY_SELECTION,
            play=best["what"],
            episodes=rec.episode,
        )

    def summary(self, out: Path, seeds: tuple[int, ...], baseline: float | None) -> dict[str, Any]:
        return best_summary(out, seeds, baseline)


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


#: every selection a run can keep, in the order they are written
SELECTIONS: tuple[Selection, ...] = (BestPolicy(), TailAverage())


def selections_for(config: RunConfig) -> list[Selection]:
    """The selections a run with this configuration keeps."""
    return [s for s in SELECTIONS if s.applies(config)]


def selections_done(out: Path, config: RunConfig, seed: int, episode: int) -> bool:
    """Whether every selection of the run has written the seed's files for this episode."""
    return all(s.done(out, config, seed, episode) for s in selections_for(config))


def write_selections(rec: SeedRecord, evaluate: bool = True) -> None:
    """Write every selection of the run for this seed (without ``evaluate``: only those that
    play no episode)."""
    for s in selections_for(rec.config):
        if evaluate or not s.plays:
            s.write(rec)


def selection_summaries(
    out: Path, config: RunConfig, baseline: float | None
) -> dict[str, dict[str, Any] | None]:
    """summary.json's entry of every selection (None where the run keeps it not)."""
    return {
        s.summary_key: s.summary(out, config.seeds, baseline) if s.applies(config) else None
        for s in SELECTIONS
    }
