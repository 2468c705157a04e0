"""What a run's task is measured against and what its score is called, in one place.

- The paper's numbers (Matsubara et al., ICRA 2007) are the punch's: its hold baseline, its
  learned momentum and their ratio. A run of another task is measured against its own hold
  baseline, and its summary, printout, figures and evaluations go without them
  (:func:`paper_numbers` is None for it).
- :func:`score_label` is what a task's score is the momentum of (``Task.score_label``: the
  punch's "ball momentum", the bag's "bag swing momentum"), for axes and printouts.
- :data:`JUDGED_TILT_DEG` is the heel rule every play of a robustness check is judged by; a
  run that trained under another, or under a ZMP rule, says so in its name (:func:`rule_words`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

__all__ = [
    "JUDGED_TILT_DEG",
    "PAPER",
    "PAPER_MOMENTA",
    "draw_paper_ratio",
    "paper_numbers",
    "rule_words",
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
#: the heel rule of ``python -m hoapcom.robustness`` (its ``--max-tilt``) [deg]: a sole tilting
#: more than this is a fall, whatever rule the run trained under
JUDGED_TILT_DEG = 2.0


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


def draw_paper_ratio(ax: Any, kinds: Iterable[str]) -> str:
    """For a figure of ratios over the hold baseline of runs of these tasks: draw the paper's
    ratio on ``ax`` where every run is a punch, and return the ratio axis' label."""
    kinds = set(kinds)
    score = score_label(next(iter(kinds))) if len(kinds) == 1 else "score"
    if kinds == {"punch"}:
        ax.axhline(PAPER["ratio"], color="0.3", ls=":", lw=1.0, label=f"paper: {PAPER['ratio']:g}x")
    return f"{score} / hold baseline [-]"


def rule_words(rule: Mapping[str, Any]) -> str:
    """A run's training rules where they are not the judged ones, for its name: a heel rule
    other than :data:`JUDGED_TILT_DEG` (", heel rule 1 deg") and a ZMP rule
    (", ZMP rule 5 mm"); "" for the judged heel rule or none (0) and no ZMP rule."""
    words = ""
    tilt = rule.get("max_foot_tilt_deg")
    if tilt and tilt != JUDGED_TILT_DEG:
        words += f", heel rule {tilt:g} deg"
    zmp = rule.get("min_zmp_margin")
    if zmp:
        words += f", ZMP rule {zmp * 1e3:g} mm"
    return words
