"""A robust objective for the episodic learners: each candidate scored on K drawn worlds.

With ``[uncertainty] worlds = K > 0`` (from ``from_episodes`` training episodes on), every
generation draws K worlds from the ``[uncertainty]`` ranges with
:func:`hoapcom.sim.uncertainty.training_generator` (the run's seed and the generation: a resume
draws the same ones), and every candidate of that generation is played on all K of them, the
same K for all (common random numbers). Each play follows the run's rules (the stand after the
episode and the heel rule apply in every world). A candidate's score, told to the learner, is
the ``aggregate`` of its K returns: their mean, the worst, or the mean of the worst
``ceil(cvar_fraction K)`` (a CVaR). The generation's mean is still played once, in the nominal
world: ``evals.csv`` and the final policy keep the paper's return in the nominal world.

A candidate's row of ``metrics.csv`` is the aggregate: its score as ``return``, the mean
momentum over its worlds, a fall or a jump if it fell or jumped in any world, the largest sole
tilt and slip and the smallest ZMP margin over them, the fewest steps and the summed wall time.
``seed_N/worlds.csv`` keeps every play: the candidate's episode, the world's index and
parameters, its return, momentum and whether it fell or jumped.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hoapcom.app.config import RunConfig
from hoapcom.app.rollouts import InWorld, Play
from hoapcom.app.run_folder import csv_text, fmt_cell, write_text_atomic
from hoapcom.sim.uncertainty import PARAMETERS, WorldDraw, draw_worlds, training_generator

#: seed_N/worlds.csv: one row per play of a robust generation
WORLD_COLUMNS = (
    "seed", "episode", "world", *PARAMETERS, "return", "momentum", "fell", "jumped",
)  # fmt: skip


@dataclass
class Scored:
    """A candidate's aggregate over its worlds, in the shape a metrics row takes."""

    episode_return: float
    n_steps: int
    outcome: dict[str, Any]
    wall_seconds: float


def active(config: RunConfig, episodes_done: int) -> bool:
    """Whether the generation that starts after ``episodes_done`` episodes is scored on K worlds."""
    u = config.uncertainty
    return u.worlds > 0 and episodes_done >= u.from_episodes


def generation_worlds(config: RunConfig, seed: int, generation: int) -> list[WorldDraw]:
    """The K worlds of one generation of one seed (the same on every call)."""
    u = config.uncertainty
    return draw_worlds(
        config.world,
        u,
        u.worlds,
        training_generator(seed, generation),
        corners=u.training_draw == "corners",
    )


def entries(candidates: list[np.ndarray], draws: list[WorldDraw]) -> list[InWorld]:
    """Every candidate in every world, world by world (the plays of one world in a row)."""
    return [InWorld(np.asarray(c), d.world) for d in draws for c in candidates]


def aggregate(returns: np.ndarray, how: str, fraction: float) -> float:
    """The score of K returns: ``mean``, ``min`` or ``cvar`` (the worst ceil(fraction K))."""
    r = np.sort(np.asarray(returns, dtype=float))
    if how == "mean":
        return float(r.mean())
    if how == "min":
        return float(r[0])
    if how == "cvar":
        return float(r[: max(1, math.ceil(fraction * len(r)))].mean())
    raise ValueError(f"aggregate {how!r}: one of mean, min, cvar")


def score(
    config: RunConfig, seed: int, episode0: int, plays: list[Play], draws: list[WorldDraw]
) -> tuple[list[Scored], list[list[Any]]]:
    """The candidates' scores from their plays (world by world, as :func:`entries` lists them),
    and the worlds.csv rows."""
    k = len(draws)
    n = len(plays) // k
    u = config.uncertainty
    scored, rows = [], []
    for i in range(n):
        mine = [plays[j * n + i] for j in range(k)]
        returns = np.array([p.episode_return for p in mine])
        outs = [p.outcome for p in mine]
        scored.append(
            Scored(
                aggregate(returns, u.aggregate, u.cvar_fraction),
                min(p.n_steps for p in mine),
                _combined(outs),
                sum(p.wall_seconds for p in mine),
            )
        )
        for j, (p, d) in enumerate(zip(mine, draws, strict=True)):
            o = p.outcome
            rows.append(
                [seed, episode0 + i, j, *(d.point[name] for name in PARAMETERS)]
                + [p.episode_return, o.get("momentum"), int(bool(o.get("fell")))]
                + [int(bool(o.get("jumped")))]
            )
    return scored, rows


def _combined(outs: list[dict[str, Any]]) -> dict[str, Any]:
    def vals(key: str) -> list[float]:
        return [float(o[key]) for o in outs if o.get(key) is not None]

    def pick(key: str, fn: Any) -> float | None:
        v = vals(key)
        return fn(v) if v else None

    out = dict(outs[0])
    out.update(
        momentum=pick("momentum", lambda v: float(np.mean(v))),
        fell=any(bool(o.get("fell")) for o in outs),
        jumped=any(bool(o.get("jumped")) for o in outs),
        hit=all(bool(o.get("hit")) for o in outs),
        zmp_margin_min=pick("zmp_margin_min", min),
        foot_tilt_max_deg=pick("foot_tilt_max_deg", max),
        foot_slip_max_m=pick("foot_slip_max_m", max),
    )
    return out


def append_rows(path: Path, rows: list[list[Any]]) -> None:
    """Append worlds.csv rows (the header first, into a new file)."""
    fresh = not path.is_file()
    with path.open("a", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        if fresh:
            w.writerow(WORLD_COLUMNS)
        for r in rows:
            w.writerow([fmt_cell(v) for v in r])


def keep_rows(path: Path, episodes: int) -> None:
    """Keep the worlds.csv rows of the first ``episodes`` candidates: those of the generations a
    checkpoint holds (the rows of an interrupted generation are written again on resume)."""
    if not path.is_file():
        return
    with path.open(newline="") as f:
        rows = list(csv.reader(f))[1:]
    kept = [r for r in rows if int(r[WORLD_COLUMNS.index("episode")]) < episodes]
    write_text_atomic(path, csv_text(WORLD_COLUMNS, kept))
