"""Training throughput of ``hoapcom.train``: episodes per minute with 1 worker and with 2.

Usage: ``python bench/bench_train.py [--episodes 4] [--out bench/results/train.json]``.
Each case trains full-length episodes (the paper's 4.5 s task, 80 learning steps) into a
temporary run folder without the evaluation episodes: 1 worker = one seed in-process,
2 workers = two seeds in two spawned processes. Reported: episodes per minute of wall time
over the whole call (process start, world build and the first 0.5 s standing phase included)
and per process from the episodes' own wall times (steady state). The load average is recorded
because other work on the machine slows the 2-worker case most.

Each worker count is timed on the default world and on the world with its fixed links merged
(``world.merge_fixed_links``), one after the other, so that their ratio comes from one run.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine, table, write_json  # noqa: E402

from hoapcom.app.run_folder import read_metrics  # noqa: E402
from hoapcom.app.sources import load_run_config  # noqa: E402
from hoapcom.app.train import run_training  # noqa: E402


def _case(workers: int, episodes: int, merged: bool = False) -> dict:
    seeds = list(range(workers))
    cfg = load_run_config(
        None,
        [
            f"run.episodes={episodes}",
            f"run.seeds={seeds}",
            f"run.checkpoint_every={episodes}",
            f"world.merge_fixed_links={str(merged).lower()}",
        ],
    )
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        run_training(cfg, out, workers=workers, progress=False, evaluate=False, log=lambda s: None)
        elapsed = time.perf_counter() - t0
        rows = read_metrics(out / "metrics.csv")
    n = len(rows)
    ep_wall = [float(r["wall_seconds"]) for r in rows]
    return {
        "world": "fixed links merged" if merged else "default",
        "workers": workers,
        "seeds": len(seeds),
        "episodes": n,
        "elapsed_s": elapsed,
        "episodes_per_minute": 60.0 * n / elapsed,
        "episode_wall_mean_s": sum(ep_wall) / n,
        "episodes_per_minute_steady": 60.0 * workers * n / sum(ep_wall),
        "loadavg_1min_before": load0,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=4, help="episodes per seed")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "train.json")
    a = ap.parse_args()
    rows = [_case(w, a.episodes, m) for w in (1, 2) for m in (False, True)]
    write_json(a.out, {"machine": machine(), "episode_length_s": 4.5, "cases": rows})
    print(
        table(
            rows,
            [
                ("world", "world", ""),
                ("workers", "workers", ""),
                ("episodes", "episodes", ""),
                ("wall [s]", "elapsed_s", ".1f"),
                ("episodes/min", "episodes_per_minute", ".1f"),
                ("s/episode", "episode_wall_mean_s", ".2f"),
                ("episodes/min (steady)", "episodes_per_minute_steady", ".1f"),
                ("load avg", "loadavg_1min_before", ".2f"),
            ],
        )
    )
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
