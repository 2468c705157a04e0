"""The best standing policy of a seed's periodic evaluations: ``seed_N/best.npz``.

With ``run.eval_every > 0`` every periodic evaluation also keeps the learner state it played
(``eval_learners`` in the seed checkpoint, one entry per ``evals.csv`` row). When the seed has
trained its last episode, the seed worker (:mod:`hoapcom.seed_worker`) picks, using
:func:`select_best`, among the evaluations that neither fell nor
jumped (with ``sim.recovery_time > 0`` the stand after the episode counts), the one with the
largest ball momentum, the earliest on a tie, and writes

- ``seed_N/best.npz``: a seed checkpoint at that episode, exactly the one the run would have
  written there (``python -m hoapcom.evaluate --policy seed_N/best.npz`` plays it; a next
  phase starts from it with ``run.init_from = RUN`` and ``run.init_policy = "best.npz"``);
- ``seed_N/best_eval.json``: that evaluation's row and the selection rule (the episode is
  null when no evaluation stood; then there is no ``best.npz``).

This is the "keep the best model" of periodic evaluation (Stable-Baselines3's EvalCallback).
The paper reports the final policy; ``summary.json`` keeps both, the selected policy under
``best_evaluated_policy``. The selection looks at the very evaluation it reports (the
simulation is deterministic, so the selected policy does reach that momentum): it is the best
of several, not a held-out estimate.
"""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path
from typing import Any

from hoapcom.evaluate import write_json_atomic
from hoapcom.run_folder import EVAL_COLUMNS, METRICS_COLUMNS, seed_dir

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
