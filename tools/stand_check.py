"""Does a trained policy leave the robot standing? Play each seed's final checkpoint with the
recovery stand after the episode (``task.recovery_time``) and write one JSON line per seed.

Usage: python tools/stand_check.py OUT.jsonl RUN [RUN ...] [--recovery SECONDS]
       [--checkpoint best.npz] [--set ...]

The paper's episode ends at ``sim.episode_length`` (4.5 s), about 0.7 s after the hit; a policy
can end it with the CoM thrown past the toe edge and get no fall. Here each
``RUN/seed_N/checkpoint.npz`` is played deterministically under its run's own configuration
plus ``task.recovery_time`` (default 1 s: the CoM brought back to its start, the fist still) and
the line records whether the robot fell in that stand, with the episode's momentum (which the
stand does not change) and the linear-inverted-pendulum capture point ``x + v / omega`` of the
CoM at the end of the episode (``omega = sqrt(g / z_com)``, v from the last 50 ms): past the toe
edge, no ankle strategy can stop it. ``--set`` (and ``--config``) change the sim or balance
settings on top of each run's configuration, as in ``python -m hoapcom.evaluate``.
``--checkpoint best.npz`` plays each seed's best standing evaluation (``hoapcom.best_policy``)
instead of its final checkpoint, ``--checkpoint averaged.npz`` its tail-averaged policy
(``hoapcom.tail_average``).
"""

import argparse
import json
import math
import sys
import time
from pathlib import Path

from hoapcom.learn import CheckpointError
from hoapcom.sim.episode import run_episode

from hoapcom.app.adapters import LearnedPolicy, build_env, make_scaler
from hoapcom.app.checkpoints import read_seed_checkpoint
from hoapcom.app.config import USER_ERRORS, add_config_arguments
from hoapcom.app.evaluate import checkpoint_run_config
from hoapcom.app.run_folder import finite_json
from hoapcom.control.pendulum import capture_point

ap = argparse.ArgumentParser(prog="python tools/stand_check.py")
ap.add_argument("out", type=Path, help="JSON-lines file, one line per seed (appended)")
ap.add_argument("runs", type=Path, nargs="+", help="run folders with seed_N/checkpoint.npz")
ap.add_argument(
    "--checkpoint",
    default="checkpoint.npz",
    metavar="NAME",
    help="which file of each seed_N/ to play: checkpoint.npz (default, the final policy), "
    "best.npz (the best standing evaluation) or averaged.npz (the tail-averaged policy)",
)
ap.add_argument("--recovery", type=float, default=1.0, metavar="SECONDS", help="default 1")
add_config_arguments(ap, "TOML applied on top of each run's configuration", "task.fall_margin=0.02")
args = ap.parse_args()
if not (math.isfinite(args.recovery) and args.recovery > 0):
    ap.error(f"--recovery {args.recovery}: give a positive number of seconds")
jobs = []
for run in args.runs:
    paths = sorted(run.glob(f"seed_*/{args.checkpoint}"))
    if not paths:
        hint = (
            ""
            if args.checkpoint == "checkpoint.npz"
            else "; best.npz and averaged.npz need run.eval_every > 0"
        )
        ap.error(
            f"{run}: no seed_N/{args.checkpoint} in it (give a hoapcom.train run folder{hint})"
        )
    jobs += [(run, p) for p in paths]
BAD_INPUT: tuple[type[Exception], ...] = (*USER_ERRORS, CheckpointError)
overrides = [*args.overrides, f"task.recovery_time={args.recovery}"]
for run, path in jobs:
    try:
        ckpt = read_seed_checkpoint(path)
        config = checkpoint_run_config(ckpt, args.config, overrides)
    except BAD_INPUT as exc:  # bad input: say what, without a traceback
        ap.error(f"{path}: {exc}")
    t0 = time.perf_counter()
    env = build_env(config)
    try:
        transitions, out = run_episode(env, LearnedPolicy(ckpt.policy(), make_scaler(config)))
        z_com = float(env.com0[2])  # m, the soles are on the floor (z = 0)
        toe = float(env.polygon[:, 0].max()) - env.poly_centre_x
    finally:
        env.close()
    # the linear-inverted-pendulum capture point at the end of the episode, from its last 50 ms
    # (NaN, written as null, if the robot fell inside the episode)
    v_end = (out.com_x_end - transitions[-1].com_x) / config.task.learning_dt
    capture = capture_point(out.com_x_end, v_end, z_com)
    row = {
        "run": str(run),
        "seed": ckpt.seed,
        "episode": ckpt.episode,
        "checkpoint": path.name,
        "recovery_time": args.recovery,
        "momentum": out.momentum,
        "stands": not (out.fell or out.jumped),
        "fell_in_recovery": out.fell_in_recovery,
        "fell_in_episode": (out.fell or out.jumped) and not out.fell_in_recovery,
        "end_seconds": out.sim_seconds,
        "com_x_end_m": out.com_x_end,
        "com_vx_end_m_s": v_end,
        "capture_point_end_m": capture,
        "toe_edge_m": toe,
        "foot_tilt_max_deg": out.foot_tilt_max_deg,
        "max_foot_tilt_deg_rule": config.task.max_foot_tilt_deg,
        "overrides": args.overrides,
        "wall_seconds": time.perf_counter() - t0,
    }
    with args.out.open("a") as f:
        f.write(json.dumps(finite_json(row)) + "\n")
    verdict = "stands" if row["stands"] else f"falls at {out.sim_seconds:.2f} s"
    print(f"{run} seed {ckpt.seed}: {out.momentum:.4f} kg m/s, {verdict}", file=sys.stderr)
