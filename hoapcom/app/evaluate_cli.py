"""The command line of ``python -m hoapcom.evaluate``: its arguments, its exit codes and what
it prints, over :func:`hoapcom.app.evaluate.evaluate` (the library call; for one episode with no
run folder at all, :func:`hoapcom.sim.evaluation.evaluate_policy`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hoapcom.app.config import USER_ERRORS
from hoapcom.app.evaluate import evaluate, format_outcome
from hoapcom.app.run_folder import EXIT_CHECKPOINT, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE
from hoapcom.app.sources import add_config_arguments
from hoapcom.learn import CheckpointError, LearnError

__all__ = ["main"]


# ------------------------------------------------------------------------------ CLI
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m hoapcom.evaluate",
        description="Run one deterministic punch episode with a policy and write summary.json.",
    )
    p.add_argument(
        "--policy",
        required=True,
        help="hold | constant:V | constant:V@T0-T1 | PATH to a hoapcom.train checkpoint (.npz)",
    )
    p.add_argument(
        "--out",
        required=True,
        help="output folder (summary.json, snapshots.png); not a training run's folder",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the evaluation already in --out (without it an existing one is kept)",
    )
    p.add_argument(
        "--snapshots",
        action="store_true",
        help="also write OUT/snapshots.png: frames at run.snapshot_times (paper Fig. 6)",
    )
    look = p.add_argument_group("looking at the play (docs/viewing.md)")
    look.add_argument(
        "--video",
        action="store_true",
        help="write OUT/video.mp4 and OUT/video.gif of the episode and the stand "
        '(pip install "hoapcom[video]")',
    )
    look.add_argument(
        "--versus",
        metavar="POLICY",
        help="with --video: another policy (hold, constant:V, a checkpoint) played in the same "
        "world on the left of the frames: OUT/versus.mp4 and OUT/versus.gif",
    )
    look.add_argument(
        "--html",
        action="store_true",
        help="write OUT/replay.html, a 3D replay that opens offline "
        '(pip install "hoapcom[viewer]")',
    )
    look.add_argument(
        "--traces",
        action="store_true",
        help="write OUT/traces.pdf and OUT/traces.png: CoM, ZMP, margins, velocities, fist, ball, "
        "sole tilt",
    )
    look.add_argument(
        "--label",
        help="the policy's name on the frames and the figures (default: the policy, or the run "
        "folder, seed and checkpoint)",
    )
    look.add_argument(
        "--fps",
        type=float,
        default=30.0,
        help="frames per second of the video and the replay (default 30; the GIF has every "
        "third frame)",
    )
    add_config_arguments(
        p,
        "TOML (or a run's config.json) for the sim / balance settings; with a checkpoint its own "
        "run configuration is the base",
        "task.episode_length=4.0",
    )
    p.add_argument("--gui", action="store_true", help="open the PyBullet GUI (needs a display)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point; the exit code: 0 ok, 2 bad input, 3 checkpoint or output-folder problem."""
    args = _parser().parse_args(argv)
    try:
        summary = evaluate(
            args.policy,
            args.out,
            config_path=args.config,
            overrides=args.overrides,
            snapshots=args.snapshots,
            gui=args.gui,
            overwrite=args.overwrite,
            video=args.video,
            versus=args.versus,
            html=args.html,
            traces=args.traces,
            fps=args.fps,
            label=args.label,
        )
    except CheckpointError as exc:
        print(f"hoapcom.evaluate: checkpoint error: {exc}", file=sys.stderr)
        return EXIT_CHECKPOINT
    except (*USER_ERRORS, LearnError) as exc:  # type: ignore[misc]
        print(f"hoapcom.evaluate: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:  # the output folder: not writable, a file in the way, disk full
        print(
            f"hoapcom.evaluate: cannot write to --out {args.out}: {exc.strerror or exc} "
            f"({exc.filename or args.out}); choose a writable folder with free space",
            file=sys.stderr,
        )
        return EXIT_CHECKPOINT
    except KeyboardInterrupt:
        print("hoapcom.evaluate: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(f"policy {args.policy}:")
    print(format_outcome(summary))
    print(f"wrote {Path(args.out) / 'summary.json'}")
    if summary.get("snapshots"):
        print(f"wrote {Path(args.out) / summary['snapshots']}")
    for key in ("video", "versus", "replay", "traces"):
        for name in summary.get(key) or ():
            print(f"wrote {Path(args.out) / name}")
    return EXIT_OK
