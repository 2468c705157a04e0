"""The command line of ``python -m hoapcom.sweep SWEEP.toml``, over
:func:`hoapcom.app.sweep.load_sweep` and :func:`hoapcom.app.sweep.run_sweep` (see
:mod:`hoapcom.app.sweep` for the sweep file and what a sweep writes)."""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from hoapcom.app.config import RunConfigError
from hoapcom.app.run_folder import EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE
from hoapcom.app.sweep import load_sweep, run_sweep
from hoapcom.app.train import TrainError
from hoapcom.app.train_cli import add_backend_arguments, check_backend_arguments, default_workers

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m hoapcom.sweep",
        description="Train one run folder per point of a sweep over configuration fields; "
        "re-run the same command to continue an interrupted sweep.",
        epilog="Exit codes: 0 ok, 2 bad sweep file or usage, 130 interrupted, else the first "
        "failed point's code (1 crash, 3 checkpoint, 4 divergence).",
    )
    p.add_argument("sweep", type=Path, help="the sweep file (TOML: [sweep] [set] [grid]|[random])")
    p.add_argument("--out", type=Path, help="sweep folder (default runs/sweeps/<file name>)")
    p.add_argument("--workers", type=int, default=None, help="workers of each point's run")
    add_backend_arguments(p)
    p.add_argument("--dry-run", action="store_true", help="list the points and stop")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--no-figures", action="store_true", help="no figures in the point folders")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code (see the module docstring)."""
    args = _parser().parse_args(argv)
    bad = check_backend_arguments(args)
    if bad:
        print(f"hoapcom.sweep: error: {bad}", file=sys.stderr)
        return EXIT_USAGE
    try:
        sweep = load_sweep(args.sweep)
    except RunConfigError as exc:
        print(f"hoapcom.sweep: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    out = args.out or Path("runs") / "sweeps" / args.sweep.stem
    if args.dry_run:
        for p in sweep.points:
            print(f"{out / p.name}  {p.config.describe()}")
        return EXIT_OK
    try:
        workers = default_workers(args)
        rows = run_sweep(
            sweep,
            out,
            workers=workers,
            backend=args.backend,
            ray_address=args.ray_address,
            progress=not args.no_progress,
            figures=not args.no_figures,
        )
    except KeyboardInterrupt:
        print(
            f"hoapcom.sweep: interrupted; continue with the same command (python -m "
            f"hoapcom.sweep {args.sweep} --out {out})",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    except TrainError as exc:
        print(f"hoapcom.sweep: error: {exc}", file=sys.stderr)
        return exc.exit_code
    print(f"sweep: {len(rows)} points -> {out / 'sweep.csv'}, {out / 'sweep.png'}")
    for r in rows:
        ratio = r.get("ratio_mean")
        text = f"{ratio:.2f}x +- {r['ratio_std']:.2f}" if ratio is not None else r["status"]
        print(f"  {r['folder']}: {text}")
    failed = [r for r in rows if r["status"] != "done"]
    if failed:
        m = re.search(r"exit (\d+)", failed[0]["status"])
        return int(m.group(1)) if m else 1
    return EXIT_OK
