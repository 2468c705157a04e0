"""Held-out test worlds and one-at-a-time sweeps of a run's policies (``python -m
hoapcom.robustness --test-worlds``, ``--sweep``).

*Test worlds*: ``n`` worlds drawn from the run's ``[uncertainty]`` ranges
(:mod:`hoapcom.sim.uncertainty`) with a test seed on a stream of its own, the same ``n`` worlds for
every seed and every run of one nominal world; each seed's policy is played on each, with the
stand after the episode and the heel rule. ``RUN/robustness/held_out/STEM.jsonl`` gets one line
per play, ``STEM.json`` the summary: the share of plays standing and the momentum's mean, 10th
percentile and minimum (also over the run's nominal hold baseline).

*Sweep*: each parameter alone, from the nominal world to each edge of its range in ``steps``
points, nearest the nominal first. A seed stops on a side at its first fall (the rest of that
side is not played for it); ``RUN/robustness/sweep/STEM.json`` gets, per parameter and side, the
values played, the seeds standing at each, and the value nearest the nominal at which a play fell
(``null``: every seed stood to the edge).

The plays are independent, so they run in a pool of ``workers`` spawned processes; the result does
not depend on the worker count (each play builds its world from its own configuration).
"""

from __future__ import annotations

import json
import multiprocessing as mp
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from hoapcom.app import policy_plays
from hoapcom.app.checkpoints import read_seed_checkpoint
from hoapcom.app.config import RunConfig
from hoapcom.app.evaluate import checkpoint_run_config
from hoapcom.app.run_folder import RunFolder, finite_json, write_text_atomic
from hoapcom.sim.uncertainty import (
    PARAMETERS,
    TEST_SEED,
    WorldDraw,
    draw_worlds,
    held_out_generator,
)
from hoapcom.sim.uncertainty import sweep_points as _sweep_points

Log = Callable[[str], None] | None
T = TypeVar("T")
R = TypeVar("R")


def pool_map(fn: Callable[[T], R], jobs: Sequence[T], workers: int) -> list[R]:
    """``[fn(j) for j in jobs]`` over ``workers`` spawned processes (here for 1 worker)."""
    if workers <= 1 or len(jobs) <= 1:
        return [fn(j) for j in jobs]
    with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=mp.get_context("spawn")) as ex:
        return list(ex.map(fn, jobs))


def _world(job: tuple[list[Path], list[str], str | None]) -> list[dict[str, Any]]:
    """One world: every seed file played in it (they share one PunchEnv)."""
    return policy_plays.play_rows(*job)


def _side(
    job: tuple[list[Path], list[str], list[tuple[float, list[str]]], str | None],
) -> list[dict[str, Any]]:
    """One side of a sweep, nearest the nominal first; a seed stops at its first fall."""
    paths, common, points, config_path = job
    alive, played = list(paths), []
    for value, overrides in points:
        if not alive:
            break
        rows = policy_plays.play_rows(alive, [*common, *overrides], config_path)
        played.append(
            {
                "value": value,
                "seeds_played": [r["seed"] for r in rows],
                "standing": sum(bool(r["stands"]) for r in rows),
                "seeds_fell": [r["seed"] for r in rows if not r["stands"]],
                "momentum": [r["momentum"] for r in rows],
            }
        )
        alive = [p for p, r in zip(alive, rows, strict=True) if r["stands"]]
    return played


def _base(paths: list[Path], rule: list[str], extra: list[str], config_path: str | None):
    """The run's configuration with the rule and the user's overrides (from its first seed)."""
    return checkpoint_run_config(read_seed_checkpoint(paths[0]), config_path, [*rule, *extra])


def _hold_momentum(run: Path) -> float | None:
    path = run / "baseline.json"
    if not path.is_file():
        return None
    return float(json.loads(path.read_text())["outcome"]["momentum"])


def held_out_worlds(base: RunConfig, n: int, seed: int = TEST_SEED) -> list[WorldDraw]:
    """The test set: ``n`` worlds drawn uniformly from the run's ranges on the test stream
    (whatever ``uncertainty.training_draw`` a robust run trained with)."""
    return draw_worlds(base.world, base.uncertainty, n, held_out_generator(seed))


def play_test_worlds(
    run: Path,
    paths: list[Path],
    rule: list[str],
    n: int,
    *,
    seed: int = TEST_SEED,
    extra: list[str] | None = None,
    config_path: str | None = None,
    workers: int = 1,
    log: Log = None,
) -> dict[str, Any]:
    """Play every seed's policy on ``n`` held-out worlds; writes ``RUN/robustness/held_out/``."""
    extra = list(extra or [])
    base = _base(paths, rule, extra, config_path)
    draws = held_out_worlds(base, n, seed)
    jobs = [(paths, [*rule, *extra, *d.overrides()], config_path) for d in draws]
    by_world = [r for rows in pool_map(_world, jobs, workers) for r in rows]
    for i, row in enumerate(by_world):
        d = draws[i // len(paths)]
        row["world"] = d.index
        row["point"] = dict(d.point)
    # seed-major order: seed 0 on every world, then seed 1, ...
    rows = [by_world[w * len(paths) + s] for s in range(len(paths)) for w in range(n)]
    momentum = np.array([r["momentum"] for r in rows], dtype=float)
    standing = [bool(r["stands"]) for r in rows]
    hold = _hold_momentum(run)
    summary = {
        "worlds": n,
        "test_seed": seed,
        "ranges": base.uncertainty.to_dict(),
        "checkpoint": paths[0].name,
        "seeds": [r["seed"] for r in rows[::n]],
        "plays": len(rows),
        "standing": sum(standing),
        "standing_share": sum(standing) / len(rows),
        "momentum_mean": float(momentum.mean()),
        "momentum_p10": float(np.percentile(momentum, 10)),
        "momentum_min": float(momentum.min()),
        "hold_momentum": hold,
        "ratio_mean": None if hold is None else float(momentum.mean() / hold),
        "ratio_p10": None if hold is None else float(np.percentile(momentum, 10) / hold),
        "ratio_min": None if hold is None else float(momentum.min() / hold),
        "standing_per_seed": {
            str(r0["seed"]): sum(standing[i * n : (i + 1) * n]) for i, r0 in enumerate(rows[::n])
        },
    }
    folder = RunFolder(run).held_out_dir()
    stem = paths[0].stem
    write_text_atomic(folder / f"{stem}.jsonl", "".join(json.dumps(r) + "\n" for r in rows))
    write_text_atomic(folder / f"{stem}.json", json.dumps(finite_json(summary), indent=1) + "\n")
    if log is not None:
        log(
            f"{run} {n} held-out worlds {paths[0].name}: {summary['standing']}/{len(rows)} stand, "
            f"momentum mean {summary['momentum_mean']:.4f}, p10 {summary['momentum_p10']:.4f}, "
            f"min {summary['momentum_min']:.4f} kg m/s"
        )
    return summary


def play_sweep(
    run: Path,
    paths: list[Path],
    rule: list[str],
    steps: int,
    *,
    parameters: Sequence[str] | None = None,
    extra: list[str] | None = None,
    config_path: str | None = None,
    workers: int = 1,
    log: Log = None,
) -> dict[str, Any]:
    """One-at-a-time sweeps to the edges of the ranges; writes ``RUN/robustness/sweep/``."""
    extra = list(extra or [])
    base = _base(paths, rule, extra, config_path)
    names = list(parameters or PARAMETERS)
    for name in names:
        base.uncertainty.bounds(name)  # an unknown name is refused before any play
    sides = []  # (parameter, side, its points)
    for name in names:
        points = _sweep_points(base.world, base.uncertainty, name, steps)
        for side in ("low", "high"):
            pts = [(v, d.overrides()) for s, v, d in points if s == side]
            if pts:
                sides.append((name, side, pts))
    jobs = [(paths, [*rule, *extra], pts, config_path) for _, _, pts in sides]
    played = pool_map(_side, jobs, workers)
    out: dict[str, Any] = {
        name: {"nominal": base.uncertainty.nominal(base.world)[name]} for name in names
    }
    for (name, side, _), points in zip(sides, played, strict=True):
        falls = [p["value"] for p in points if p["seeds_fell"]]
        last = points[-1]
        out[name][side] = {
            "edge": base.uncertainty.bounds(name)[0 if side == "low" else 1],
            "first_fall": falls[0] if falls else None,
            # the seeds that stood at every point of this side, the edge included
            "seeds_standing_at_edge": last["standing"] if len(points) == steps else 0,
            "points": points,
        }
    if log is not None:
        for name in names:
            log(f"{run} sweep {name}: " + _describe(out[name]))
    summary = {"steps": steps, "checkpoint": paths[0].name, "parameters": out}
    write_text_atomic(
        RunFolder(run).sweep_json(paths[0].stem),
        json.dumps(finite_json(summary), indent=1) + "\n",
    )
    return summary


def _describe(result: dict[str, Any]) -> str:
    parts = []
    for side in ("low", "high"):
        r = result.get(side)
        if r is None:
            continue
        at = (
            "stands to the edge" if r["first_fall"] is None else f"falls from {r['first_fall']:.4g}"
        )
        parts.append(f"{side} {at}")
    return ", ".join(parts) or "no range"
