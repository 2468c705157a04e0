"""The selection hook: what a seed's loop hands a selection, and what a selection does."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from hoapcom.app.config import RunConfig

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
