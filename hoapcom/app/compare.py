"""Compare finished training runs: one table and one figure of learning curves
(:func:`write_comparison`; the command line ``python -m hoapcom.compare OUT_DIR RUN [RUN ...]``
is :mod:`hoapcom.app.compare_cli`).

For each run folder (written by ``python -m hoapcom.train``) the table gives the learner (with
its training rules and the balance controller's settings where they are not the defaults), the
training episodes per seed, the final deterministic policies' ratio to the hold baseline
(mean +- population std over seeds, and how many stood under the run's rule), the episodes to
2.0x and 2.3x per seed (the first deterministic play at that ratio that stood:
``summary.json``'s ``episodes_to_ratio``, recomputed from ``seed_N/evals.csv``), the share of
training episodes that fell or jumped, the largest heel tilt of the final policies, the wall
time, and, if the run folder has a ``robustness/`` folder (``python -m hoapcom.robustness``),
how many of those perturbed plays stood, and of the held-out worlds (``--test-worlds``: the
plays standing and the mean momentum over the hold baseline). Writes ``OUT_DIR/comparison.md``
(the table), ``OUT_DIR/comparison.json`` (every number in it) and
``OUT_DIR/learning_curves.{png,pdf}`` (one panel per run, episodes on x; a 300-dpi PNG and a PDF)
and, where held-out worlds were played, ``OUT_DIR/tradeoff.{png,pdf}`` (momentum against
standing).
"""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path
from typing import Any

import numpy as np

from hoapcom.app.analysis import moving_average
from hoapcom.app.config import RunConfig, setting_word
from hoapcom.app.plotting import average_label, integer_ticks, plot_window, save_figure
from hoapcom.app.run_folder import RunFolder, write_text_atomic
from hoapcom.app.summary import RATIO_MILESTONES
from hoapcom.app.task_reference import draw_paper_ratio, rule_words
from hoapcom.errors import HoapcomError
from hoapcom.learn.config import EPISODIC_KINDS
from hoapcom.sim.uncertainty import objective_words


class CompareError(HoapcomError):
    """Bad input to the comparison: a folder that is not a finished run."""


def _config(run: Path) -> RunConfig:
    return RunConfig.from_dict(RunFolder(run).config_dict(), where=str(run))


def run_row(run: Path) -> dict[str, Any]:
    """The comparison numbers of one finished run folder."""
    cfg = _config(run)
    folder = RunFolder(run)
    summary = folder.summary()
    seeds = list(cfg.seeds)
    base = float(summary["baseline_momentum"])
    learner = cfg.learner
    kind = learner.kind
    finals = {s: folder.seed(s).final_eval() for s in seeds}
    evals = {s: _evals(run, s) for s in seeds}
    to_ratio = {
        f"{r:.1f}": {str(s): _first_at(evals[s], base, r) for s in seeds} for r in RATIO_MILESTONES
    }
    best_det = {
        str(s): max((e["momentum"] / base for e in evals[s] if _stood(e)), default=None)
        for s in seeds
    }
    moms = [float(finals[s]["outcome"]["momentum"]) for s in seeds]
    stood = sum(_stood(finals[s]["outcome"]) for s in seeds)
    tilts = [finals[s]["outcome"]["foot_tilt_max_deg"] for s in seeds]
    rob = _robustness(run, "checkpoint")
    episodes = int(summary["training_episodes_total"]) // len(seeds)
    best = summary.get("best_evaluated_policy") or {}
    best_row = None
    if learner.episodic and best.get("momentum_mean") is not None:
        per = best.get("per_seed") or {}
        kept = [per[str(s)] for s in seeds if per.get(str(s))]
        best_row = {
            "momentum_per_seed": {str(s): (per.get(str(s)) or {}).get("momentum") for s in seeds},
            "ratio_mean": float(best["momentum_mean"]) / base,
            "ratio_std": float(best.get("momentum_std") or 0.0) / base,
            "standing": len(kept),
            "episode_per_seed": {str(s): (per.get(str(s)) or {}).get("episode") for s in seeds},
            "foot_tilt_max_deg": max((k["foot_tilt_max_deg"] for k in kept), default=None),
            "robustness": _robustness(run, "best"),
            "held_out": _held_out(run, "best"),
        }
    return {
        "run": str(run),
        "learner": kind,
        "basis": (
            f"MLP {' x '.join(map(str, learner.rl_net_arch)) or 'default'}"
            if learner.rl
            else f"{learner.n_basis_x} x {learner.n_basis_t}"
            + (f", cut at {learner.t_support:g} widths" if learner.t_support else "")
        ),
        "population": learner.population if learner.episodic else None,
        "rule": {
            "recovery_time": cfg.task.recovery_time,
            "max_foot_tilt_deg": cfg.task.max_foot_tilt_deg,
            "min_zmp_margin": cfg.task.min_zmp_margin,
        },
        "controller": cfg.controller_changes(),
        "seeds": seeds,
        "task": cfg.task.kind,
        "worlds": cfg.uncertainty.worlds,  # 0: scored in the nominal world alone
        "aggregate": cfg.uncertainty.aggregate if cfg.uncertainty.worlds else None,
        "training_draw": cfg.uncertainty.training_draw if cfg.uncertainty.worlds else None,
        "cvar_fraction": cfg.uncertainty.cvar_fraction if cfg.uncertainty.worlds else None,
        "worlds_from_episode": cfg.uncertainty.from_episodes if cfg.uncertainty.worlds else None,
        "episodes_per_seed": episodes,
        "baseline_momentum": base,
        "momentum_per_seed": dict(zip(map(str, seeds), moms, strict=True)),
        "momentum_mean": statistics.fmean(moms),
        "momentum_std": statistics.pstdev(moms) if len(moms) > 1 else 0.0,
        "ratio_mean": statistics.fmean(moms) / base,
        "ratio_std": (statistics.pstdev(moms) if len(moms) > 1 else 0.0) / base,
        "finals_standing": stood,
        "episodes_to_ratio": to_ratio,
        "best_standing_deterministic_ratio": best_det,
        "training_fall_or_jump_share": summary.get("fall_or_jump_share"),
        "final_foot_tilt_max_deg": max(t for t in tilts if t is not None),
        "wall_seconds": _wall(summary, learner.episodic),
        "robustness": rob,
        "held_out": _held_out(run, "checkpoint"),
        "best_standing_play": best_row,
    }


def _evals(run: Path, seed: int) -> list[dict[str, Any]]:
    """The seed's deterministic plays by episode: evals.csv, then the final evaluation."""
    sf = RunFolder(run).seed(seed)
    rows = sf.evals()
    final = sf.final_eval()
    if not rows or rows[-1]["episode"] < final["episode"]:
        rows.append({"episode": final["episode"], **final["outcome"]})
    return sorted((r for r in rows if r.get("momentum") is not None), key=lambda r: r["episode"])


def _wall(summary: dict[str, Any], episodic: bool) -> float | None:
    """The run's wall time [s]: the sittings' (``wall_seconds``); an episodic run trains its
    seeds in turn, so their summed training time is a lower bound that also covers a sitting
    whose record a hard kill lost."""
    wall = summary.get("wall_seconds")
    train = summary.get("train_wall_seconds")
    if episodic and train is not None:
        return max(float(wall or 0.0), float(train))
    return wall


def _stood(o: dict[str, Any]) -> bool:
    return not (o.get("fell") or o.get("jumped"))


def _first_at(evals: list[dict[str, Any]], base: float, ratio: float) -> int | None:
    for e in evals:
        if e["momentum"] >= ratio * base and _stood(e):
            return int(e["episode"])
    return None


def _robustness(run: Path, policy: str) -> dict[str, Any] | None:
    """Counts over ``RUN/robustness/*_POLICY.jsonl`` (python -m hoapcom.robustness lines of one
    policy file, ``checkpoint`` or ``best``), per perturbation."""
    folder = RunFolder(run).robustness_dir
    files = sorted(folder.glob(f"*_{policy}.jsonl")) if folder.is_dir() else []
    if not files:
        return None
    per: dict[str, list[int]] = {}
    for f in files:
        lines = [json.loads(x) for x in f.read_text().splitlines() if x.strip()]
        per[f.stem] = [sum(bool(x["stands"]) for x in lines), len(lines)]
    return {
        "per_perturbation": per,
        "standing": sum(v[0] for v in per.values()),
        "plays": sum(v[1] for v in per.values()),
    }


def _held_out(run: Path, policy: str) -> dict[str, Any] | None:
    """The held-out worlds' summary of one policy file (``RUN/robustness/held_out/POLICY.json``)."""
    path = RunFolder(run).held_out_json(policy)
    if not path.is_file():
        return None
    s = json.loads(path.read_text())
    keys = ("worlds", "test_seed", "plays", "standing", "ratio_mean", "ratio_p10", "ratio_min")
    return {k: s.get(k) for k in keys}


def _fmt_held(h: dict[str, Any] | None) -> str:
    if h is None:
        return "n/a"
    ratio = "" if h["ratio_mean"] is None else f", {h['ratio_mean']:.2f}x"
    return f"{h['standing']}/{h['plays']}{ratio}"


def _fmt_eps(d: dict[str, int | None]) -> str:
    vals = list(d.values())
    if all(v is None for v in vals):
        return "never"
    return ", ".join("-" if v is None else str(v) for v in vals)


def _hours(s: float | None) -> str:
    return "n/a" if s is None else f"{s / 3600:.1f} h"


def _kind(row: dict[str, Any]) -> str:
    """The learner, its training rules and controller settings other than the judged ones and
    the defaults, and its objective when that is not the nominal world alone."""
    kind = str(row["learner"]) + rule_words(row.get("rule") or {})
    kind += "".join(f", {k} = {setting_word(v)}" for k, v in (row.get("controller") or {}).items())
    if row.get("worlds"):
        draw, how = str(row.get("training_draw")), str(row["aggregate"])
        kind += " " + objective_words(row["worlds"], draw, how, row.get("cvar_fraction"))
        if row.get("worlds_from_episode"):
            kind += f" from episode {row['worlds_from_episode']}"
    return kind


def _name(row: dict[str, Any], shared: bool) -> str:
    """The learner (:func:`_kind`); with its seeds when another run of the table has the same."""
    if not shared:
        return _kind(row)
    seeds = [int(s) for s in row["seeds"]]
    contiguous = seeds == list(range(seeds[0], seeds[0] + len(seeds)))
    which = (
        f"{seeds[0]}-{seeds[-1]}" if contiguous and len(seeds) > 1 else ", ".join(map(str, seeds))
    )
    return f"{_kind(row)} (seeds {which})"


def table(rows: list[dict[str, Any]]) -> str:
    """The comparison as a markdown table."""
    head = (
        "| policy | basis | episodes / seed | ratio, mean +- std | standing | "
        "episodes to 2.0x | episodes to 2.3x | training falls | largest heel tilt | wall time | "
        "plays standing, nominal + 5 perturbed | held-out worlds: standing, mean ratio |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    kinds = [_kind(r) for r in rows]
    for r in rows:
        name = _name(r, kinds.count(_kind(r)) > 1)
        rob = r["robustness"]
        robust = "n/a" if rob is None else f"{rob['standing']}/{rob['plays']}"
        share = r["training_fall_or_jump_share"]
        falls = "n/a" if share is None else f"{100 * share:.1f} %"
        lines.append(
            f"| {name}, final policy | {r['basis']} | {r['episodes_per_seed']} | "
            f"{r['ratio_mean']:.2f}x +- {r['ratio_std']:.2f} | "
            f"{r['finals_standing']}/{len(r['seeds'])} | "
            f"{_fmt_eps(r['episodes_to_ratio']['2.0'])} | "
            f"{_fmt_eps(r['episodes_to_ratio']['2.3'])} | "
            f"{falls} | "
            f"{r['final_foot_tilt_max_deg']:.2f} deg | {_hours(r['wall_seconds'])} | "
            f"{robust} | {_fmt_held(r.get('held_out'))} |"
        )
        b = r.get("best_standing_play")
        if b is not None:
            brob = b["robustness"]
            brobust = "n/a" if brob is None else f"{brob['standing']}/{brob['plays']}"
            tilt = "n/a" if b["foot_tilt_max_deg"] is None else f"{b['foot_tilt_max_deg']:.2f} deg"
            lines.append(
                f"| {name}, best standing play | {r['basis']} | "
                f"{r['episodes_per_seed']} | {b['ratio_mean']:.2f}x +- {b['ratio_std']:.2f} | "
                f"{b['standing']}/{len(r['seeds'])} | | | {falls} | {tilt} | "
                f"{_hours(r['wall_seconds'])} | {brobust} | {_fmt_held(b.get('held_out'))} |"
            )
    return head + "\n".join(lines) + "\n"


def plot_curves(
    runs: list[Path], rows: list[dict[str, Any]], path_stem: Path, window: int | None = None
) -> list[Path]:
    """One panel per run: the deterministic policy's momentum against training episodes.

    Episodic learners: the mean policy, played every generation. The actor-critic (and the
    Stable-Baselines3 baselines): the moving
    average of its training episodes (the paper's Fig. 4 curve; ``window``, default the run's
    ``moving_average_window``, as :func:`~hoapcom.app.plotting.plot_window` adapts it to the
    run's length), with its deterministic evaluations as markers where the run kept some.
    Returns the PNG (300 dpi) and the PDF.
    """
    from hoapcom.app.plotting import pyplot

    kinds = [r.get("task", "punch") for r in rows]

    plt = pyplot()
    fig, axes = plt.subplots(1, len(runs), figsize=(4.2 * len(runs), 3.8), sharey=True)
    axes = np.atleast_1d(axes)
    for ax, run, row in zip(axes, runs, rows, strict=True):
        base = row["baseline_momentum"]
        curves = []
        what = "mean policy, every generation"
        for i, s in enumerate(row["seeds"]):
            ev = _evals(run, s)
            if row["learner"] not in EPISODIC_KINDS:  # the actor-critic, PPO, SAC
                m = RunFolder(run).seed_metrics(s)
                mom = np.array([math.nan if r["momentum"] is None else r["momentum"] for r in m])
                w = window if window is not None else _config(run).moving_average_window
                w = plot_window(w, len(mom))
                what = f"training episodes, {average_label(w)}"
                ma = moving_average(mom, w)
                ep = np.arange(1, len(ma) + 1)
                ax.plot(ep, ma / base, lw=0.8, color=f"C{i}", alpha=0.7)
                if ev:
                    ax.plot(
                        [e["episode"] for e in ev],
                        [e["momentum"] / base for e in ev],
                        "o",
                        ms=3,
                        color=f"C{i}",
                    )
                curves.append((ep, ma / base))
            else:
                ep = np.array([e["episode"] for e in ev])
                y = np.array([e["momentum"] / base for e in ev])
                ax.plot(ep, y, lw=0.8, color=f"C{i}", alpha=0.7, label=f"seed {s}")
                curves.append((ep, y))
        n = min(len(c[1]) for c in curves)
        ax.plot(
            curves[0][0][:n],
            np.nanmean([c[1][:n] for c in curves], axis=0),
            "k",
            lw=1.6,
            label="mean over seeds",
        )
        ax.axhline(1.0, color="C3", ls="--", lw=1.0, label="hold baseline")
        label = draw_paper_ratio(ax, kinds)
        title = _name(row, [_kind(r) for r in rows].count(_kind(row)) > 1)
        ax.set_title(f"{title}, {row['basis']} basis\n({what})", fontsize=9)
        ax.set_xlabel("training episodes per seed")
        integer_ticks(ax.xaxis)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(label)
    axes[0].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    written = list(save_figure(fig, path_stem))
    plt.close(fig)
    return written


def plot_tradeoff(rows: list[dict[str, Any]], path_stem: Path) -> list[Path]:
    """Momentum against standing: each policy with held-out worlds played, its nominal ratio
    (filled) and its mean ratio over those worlds (hollow) against the share of them it stood
    on. Returns the PNG (300 dpi) and the PDF, or nothing if no policy has held-out plays."""
    points = []
    kinds = [_kind(r) for r in rows]
    for r in rows:
        name = _name(r, kinds.count(_kind(r)) > 1)
        b = r.get("best_standing_play") or {}
        for what, h, ratio in (("final", r.get("held_out"), r["ratio_mean"]),
                               ("best play", b.get("held_out"), b.get("ratio_mean"))):  # fmt: skip
            if h is not None and ratio is not None:
                points.append((f"{name}, {what}", 100.0 * h["standing"] / h["plays"], ratio, h))
    if not points:
        return []
    from hoapcom.app.plotting import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9.6, 4.4))  # the legend to the right
    for i, (label, share, ratio, h) in enumerate(points):
        c = f"C{i}"
        ax.plot([share], [ratio], "o", color=c, ms=7, label=label)
        if h.get("ratio_mean") is not None:
            ax.plot([share, share], [ratio, h["ratio_mean"]], color=c, lw=1.0)
            ax.plot([share], [h["ratio_mean"]], "o", mfc="none", color=c, ms=7)
    label = draw_paper_ratio(ax, (r.get("task", "punch") for r in rows))
    worlds = points[0][3]["worlds"]
    ax.set_xlabel(f"plays standing on the {worlds} held-out worlds [%]")
    ax.set_ylabel(label)
    ax.set_title("filled: the nominal world; hollow: the mean over the held-out worlds", fontsize=9)
    ax.set_xlim(-3, 103)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))  # beside, not on, a point
    fig.tight_layout()
    written = list(save_figure(fig, path_stem))
    plt.close(fig)
    return written


def write_comparison(out: Path, runs: list[Path]) -> list[dict[str, Any]]:
    """Compare finished run folders: write ``out/comparison.md`` (the table),
    ``out/comparison.json`` (every number of it), ``out/learning_curves.{png,pdf}`` and, where
    held-out worlds were played, ``out/tradeoff.{png,pdf}``; return the rows.

    Raises:
        CompareError: a run folder without its ``summary.json`` (not a finished run).
    """
    for run in runs:
        if not RunFolder(run).summary_json.is_file():
            raise CompareError(f"{run} has no summary.json: give finished run folders")
    rows = [run_row(r) for r in runs]
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "comparison.json", json.dumps(rows, indent=2) + "\n")
    write_text_atomic(out / "comparison.md", table(rows))
    plot_curves(runs, rows, out / "learning_curves")
    plot_tradeoff(rows, out / "tradeoff")
    return rows
