"""Does a trained policy still stand on a perturbed simulation? ``python -m hoapcom.robustness``.

Usage::

    python -m hoapcom.robustness RUN [RUN ...] [--checkpoint best.npz] [--perturbation kp250]
    python -m hoapcom.robustness RUN --test-worlds [N] [--test-seed S] [--sweep [STEPS]]

Each seed's policy (``RUN/seed_N/checkpoint.npz``, the final one, by default; ``best.npz`` or
``averaged.npz`` with ``--checkpoint``) is played deterministically on each perturbation of its
run's own configuration, always with the stand after the episode and the heel rule of the
from-zero target (a fall or jump in the episode or in the stand, or a sole tilting more than
``--max-tilt`` degrees, and the policy does not stand):

=============  ======================================================================
nominal        as trained, with a 1 s stand
stand2s        a 2 s stand
friction0.7    floor friction 0.7 instead of 1.0
floor2e4       a softer floor: 2e4 N/m per contact point instead of 3e4
kp250          softer servos: 250 N m/rad instead of 300
ball1.2x       a heavier target: 1.2x the run's ball mass (the punch's ball: 0.12 kg
               instead of 0.1; the bag: 0.6 kg instead of 0.5)
=============  ======================================================================

One JSON line per seed goes to ``RUN/robustness/PERTURBATION_CHECKPOINT.jsonl`` (the file is
replaced): the momentum (the stand does not change it), whether the robot stands, where it
fell, the largest sole tilt, and the linear-inverted-pendulum capture point ``x + v / omega``
of the CoM at the end of the episode (``omega = sqrt(g / z_com)``, v from its last 50 ms): past
the toe edge no ankle strategy can stop it. ``python -m hoapcom.compare`` counts the lines.
``--set`` (and ``--config``) change the world, task or balance settings on top of each run's
configuration and of the perturbation, as in ``python -m hoapcom.evaluate``.

``--test-worlds N`` (50 when given bare) plays each seed's policy on N worlds drawn from the run's
``[uncertainty]`` ranges with a held-out test seed, and ``--sweep STEPS`` (4 when bare) moves each
of those parameters alone to the edges of its range (:mod:`hoapcom.app.held_out`); with either
of them the six perturbations are played only if ``--perturbation`` names them.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hoapcom.app.checkpoints import read_seed_checkpoint
from hoapcom.app.config import USER_ERRORS
from hoapcom.app.evaluate import checkpoint_run_config
from hoapcom.app.held_out import play_sweep, play_test_worlds
from hoapcom.app.policy_plays import play_seed_rows, seed_files, stand_rule
from hoapcom.app.run_folder import (
    EXIT_OK,
    EXIT_USAGE,
    RunFolder,
    write_text_atomic,
)
from hoapcom.app.sources import add_config_arguments
from hoapcom.app.task_reference import JUDGED_TILT_DEG
from hoapcom.learn import CheckpointError
from hoapcom.sim.config import WorldConfig
from hoapcom.sim.uncertainty import TEST_SEED

#: the perturbations, as --set overrides on top of the run's configuration; a perturbation of
#: the task's target is a factor on the run's own value (a (field, factor) pair of ``world``)
PERTURBATIONS: dict[str, tuple[str, ...] | tuple[tuple[str, float]]] = {
    "nominal": (),
    "stand2s": ("task.recovery_time=2.0",),
    "friction0.7": ("world.floor_friction=0.7",),
    "floor2e4": ("world.floor_stiffness=2e4",),
    "kp250": ("world.pd_kp=250.0",),
    "ball1.2x": (("ball_mass", 1.2),),
}


def perturbation_overrides(name: str, world: WorldConfig, extra: Sequence[str] = ()) -> list[str]:
    """The ``--set`` overrides of one perturbation on top of a run whose world is ``world``
    (with the user's ``extra`` applied), in the order they apply: a fixed value before the
    user's overrides, which may change it; a factor on the world's value after them, applied to
    the world as the user set it (written so that it reads back exactly)."""
    fixed, scaled = [], []
    for item in PERTURBATIONS[name]:
        if isinstance(item, str):
            fixed.append(item)
        else:
            field, factor = item
            scaled.append(f"world.{field}={factor * getattr(world, field)!r}")
    return [*fixed, *extra, *scaled]


CHECKPOINTS = ("checkpoint.npz", "best.npz", "averaged.npz")


def check_run(
    run: Path,
    checkpoint: str = "checkpoint.npz",
    perturbations: list[str] | None = None,
    *,
    recovery: float = 1.0,
    max_tilt: float = JUDGED_TILT_DEG,
    extra: list[str] | None = None,
    config_path: str | None = None,
    log: Any = None,
) -> dict[str, list[dict[str, Any]]]:
    """Play every seed of a run on each perturbation; writes RUN/robustness/*.jsonl. A factor
    (``ball1.2x``) scales each seed's own world, with ``extra`` on it."""
    paths = seed_files(run, checkpoint)
    rule = stand_rule(recovery, max_tilt)
    worlds = [
        checkpoint_run_config(read_seed_checkpoint(p), config_path, [*rule, *(extra or [])]).world
        for p in paths
    ]
    results = {}
    for name in list(PERTURBATIONS) if perturbations is None else perturbations:
        plays = [
            (p, [*rule, *perturbation_overrides(name, world, extra or [])])
            for p, world in zip(paths, worlds, strict=True)
        ]
        rows = play_seed_rows(plays, config_path)  # a run's seeds share their world: one env
        out = RunFolder(run).robustness_jsonl(name, Path(checkpoint).stem)
        write_text_atomic(out, "".join(json.dumps(r) + "\n" for r in rows))
        results[name] = rows
        if log is not None:
            verdicts = ", ".join(f"{r['momentum']:.4f}{'' if r['stands'] else ' F'}" for r in rows)
            n = sum(r["stands"] for r in rows)
            log(f"{run} {name} {checkpoint}: {n}/{len(rows)} stand ({verdicts})")
    return results


def main(argv: list[str] | None = None) -> int:
    """Entry point: 0 ok, 2 bad input."""
    ap = argparse.ArgumentParser(
        prog="python -m hoapcom.robustness",
        description="Play each seed's policy on perturbed simulations, with the stand after "
        "the episode and the heel rule; one JSON-lines file per perturbation in RUN/robustness/.",
    )
    ap.add_argument("runs", type=Path, nargs="+", help="hoapcom.train run folders")
    ap.add_argument(
        "--checkpoint",
        choices=CHECKPOINTS,
        default="checkpoint.npz",
        help="which file of each seed_N/ to play (default: the final policy)",
    )
    ap.add_argument(
        "--perturbation",
        action="append",
        choices=sorted(PERTURBATIONS),
        help="only these (repeatable; default: all six)",
    )
    ap.add_argument(
        "--recovery",
        type=float,
        default=1.0,
        metavar="SECONDS",
        help="the stand after the episode (default 1 s)",
    )
    ap.add_argument(
        "--max-tilt",
        type=float,
        default=JUDGED_TILT_DEG,
        metavar="DEG",
        help=f"a sole tilting more than this is a fall (default {JUDGED_TILT_DEG:g} deg)",
    )
    ap.add_argument(
        "--test-worlds",
        type=int,
        nargs="?",
        const=50,
        metavar="N",
        help="also play N held-out worlds drawn from the run's [uncertainty] ranges (50 if no N "
        "is given): RUN/robustness/held_out/",
    )
    ap.add_argument(
        "--test-seed",
        type=int,
        default=TEST_SEED,
        metavar="S",
        help=f"the held-out worlds' seed, on a stream no training uses (default {TEST_SEED})",
    )
    ap.add_argument(
        "--sweep",
        type=int,
        nargs="?",
        const=4,
        metavar="STEPS",
        help="also move each [uncertainty] parameter alone to the edges of its range in STEPS "
        "points per side (4 if none is given): RUN/robustness/sweep/",
    )
    ap.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="processes for the held-out worlds and the sweep (default: every core)",
    )
    add_config_arguments(ap, "TOML applied on top of each run's configuration", "world.pd_kp=280")
    args = ap.parse_args(argv)
    if not (math.isfinite(args.recovery) and args.recovery > 0):
        ap.error(f"--recovery {args.recovery}: give a positive number of seconds")
    if args.test_worlds is not None and args.test_worlds < 1:
        ap.error(f"--test-worlds {args.test_worlds}: give a number of worlds >= 1")
    if args.sweep is not None and args.sweep < 1:
        ap.error(f"--sweep {args.sweep}: give a number of steps per side >= 1")
    if args.workers < 1:
        ap.error(f"--workers {args.workers}: give at least 1")
    held = args.test_worlds is not None or args.sweep is not None
    perturbations = args.perturbation if args.perturbation or not held else []
    log = lambda s: print(s, file=sys.stderr)  # noqa: E731
    try:
        for run in args.runs:
            check_run(
                run,
                args.checkpoint,
                perturbations,
                recovery=args.recovery,
                max_tilt=args.max_tilt,
                extra=args.overrides,
                config_path=args.config,
                log=log,
            )
            if not held:
                continue
            paths = seed_files(run, args.checkpoint)
            rule = stand_rule(args.recovery, args.max_tilt)
            common = {"extra": args.overrides, "config_path": args.config, "workers": args.workers}
            if args.test_worlds is not None:
                play_test_worlds(
                    run, paths, rule, args.test_worlds, seed=args.test_seed, log=log, **common
                )
            if args.sweep is not None:
                play_sweep(run, paths, rule, args.sweep, log=log, **common)
    except (*USER_ERRORS, CheckpointError) as exc:  # type: ignore[misc]
        print(f"hoapcom.robustness: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    return EXIT_OK
