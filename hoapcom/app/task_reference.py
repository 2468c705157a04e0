"""What a run's task is measured against and what its score is called, in one place.

- The paper's numbers (Matsubara et al., ICRA 2007) are the punch's: its hold baseline, its
  learned momentum and their ratio. A run of another task is measured against its own hold
  baseline, and its summary, printout, figures and evaluations go without them
  (:func:`paper_numbers` is None for it).
- :func:`score_label` is what a task's score is the momentum of (``Task.score_label``: the
  punch's "ball momentum", the bag's "bag swing momentum"), for axes and printouts.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

__all__ = [
    "PAPER",
    "PAPER_MOMENTA",
    "draw_paper_ratio",
    "paper_numbers",
    "ratio_axis",
    "score_label",
    "task_kind",
]

#: the paper's results: the hold baseline and the learned momentum [kg m/s], their ratio and
#: the episodes it took
PAPER: Mapping[str, float] = {
    "baseline_momentum": 0.037,
    "learned_momentum": 0.085,
    "learned_std": 0.005,
    "ratio": 2.3,
    "episodes_to_converge": 3000,
}
#: the paper's (hold baseline, learned) ball momentum [kg m/s], as the figures draw them
PAPER_MOMENTA = (PAPER["baseline_momentum"], PAPER["learned_momentum"])


def task_kind(config: Mapping[str, Any] | None) -> str:
    """The ``task.kind`` of a configuration as a dict (``config.json``); the punch where a
    configuration has none (a run folder written before tasks were plug-ins)."""
    return str(((config or {}).get("task") or {}).get("kind", "punch"))


def paper_numbers(kind: str) -> dict[str, float] | None:
    """The paper's numbers for a run of task ``kind``: the punch's only, None for another."""
    return dict(PAPER) if kind == "punch" else None


def score_label(kind: str) -> str:
    """What the score of task ``kind`` is the momentum of (its ``Task.score_label``); a task
    that cannot be imported here gets the generic label."""
    from hoapcom.sim.tasks import UnknownTaskError, task_class

    try:
        return task_class(kind).score_label
    except UnknownTaskError:
        return "target momentum"


def ratio_axis(kinds: Iterable[str]) -> tuple[str, float | None]:
    """For a figure of ratios over the hold baseline of runs of these tasks: the axis label and
    the paper's ratio to draw (None unless every run is a punch)."""
    kinds = set(kinds)
    score = score_label(next(iter(kinds))) if len(kinds) == 1 else "score"
    ratio = PAPER["ratio"] if kinds == {"punch"} else None
    return f"{score} / hold baseline [-]", ratio


def draw_paper_ratio(ax: Any, kinds: Iterable[str]) -> str:
    """Draw the paper's ratio on ``ax`` where every run is a punch (:func:`ratio_axis`); the
    ratio axis' label."""
    label, paper = ratio_axis(kinds)
    if paper is not None:
        ax.axhline(paper, color="0.3", ls=":", lw=1.0, label=f"paper: {paper:g}x")
    return label
