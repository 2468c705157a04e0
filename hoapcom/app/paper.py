"""The paper's numbers (Matsubara et al., ICRA 2007), and the one rule for where they apply.

They are the punch's: its hold baseline, its learned momentum and their ratio. A run of
another task is measured against its own hold baseline, and its summary, its printout, its
figures and its evaluations go without them (:func:`paper_numbers` is None for it).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["PAPER", "PAPER_MOMENTA", "paper_numbers", "task_kind"]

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
