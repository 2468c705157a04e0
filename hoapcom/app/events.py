"""What a training run reports while it runs: typed progress events.

The seed loops and the hold baseline send these to the run's ``report`` callback (in this
process, through a worker queue or through Ray); :class:`hoapcom.app.progress.Progress` shows
them. They are plain frozen dataclasses, so they pickle across processes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "BaselinePlayed",
    "EpisodeDone",
    "GenerationDone",
    "ProgressEvent",
    "Report",
    "SeedStarted",
]


@dataclass(frozen=True)
class SeedStarted:
    """A seed began (or resumed) training with ``episodes_done`` episodes behind it."""

    seed: int
    episodes_done: int


@dataclass(frozen=True)
class EpisodeDone:
    """One training episode of an online learner (the actor-critic)."""

    seed: int
    episode: int  # 0-based index of the episode just played
    momentum: float | None  # kg m/s; None: not measured
    episode_return: float
    fell: bool
    jumped: bool


@dataclass(frozen=True)
class GenerationDone:
    """One generation of an episodic learner: its mean policy's deterministic play."""

    seed: int
    generation: int
    episodes: int  # candidate episodes trained so far
    population: int  # the generation's candidates
    mean_outcome: dict[str, Any] = field(default_factory=dict)  # the mean's Outcome (JSON)
    falls: int = 0  # candidates that fell or jumped


@dataclass(frozen=True)
class BaselinePlayed:
    """The hold baseline's play."""

    momentum: float | None  # kg m/s


ProgressEvent = SeedStarted | EpisodeDone | GenerationDone | BaselinePlayed
#: the callback every seed loop reports to
Report = Callable[[ProgressEvent], None]
