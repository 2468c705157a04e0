"""The cost of a deep-RL baseline's training episode: PPO and SAC against the actor-critic's.

Usage: ``python bench/bench_baselines.py [--episodes 26] [--out bench/results/baselines.json]``
(needs the ``[rl]`` extra). Each case trains one seed in this process into a temporary run
folder, without the evaluations, on the ``ppo`` and ``sac`` presets' task and world (full-length
episodes, fixed links merged): PPO (one rollout of 2048 steps is about 26 episodes), SAC (one
gradient step per environment step after its first 100), and the actor-critic on the same task
and world as the yardstick (an online learner whose every episode is also played from t = 0).
Reported per case: the episodes' mean wall time from ``metrics.csv`` (PPO's update at the end
of a rollout falls outside every episode's row; SAC's gradient steps and the actor-critic's
updates are inside),
the CPU time of the whole call, and the 3000-episode, 3-seed run on 2 workers it projects to
(a seed a worker: two rounds; from the first episodes, so for SAC, whose first episodes fall
at once, a floor rather than an estimate).
The cases run one after the other, so their ratios come from one run; the load average is
recorded because other work on the machine slows every case.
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
from hoapcom.app.sources import load_run_config, preset_config  # noqa: E402
from hoapcom.app.train import run_training  # noqa: E402

RUN_EPISODES, RUN_SEEDS, WORKERS = 3000, 3, 2  # the committed baselines' runs
#: the ppo and sac presets' rule and world on the paper preset
SAME_TASK = ["task.recovery_time=1.0", "task.max_foot_tilt_deg=2.0", "world.merge_fixed_links=true"]


def _case(name: str, preset: str, extra: list[str], episodes: int) -> dict:
    cfg = load_run_config(
        None,
        [*extra, f"run.episodes={episodes}", "run.seeds=[0]", "run.eval_every=0"],
        base=preset_config(preset),
    )
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        load0 = os.getloadavg()[0]
        c0, t0 = time.process_time(), time.perf_counter()
        run_training(cfg, out, workers=1, progress=False, evaluate=False, log=lambda s: None)
        elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
        rows = read_metrics(out / "metrics.csv")
    n = len(rows)
    ep = sum(float(r["wall_seconds"]) for r in rows) / n
    return {
        "case": name,
        "episodes": n,
        "falls": sum(int(r["fell"]) or int(r["jumped"]) for r in rows),
        "episode_wall_mean_s": ep,
        "elapsed_s": elapsed,
        "cpu_s": cpu,
        "cpu_per_episode_s": cpu / n,
        # one seed a worker: 3 seeds on 2 workers take two rounds
        "projected_run_h": -(-RUN_SEEDS // WORKERS) * RUN_EPISODES * (cpu / n) / 3600.0,
        "load_average_start": load0,
        "load_average_end": os.getloadavg()[0],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=26)
    ap.add_argument("--out", type=Path, default=Path("bench/results/baselines.json"))
    args = ap.parse_args()
    cases = [
        _case("PPO (ppo preset)", "ppo", [], args.episodes),
        _case("SAC (sac preset)", "sac", [], args.episodes),
        # the yardstick: the paper's actor-critic on the same task and world
        _case(
            "actor-critic (paper preset), same task and world",
            "paper",
            SAME_TASK,
            args.episodes,
        ),
    ]
    ref = cases[-1]["cpu_per_episode_s"]
    for c in cases:
        c["cpu_per_episode_vs_actor_critic"] = c["cpu_per_episode_s"] / ref
    write_json(args.out, {"machine": machine(), "cases": cases})
    print(
        table(
            cases,
            [
                ("case", "case", ""),
                ("episodes", "episodes", ""),
                ("falls", "falls", ""),
                ("s / episode (wall)", "episode_wall_mean_s", ".2f"),
                ("CPU s / episode", "cpu_per_episode_s", ".2f"),
                ("x actor-critic", "cpu_per_episode_vs_actor_critic", ".2f"),
                ("3000 episodes x 3 seeds on 2 workers [h]", "projected_run_h", ".1f"),
            ],
        )
    )


if __name__ == "__main__":
    main()
