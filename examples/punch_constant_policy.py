"""One punch episode with a constant CoM-velocity policy, its ball momentum and its figures.

The policy drives the CoM forward at ``--velocity`` [m/s] during the stroke (``--window``
seconds from the punch start) and holds it elsewhere; the rest of the stack is the paper's.
Prints the outcome (ball momentum, fall, ZMP margin) next to the hold baseline's and writes the
episode's figure (CoM x, command and reward over t, :func:`hoapcom.app.figures.plot_trajectory`,
PDF + PNG) and, unless ``--quick``, the snapshot strip of the paper's Fig. 6 times, to OUT
(default: a new temporary folder)::

    pip install -e ".[train]"
    python examples/punch_constant_policy.py --velocity 0.04 --out figures/
    python examples/punch_constant_policy.py --quick   # a 1.6 s episode, the punch at 1.0 s
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from hoapcom.sim.config import TaskConfig
from hoapcom.sim.episode import PunchEnv
from hoapcom.sim.policies import ConstantPolicy, HoldPolicy
from hoapcom.sim.render import snapshot_strip

from hoapcom.app.figures import plot_trajectory
from hoapcom.app.rollouts import play


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", type=Path, default=None, help="folder for the figures")
    p.add_argument("--velocity", type=float, default=0.04, help="CoM x velocity [m/s]")
    p.add_argument("--window", type=float, default=0.3, help="how long it acts [s]")
    p.add_argument("--quick", action="store_true", help="short episode, no snapshots")
    args = p.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="punch_"))
    # the paper's task, or a shortened one (the punch at 1.0 s, episodes of 1.6 s)
    task = (
        TaskConfig(punch_start=1.0, episode_length=1.6, reward_time_offset=0.5)
        if args.quick
        else TaskConfig()
    )
    t0 = task.punch_start
    policy = ConstantPolicy(args.velocity, t0, t0 + args.window)
    env = PunchEnv(task)
    try:
        base, _ = play(env, HoldPolicy())
        outcome, trajectory = play(env, policy)
        title = f"CoM x, its command ({args.velocity} m/s from {t0} s) and reward"
        png = plot_trajectory(trajectory, out / "trajectory.png", punch_start=t0, title=title)
        written = [png, png.with_suffix(".pdf")]
        if not args.quick:
            written.append(snapshot_strip(env, policy, path=out / "snapshots.png"))
    finally:
        env.close()
    print(f"policy: {policy}")
    mom, hold = outcome["momentum"], base["momentum"]
    print(f"ball momentum: {mom:.4f} kg m/s (hold: {hold:.4f} kg m/s, {mom / hold:.2f}x)")
    zmp = outcome["zmp_margin_min"]
    zmp_text = "n/a" if zmp is None else f"{1000 * zmp:.1f} mm"
    fell, jumped, hit = outcome["fell"], outcome["jumped"], outcome["hit"]
    print(f"fell: {fell}, jumped: {jumped}, hit: {hit}, min ZMP margin: {zmp_text}")
    for path in written:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
