"""best.npz: the best standing play of a seed.

- the actor-critic (with ``run.eval_every > 0``): every periodic evaluation keeps the learner
  state it played (``eval_learners`` in the seed checkpoint, one entry per ``evals.csv`` row);
  the selection is the evaluation that neither fell nor jumped (with ``task.recovery_time > 0``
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
"""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path
from typing import Any

import numpy as np

from hoapcom.app.checkpoints import seed_payload, write_seed_checkpoint
from hoapcom.app.config import RunConfig
from hoapcom.app.run_folder import EVAL_COLUMNS, METRICS_COLUMNS, seed_dir, write_json_atomic
from hoapcom.app.selections.base import SeedRecord, Selection

BEST_SELECTION = (
    "the periodic deterministic evaluation (run.eval_every) with the largest ball momentum "
    "among those that neither fell nor jumped (the stand after the episode included when "
    "task.recovery_time > 0); the earliest on a tie; only evaluations whose learner state was "
    "kept (a checkpoint of the older format, without eval_learners, kept none, except the "
    "evaluation at its own episode, which played the checkpointed learner)"
)
#: the selection of an episodic learner's best.npz (kept by hoapcom.app.best_play.BestPlayRecord)
BEST_PLAY_SELECTION = (
    "the deterministic play of the training (every candidate and every generation's mean) with "
    "the largest ball momentum among those that neither fell nor jumped (the stand after the "
    "episode included when task.recovery_time > 0, a heel lift above task.max_foot_tilt_deg a "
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
        # no evaluation stood, or none kept its learner (older checkpoints: no eval_learners)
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


class BestPolicy(Selection):
    """seed_N/best.npz and best_eval.json: the best standing play (module docstring)."""

    name = "best"
    summary_key = "best_evaluated_policy"
    plays = False

    def applies(self, config: RunConfig) -> bool:
        return not config.learner.rl and (config.eval_every > 0 or config.learner.episodic)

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
