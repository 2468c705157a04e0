"""The numbers the summaries and figures read from the training curves: moving averages,
episodes to converge, per-seed series."""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "CONVERGENCE_DEFINITION",
    "Convergence",
    "convergence",
    "episodes_to_converge",
    "moving_average",
    "seed_curves",
]

CONVERGENCE_DEFINITION = (
    "first episode (1-based count) at which the trailing {window}-episode moving average of the "
    "{score}, averaged over seeds, has covered {fraction:.0%} of its rise from the first "
    "full window to the last: MA(e) >= MA_first + {fraction} (MA_last - MA_first); null if "
    "MA_last <= MA_first (no rise)"
)


def moving_average(x: Sequence[float] | np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average: ``m[e] = mean(x[max(0, e - window + 1) : e + 1])``.

    Same length as x; the first ``window - 1`` entries average over the episodes so far.
    NaN entries are ignored (a window of only NaN gives NaN).
    """
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"moving_average needs a 1-D series, got shape {a.shape}")
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    valid = np.isfinite(a)
    cs = np.concatenate([[0.0], np.cumsum(np.where(valid, a, 0.0))])
    cn = np.concatenate([[0], np.cumsum(valid)])
    idx = np.arange(a.size)
    lo = np.maximum(0, idx - window + 1)
    n = cn[idx + 1] - cn[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, (cs[idx + 1] - cs[lo]) / np.maximum(n, 1), np.nan)


def episodes_to_converge(
    curve: Sequence[float] | np.ndarray, window: int = 50, fraction: float = 0.95
) -> int | None:
    """Episodes needed to converge, per :data:`CONVERGENCE_DEFINITION`.

    ``curve`` is the per-episode ball momentum (the mean over seeds for the run's number).
    With ``m = moving_average(curve, window)``, ``w = min(window, len(curve))``,
    ``start = m[w - 1]`` (the first full window: the initial policy's level) and
    ``final = m[-1]`` (the last window: the learned level), returns ``e + 1`` for the first
    ``e >= w - 1`` with ``m[e] >= start + fraction (final - start)``; None if
    ``final <= start`` (nothing was learned) or the curve is empty.

    Relative to the rise rather than to ``fraction * final``: the initial policy already
    punches at the baseline's momentum, so "95 % of the final value" would be met at once.
    """
    a = np.asarray(curve, dtype=float)
    if a.size == 0:
        return None
    m = moving_average(a, window)
    w = min(window, a.size)
    start, final = m[w - 1], m[-1]
    if not (math.isfinite(start) and math.isfinite(final)):
        return None
    if final - start <= 1e-9 * (abs(start) + abs(final)):  # no rise (beyond rounding)
        return None
    target = start + fraction * (final - start)
    hits = np.nonzero(m[w - 1 :] >= target)[0]
    return int(hits[0] + w) if hits.size else None


def seed_curves(
    rows: Sequence[Mapping[str, Any]], key: str = "momentum"
) -> tuple[list[int], np.ndarray]:
    """Per-seed series of ``key`` by episode: (seeds, array (n_seeds, n_episodes)).

    Series are cut to the shortest seed's length (so the mean over seeds is well defined).
    """
    by_seed: dict[int, dict[int, float]] = {}
    for r in rows:
        v = r.get(key)
        by_seed.setdefault(int(r["seed"]), {})[int(r["episode"])] = (
            math.nan if v is None else float(v)
        )
    seeds = sorted(by_seed)
    if not seeds:
        return [], np.zeros((0, 0))
    n = min(len(d) for d in by_seed.values())
    arr = np.full((len(seeds), n), np.nan)
    for i, s in enumerate(seeds):
        d = by_seed[s]
        arr[i] = [d.get(e, math.nan) for e in range(n)]
    return seeds, arr


@dataclass(frozen=True)
class Convergence:
    """A run's convergence numbers (:func:`convergence`)."""

    episodes: int | None  # of the mean curve over seeds
    per_seed: dict[str, int | None]  # of each seed's curve
    last_window_mean: float | None  # the seeds' last moving-average values, averaged


def convergence(
    curves: Mapping[str, Sequence[float]], window: int = 50, fraction: float = 0.95
) -> Convergence:
    """:func:`episodes_to_converge` of the mean curve and of each seed's (cut to the shortest
    seed's length for the mean), and the seeds' mean final moving average."""
    if not curves:
        return Convergence(None, {}, None)
    n = min(len(c) for c in curves.values())
    mean_curve = np.nanmean(np.array([list(c)[:n] for c in curves.values()]), axis=0)
    final_ma = [float(moving_average(c, window)[-1]) for c in curves.values() if len(c)]
    return Convergence(
        episodes=episodes_to_converge(mean_curve, window, fraction),
        per_seed={s: episodes_to_converge(c, window, fraction) for s, c in curves.items()},
        last_window_mean=statistics.fmean(final_ma) if final_ma else None,
    )
