"""Open-loop CoM-velocity profiles: what momentum the stack allows without learning.

Usage: python tools/profile_search.py OUT.jsonl [--set SECTION.FIELD=VALUE ...] SPEC [SPEC ...]
Each SPEC is a ``sim.policies.parse_policy`` spec (``hold``, ``constant:V@T0-T1``, several
windows joined by ``+``). One JSON line per spec: momentum, hit time, falls/jumps, ZMP margin,
foot tilt and slip (degrees of tilt mean a heel left the floor: not a fall by the episode's
rule, but not "feet flat" either), CoM range and the overrides. ``--set`` takes the overrides
of ``hoapcom.train`` (e.g. ``balance.compensation.measured_zmp_gain=0.5``). One environment is
reused (its episodes are bit-identical to fresh ones). docs/reproduction.md lists the grids.
"""

import argparse
import json
import time

from hoapcom.config import add_config_arguments, load_run_config
from sim.episode import PunchEnv, run_episode
from sim.policies import parse_policy

ap = argparse.ArgumentParser(prog="python tools/profile_search.py")
ap.add_argument("out", help="JSON-lines file to append to")
ap.add_argument("specs", nargs="+", metavar="SPEC", help="sim.policies.parse_policy specs")
add_config_arguments(ap, "TOML for the sim / balance settings", "sim.ball_stiffness=2e4")
args = ap.parse_args()
out_path, specs, overrides = args.out, args.specs, args.overrides
cfg = load_run_config(args.config, overrides)
env = PunchEnv(cfg.sim, cfg.balance)
with open(out_path, "a") as f:
    for spec in specs:
        t0 = time.perf_counter()
        _, o = run_episode(env, parse_policy(spec))
        row = {
            "policy": spec,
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
