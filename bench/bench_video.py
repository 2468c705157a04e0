"""The cost of looking at a play: a video of the default's final policy against its play.

Usage::

    python bench/bench_video.py [--rounds 5]

One process; the committed default's seed-0 final policy (``docs/results/repro``: the 4.5 s
episode and the 1 s stand). Each round, in turn: the play as ``python -m hoapcom.evaluate``
plays it (from the shared start), the same play traced (:func:`hoapcom.sim.trace.record_episode`,
from the start), and the traced play with a 30 fps video at the default 320 x 320 frames, with
TinyRenderer's shadows and without them. Reported: the median CPU time (``time.process_time``)
of each and the ratios to the play, the frames and the milliseconds per frame. Writes
``bench/results/video.json``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine, table, write_json  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    from hoapcom.sim.trace import record_episode
    from hoapcom.sim.video import FrameGrabber

    from hoapcom.app.adapters import LearnedPolicy, build_env, make_scaler
    from hoapcom.app.checkpoints import read_seed_checkpoint
    from hoapcom.app.rollouts import play

    ck = read_seed_checkpoint(REPO / "docs/results/repro/seed_0/checkpoint.npz")
    env = build_env(ck.config)
    policy = LearnedPolicy(ck.policy(), make_scaler(ck.config))
    play(env, policy)  # warm-up: the standing start and the shared start

    def cpu(fn) -> float:  # type: ignore[no-untyped-def]
        t = time.process_time()
        fn()
        return time.process_time() - t

    times: dict[str, list[float]] = {k: [] for k in ("play", "traced", "video", "video_flat")}
    frames = 0
    for _ in range(args.rounds):
        times["play"].append(cpu(lambda: play(env, policy)))
        times["traced"].append(cpu(lambda: record_episode(env, policy)))
        for key, shadow in (("video", True), ("video_flat", False)):
            g = FrameGrabber(fps=30.0, shadow=shadow)
            times[key].append(cpu(lambda g=g: record_episode(env, policy, (g,))))
            frames = len(g.frames)
    env.close()
    med = {k: statistics.median(v) for k, v in times.items()}
    rows = [
        {
            "what": k,
            "cpu_s": med[k],
            "ratio": med[k] / med["play"],
            "ms_frame": (1000.0 * (med[k] - med["traced"]) / frames) if "video" in k else 0.0,
        }
        for k in times
    ]
    payload = {
        "machine": machine(),
        "rounds": args.rounds,
        "frames": frames,
        "fps": 30.0,
        "size": [320, 320],
        "cpu_seconds": times,
        "median_cpu_seconds": med,
        "ratio_video_to_play": med["video"] / med["play"],
        "ratio_video_flat_to_play": med["video_flat"] / med["play"],
    }
    write_json(REPO / "bench/results/video.json", payload)
    cols = [("", "what", ""), ("CPU [s]", "cpu_s", ".2f"), ("x play", "ratio", ".2f")]
    print(table(rows, [*cols, ("ms per frame", "ms_frame", ".1f")]))


if __name__ == "__main__":
    main()
