"""The run folder of ``hoapcom.train``: paths, CSV tables, the atomic writer, locks, sittings.

Layout (see :mod:`hoapcom.app.train`)::

    OUT/config.json  OUT/metrics.csv  OUT/summary.json  OUT/baseline.json  OUT/sittings.jsonl
    OUT/seed_N/metrics.csv  OUT/seed_N/checkpoint.npz  OUT/seed_N/final_eval.json

:class:`RunFolder` (and its :class:`SeedFolder` s) is the one owner of this layout: every other
module asks it for a path or a table and builds none of its own. Also the exit codes and the
run-level errors every part of the training job shares. Every file is written through
:func:`write_bytes_atomic` (a temporary file in the same folder, fsync,
rename): a kill leaves the old file or the new one, never a part of one. The seed checkpoints
are read and written in :mod:`hoapcom.app.checkpoints`.

Longer than 400 lines: the one owner of a run folder (its layout, tables, play records, the
writer, the lock and the sittings), kept together so that no other module builds a path or
writes a file of its own.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import platform
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hoapcom.errors import HoapcomError
from hoapcom.files import atomic_path

EXIT_OK, EXIT_CRASH, EXIT_USAGE, EXIT_CHECKPOINT, EXIT_DIVERGED, EXIT_INTERRUPTED = (
    0,
    1,
    2,
    3,
    4,
    130,
)


class TrainError(HoapcomError):
    """A training run cannot start or continue (run folder, resume, lock)."""

    exit_code = EXIT_USAGE


class RunFolderError(TrainError):
    """The output folder holds another run, or nothing to resume."""

    exit_code = EXIT_CHECKPOINT


METRICS_COLUMNS = (
    "seed",
    "episode",  # 0-based index of the episode within the seed
    "return",  # undiscounted sum of rewards (eq. 26)
    "momentum",  # kg m/s, ball momentum at the end of the episode
    "fell",
    "jumped",
    "hit",
    "n_steps",  # 50 ms learning steps played
    "zmp_margin_min",  # m, min distance of the measured ZMP to the support-polygon edge
    "foot_tilt_max_deg",
    "foot_slip_max_m",
    "wall_seconds",  # s, wall time of the episode including the learner's updates
)
# The deterministic policy every run.eval_every episodes. The first format had seed, episode,
# return, momentum, fell, jumped and wall_seconds only; rows checkpointed in it get empty cells in
# the later columns (hit and the balance columns, table_rows).
EVAL_COLUMNS = (
    "seed",
    "episode",
    "return",
    "momentum",
    "fell",
    "jumped",
    "hit",
    "zmp_margin_min",
    "foot_tilt_max_deg",
    "foot_slip_max_m",
    "wall_seconds",
)


#: what an episode's outcome says about the punch and the balance (summary.json, evaluate)
OUTCOME_KEYS = (
    "momentum",
    "fell",
    "jumped",
    "zmp_margin_min",
    "foot_tilt_max_deg",
    "foot_slip_max_m",
)
#: keys of the summary.json that every evaluation writes
SUMMARY_KEYS = (*OUTCOME_KEYS, "sim_seconds", "wall_seconds")

_FLAGS = ("fell", "jumped", "hit")


def outcome_row(columns: tuple[str, ...], outcome: dict[str, Any], **fields: Any) -> list[Any]:
    """One CSV row: the outcome's values (flags as 0/1) under their column names, then fields."""
    cells = {**outcome, **{k: int(bool(outcome.get(k))) for k in _FLAGS}, **fields}
    return [cells.get(c) for c in columns]


def metrics_row(
    seed: int, episode: int, ret: float, n_steps: int, outcome: dict[str, Any], wall: float
) -> list[Any]:
    """A metrics.csv row: one training episode."""
    return outcome_row(
        METRICS_COLUMNS,
        outcome,
        seed=seed,
        episode=episode,
        n_steps=int(n_steps),
        wall_seconds=float(wall),
        **{"return": float(ret)},
    )


def eval_row(
    seed: int, episode: int, ret: float, outcome: dict[str, Any], wall: float
) -> list[Any]:
    """An evals.csv row: one deterministic play after ``episode`` training episodes."""
    return outcome_row(
        EVAL_COLUMNS,
        outcome,  # non-finite values already None (Outcome.to_dict / finite_json)
        seed=seed,
        episode=episode,
        wall_seconds=float(wall),
        **{"return": float(ret)},
    )


def seed_dir(out: Path, seed: int) -> Path:
    """``OUT/seed_N``: :meth:`RunFolder.seed`'s folder."""
    return RunFolder(out).seed(seed).path


def checkpoint_path(out: Path, seed: int) -> Path:
    """``OUT/seed_N/checkpoint.npz``."""
    return RunFolder(out).seed(seed).checkpoint


_INT_COLUMNS = ("seed", "episode", "fell", "jumped", "hit", "n_steps")


def read_metrics(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a run's CSV table (metrics.csv, evals.csv, ...) as dicts: ints for the integer
    columns, floats else, None if empty."""
    rows: list[dict[str, Any]] = []
    with Path(path).open(newline="") as f:
        for raw in csv.DictReader(f):
            row: dict[str, Any] = {}
            for k, v in raw.items():
                if v is None or v == "":
                    row[k] = None
                elif k in _INT_COLUMNS:
                    row[k] = int(v)
                else:
                    try:
                        row[k] = float(v)
                    except ValueError:
                        row[k] = v
            rows.append(row)
    return rows


def _read_json(path: Path) -> Any:
    return json.loads(path.read_text())


@dataclass(frozen=True)
class SeedFolder:
    """``OUT/seed_N``: one seed's checkpoints, tables and evaluations."""

    path: Path
    seed: int

    checkpoint = property(lambda self: self.path / "checkpoint.npz")
    best = property(lambda self: self.path / "best.npz")  # the best standing play
    averaged = property(lambda self: self.path / "averaged.npz")  # the tail average
    metrics_csv = property(lambda self: self.path / "metrics.csv")  # one row per episode
    evals_csv = property(lambda self: self.path / "evals.csv")  # the deterministic plays
    worlds_csv = property(lambda self: self.path / "worlds.csv")  # plays in drawn worlds
    final_eval_json = property(lambda self: self.path / "final_eval.json")
    best_eval_json = property(lambda self: self.path / "best_eval.json")
    averaged_eval_json = property(lambda self: self.path / "averaged_eval.json")

    def policy(self, name: str) -> Path:
        """The policy file ``name`` (``checkpoint.npz``, ``best.npz``, ``averaged.npz``)."""
        return self.path / name

    def final_eval(self) -> dict[str, Any]:
        """The final evaluation (the deterministic policy's outcome and trajectory)."""
        return dict(_read_json(self.final_eval_json))

    def evals(self) -> list[dict[str, Any]]:
        """The rows of evals.csv (none if the seed has no such table)."""
        return read_metrics(self.evals_csv) if self.evals_csv.is_file() else []


@dataclass(frozen=True)
class RunFolder:
    """A training run's folder: the one owner of its layout (module docstring)."""

    path: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "path", Path(self.path))

    config_json = property(lambda self: self.path / "config.json")
    summary_json = property(lambda self: self.path / "summary.json")
    baseline_json = property(lambda self: self.path / "baseline.json")
    metrics_csv = property(lambda self: self.path / "metrics.csv")  # every seed's episodes
    sittings_jsonl = property(lambda self: self.path / "sittings.jsonl")
    lock = property(lambda self: self.path / ".lock")

    def seed(self, seed: int) -> SeedFolder:
        return SeedFolder(self.path / f"seed_{seed}", int(seed))

    # python -m hoapcom.robustness writes beside the run, under robustness/
    robustness_dir = property(lambda self: self.path / "robustness")

    def robustness_jsonl(self, perturbation: str, policy: str) -> Path:
        """One perturbation's plays of one policy file (``checkpoint``, ``best``)."""
        return self.robustness_dir / f"{perturbation}_{policy}.jsonl"

    def held_out_dir(self) -> Path:
        return self.robustness_dir / "held_out"

    def held_out_json(self, policy: str) -> Path:
        """The held-out worlds' summary of one policy file."""
        return self.held_out_dir() / f"{policy}.json"

    def sweep_json(self, policy: str) -> Path:
        """The one-at-a-time sweep's table of one policy file."""
        return self.robustness_dir / "sweep" / f"{policy}.json"

    def seed_folders(self) -> list[SeedFolder]:
        """The ``seed_N`` folders present, by seed."""
        found = []
        for p in self.path.glob("seed_*"):
            tail = p.name[len("seed_") :]
            if p.is_dir() and tail.isdigit():
                found.append(SeedFolder(p, int(tail)))
        return sorted(found, key=lambda f: f.seed)

    def config_dict(self) -> dict[str, Any]:
        """config.json as written (a dict; :meth:`hoapcom.app.config.RunConfig.from_dict`)."""
        return dict(_read_json(self.config_json))

    def summary(self) -> dict[str, Any]:
        return dict(_read_json(self.summary_json))

    def baseline_current(self, settings: dict[str, Any]) -> bool:
        """Whether baseline.json is there and was played with ``settings``
        (``RunConfig.baseline_settings()``: the world, the task and the balance controller)."""
        try:
            d = json.loads(self.baseline_json.read_text())
        except (OSError, ValueError):
            return False
        want = json.loads(json.dumps(settings["balance"]))
        return isinstance(d, dict) and same_play_settings(d, settings) and d.get("balance") == want

    def baseline_momentum(self) -> float | None:
        """The hold baseline's momentum [kg m/s] (None: not played yet)."""
        if not self.baseline_json.is_file():
            return None
        m = _read_json(self.baseline_json)["outcome"]["momentum"]
        return None if m is None else float(m)

    def metrics(self) -> list[dict[str, Any]]:
        """The merged metrics.csv (none if it is not written yet)."""
        return read_metrics(self.metrics_csv) if self.metrics_csv.is_file() else []

    def seed_metrics(self, seed: int) -> list[dict[str, Any]]:
        """The seed's training episodes: seed_N/metrics.csv, or its rows of the merged table
        (a committed run folder may keep only the merged one)."""
        own = self.seed(seed).metrics_csv
        if own.is_file():
            return read_metrics(own)
        return [r for r in self.metrics() if int(r["seed"]) == seed]


def fmt_cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(int(v))
    if isinstance(v, float | np.floating):
        return repr(float(v)) if math.isfinite(v) else ""
    return str(int(v)) if isinstance(v, np.integer) else str(v)


def table_rows(table: dict[str, Any], columns: tuple[str, ...]) -> list[list[Any]]:
    """The rows of a checkpointed table ``{"columns": [...], "rows": [...]}`` in ``columns`` order.

    A column the table lacks (it was written by an older version) is None in every row, so a
    resumed run's CSV gets the current header with empty cells for the old rows. A column this
    version does not know is an error (ValueError): the file was written by a newer version.
    """
    have = [str(c) for c in table["columns"]]
    unknown = sorted(set(have) - set(columns))
    if unknown:
        raise ValueError(f"unknown columns {unknown}: written by a newer hoapcom?")
    where = [have.index(c) if c in have else None for c in columns]
    out = []
    for r in table["rows"]:
        if len(r) != len(have):
            raise ValueError(f"a row has {len(r)} cells for {len(have)} columns")
        out.append([None if i is None else r[i] for i in where])
    return out


def csv_text(columns: tuple[str, ...], rows: list[list[Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([fmt_cell(v) for v in r])
    return buf.getvalue()


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` whole or not at all (:func:`hoapcom.files.atomic_path`).

    The writer of every file of a run folder (text, JSON, a checkpoint a Ray worker sends
    back); nothing partial is left behind on an error and the old file, if any, stays.
    """
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`write_bytes_atomic`)."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write ``obj`` as indented, strict JSON (no NaN: use :func:`finite_json`) atomically."""
    write_text_atomic(path, json.dumps(obj, indent=2, allow_nan=False) + "\n")


def finite_json(obj: Any) -> Any:
    """Replace non-finite floats by None (strict JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite_json(v) for v in obj]
    return obj


def plain_values(d: dict[str, Any]) -> dict[str, Any]:
    """The dict with numpy scalars turned into Python ones (for JSON and checkpoints)."""
    return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in d.items()}


def same_play_settings(record: dict[str, Any], settings: dict[str, Any]) -> bool:
    """Whether a play record was played with ``settings`` (``RunConfig.play_settings()``).

    A record written before the world and the task had their own sections keeps both merged
    under ``sim``; it is compared merged. A record written before the task had a kind is the
    punch's (``task.kind = "punch"``).
    """
    want = json.loads(json.dumps(settings))
    if "world" in record or "task" in record:
        task = {"kind": "punch", **(record.get("task") or {})}
        return record.get("world") == want["world"] and task == want["task"]
    return {"kind": "punch", **(record.get("sim") or {})} == {**want["world"], **want["task"]}


def read_play_record(path: Path, episode: int, settings: dict[str, Any]) -> dict[str, Any] | None:
    """A play's JSON written by a run (final_eval.json, averaged_eval.json), or None if it is
    missing, unreadable, or for another episode count or other world or task settings
    (``settings``: the run's ``RunConfig.play_settings()``)."""
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(d, dict) or d.get("episode") != episode:
        return None
    return d if same_play_settings(d, settings) else None


@contextlib.contextmanager
def flock(path: Path, what: str, wait_s: float = 0.0) -> Iterator[None]:
    """Hold an exclusive advisory lock on path (POSIX; a no-op where fcntl is missing)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows
        yield
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    f = path.open("a+")
    deadline = time.monotonic() + wait_s
    try:
        while True:
            try:
                fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    raise RunFolderError(
                        f"{what} is in use by another hoapcom.train process ({path} is locked): "
                        "wait for it to finish or stop it, then retry"
                    ) from None
                time.sleep(0.5)
        yield
    finally:
        f.close()


def merge_metrics(out: Path, seeds: tuple[int, ...]) -> Path:
    """Concatenate the seeds' metrics.csv (in seed order) into OUT/metrics.csv, atomically."""
    parts = [",".join(METRICS_COLUMNS) + "\n"]
    for s in seeds:
        log = seed_dir(out, s) / "metrics.csv"
        if not log.is_file():
            continue
        lines = log.read_text().splitlines(keepends=True)[1:]
        # a kill in the middle of a write can leave a partial last line: keep whole rows only
        parts += [
            ln for ln in lines if ln.endswith("\n") and ln.count(",") == len(METRICS_COLUMNS) - 1
        ]
    path = out / "metrics.csv"
    write_text_atomic(path, "".join(parts))
    return path


def read_sittings(out: Path) -> list[dict[str, Any]]:
    path = out / "sittings.jsonl"
    if not path.is_file():
        return []
    items = []
    for line in path.read_text().splitlines():
        with contextlib.suppress(ValueError):
            items.append(json.loads(line))
    return items


def append_sitting(out: Path, record: dict[str, Any]) -> None:
    with (out / "sittings.jsonl").open("a") as f:
        f.write(json.dumps(record) + "\n")


def machine_info() -> dict[str, Any]:
    return {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
    }
