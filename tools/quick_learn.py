"""Minimal learning driver used for the first learner sweep (docs/learning.md).

Usage: python tools/quick_learn.py SIGMA ETA EPISODES SEED OUT.jsonl
One JSON line per episode (return, momentum, fell, jumped, wall seconds; every 25 episodes the
deterministic policy's momentum). It wires learn.ActorCritic to sim.PunchEnv exactly as
hoapcom.train does (same state scaling, same defaults); use hoapcom.train for real runs.
"""

import json
import sys
import time

import numpy as np

from learn import ActorCritic, AffineStateScaler, LearnerConfig
from sim.config import SimConfig
from sim.episode import PunchEnv

sigma = float(sys.argv[1])
eta = float(sys.argv[2])
n = int(sys.argv[3])
seed = int(sys.argv[4])
out = sys.argv[5]
cfg = LearnerConfig(sigma=sigma, eta=eta)
rng = np.random.default_rng(seed)
ac = ActorCritic(cfg, rng)
env = PunchEnv(SimConfig())
sc = AffineStateScaler(x_range_m=(-0.047, 0.047))


class Adapter:
    def reset(self, seed):
        s = env.reset(seed)
        return sc.state(s[0], s[1])

    def step(self, a):
        s, r, d, i = env.step(a)
        return sc.state(s[0], s[1]), r, d, i


ad = Adapter()
f = open(out, "w")
for ep in range(n):
    t = time.perf_counter()
    st = ac.run_episode(ad, rng)
    o = env.outcome
    rec = dict(
        ep=ep,
        ret=st.episode_return,
        mom=o.momentum,
        fell=o.fell,
        jumped=o.jumped,
        wall=time.perf_counter() - t,
    )
    if ep % 25 == 24:
        ev = ac.evaluate_episode(ad, 0)
        rec["det_mom"] = env.outcome.momentum
        rec["det_fell"] = env.outcome.fell
        rec["theta_mean"] = float(np.mean(ac.theta))
        rec["theta_max"] = float(np.max(np.abs(ac.theta)))
    f.write(json.dumps(rec) + "\n")
    f.flush()
