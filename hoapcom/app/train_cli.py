"""The command line of the training job: ``python -m hoapcom.train``.

Parses the options (:func:`main`), applies the preset, ``--config``, ``--set``, ``--episodes``
and ``--seeds`` in that order, runs :func:`hoapcom.app.train.run_training`, maps its errors to
the documented exit codes and prints the summary. ``python -m hoapcom.train --help`` lists the
options; the usage examples and the run folder's layout are in :mod:`hoapcom.app.train`.

Exit codes: 0 done; 2 bad configuration or usage (also: ``--backend ray`` without Ray
installed, or a ``--ray-address`` nothing answers at); 3 missing / corrupt checkpoint or run
folder; 4 the learner diverged (NaN); 1 a seed crashed; 130 interrupted.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from datetime import datetime
from pathlib import Path
from typing import Any

from hoapcom.app.backends import BACKENDS, backend_named
from hoapcom.app.config import USER_ERRORS, RunConfig, RunConfigError
from hoapcom.app.run_folder import (
    EXIT_CHECKPOINT,
    EXIT_DIVERGED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    TrainError,
)
from hoapcom.app.sources import (
    DEFAULT_PRESET,
    PRESETS,
    add_config_arguments,
    load_run_config,
    parse_seeds,
    preset_config,
)
from hoapcom.app.summary import print_summary
from hoapcom.app.train import RunFailed, run_training
from hoapcom.learn import CheckpointError, DivergenceError, LearnError

__all__ = ["main"]


class _Terminated(KeyboardInterrupt):
    """SIGTERM, turned into an interrupt so workers are stopped and files merged."""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m hoapcom.train",
        description="Learn the forward CoM velocity of the HOAP-2 punch (Matsubara et al., "
        f"ICRA 2007). The default is the {DEFAULT_PRESET} preset (separable CMA-ES from zero, "
        "5 seeds x 800 episodes); --preset paper is the paper's protocol (its actor-critic, "
        "3000 episodes x 5 seeds).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Precedence: defaults < --config FILE < --set < --episodes/--seeds. "
        "Exit codes: 0 ok, 2 bad input, 3 checkpoint/run-folder problem, 4 divergence (NaN), "
        "1 crash, 130 interrupted.",
    )
    p.add_argument(
        "--episodes",
        type=int,
        help="episodes per seed (run.episodes; default preset 800, paper 3000)",
    )
    p.add_argument("--seeds", help="seeds, e.g. 0,1,2 or 0-4 (run.seeds; paper 5 seeds)")
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="parallel workers: one seed each (actor-critic) or one play each (episodic "
        "learners) (default: the number of CPUs, of the cluster with --backend ray)",
    )
    add_backend_arguments(p)
    p.add_argument("--out", help="run folder (default runs/<YYYYmmdd-HHMMSS>)")
    p.add_argument(
        "--resume",
        nargs="?",
        const=True,
        default=False,
        metavar="DIR",
        help="continue the run in DIR (or --out) from its checkpoints; --episodes/--seeds may "
        "extend it, and --set learner.restart_episodes=N add CMA-ES's local restart to seeds "
        "that have trained at most N episodes",
    )
    p.add_argument(
        "--init-from",
        metavar="DIR",
        help="start each seed from the weights of DIR/seed_N/checkpoint.npz, e.g. a second "
        "phase with a smaller sigma (run.init_from)",
    )
    p.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        help="the configuration a new run starts from, before --config and --set: "
        + "; ".join(f"{k}: {v}" for k, v in sorted(PRESETS.items()))
        + f" (default: {DEFAULT_PRESET})",
    )
    add_config_arguments(
        p, "TOML file: [run] [learner] [world] [task] [balance] [uncertainty]", "learner.eta=0.1"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-figures", action="store_true", help="do not draw the PNG figures")
    return p


def add_backend_arguments(p: argparse.ArgumentParser) -> None:
    """``--backend`` and ``--ray-address`` (shared with ``python -m hoapcom.sweep``)."""
    p.add_argument(
        "--backend",
        choices=list(BACKENDS),
        default="local",
        help="where the workers run: local = spawned processes on this machine (default); "
        'ray = a Ray cluster (pip install "hoapcom[ray]"; docs/distributed.md)',
    )
    p.add_argument(
        "--ray-address",
        metavar="ADDR",
        help="with --backend ray: auto (the cluster started here with `ray start --head`) or "
        "HOST:PORT of its head node (default: RAY_ADDRESS, else a Ray instance started for "
        "this run)",
    )


def check_backend_arguments(args: argparse.Namespace) -> str | None:
    """An error message if --ray-address is given without --backend ray."""
    if args.ray_address and args.backend != "ray":
        return f"--ray-address {args.ray_address} needs --backend ray"
    return None


def default_workers(args: argparse.Namespace) -> int:
    """--workers, else the CPUs of this machine (local) or of the cluster (ray; connects)."""
    if args.workers is not None:
        return int(args.workers)
    backend = backend_named(args.backend)
    backend.connect(args.ray_address)
    return backend.cpus()


def _apply_cli(config: RunConfig, args: argparse.Namespace, base_given: bool) -> RunConfig:
    """--config and --set onto config (when base_given), then --episodes / --seeds / --init-from."""
    if base_given:
        config = load_run_config(args.config, args.overrides, base=config)
    changes: dict[str, Any] = {}
    if args.episodes is not None:
        changes["episodes"] = args.episodes
    if args.seeds is not None:
        changes["seeds"] = parse_seeds(args.seeds)
    if args.init_from is not None:
        changes["init_from"] = args.init_from
    if changes:
        try:
            config = config.replace(**changes)
        except RunConfigError as exc:
            raise RunConfigError(f"command line: {exc}", field=exc.field) from None
    return config


def _on_sigterm(signum: int, frame: Any) -> None:
    raise _Terminated()


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code (see the module docstring)."""
    args = _parser().parse_args(argv)
    # Children inherit this: numpy's BLAS threads would steal the cores from PyBullet.
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    bad = check_backend_arguments(args)
    if bad:
        print(f"hoapcom.train: error: {bad}", file=sys.stderr)
        return EXIT_USAGE
    if args.resume is not False and args.preset is not None:
        print(
            f"hoapcom.train: error: --preset {args.preset} with --resume: a resumed run keeps "
            "its own config.json; a preset only starts new runs",
            file=sys.stderr,
        )
        return EXIT_USAGE
    if args.resume is not False:
        out = args.resume if isinstance(args.resume, str) else args.out
        if out is None:
            print(
                "hoapcom.train: error: --resume needs the run folder: --resume DIR or --out DIR",
                file=sys.stderr,
            )
            return EXIT_USAGE
        if isinstance(args.resume, str) and args.out and Path(args.out) != Path(args.resume):
            print(
                f"hoapcom.train: error: --resume {args.resume} and --out {args.out} disagree",
                file=sys.stderr,
            )
            return EXIT_USAGE
    else:
        if args.out is not None and not args.out.strip():
            print("hoapcom.train: error: --out is empty: give a folder", file=sys.stderr)
            return EXIT_USAGE
        out = args.out or str(Path("runs") / datetime.now().strftime("%Y%m%d-%H%M%S"))
    old_handler = None
    if _in_main_thread():
        old_handler = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        if args.resume is not False:
            config = RunConfig()  # replaced by the stored one

            def overrides(stored: RunConfig) -> RunConfig:
                return _apply_cli(stored, args, base_given=bool(args.config or args.overrides))
        else:
            config = _apply_cli(preset_config(args.preset or DEFAULT_PRESET), args, True)
            overrides = None  # type: ignore[assignment]
        workers = default_workers(args)
        summary = run_training(
            config,
            out,
            resume=args.resume is not False,
            resume_overrides=overrides,
            workers=workers,
            progress=not args.no_progress,
            figures=not args.no_figures,
            backend=args.backend,
            ray_address=args.ray_address,
        )
    except KeyboardInterrupt:
        print(
            f"hoapcom.train: interrupted; every seed keeps its last checkpoint (at most "
            f"run.checkpoint_every episodes lost). Continue with: python -m hoapcom.train "
            f"--resume {out}",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    except RunFailed as exc:
        for line in str(exc).splitlines():
            print(f"hoapcom.train: error: {line}", file=sys.stderr)
        return exc.exit_code
    except TrainError as exc:
        print(f"hoapcom.train: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except CheckpointError as exc:
        print(f"hoapcom.train: checkpoint error: {exc}", file=sys.stderr)
        return EXIT_CHECKPOINT
    except DivergenceError as exc:
        print(f"hoapcom.train: error: {exc}", file=sys.stderr)
        return EXIT_DIVERGED
    except (*USER_ERRORS, LearnError) as exc:  # type: ignore[misc]
        print(f"hoapcom.train: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:  # the run folder: a file in the way, read-only, the disk full
        print(
            f"hoapcom.train: error: cannot write the run folder {out}: {exc.strerror or exc} "
            f"({exc.filename or out}). Choose a writable --out with free space; the checkpoints "
            f"already written stay valid (continue with --resume {out})",
            file=sys.stderr,
        )
        return EXIT_CHECKPOINT
    finally:
        if old_handler is not None:
            signal.signal(signal.SIGTERM, old_handler)
    print_summary(summary, Path(out))
    return EXIT_OK


def _in_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()
