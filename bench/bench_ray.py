"""Rollout throughput of the Ray backend vs the local process pool, and a wall-time estimate.

Usage: ``python bench/bench_ray.py [--batch 4] [--repeats 3] [--out bench/results/ray.json]``.
Each case plays the same batches of weight vectors (full-length episodes of the default preset,
``cmaes``: 4.5 s of punch task and the 1 s stand) on one rollout executor: the local pool at 1
and 2 workers (plus the in-process executor, no process boundary) and Ray actors at 1 and 2
workers on a local Ray instance. The cases take turns batch by batch (every case's first batch,
which builds the worker's PunchEnv, is a warm-up), so a change in the machine's load hits them
alike; reported are medians over the repeats. The Ray overhead per rollout is the median batch
wall time of Ray over that of the local pool at the same number of workers, minus 1. From the
measured per-rollout cost (the in-process case) the script estimates the wall time of the
default run (5 seeds, the preset's training episodes, from zero) on 8, 32 and 128 cores.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))
import numpy as np  # noqa: E402
from common import machine, table, write_json  # noqa: E402

from hoapcom.app.rollouts import InProcessExecutor, ProcessExecutor  # noqa: E402
from hoapcom.app.sources import preset_config  # noqa: E402

SEEDS = 5  # the default run: 5 seeds x the preset's generations of 16
CORES = (8, 32, 128)


def _executors(config, workers: tuple[int, ...]) -> dict[str, object]:
    import ray

    from hoapcom.app.ray_backend import WORKER_ENV, RayExecutor

    # a local Ray instance; both Ray executors hold their actors at once (one plays at a time)
    ray.init(
        address="local",
        num_cpus=sum(workers),
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={"env_vars": WORKER_ENV},
    )
    out: dict[str, object] = {"in-process (1)": InProcessExecutor(config)}
    for w in workers:
        out[f"local pool ({w})"] = ProcessExecutor(config, w)
        out[f"ray ({w})"] = RayExecutor(config, w, log=lambda s: None)
    return out


def _estimate(c: float, overhead: float, population: int, generations: int) -> list[dict]:
    """Wall time [h] of the default run: the seeds in turn (how runs were scheduled before)
    and all seeds' generations side by side (how run_episodic schedules them now)."""
    per_gen = population + 1  # the candidates and the mean policy
    cost = c * (1.0 + overhead)
    after = 3  # per seed after training: the final mean, under the paper's rule, the best play
    rows = []
    for cores in CORES:
        turn = SEEDS * (generations * math.ceil(per_gen / cores) + after) * cost
        side = (generations * math.ceil(SEEDS * per_gen / cores) + after) * cost
        rows.append(
            {
                "cores": cores,
                "seeds_in_turn_h": turn / 3600.0,
                "seeds_side_by_side_h": side / 3600.0,
                "one_core_h": SEEDS * (generations * per_gen + after) * c / 3600.0,
            }
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=4, help="weight vectors per batch")
    ap.add_argument("--repeats", type=int, default=3, help="timed batches per case")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "ray.json")
    a = ap.parse_args()
    config = preset_config("cmaes")
    n = config.learner.n_basis_x * config.learner.n_basis_t
    rng = np.random.default_rng(0)
    batches = [
        [rng.normal(0.0, config.learner.sigma, n) for _ in range(a.batch)]
        for _ in range(a.repeats + 1)
    ]
    executors = _executors(config, (1, 2))
    walls: dict[str, list[float]] = {k: [] for k in executors}
    plays: dict[str, list[float]] = {k: [] for k in executors}
    returns: dict[str, list[float]] = {k: [] for k in executors}
    load0 = os.getloadavg()[0]
    try:
        for r, thetas in enumerate(batches):
            for name, ex in executors.items():
                t0 = time.perf_counter()
                out = ex.play(thetas)  # type: ignore[attr-defined]
                dt = time.perf_counter() - t0
                returns[name] += [p.episode_return for p in out]
                if r:  # the first batch builds the workers' envs
                    walls[name].append(dt)
                    plays[name] += [p.wall_seconds for p in out]
    finally:
        for ex in executors.values():
            ex.close()  # type: ignore[attr-defined]
    load1 = os.getloadavg()[0]
    same = all(returns[k] == returns["in-process (1)"] for k in executors)
    rows = []
    for name in executors:
        w = 1 if "(1)" in name else 2
        wall = statistics.median(walls[name])
        play = statistics.median(plays[name])
        rows.append(
            {
                "case": name,
                "workers": w,
                "batch_wall_median_s": wall,
                "rollouts_per_minute": 60.0 * a.batch / wall,
                "play_wall_median_s": play,
                "dispatch_ms_per_rollout": 1e3 * (wall * w / a.batch - play),
            }
        )
    by = {r["case"]: r for r in rows}
    for r in rows:
        if r["case"].startswith("ray"):
            local = by[f"local pool ({r['workers']})"]
            r["overhead_vs_local"] = r["batch_wall_median_s"] / local["batch_wall_median_s"] - 1.0
        else:
            r["overhead_vs_local"] = None
    c = by["in-process (1)"]["play_wall_median_s"]
    overhead = max(0.0, by["ray (1)"]["overhead_vs_local"])
    est = _estimate(c, overhead, config.learner.population, config.generations)
    payload = {
        "machine": machine(),
        "ray_version": __import__("ray").__version__,
        "preset": "cmaes",
        "episode_s": config.task.episode_length + config.task.recovery_time,
        "batch": a.batch,
        "repeats": a.repeats,
        "loadavg_1min_before": load0,
        "loadavg_1min_after": load1,
        "returns_equal_across_cases": same,
        "cases": rows,
        "estimate": {
            "run": f"{SEEDS} seeds x {config.generations * config.learner.population} "
            f"training episodes ({config.generations} generations of "
            f"{config.learner.population} + the mean each generation), from zero",
            "per_rollout_s": c,
            "ray_overhead_used": overhead,
            "rows": est,
        },
    }
    write_json(a.out, payload)
    print(
        table(
            rows,
            [
                ("case", "case", ""),
                ("batch wall [s]", "batch_wall_median_s", ".2f"),
                ("rollouts/min", "rollouts_per_minute", ".1f"),
                ("s/rollout in worker", "play_wall_median_s", ".2f"),
                ("dispatch [ms/rollout]", "dispatch_ms_per_rollout", ".0f"),
            ],
        )
    )
    for r in rows:
        if r["overhead_vs_local"] is not None:
            print(f"{r['case']}: {100 * r['overhead_vs_local']:+.1f} % vs the local pool")
    print(
        table(
            est,
            [
                ("cores", "cores", ""),
                ("seeds in turn [h]", "seeds_in_turn_h", ".2f"),
                ("seeds side by side [h]", "seeds_side_by_side_h", ".2f"),
            ],
        )
    )
    print(f"returns equal across cases: {same}; load {load0:.2f} -> {load1:.2f}; wrote {a.out}")


if __name__ == "__main__":
    main()
