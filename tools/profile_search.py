"""Open-loop CoM-velocity profiles: what momentum the stack allows without learning.

Usage: python tools/profile_search.py OUT.jsonl SPEC [SPEC ...]
Each SPEC is a ``sim.policies.parse_policy`` spec (``hold``, ``constant:V@T0-T1``, several
windows joined by ``+``). One JSON line per spec: momentum, hit time, falls/jumps, ZMP margin,
CoM range. One environment is reused (episodes are bit-identical to fresh ones). The grid used in
docs/reproduction.md ("what limits the ratio") is in its command table.
"""

import json
import sys
import time

from sim.config import SimConfig
from sim.episode import PunchEnv, run_episode
from sim.policies import parse_policy

out_path, specs = sys.argv[1], sys.argv[2:]
env = PunchEnv(SimConfig())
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
            "com_x_max": o.com_x_max,
            "com_x_min": o.com_x_min,
            "wall_seconds": time.perf_counter() - t0,
        }
        f.write(json.dumps(row) + "\n")
        f.flush()
        print(f"{spec:45s} {o.momentum:.4f} fell={o.fell} hit={row['hit_time']}", flush=True)
env.close()
