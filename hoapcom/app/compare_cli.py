"""The command line of ``python -m hoapcom.compare OUT RUN [RUN ...]``, over
:func:`hoapcom.app.compare.write_comparison` (see :mod:`hoapcom.app.compare` for the columns)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hoapcom.app.compare import CompareError, table, write_comparison
from hoapcom.app.run_folder import EXIT_OK, EXIT_USAGE

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """Entry point: 0 ok, 2 bad input."""
    p = argparse.ArgumentParser(
        prog="python -m hoapcom.compare",
        description="Compare finished training runs: one table and one figure of learning curves.",
    )
    p.add_argument("out", type=Path, help="folder for comparison.md/.json, learning_curves.*")
    p.add_argument("runs", type=Path, nargs="+", help="finished hoapcom.train run folders")
    args = p.parse_args(argv)
    try:
        rows = write_comparison(args.out, args.runs)
    except CompareError as exc:
        print(f"hoapcom.compare: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    print(table(rows))
    return EXIT_OK
