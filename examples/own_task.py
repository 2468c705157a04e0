"""Write your own task: a left-fist jab, played by the balanced episode and learned by hoapcom.

A task (``hoapcom.sim.task.Task``) says which frames the null space moves and how, what a
learning step earns and what the episode scores; the episode brings the world, the balance
controller, the policy's CoM-velocity steps and the fall rules. This one jabs the left fist
forward from the punch's start and scores the left hand's fastest forward speed in the world:
the whole body's forward CoM motion adds to the arm's. The script plays it once with the CoM
held, then trains one generation of the default learner on it (one worker, in this process:
for several workers, or to resume or replay the run folder later, put the task in a module
they can import and name it ``"module:Class"``: this run's records name ``__main__:Jab``)::

    pip install -e ".[train]"
    python examples/own_task.py --out jab_run
    python examples/own_task.py --quick   # a 1.6 s episode, the jab at 1.0 s
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import numpy as np
import pybullet as pb
from hoapcom.sim.episode import PunchEnv, run_episode
from hoapcom.sim.policies import HoldPolicy
from hoapcom.sim.task import Task

from hoapcom.app.sources import load_run_config, preset_config
from hoapcom.app.train import run_training


class Jab(Task):
    """The left fist out by 3 cm and back, over one period of the punch's frequency."""

    name = "jab"

    def arm_frames(self, robot):
        return ("l_fist",)  # a frame of the robot's URDF, its position in the torso frame

    def arm_targets(self, t, holds):
        cfg, hold = self.config, holds[0]
        w, s = 2.0 * math.pi * cfg.punch_frequency, max(0.0, t - cfg.punch_start)
        x, v = 0.015 * (1 - math.cos(w * s)), 0.015 * w * math.sin(w * s)
        return [(hold + np.array([x, 0.0, 0.0]), np.array([v, 0.0, 0.0]))]

    def new_outcome(self):  # a fresh episode: no fist position yet
        self.x = None
        return super().new_outcome()

    def after_tick(self, t, world, outcome):  # the fist tip's forward speed, tick to tick
        st = pb.getLinkState(world.body, world.carrier("l_fist"), physicsClientId=world.client)
        offset = world.frames["l_fist"][1][:3, 3].tolist()
        x = pb.multiplyTransforms(st[4], st[5], offset, [0, 0, 0, 1])[0][0]
        self.speed = 0.0 if self.x is None else (x - self.x) / world.config.control_dt
        self.x = x
        if self.config.punch_start < t <= self.config.episode_length:  # not in the stand
            outcome.momentum = max(outcome.momentum, self.speed)

    def reward(self, t, world):
        return max(0.0, self.speed) if t > self.config.punch_start else 0.0

    def finish(self, world, outcome):
        pass  # the score (the fastest forward speed, m/s) is kept by after_tick


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", type=Path, default=None, help="the training's run folder")
    p.add_argument("--quick", action="store_true", help="a 1.6 s episode, the jab at 1.0 s")
    args = p.parse_args(argv)
    short = {"punch_start": 1.0, "episode_length": 1.6, "reward_time_offset": 0.5}
    # the default learner's run (one generation, 16 plays), the task named by its import path
    sets = ["run.episodes=16", "run.seeds=[0]", f'task.kind="{__name__}:Jab"']
    if args.quick:
        sets += [f"task.{k}={v}" for k, v in short.items()]
        sets += ["learner.t_low=0.5", "learner.t_high=1.5", "task.recovery_time=0.2"]
        sets += ["learner.population=4", "run.episodes=4"]  # one generation of 4 plays
    config = load_run_config(overrides=sets, base=preset_config("cmaes"))
    env = PunchEnv(Jab(config.task), world=config.world)
    try:
        _, held = run_episode(env, HoldPolicy())
    finally:
        env.close()
    print(f"CoM held: left fist at {held.momentum:.3f} m/s, fell: {held.fell}")
    out = args.out or Path(tempfile.mkdtemp(prefix="jab_"))
    summary = run_training(config, out, progress=False, figures=False)
    print(
        f"learned: {summary['learned_momentum_mean']:.3f} m/s "
        f"({summary['ratio']:.2f}x the held CoM's), run folder {out}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
