"""Open-loop CoM-velocity profiles: what momentum the stack allows without learning.

Usage: python experiments/profile_search.py OUT.jsonl [--set SECTION.FIELD=VALUE ...]
       SPEC [SPEC ...]
Each SPEC is a ``hoapcom.sim.policies.parse_policy`` spec (``hold``, ``constant:V@T0-T1``, several
windows joined by ``+``). One JSON line per spec: momentum, hit time, falls/jumps, ZMP margin,
foot tilt and slip (degrees of tilt mean a heel left the floor: not a fall by the episode's
rule, but not "feet flat" either), CoM range and the overrides. ``--set`` takes the overrides
of ``hoapcom.train`` (e.g. ``balance.compensation.measured_zmp_gain=0.5``). One environment is
reused (its episodes are bit-identical to fresh ones). docs/reproduction.md lists the grids.

``--noise SIGMA --repeats N`` plays each profile N times with the learner's exploration added:
every 50 ms the action is the profile's velocity (0 where the profile holds: the learner has no
hold, its mean is a velocity) plus SIGMA * N(0, 1), repeat k drawing from seed k. It measures
what the learner optimises, the expected momentum under its own noise, and how often that noise
makes the robot fall. ``--noise 0`` is the same profile without noise (0 instead of hold).
"""

import argparse
import json
import math
import time

import numpy as np
from hoapcom.sim.episode import PunchEnv, run_episode
from hoapcom.sim.policies import Policy, parse_policy

from hoapcom.app.sources import add_config_arguments, load_run_config


class NoisyPolicy:
    """``base`` (None -> 0 m/s) plus Gaussian exploration noise, like the learner's actions."""

    def __init__(self, base: Policy, sigma: float, seed: int) -> None:
        self.base, self.sigma = base, sigma
        self.rng = np.random.default_rng(seed)

    def __call__(self, com_x: float, t: float) -> float:
        v = self.base(com_x, t)
        return (0.0 if v is None else v) + self.sigma * float(self.rng.standard_normal())


ap = argparse.ArgumentParser(prog="python experiments/profile_search.py")
ap.add_argument("out", help="JSON-lines file to append to")
ap.add_argument("specs", nargs="+", metavar="SPEC", help="hoapcom.sim.policies.parse_policy specs")
add_config_arguments(ap, "TOML for the sim / balance settings", "world.ball_stiffness=2e4")
ap.add_argument(
    "--noise",
    type=float,
    default=None,
    metavar="SIGMA",
    help="add the learner's exploration noise, SIGMA m/s per 50 ms step",
)
ap.add_argument(
    "--repeats",
    type=int,
    default=1,
    metavar="N",
    help="with --noise: episodes per profile (seeds 0..N-1)",
)
args = ap.parse_args()
if args.noise is not None and not (math.isfinite(args.noise) and args.noise >= 0):
    ap.error(f"--noise {args.noise}: give a standard deviation >= 0 in m/s")
if args.repeats < 1:
    ap.error(f"--repeats {args.repeats}: give at least 1 episode per profile")
out_path, specs, overrides = args.out, args.specs, args.overrides
cfg = load_run_config(args.config, overrides)
env = PunchEnv(cfg.task, cfg.balance, cfg.world)
with open(out_path, "a") as f:
    runs = [
        (spec, k) for spec in specs for k in range(args.repeats if args.noise is not None else 1)
    ]
    for spec, k in runs:
        t0 = time.perf_counter()
        policy = parse_policy(spec)
        if args.noise is not None:
            policy = NoisyPolicy(policy, args.noise, seed=k)
        _, o = run_episode(env, policy)
        row = {
            "policy": spec,
            "noise": args.noise,
            "noise_seed": k if args.noise is not None else None,
            "momentum": o.momentum,
            "hit": o.hit,
            "hit_time": o.hit_time if o.hit else None,
            "fell": o.fell,
            "jumped": o.jumped,
            "zmp_margin_min": o.zmp_margin_min,
            "foot_tilt_max_deg": o.foot_tilt_max_deg,
            "foot_slip_max_m": o.foot_slip_max_m,
            "com_x_max": o.com_x_max,
            "com_x_min": o.com_x_min,
            "overrides": overrides,
            "wall_seconds": time.perf_counter() - t0,
        }
        f.write(json.dumps(row) + "\n")
        f.flush()
        print(
            f"{spec:50s} {o.momentum:.4f} fell={o.fell} tilt={o.foot_tilt_max_deg:.1f}deg "
            f"hit={row['hit_time']}",
            flush=True,
        )
env.close()
