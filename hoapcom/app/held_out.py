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
from typing import Any

import numpy as np

from hoapcom.app.checkpoints import read_seed_checkpoint
from hoapcom.app.evaluate import checkpoint_run_config
from hoapcom.app.run_folder import finite_json, write_text_atomic
from hoapcom.sim.uncertainty import PARAMETERS, TEST_SEED, draw_worlds, held_out_generator
from hoapcom.sim.uncertainty import sweep_points as _sweep_points

Job = tuple[Path, list[str], Any]  # a seed file, its overrides, the --config file or None
Log = Callable[[str], None] | None


def _play(job: Job) -> dict[str, Any]:
    from hoapcom.app.robustness import play_row

    path, overrides, config_path = job
    return play_row(path, overrides, config_path)


def play_all(jobs: Sequence[Job], workers: int) -> list[dict[str, Any]]:
    """Every job's robustness row, in the jobs' order, over ``workers`` processes."""
    if workers <= 1 or len(jobs) <= 1:
        return [_play(j) for j in jobs]
    with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=mp.get_context("spawn")) as ex:
        return list(ex.map(_play, jobs))


def _base(paths: list[Path], rule: list[str], extra: list[str], config_path: str | None):
    """The run's configuration with the rule and the user's overrides (from its first seed)."""
    return checkpoint_run_config(read_seed_checkpoint(paths[0]), config_path, [*rule, *extra])


def _hold_momentum(run: Path) -> float | None:
    path = run / "baseline.json"
    if not path.is_file():
        return None
    return float(json.loads(path.read_text())["outcome"]["momentum"])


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
    draws = draw_worlds(base.world, base.uncertainty, n, held_out_generator(seed))
    pairs = [(p, d) for p in paths for d in draws]
    rows = play_all([(p, [*rule, *extra, *d.overrides()], config_path) for p, d in pairs], workers)
    for row, (_, d) in zip(rows, pairs, strict=True):
        row["world"] = d.index
        row["point"] = dict(d.point)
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
    folder = run / "robustness" / "held_out"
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
    out: dict[str, Any] = {}
    for name in names:
        points = _sweep_points(base.world, base.uncertainty, name, steps)
        result: dict[str, Any] = {"nominal": base.uncertainty.nominal(base.world)[name]}
        for side in ("low", "high"):
            side_points = [(v, d) for s, v, d in points if s == side]
            if not side_points:
                continue
            alive = list(paths)
            played: list[dict[str, Any]] = []
            first_fall = None
            for value, draw in side_points:
                if not alive:
                    break
                jobs = [(p, [*rule, *extra, *draw.overrides()], config_path) for p in alive]
                rows = play_all(jobs, workers)
                fell = [p for p, r in zip(alive, rows, strict=True) if not r["stands"]]
                if fell and first_fall is None:
                    first_fall = value
                played.append(
                    {
                        "value": value,
                        "seeds_played": [r["seed"] for r in rows],
                        "standing": sum(bool(r["stands"]) for r in rows),
                        "momentum": [r["momentum"] for r in rows],
                    }
                )
                alive = [p for p in alive if p not in fell]
            result[side] = {
                "edge": base.uncertainty.bounds(name)[0 if side == "low" else 1],
                "first_fall": first_fall,
                "seeds_standing_at_edge": len(alive),  # the seeds that stood at every point
                "points": played,
            }
        out[name] = result
        if log is not None:
            log(f"{run} sweep {name}: " + _describe(result))
    summary = {"steps": steps, "checkpoint": paths[0].name, "parameters": out}
    write_text_atomic(
        run / "robustness" / "sweep" / f"{paths[0].stem}.json",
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
