"""Wall time of one generation of the default's five seeds, with 1 and 2 workers, the seeds in
turn against all their generations in flight together.

Usage: ``python bench/bench_generation.py [--workers 1 2] [--reps 1]``.

The batches are the default's (``preset_config("cmaes")``) first generation of each of its 5
seeds: the mean and the 16 candidates of CMA-ES from zero with the seed's own generator, 17
full candidate plays each (the 4.5 s episode and the 1 s stand, from the shared start). Each
case builds a fresh executor (``make_executor``: this process for 1 worker, a pool of spawned
processes for 2), plays one warm-up batch on every worker (world build, the standing start,
the shared start), then times the 85 plays:

- *in turn*: each seed's batch played and waited for before the next one is submitted (how a
  run scheduled its seeds before);
- *together*: all five batches submitted at once, then collected (how ``python -m
  hoapcom.train`` schedules them now).

Every case plays the same 85 weight vectors and must give the same plays (checked). Writes
``bench/results/generation.json``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))
import numpy as np  # noqa: E402
from common import machine, table, write_json  # noqa: E402
from hoapcom.learn import make_episodic_learner  # noqa: E402

from hoapcom.app.rollouts import make_executor  # noqa: E402
from hoapcom.app.sources import preset_config  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def first_generations(config) -> list[list[np.ndarray]]:
    """Each seed's first batch: its mean, then its 16 candidates."""
    out = []
    for seed in config.seeds:
        learner = make_episodic_learner(config.learner, np.random.default_rng(seed))
        out.append([np.array(learner.theta), *np.array(learner.ask())])
    return out


def _case(config, batches, workers: int, schedule: str) -> dict:
    ex = make_executor(config, workers)
    try:
        ex.play([batches[0][0]] * workers)  # warm-up: every worker builds its world
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        if schedule == "in turn":
            plays = [ex.play(b) for b in batches]
        else:
            tickets = [ex.submit(b) for b in batches]
            got = {}
            while len(got) < len(tickets):
                t, result = ex.next_batch()
                if isinstance(result, BaseException):
                    raise result
                got[t] = result
            plays = [got[t] for t in tickets]
        wall = time.perf_counter() - t0
    finally:
        ex.close()
    n = sum(len(b) for b in batches)
    return {
        "workers": workers,
        "schedule": schedule,
        "plays": n,
        "wall_s": wall,
        "wall_per_play_s": wall / n,
        "play_seconds_in_workers": sum(p.wall_seconds for b in plays for p in b),
        "load_before": load0,
        "load_after": os.getloadavg()[0],
        "momenta": [p.outcome.get("momentum") for b in plays for p in b],
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    p.add_argument("--reps", type=int, default=1)
    p.add_argument("--out", type=Path, default=REPO / "bench" / "results" / "generation.json")
    args = p.parse_args(argv)
    config = preset_config("cmaes")
    batches = first_generations(config)
    rows = []
    for rep in range(args.reps):
        for w in args.workers:
            schedules = ["in turn", "together"] if rep % 2 == 0 else ["together", "in turn"]
            for sch in schedules:
                r = _case(config, batches, w, sch)
                r["rep"] = rep
                rows.append(r)
                print(
                    f"{w} worker(s), {sch}: {r['wall_s']:.1f} s for {r['plays']} plays "
                    f"(load {r['load_before']:.2f} -> {r['load_after']:.2f})",
                    flush=True,
                )
    ref = rows[0]["momenta"]
    same = all(r["momenta"] == ref for r in rows)
    summary = []
    for w in args.workers:
        med = {
            sch: float(
                np.median([r["wall_s"] for r in rows if r["workers"] == w and r["schedule"] == sch])
            )
            for sch in ("in turn", "together")
        }
        summary.append(
            {
                "workers": w,
                "in_turn_s": med["in turn"],
                "together_s": med["together"],
                "ratio": med["together"] / med["in turn"],
            }
        )
    for r in rows:
        r.pop("momenta")
    write_json(
        args.out,
        {
            "benchmark": "one generation of the default's 5 seeds (bench/bench_generation.py)",
            "machine": machine(),
            "seeds": list(config.seeds),
            "plays_per_seed": len(batches[0]),
            "same_plays_in_every_case": same,
            "rows": rows,
            "summary": summary,
        },
    )
    print(
        table(
            summary,
            [
                ("workers", "workers", ""),
                ("seeds in turn [s]", "in_turn_s", ".1f"),
                ("seeds together [s]", "together_s", ".1f"),
                ("together / in turn", "ratio", ".3f"),
            ],
        )
    )
    print(f"same plays in every case: {same}; wrote {args.out}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
