"""Post-hoc selections a run keeps beside each seed's final policy: best.npz and averaged.npz.

A selection is a hook (:class:`Selection`): when a seed has trained its last episode, the
seed's loop hands every selection that applies to the run a :class:`SeedRecord` (the seed's
tables, its kept plays, a way to play a policy), the selection writes its files, and
``summary.json`` gets its entry from :meth:`Selection.summary`. A new selection is a class here
and an entry in :data:`SELECTIONS`; the training loops and the summary need no change.

The selections: :mod:`~hoapcom.app.selections.best` (``best.npz``, the best standing play) and
:mod:`~hoapcom.app.selections.averaged` (``averaged.npz``, the actor-critic's tail average).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hoapcom.app.config import RunConfig
from hoapcom.app.selections.averaged import TailAverage
from hoapcom.app.selections.base import PlayFn, SeedRecord, Selection
from hoapcom.app.selections.best import BEST_PLAY_SELECTION, BEST_SELECTION, BestPolicy

__all__ = [
    "BEST_PLAY_SELECTION",
    "BEST_SELECTION",
    "SELECTIONS",
    "BestPolicy",
    "PlayFn",
    "SeedRecord",
    "Selection",
    "TailAverage",
    "selection_summaries",
    "selections_done",
    "selections_for",
    "write_selections",
]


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
