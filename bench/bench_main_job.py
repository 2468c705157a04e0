"""The main job's wall time as it was run: read off finished run folders.

Usage: ``python bench/bench_main_job.py RUN [RUN ...] [--out bench/results/main_job.json]``.

For each run folder: the sittings' wall time (``sittings.jsonl``: each start to end, whatever
else the machine did meanwhile), the workers, the episodes per seed and the plays (training
episodes, the mean played every generation, the final evaluations), the plays' own time in
the workers (``metrics.csv`` and ``evals.csv``, or the seed's rows of the run's ``metrics.csv``:
the CPU a run needs, about). A sitting lost to a hard kill is missing from the sittings' sum;
the wall time is the larger of that sum and the seeds' training time (``train_wall_seconds`` of
the summary).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine, table, write_json  # noqa: E402

from hoapcom.app.run_folder import RunFolder

REPO = Path(__file__).resolve().parents[1]


def _sum_wall(path: Path, seed: int | None = None) -> tuple[int, float]:
    """Rows and summed wall_seconds of a table (only the seed's rows, if given)."""
    with path.open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if seed is None or int(r["seed"]) == seed]
    return len(rows), sum(float(r["wall_seconds"]) for r in rows if r["wall_seconds"])


def read_run(run: Path) -> dict:
    config = json.loads((run / "config.json").read_text())
    summary = json.loads((run / "summary.json").read_text())
    sittings = [json.loads(x) for x in (run / "sittings.jsonl").read_text().splitlines() if x]
    seeds = config["run"]["seeds"]
    plays, play_s = 0, 0.0
    for s in seeds:
        for name in ("metrics.csv", "evals.csv"):
            path = RunFolder(run).seed(s).path / name
            if path.is_file():
                n, w = _sum_wall(path)
            elif name == "metrics.csv":  # a folder that keeps the seeds' rows in the run's table
                n, w = _sum_wall(run / name, s)
            else:
                continue
            plays, play_s = plays + n, play_s + w
    wall_s = sum(float(x["elapsed_seconds"]) for x in sittings)
    train_s = float(summary.get("train_wall_seconds") or 0.0)
    return {
        "run": f"{run.name}, seeds {seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else run.name,
        "learner": config["learner"]["kind"],
        "seeds": len(seeds),
        "episodes_per_seed": summary["episodes"],
        "plays": plays,
        "sittings_wall_h": wall_s / 3600.0,
        "seeds_training_h": train_s / 3600.0,
        # a sitting lost to a hard kill is missing from the first; the seeds' training is then
        # the better figure of what the run took
        "wall_h": max(wall_s, train_s) / 3600.0,
        "sittings": len(sittings),
        "workers": sorted({int(x["workers"]) for x in sittings}),
        "play_time_in_workers_h": play_s / 3600.0,
        "seconds_per_play_in_a_worker": play_s / plays if plays else None,
        "ratio": summary["ratio"],
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", type=Path, nargs="+")
    p.add_argument("--out", type=Path, default=REPO / "bench" / "results" / "main_job.json")
    args = p.parse_args(argv)
    rows = [read_run(r) for r in args.runs]
    write_json(args.out, {"benchmark": "the main job as run", "machine": machine(), "runs": rows})
    print(
        table(
            rows,
            [
                ("run", "run", ""),
                ("episodes / seed", "episodes_per_seed", ""),
                ("plays", "plays", ""),
                ("sittings [h]", "sittings_wall_h", ".2f"),
                ("seeds' training [h]", "seeds_training_h", ".2f"),
                ("wall [h]", "wall_h", ".2f"),
                ("play time in the workers [h]", "play_time_in_workers_h", ".2f"),
                ("s per play", "seconds_per_play_in_a_worker", ".2f"),
                ("ratio", "ratio", ".2f"),
            ],
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
