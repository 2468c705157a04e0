"""Shared helpers of the benchmark scripts: timing loops, JSON output, markdown tables."""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np


def time_calls(fn: Callable[[], object], n: int, warmup: int = 200) -> dict[str, float]:
    """Median, p95 and mean wall time of ``fn()`` in microseconds over ``n`` calls after warm-up."""
    for _ in range(warmup):
        fn()
    t = np.empty(n)
    clock = time.perf_counter
    for i in range(n):
        t0 = clock()
        fn()
        t[i] = clock() - t0
    t *= 1e6
    return {
        "median_us": float(np.median(t)),
        "p95_us": float(np.percentile(t, 95)),
        "mean_us": float(t.mean()),
        "n": int(n),
    }


def machine() -> dict[str, str]:
    """A short description of the machine the benchmark ran on."""
    import os

    return {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": str(os.cpu_count()),
    }


def write_json(path: Path, payload: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(payload, indent=2) + "\n")


def table(rows: list[dict], columns: list[tuple[str, str, str]]) -> str:
    """Markdown table: ``columns`` = [(header, key, format)]."""
    head = "| " + " | ".join(c[0] for c in columns) + " |"
    sep = "|" + "|".join("---" for _ in columns) + "|"
    lines = [head, sep]
    for r in rows:
        lines.append(
            "| " + " | ".join(format(r[k], f) if f else str(r[k]) for _, k, f in columns) + " |"
        )
    return "\n".join(lines)
