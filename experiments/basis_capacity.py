"""What can a basis hold? Fit known policies into it by imitation and play the fits.

Usage: python experiments/basis_capacity.py OUT.jsonl SOURCE.npz [SOURCE.npz ...]
       --basis 5x12@2.0-4.0u --basis 10x20 [--rounds 5] [--ridge 1e-4] [--set ...]

Each SOURCE is a seed checkpoint (its policy is the one imitated); each ``--basis`` is
``NXxNT``, optionally ``@TLOW-THIGH`` (the time box, s) and ``u`` (Gaussians not normalised).
The fit is DAgger-style: round 0 plays the source and records the states it visits; each round
fits the basis' weights by least squares (``hoapcom.learn.fit_weights``) to the source's
actions at every state recorded so far, plays the fit, and adds the states it visits. Every
play uses the source run's configuration with ``--set`` on top (for the comparison of bases,
``task.recovery_time=1.0`` and ``task.max_foot_tilt_deg=2.0``: the from-zero rule). One JSON
line per (source, basis, round) is appended to OUT.jsonl: momentum, ratio to the source's,
whether it stood, the largest sole tilt.
"""

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np
from hoapcom.learn import DeterministicPolicy, GaussianBasis, fit_weights

from hoapcom.app.adapters import LearnedPolicy, build_env, make_scaler
from hoapcom.app.checkpoints import read_seed_checkpoint
from hoapcom.app.config import USER_ERRORS
from hoapcom.app.rollouts import play
from hoapcom.app.sources import add_config_arguments, load_run_config

BASIS = re.compile(r"^(\d+)x(\d+)(?:@([0-9.]+)-([0-9.]+))?(u?)$")

ap = argparse.ArgumentParser(prog="python experiments/basis_capacity.py")
ap.add_argument("out", type=Path, help="JSON-lines file (appended)")
ap.add_argument("sources", type=Path, nargs="+", help="seed checkpoints whose policy to imitate")
ap.add_argument("--basis", action="append", required=True, help="NXxNT[@TLOW-THIGH][u]")
ap.add_argument("--rounds", type=int, default=5, help="fit-and-play rounds (default 5)")
ap.add_argument("--ridge", type=float, default=1e-4, help="ridge of the fit (default 1e-4)")
add_config_arguments(ap, "TOML on top of each source's configuration", "task.recovery_time=1")
args = ap.parse_args()
bases = []
for spec in args.basis:
    m = BASIS.match(spec)
    if m is None:
        ap.error(f"--basis {spec!r}: expected NXxNT[@TLOW-THIGH][u], e.g. 5x12@2.0-4.0u")
    nx, nt, lo, hi, u = m.groups()
    box = {} if lo is None else {"t_low": float(lo), "t_high": float(hi)}
    bases.append((spec, {"n_basis_x": int(nx), "n_basis_t": int(nt), "normalized": not u, **box}))
for src in args.sources:
    try:
        ck = read_seed_checkpoint(src)
        config = load_run_config(args.config, args.overrides, base=ck.config)
    except USER_ERRORS as exc:  # type: ignore[misc]
        ap.error(f"{src}: {exc}")
    env, scaler = build_env(config), make_scaler(config)
    try:
        source = ck.policy()
        o0, traj = play(env, LearnedPolicy(source, scaler))
        print(f"{src}: {o0['momentum']:.4f} kg m/s, fell {o0['fell']}", file=sys.stderr)
        for spec, changes in bases:
            lc = config.learner.replace(**changes)
            basis = GaussianBasis.from_config(lc)
            states = [scaler.state(x, t) for x, t in zip(traj["com_x_m"], traj["t"], strict=True)]
            for rnd in range(args.rounds):
                X = np.array(states)
                y = np.array([source.mean_action(s) for s in X])
                theta = fit_weights(basis, X, y, ridge=args.ridge)
                o, tr = play(env, LearnedPolicy(DeterministicPolicy(lc, theta), scaler))
                row = {
                    "source": str(src),
                    "basis": spec,
                    "round": rnd,
                    "momentum": o["momentum"],
                    "ratio_to_source": o["momentum"] / o0["momentum"] if o0["momentum"] else None,
                    "stands": not (o["fell"] or o["jumped"]),
                    "foot_tilt_max_deg": o["foot_tilt_max_deg"],
                    "source_momentum": o0["momentum"],
                    "source_stands": not (o0["fell"] or o0["jumped"]),
                }
                with args.out.open("a") as f:
                    f.write(json.dumps(row) + "\n")
                states += [scaler.state(x, t) for x, t in zip(tr["com_x_m"], tr["t"], strict=True)]
    finally:
        env.close()
