"""Per block of generations of an episodic run: the mean policy against its candidates.

For each seed of a ``python -m hoapcom.train`` run folder of an episodic learner (PGPE, CMA-ES),
in blocks of ``--block`` generations: the median ratio (momentum / hold baseline) of the mean
policy's plays that stood, the median and the largest ratio of the candidates that stood, and the
share of candidates that fell or jumped (under the run's rule: with the stand and the heel rule
a fall there counts). Prints one line per block; ``--json`` writes every number.

    python experiments/generation_stats.py docs/results/repro --block 16
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import sys
from pathlib import Path

from hoapcom.app.run_folder import RunFolder


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _seed_rows(run: Path, seed: int) -> list[dict[str, str]]:
    """The seed's training episodes: its own table, or its rows of the run's merged one (a
    committed run keeps only the merged table)."""
    own = RunFolder(run).seed(seed).metrics_csv
    if own.is_file():
        return _rows(own)
    return [r for r in _rows(run / "metrics.csv") if r["seed"] == str(seed)]


def _stood(r: dict[str, str]) -> bool:
    return r["fell"] == "0" and r["jumped"] == "0" and r["momentum"] not in ("", "nan")


def block_stats(run: Path, block: int) -> dict[str, list[dict[str, float | int]]]:
    """seed -> one dict per block of generations."""
    config = json.loads((run / "config.json").read_text())
    population = int(config["learner"]["population"])
    hold = float(json.loads((run / "summary.json").read_text())["baseline_momentum"])
    out: dict[str, list[dict[str, float | int]]] = {}
    for seed in config["run"]["seeds"]:
        evals = _rows(RunFolder(run).seed(seed).evals_csv)
        cands = _seed_rows(run, seed)
        rows = []
        for g0 in range(0, len(evals), block):
            mean = [float(r["momentum"]) / hold for r in evals[g0 : g0 + block] if _stood(r)]
            c = cands[g0 * population : (g0 + block) * population]
            stood = [float(r["momentum"]) / hold for r in c if _stood(r)]
            rows.append(
                {
                    "first_generation": g0,
                    "generations": len(evals[g0 : g0 + block]),
                    "mean_policy_median_ratio": statistics.median(mean) if mean else float("nan"),
                    "candidate_median_ratio": statistics.median(stood) if stood else float("nan"),
                    "candidate_max_ratio": max(stood, default=float("nan")),
                    "candidate_fall_share": 1.0 - len(stood) / len(c) if c else float("nan"),
                }
            )
        out[str(seed)] = rows
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="a finished run folder of an episodic learner")
    ap.add_argument("--block", type=int, default=16, help="generations per block (default 16)")
    ap.add_argument("--json", type=Path, help="also write every number to this JSON file")
    args = ap.parse_args(argv)
    if args.block < 1:
        ap.error("--block must be >= 1")
    for name in ("config.json", "summary.json"):
        if not (args.run / name).is_file():
            ap.error(f"{args.run} has no {name}: give a finished hoapcom.train run folder")
    stats = block_stats(args.run, args.block)
    for seed, rows in stats.items():
        for r in rows:
            g0 = int(r["first_generation"])
            print(
                f"seed {seed} gens {g0}-{g0 + int(r['generations']) - 1}: mean policy "
                f"{r['mean_policy_median_ratio']:.2f}x, candidates "
                f"{r['candidate_median_ratio']:.2f}x (best {r['candidate_max_ratio']:.2f}x), "
                f"{r['candidate_fall_share']:.0%} fell"
            )
    if args.json:
        args.json.write_text(json.dumps(stats, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
