"""How the return looks around an episodic run's final policy and around its best standing play.

For each seed of a finished ``python -m hoapcom.train`` run folder of an episodic learner, plays
the final mean policy (``checkpoint.npz``) and the best standing play (``best.npz``), then
``--draws`` random perturbations of each at every ``--scales`` multiple of the search's final
per-weight standard deviation (its ``search_std``), under the run's own rules. A smooth optimum
keeps most of its ratio a tenth of a search step away; an isolated spike does not. The draws
come from a generator seeded with the seed number, so the script replays to the same numbers.

Also counts, over the last ``--tail`` generations of training, why the candidates that fell
fell: the share whose largest sole tilt passed the heel rule (``task.max_foot_tilt_deg``).

    python experiments/neighbourhood.py docs/results/repro --workers 2 \\
        --json docs/results/repro/neighbourhood.json
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import sys
from pathlib import Path
from typing import Any

import numpy as np

from hoapcom.app.checkpoints import read_seed_checkpoint
from hoapcom.app.config import RunConfig
from hoapcom.app.rollouts import make_executor
from hoapcom.app.run_folder import RunFolder


def _stood(outcome: dict[str, Any]) -> bool:
    return not (outcome["fell"] or outcome["jumped"])


def fall_causes(run: Path, seed: int, population: int, tail: int, tilt_limit: float) -> dict:
    """Over the last ``tail`` generations: the share that fell, and of those, by the heel rule."""
    own = RunFolder(run).seed(seed).metrics_csv  # a committed run keeps only the merged table
    with (own if own.is_file() else run / "metrics.csv").open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["seed"] == str(seed)][-tail * population :]
    fell = [r for r in rows if r["fell"] == "1" or r["jumped"] == "1"]
    by_tilt = [r for r in fell if float(r["foot_tilt_max_deg"]) > tilt_limit]
    return {
        "candidates": len(rows),
        "fell_share": len(fell) / len(rows),
        "heel_rule_share_of_falls": len(by_tilt) / len(fell) if fell else float("nan"),
    }


def probe(run: Path, scales: list[float], draws: int, workers: int, tail: int) -> dict:
    """seed -> plays of the final mean, the best play and their perturbations."""
    config = RunConfig.from_dict(json.loads((run / "config.json").read_text()))
    hold = float(json.loads((run / "summary.json").read_text())["baseline_momentum"])
    out: dict[str, Any] = {"baseline_momentum": hold, "scales": scales, "draws": draws}
    ex = make_executor(config, workers)
    try:
        for seed in config.seeds:
            sdir = RunFolder(run).seed(seed).path
            learner = read_seed_checkpoint(sdir / "checkpoint.npz").learner()
            std = np.asarray(learner.search_std, dtype=float)
            centres = {
                "final": np.asarray(learner.theta, dtype=float),
                "best": np.asarray(
                    read_seed_checkpoint(sdir / "best.npz").learner_state["theta"], dtype=float
                ),
            }
            rng = np.random.default_rng(seed)
            thetas, labels = [], []
            for name, c in centres.items():
                thetas.append(c)
                labels.append((name, 0.0))
                for s in scales:
                    for _ in range(draws):
                        thetas.append(c + s * std * rng.standard_normal(c.size))
                        labels.append((name, s))
            plays = ex.play(thetas)
            rec: dict[str, Any] = {}
            for name in centres:
                sub = [(s, p.outcome) for (n, s), p in zip(labels, plays, strict=True) if n == name]
                centre = sub[0][1]
                rec[name] = {
                    "ratio": centre["momentum"] / hold,
                    "stood": _stood(centre),
                    "perturbed": {
                        str(s): {
                            "ratios": [o["momentum"] / hold for t, o in sub if t == s],
                            "stood": [_stood(o) for t, o in sub if t == s],
                        }
                        for s in scales
                    },
                }
            rec["fall_causes"] = fall_causes(
                run, seed, config.learner.population, tail, config.task.max_foot_tilt_deg
            )
            out[str(seed)] = rec
            _print_seed(seed, rec, scales)
    finally:
        ex.close()
    return out


def _print_seed(seed: int, rec: dict, scales: list[float]) -> None:
    for name in ("final", "best"):
        r = rec[name]
        parts = [f"{r['ratio']:.2f}x{'' if r['stood'] else ' (fell)'}"]
        for s in scales:
            p = r["perturbed"][str(s)]
            st = [x for x, ok in zip(p["ratios"], p["stood"], strict=True) if ok]
            med = f"{statistics.median(st):.2f}x" if st else "-"
            parts.append(f"{s} std: {len(st)}/{len(p['stood'])} stand, median {med}")
        print(f"seed {seed} {name}: " + "; ".join(parts))
    fc = rec["fall_causes"]
    print(
        f"seed {seed}: {fc['fell_share']:.0%} of the last candidates fell, "
        f"{fc['heel_rule_share_of_falls']:.0%} of them by the heel rule"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="a finished run folder of an episodic learner")
    ap.add_argument("--scales", default="0.1,0.3", help="perturbation sizes in search stds")
    ap.add_argument("--draws", type=int, default=4, help="perturbations per scale (default 4)")
    ap.add_argument("--tail", type=int, default=20, help="generations for the fall causes")
    ap.add_argument("--workers", type=int, default=1, help="rollout processes (default 1)")
    ap.add_argument("--json", type=Path, help="also write every number to this JSON file")
    args = ap.parse_args(argv)
    try:
        scales = [float(s) for s in args.scales.split(",")]
    except ValueError:
        ap.error(f"--scales {args.scales!r}: give numbers separated by commas, e.g. 0.1,0.3")
    if args.draws < 1 or args.tail < 1 or args.workers < 1:
        ap.error("--draws, --tail and --workers must be >= 1")
    for name in ("config.json", "summary.json"):
        if not (args.run / name).is_file():
            ap.error(f"{args.run} has no {name}: give a finished hoapcom.train run folder")
    stats = probe(args.run, scales, args.draws, args.workers, args.tail)
    if args.json:
        args.json.write_text(json.dumps(stats, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
