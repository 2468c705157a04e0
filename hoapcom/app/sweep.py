"""Sweeps of the training job over configuration fields: ``python -m hoapcom.sweep SWEEP.toml``.

A sweep file names a base configuration, the fields to vary and the seeds; every point of the
sweep is an ordinary run folder of ``python -m hoapcom.train`` (``OUT/point_000_.../``), trained
with the sweep's seeds::

    [sweep]
    preset = "cmaes"          # the base configuration (default: the default preset)
    # config = "base.toml"    # a TOML file on top of it (relative to the sweep file)
    seeds = [0, 1, 2]         # run.seeds of every point (default: the base's)
    x = "learner.sigma"       # the field on the figure's x axis (default: the last swept one)

    [set]                     # fixed fields of every point (as --set)
    run.episodes = 400

    [grid]                    # every combination of these values ...
    learner.population = [8, 16, 32]
    learner.sigma = [0.005, 0.01, 0.02]

    # ... or, instead of [grid], `samples` random points (with `sample_seed` in [sweep]):
    # [random]
    # learner.sigma = { log_uniform = [0.003, 0.03] }   # also: uniform, int_uniform, choice

Fields are the dotted names of ``--set`` (``learner.population``, ``task.recovery_time``);
an unknown field, a value out of range or a malformed table raises :class:`SweepError`
naming the field before anything runs. Re-running the same command skips the finished points
and resumes the others from their checkpoints (each point is resumed like ``--resume``). The
sweep writes ``OUT/sweep.json`` (the points), ``OUT/sweep.csv`` (one row per point: the swept
values, the final policies' ratio to the hold baseline, mean and std over seeds, falls, the
episodes to 2.0x and 2.3x, wall time) and ``OUT/sweep.png`` (300 dpi) / ``OUT/sweep.pdf``: the
ratio against the x field, one line per value of the other fields. ``--backend ray`` runs each
point's workers on a Ray cluster, as ``python -m hoapcom.train`` does.

Exit codes: 0 every point done; 2 bad sweep file or usage; 130 interrupted; otherwise the
exit code of the first point that failed (1 crash, 3 checkpoint, 4 divergence).

Longer than 400 lines: one command's file format with its checks (each error names the
field), the runner that skips, resumes or starts each point, and the sweep's table and figure.
"""

from __future__ import annotations

import itertools
import json
import math
import re
import statistics
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hoapcom.app.config import RunConfig, RunConfigError, build_config, full_dict, merge_config
from hoapcom.app.run_folder import (
    EXIT_USAGE,
    TrainError,
    csv_text,
    write_text_atomic,
)
from hoapcom.app.sources import DEFAULT_PRESET, PRESETS, preset_config, read_config_file
from hoapcom.app.summary import RATIO_MILESTONES
from hoapcom.app.task_reference import draw_paper_ratio
from hoapcom.app.train import run_training
from hoapcom.learn import CheckpointError, DivergenceError, LearnError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["Point", "Sweep", "SweepError", "load_sweep", "run_sweep"]

SWEEP_KEYS = ("preset", "config", "seeds", "x", "samples", "sample_seed")
DISTRIBUTIONS = ("uniform", "log_uniform", "int_uniform", "choice")


class SweepError(RunConfigError):
    """The sweep file is malformed: ``field`` names the offending key (``learner.sigma``)."""


@dataclass(frozen=True)
class Point:
    """One point of a sweep: its values of the swept fields and its run configuration."""

    index: int
    values: dict[str, Any]  # dotted field name -> value
    config: RunConfig
    name: str  # the run folder's name


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file."""

    path: Path
    fields: tuple[str, ...]  # the swept fields, dotted
    x: str
    points: tuple[Point, ...]
    mode: str  # "grid" or "random"


def _wrap(exc: RunConfigError) -> SweepError:
    """A configuration error as a SweepError whose message starts with the dotted field."""
    text = str(exc)
    if exc.field and exc.field not in text:
        text = f"{exc.field}: {text}"
    return SweepError(text, field=exc.field)


def _flatten(table: Any, where: str, leaf: Any, prefix: str = "") -> dict[str, Any]:
    """{"learner": {"sigma": v}} (TOML's dotted keys) -> {"learner.sigma": v}; leaf(v) ends it."""
    if not isinstance(table, dict):
        raise SweepError(f"{where} must be a table of fields, got {table!r}", field=prefix or None)
    out: dict[str, Any] = {}
    for k, v in table.items():
        name = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict) and not leaf(v):
            out.update(_flatten(v, where, leaf, name))
        else:
            out[name] = v
    return out


def _nested(values: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, v in values.items():
        *parents, last = name.split(".")
        node = out
        for p in parents:
            node = node.setdefault(p, {})
        node[last] = v
    return out


def _sample(field: str, spec: Any, rng: np.random.Generator, where: str) -> Any:
    """One draw of a [random] field; floats rounded to 3 significant digits."""
    if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
        raise SweepError(
            f"{where}: {field} must be one of {{ {' | '.join(f'{d} = ...' for d in DISTRIBUTIONS)}"
            f" }}, got {spec!r}",
            field=field,
        )
    kind, arg = next(iter(spec.items()))
    if kind == "choice":
        if not isinstance(arg, list) or not arg:
            raise SweepError(f"{where}: {field} choice must be a non-empty list", field=field)
        return arg[int(rng.integers(len(arg)))]
    ok = isinstance(arg, list) and len(arg) == 2 and all(isinstance(a, int | float) for a in arg)
    if not ok or not arg[0] < arg[1] or (kind == "log_uniform" and arg[0] <= 0):
        raise SweepError(
            f"{where}: {field} {kind} must be [low, high] with low < high"
            + (" and low > 0" if kind == "log_uniform" else ""),
            field=field,
        )
    lo, hi = arg
    if kind == "int_uniform":
        return int(rng.integers(int(lo), int(hi) + 1))
    v = (
        math.exp(rng.uniform(math.log(lo), math.log(hi)))
        if kind == "log_uniform"
        else rng.uniform(lo, hi)
    )
    return float(f"{v:.3g}")


def _label(v: Any) -> str:
    text = f"{v:g}" if isinstance(v, float) else str(v)
    return re.sub(r"[^A-Za-z0-9.+-]", "-", text)


def _short_names(fields: tuple[str, ...]) -> dict[str, str]:
    last = [f.rsplit(".", 1)[-1] for f in fields]
    return {f: (s if last.count(s) == 1 else f) for f, s in zip(fields, last, strict=True)}


def load_sweep(path: str | Path) -> Sweep:
    """Parse and check a sweep file: every point's configuration is built (and validated)."""
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"sweep file {path} does not exist")
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise SweepError(f"cannot read sweep file {path}: {exc}") from None
    unknown = sorted(set(data) - {"sweep", "set", "grid", "random"})
    if unknown:
        raise SweepError(
            f"{path}: unknown table [{unknown[0]}]; a sweep file has [sweep], [set] and [grid] "
            "or [random]",
            field=unknown[0],
        )
    head = data.get("sweep", {})
    if not isinstance(head, dict):
        raise SweepError(f"{path}: [sweep] must be a table", field="sweep")
    bad = sorted(set(head) - set(SWEEP_KEYS))
    if bad:
        raise SweepError(
            f"{path}: unknown key sweep.{bad[0]}; the keys of [sweep] are {', '.join(SWEEP_KEYS)}",
            field=f"sweep.{bad[0]}",
        )
    if ("grid" in data) == ("random" in data):
        raise SweepError(f"{path}: give exactly one of [grid] and [random]", field="grid")
    mode = "grid" if "grid" in data else "random"
    preset = head.get("preset", DEFAULT_PRESET)
    if preset not in PRESETS:
        raise SweepError(
            f"{path}: sweep.preset = {preset!r}: unknown; the presets are {sorted(PRESETS)}",
            field="sweep.preset",
        )
    d = merge_config(full_dict(), preset_config(preset).to_dict(), "config")
    try:
        if "config" in head:
            d = merge_config(d, read_config_file(path.parent / str(head["config"])), "config")
        fixed = _flatten(data.get("set", {}), f"{path}: [set]", lambda v: False)
        d = merge_config(d, _nested(fixed), f"{path}: [set]")
        if "seeds" in head:
            d = merge_config(d, {"run": {"seeds": head["seeds"]}}, f"{path}: [sweep] seeds")
    except RunConfigError as exc:
        raise _wrap(exc) from None
    if mode == "grid":
        axes = _flatten(data["grid"], f"{path}: [grid]", lambda v: False)
        for name, vals in axes.items():
            if not isinstance(vals, list) or not vals:
                raise SweepError(
                    f"{path}: [grid] {name} must be a non-empty list of values", field=name
                )
        fields = tuple(axes)
        combos = [dict(zip(fields, c, strict=True)) for c in itertools.product(*axes.values())]
    else:
        specs = _flatten(
            data["random"],
            f"{path}: [random]",
            lambda v: not any(isinstance(x, dict) for x in v.values()),
        )
        fields = tuple(specs)
        n = head.get("samples")
        if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= 10_000:
            raise SweepError(
                f"{path}: [random] needs sweep.samples = N in [sweep] (1..10000)",
                field="sweep.samples",
            )
        rng = np.random.default_rng(head.get("sample_seed", 0))
        combos = [
            {f: _sample(f, specs[f], rng, f"{path}: [random]") for f in fields} for _ in range(n)
        ]
    if not fields:
        raise SweepError(f"{path}: [{mode}] names no field to sweep", field=mode)
    for name in fields:
        if name == "run.seeds":
            raise SweepError(
                f"{path}: {name} is not swept: give the seeds with sweep.seeds = [...] in [sweep]",
                field=name,
            )
    x = head.get("x", fields[-1])
    if x not in fields:
        raise SweepError(
            f"{path}: sweep.x = {x!r} is not a swept field ({', '.join(fields)})", field="sweep.x"
        )
    short = _short_names(fields)
    points = []
    for i, values in enumerate(combos):
        where = f"{path}: point {i} ({', '.join(f'{k} = {v!r}' for k, v in values.items())})"
        try:
            cfg = build_config(merge_config(d, _nested(values), where), where)
        except RunConfigError as exc:
            raise _wrap(exc) from None
        name = f"point_{i:03d}_" + "_".join(f"{short[k]}={_label(v)}" for k, v in values.items())
        points.append(Point(i, values, cfg, name))
    return Sweep(path, fields, x, tuple(points), mode)


# ------------------------------------------------------------------------------- running
def _finished(folder: Path, config: RunConfig) -> bool:
    try:
        stored = json.loads((folder / "config.json").read_text())
    except (OSError, ValueError):
        return False
    same = stored == json.loads(json.dumps(config.to_dict()))
    return same and (folder / "summary.json").is_file()


def _keep(config: RunConfig) -> Callable[[RunConfig], RunConfig]:
    """The resume override of a point: its configuration from the sweep file."""
    return lambda stored: config


def run_sweep(
    sweep: Sweep,
    out: str | Path,
    *,
    workers: int = 1,
    backend: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
    figures: bool = True,
    log: Any = None,
    on_episode: Any = None,
) -> list[dict[str, Any]]:
    """Train (or skip, or resume) every point into OUT/<point name>/; returns sweep.csv's rows.

    A point that fails is recorded in its row (``status``) and the others go on; Ctrl-C stops
    the sweep (re-run it to continue). ``on_episode`` goes to every point's run (tests).
    """
    out = Path(out)
    say = log or (lambda s: print(s, file=sys.stderr))
    out.mkdir(parents=True, exist_ok=True)
    record = {
        "sweep": str(sweep.path),
        "mode": sweep.mode,
        "fields": list(sweep.fields),
        "x": sweep.x,
        "points": [{"point": p.index, "name": p.name, "values": p.values} for p in sweep.points],
    }
    write_text_atomic(out / "sweep.json", json.dumps(record, indent=2) + "\n")
    rows = []
    for p in sweep.points:
        folder = out / p.name
        head = f"hoapcom.sweep: point {p.index + 1}/{len(sweep.points)} {p.name}"
        status = "done"
        if _finished(folder, p.config):
            say(f"{head}: finished before, skipped")
        else:
            resume = (folder / "config.json").is_file()
            say(f"{head}: {'resuming' if resume else 'training'}")
            try:
                run_training(
                    p.config,
                    folder,
                    resume=resume,
                    resume_overrides=_keep(p.config) if resume else None,
                    workers=workers,
                    progress=progress,
                    figures=figures,
                    on_episode=on_episode,
                    log=say,
                    backend=backend,
                    ray_address=ray_address,
                )
            except (
                TrainError,
                RunConfigError,
                CheckpointError,
                DivergenceError,
                LearnError,
            ) as exc:
                status = f"failed (exit {getattr(exc, 'exit_code', EXIT_USAGE)}): {exc}"
                say(f"{head}: {status}")
        rows.append(point_row(p, folder, status))
    write_table(out / "sweep.csv", sweep, rows)
    plot_sweep(sweep, rows, out / "sweep")
    return rows


def point_row(p: Point, folder: Path, status: str) -> dict[str, Any]:
    """One row of sweep.csv: the point's values and its summary's numbers (empty if none)."""
    row: dict[str, Any] = {"point": p.index, "folder": p.name, **p.values}
    row["seeds"] = " ".join(map(str, p.config.seeds))
    row["episodes_per_seed"] = p.config.episodes_to_train
    row["status"] = status
    try:
        s = json.loads((folder / "summary.json").read_text()) if status == "done" else None
    except (OSError, ValueError):
        s = None
    if s is None:
        return row
    b = float(s["baseline_momentum"])
    row["ratio_mean"] = s["ratio"]
    row["ratio_std"] = s["learned_momentum_std"] / b if b else None
    row["momentum_mean"] = s["learned_momentum_mean"]
    row["momentum_std"] = s["learned_momentum_std"]
    row["baseline_momentum"] = b
    row["final_falls"] = s["final_policy_falls"] + s["final_policy_jumps"]
    row["fall_or_jump_share"] = s["fall_or_jump_share"]
    for r in RATIO_MILESTONES:
        eps = [e for e in s["episodes_to_ratio"][f"{r:.1f}"].values() if e is not None]
        row[f"seeds_at_{r:.1f}x"] = len(eps)
        row[f"episodes_to_{r:.1f}x_median"] = statistics.median(eps) if eps else None
    row["wall_seconds"] = s["wall_seconds"]
    return row


def write_table(path: Path, sweep: Sweep, rows: list[dict[str, Any]]) -> None:
    cols = ["point", "folder", *sweep.fields, "seeds", "episodes_per_seed", "status"]
    cols += ["ratio_mean", "ratio_std", "momentum_mean", "momentum_std", "baseline_momentum"]
    cols += ["final_falls", "fall_or_jump_share"]
    for r in RATIO_MILESTONES:
        cols += [f"seeds_at_{r:.1f}x", f"episodes_to_{r:.1f}x_median"]
    cols.append("wall_seconds")
    table = [[row.get(c) for c in cols] for row in rows]
    write_text_atomic(path, csv_text(tuple(cols), table))


def plot_sweep(sweep: Sweep, rows: list[dict[str, Any]], stem: Path) -> list[Path]:
    """The final policies' ratio (mean +- std over seeds) against the x field: PNG and PDF."""
    from hoapcom.app.plotting import pyplot

    plt = pyplot()
    done = [r for r in rows if r.get("ratio_mean") is not None]
    others = [f for f in sweep.fields if f != sweep.x]
    short = _short_names(sweep.fields)
    xs_all = [r[sweep.x] for r in done]
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in xs_all)
    cats = sorted({str(v) for v in xs_all})
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in done:
        groups.setdefault(tuple(r[f] for f in others), []).append(r)
    for i, (key, rs) in enumerate(sorted(groups.items(), key=lambda kv: str(kv[0]))):
        rs = sorted(rs, key=lambda r: r[sweep.x] if numeric else str(r[sweep.x]))
        x = [r[sweep.x] if numeric else cats.index(str(r[sweep.x])) for r in rs]
        label = ", ".join(f"{short[f]} = {_label(v)}" for f, v in zip(others, key, strict=True))
        ax.errorbar(
            x,
            [r["ratio_mean"] for r in rs],
            yerr=[r["ratio_std"] or 0.0 for r in rs],
            marker="o",
            ms=4,
            capsize=3,
            lw=1.0 if sweep.mode == "grid" else 0.0,
            elinewidth=1.0,
            color=f"C{i % 10}",
            label=label or None,
        )
    ax.axhline(1.0, color="C3", ls="--", lw=1.0, label="hold baseline")
    label = draw_paper_ratio(ax, (p.config.task.kind for p in sweep.points))
    if numeric and xs_all and min(xs_all) > 0 and max(xs_all) >= 4 * min(xs_all):
        ax.set_xscale("log")
    if not numeric:
        ax.set_xticks(range(len(cats)), cats)
    seeds = {r["seeds"] for r in done}
    ax.set_xlabel(sweep.x)
    ax.set_ylabel(f"final policy's {label}")
    ax.set_title(
        f"{sweep.path.stem}: mean +- std over seeds {', '.join(sorted(seeds)) or '-'}", fontsize=9
    )
    ax.grid(alpha=0.3)
    if len(groups) <= 12:
        ax.legend(fontsize=7)
    fig.tight_layout()
    written = []
    for ext, kw in (("png", {"dpi": 300}), ("pdf", {})):
        p = stem.with_suffix(f".{ext}")
        fig.savefig(p, **kw)
        written.append(p)
    plt.close(fig)
    return written
