"""The best standing play of a seed's training, kept by a callback on the seed loop.

:class:`BestPlayRecord` is a :class:`hoapcom.app.seed_loop.SeedCallback`: it is told every
step's plays of known weights (an episodic learner's mean and, outside a robust generation,
its candidates) and keeps the one that stood with the largest momentum, the earliest on ties.
Its state is the checkpoint's ``best_play`` entry, so a resume continues with it; the
:data:`hoapcom.app.selections.BEST_PLAY_SELECTION` selection writes it as ``best.npz`` and
``best_eval.json`` when the seed ends, and CMA-ES's local restart starts around it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hoapcom.app.run_folder import EVAL_COLUMNS
from hoapcom.app.seed_loop import PlayedPolicy, Step

__all__ = ["BestPlay", "BestPlayRecord"]

_MOMENTUM = EVAL_COLUMNS.index("momentum")
_FELL = EVAL_COLUMNS.index("fell")
_JUMPED = EVAL_COLUMNS.index("jumped")


@dataclass
class BestPlay:
    """A play's weights and its evals.csv-style row."""

    theta: np.ndarray
    row: list[Any]  # EVAL_COLUMNS; episode = the play's training-episode index
    what: str  # "candidate" or "mean"

    @property
    def momentum(self) -> float:
        return float(self.row[_MOMENTUM])

    def to_payload(self) -> dict[str, Any]:
        return {"theta": self.theta, "row": self.row, "what": self.what}

    @classmethod
    def from_payload(cls, d: Any) -> BestPlay | None:
        if d is None:
            return None
        return cls(np.asarray(d["theta"], dtype=float), list(d["row"]), str(d["what"]))


def stood(row: list[Any]) -> bool:
    """Whether the play of this evals.csv-style row stood with a finite momentum."""
    m = row[_MOMENTUM]
    return not (m is None or row[_FELL] or row[_JUMPED] or not math.isfinite(float(m)))


class BestPlayRecord:
    """The seed loop's callback that keeps the best standing play (checkpoint key best_play)."""

    key = "best_play"

    def __init__(self, best: BestPlay | None = None) -> None:
        self.best = best

    @classmethod
    def from_checkpoint(cls, payload: dict[str, Any]) -> BestPlayRecord:
        """The record as a checkpoint's payload kept it (none yet: empty)."""
        return cls(BestPlay.from_payload(payload.get(cls.key)))

    def offer(self, play: PlayedPolicy) -> None:
        """Keep play if it stood and has a larger momentum than the best so far."""
        if not stood(play.row):
            return
        if self.best is not None and float(play.row[_MOMENTUM]) <= self.best.momentum:
            return
        self.best = BestPlay(np.array(play.theta, dtype=float), list(play.row), play.what)

    def on_step(self, step: Step) -> None:
        for play in step.plays:
            self.offer(play)

    def state(self) -> dict[str, Any] | None:
        return None if self.best is None else self.best.to_payload()
