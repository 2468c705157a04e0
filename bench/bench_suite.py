"""Wall time of the test suite (what CI runs): in one process against one worker per core.

    python bench/bench_suite.py [--out bench/results/suite.json] [-- PYTEST_ARGS ...]

Runs ``python -m pytest -q`` of this checkout twice, one after the other in one sitting:
``-n 0`` (every test in one process) and the suite's own setting (``addopts`` in
pyproject.toml: one worker per core, each test module on one worker). Both runs select the same
tests (``-m 'not slow'``); any further arguments after ``--`` go to both. Records each run's
wall time and its passed, skipped and failed counts, and their ratio. Run it on idle cores:
the two runs share the machine with nothing else, so their ratio is what the workers buy.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine, table, write_json  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
CASES = (("one process (-n 0)", ["-n", "0"]), ("one worker per core (the default)", []))


def _counts(tail: str) -> dict[str, int]:
    """pytest's last line, e.g. '1015 passed, 21 skipped in 509.36s', as counts."""
    found = {k: int(n) for n, k in re.findall(r"(\d+) (passed|skipped|failed|errors?)", tail)}
    return {k: found.get(k, 0) for k in ("passed", "skipped", "failed")}


def run_suite(extra: list[str]) -> dict[str, object]:
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *extra],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    wall = time.perf_counter() - t0
    last = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else ""
    return {"wall_s": wall, "returncode": proc.returncode, "summary": last, **_counts(last)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "bench" / "results" / "suite.json")
    ap.add_argument("pytest_args", nargs="*", help="after --: more pytest arguments, for both")
    args = ap.parse_args(argv)
    rows = []
    for name, flags in CASES:
        r = run_suite([*flags, *args.pytest_args])
        rows.append({"case": name, **r, "wall_min": r["wall_s"] / 60})
        print(f"{name}: {r['summary']} ({r['wall_s']:.0f} s)", flush=True)
    for r in rows:
        r["x_one_process"] = r["wall_s"] / rows[0]["wall_s"]
    write_json(args.out, {"machine": machine(), "pytest_args": args.pytest_args, "rows": rows})
    cols = [
        ("case", "case", ""),
        ("passed", "passed", ""),
        ("skipped", "skipped", ""),
        ("failed", "failed", ""),
        ("wall [min]", "wall_min", ".2f"),
        ("x one process", "x_one_process", ".2f"),
    ]
    print(table(rows, cols))
    return 0 if all(r["returncode"] == 0 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
