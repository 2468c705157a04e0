"""CPU per candidate play: an earlier default (its code and its preset) against today's.

Usage::

    git worktree add ../hoapcom-base a4b2fe0          # the code of the earlier default
    python -m venv ../hoapcom-base/.venv
    ../hoapcom-base/.venv/bin/pip install -e "../hoapcom-base[train]"
    python bench/bench_play.py --baseline ../hoapcom-base [--rounds 8] [--plays 4]

Two long-lived worker processes, one per side, each with the default preset of its own code
(``hoapcom.app.sources.preset_config("cmaes")``) and one ``InProcessExecutor``: ``baseline``
runs the checkout given with ``--baseline`` (its ``.venv/bin/python``), ``current`` this
checkout. Each round, both play the same ``--plays`` candidates, in alternating order (A/B,
B/A), and report the CPU time (``time.process_time``) per play; the candidates are the first
generation of the default's search (weights drawn N(0, sigma^2), sigma = learner.sigma of the
current preset, seed 0). Every round also times a fixed bare-PyBullet yardstick in each worker
(``r2d2.urdf`` on a plane, 5000 steps of 0.2 ms) that no change of this project touches, so a
round can be read in yardsticks when the machine's speed drifts. Each worker plays one warm-up
batch first (world build, the 0.5 s standing start, the shared start). Reported: the medians
per side and the ratio current / baseline, of the medians and the median of the per-round
ratios. Writes ``bench/results/play.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine, table, write_json  # noqa: E402

REPO = Path(__file__).resolve().parents[1]

# The worker: reads JSON commands on stdin, answers one JSON line each. Only public API that
# both the earlier and today's code have.
WORKER = textwrap.dedent(
    """
    import json, os, sys, time
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    import numpy as np
    import pybullet as pb
    import pybullet_data
    from hoapcom.app.rollouts import InProcessExecutor
    from hoapcom.app.sources import preset_config

    config = preset_config("cmaes")
    ex = InProcessExecutor(config)

    def yardstick():
        c = pb.connect(pb.DIRECT)
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=c)
        pb.setTimeStep(0.0002, physicsClientId=c)
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.loadURDF("plane.urdf", physicsClientId=c)
        pb.loadURDF("r2d2.urdf", [0, 0, 0.5], physicsClientId=c)
        t0 = time.process_time()
        for _ in range(5000):
            pb.stepSimulation(physicsClientId=c)
        dt = time.process_time() - t0
        pb.disconnect(c)
        return dt

    print(json.dumps({"ready": True, "episodes": config.episodes}), flush=True)
    for line in sys.stdin:
        cmd = json.loads(line)
        if cmd["do"] == "play":
            thetas = [np.asarray(t) for t in cmd["thetas"]]
            cpu, plays = [], []
            for t in thetas:
                t0 = time.process_time()
                p = ex.play([t])[0]
                cpu.append(time.process_time() - t0)
                plays.append(p)
            out = {
                "cpu": cpu,
                "sim_seconds": [p.outcome.get("sim_seconds") for p in plays],
                "fell": [bool(p.outcome.get("fell") or p.outcome.get("jumped")) for p in plays],
                "momentum": [p.outcome.get("momentum") for p in plays],
            }
        elif cmd["do"] == "yardstick":
            out = {"cpu": yardstick()}
        else:
            break
        print(json.dumps(out), flush=True)
    """
)


class Worker:
    """One side: a python process with its checkout's hoapcom, answering JSON commands."""

    def __init__(self, name: str, python: Path, cwd: Path) -> None:
        self.name = name
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "PYTHONDONTWRITEBYTECODE": "1"}
        self.proc = subprocess.Popen(
            [str(python), "-c", WORKER],
            cwd=cwd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            env=env,
        )
        self.hello = self._read()

    def _read(self) -> dict:
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the {self.name} worker exited (run it by hand to see why)")
        return json.loads(line)

    def ask(self, **cmd: object) -> dict:
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps(cmd) + "\n")
        self.proc.stdin.flush()
        return self._read()

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        self.proc.wait(timeout=60)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--baseline", type=Path, required=True, help="checkout of the earlier code")
    p.add_argument("--baseline-python", type=Path, help="default: BASELINE/.venv/bin/python")
    p.add_argument("--rounds", type=int, default=8)
    p.add_argument("--plays", type=int, default=4, help="candidates per round and side")
    p.add_argument("--out", type=Path, default=REPO / "bench" / "results" / "play.json")
    args = p.parse_args(argv)
    base_py = args.baseline_python or args.baseline / ".venv" / "bin" / "python"
    from hoapcom.app.sources import preset_config

    config = preset_config("cmaes")
    rng = np.random.default_rng(0)
    n = config.learner.n_basis_x * config.learner.n_basis_t
    thetas = [rng.normal(0.0, config.learner.sigma, n).tolist() for _ in range(args.plays)]
    rev = subprocess.run(
        ["git", "-C", str(args.baseline), "rev-parse", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    here = subprocess.run(
        ["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    sides = {
        "baseline": Worker("baseline", base_py, args.baseline),
        "current": Worker("current", Path(sys.executable), REPO),
    }
    rounds = []
    try:
        for w in sides.values():
            w.ask(do="play", thetas=thetas[:1])  # warm-up: build, standing start, shared start
        for r in range(args.rounds):
            order = ["baseline", "current"] if r % 2 == 0 else ["current", "baseline"]
            row: dict = {"round": r, "order": "/".join(order), "load": os.getloadavg()[0]}
            for name in order:
                res = sides[name].ask(do="play", thetas=thetas)
                yard = sides[name].ask(do="yardstick")["cpu"]
                row[name] = float(np.median(res["cpu"]))
                row[f"{name}_yardstick"] = yard
                row[f"{name}_plays"] = res
            row["ratio"] = row["current"] / row["baseline"]
            row["ratio_in_yardsticks"] = (row["current"] / row["current_yardstick"]) / (
                row["baseline"] / row["baseline_yardstick"]
            )
            rounds.append(row)
            print(
                f"round {r} ({row['order']}): baseline {row['baseline']:.3f} s, current "
                f"{row['current']:.3f} s per play, ratio {row['ratio']:.3f} "
                f"({row['ratio_in_yardsticks']:.3f} in yardsticks), load {row['load']:.2f}",
                flush=True,
            )
    finally:
        for w in sides.values():
            w.close()
    med = {k: float(np.median([r[k] for r in rounds])) for k in ("baseline", "current")}
    summary = {
        "baseline_cpu_per_play_s": med["baseline"],
        "current_cpu_per_play_s": med["current"],
        "ratio_of_medians": med["current"] / med["baseline"],
        "median_of_round_ratios": float(np.median([r["ratio"] for r in rounds])),
        "median_ratio_in_yardsticks": float(np.median([r["ratio_in_yardsticks"] for r in rounds])),
        "baseline_episodes_per_seed": sides["baseline"].hello["episodes"],
        "current_episodes_per_seed": sides["current"].hello["episodes"],
    }
    payload = {
        "benchmark": "CPU per candidate play, earlier default vs today's (bench/bench_play.py)",
        "machine": machine(),
        "baseline_commit": rev,
        "current_commit": here,
        "plays_per_round": args.plays,
        "rounds": rounds,
        "summary": summary,
        "candidates": "first-generation candidates of the default: N(0, learner.sigma^2), seed 0",
    }
    write_json(args.out, payload)
    print(
        table(
            [
                {"k": "CPU per candidate play, earlier default [s]", "v": med["baseline"]},
                {"k": "CPU per candidate play, today's default [s]", "v": med["current"]},
                {"k": "ratio (of the medians)", "v": summary["ratio_of_medians"]},
                {"k": "median of the per-round ratios", "v": summary["median_of_round_ratios"]},
                {"k": "  the same in yardsticks", "v": summary["median_ratio_in_yardsticks"]},
            ],
            [("", "k", ""), ("", "v", ".3f")],
        )
    )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
