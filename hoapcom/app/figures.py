"""Learning curves and figures of a training run (matplotlib, Agg backend, PDF + PNG).

- :func:`plot_learning_curve`: the paper's Fig. 4, ball momentum (and return) per episode, a
  moving average of each seed (window: :func:`plot_window`), their mean over seeds with the
  spread (min-max band), the hold baseline as a line.
- :func:`plot_policy_curve`: an episodic learner's curve, the mean policy's momentum per
  generation.
- :func:`plot_policy_map`: the paper's Fig. 5, the learned mean target CoM x velocity [m/s]
  over (t [s], CoM x [cm]) with the executed deterministic trajectory on it.
- :func:`plot_trajectory`: one episode's CoM x, commanded CoM velocity and step reward over t.
- :func:`make_run_figures`: the curve and the maps for a run folder (``python -m
  hoapcom.figures RUN_DIR`` rebuilds them from the files, e.g. from ``docs/results/``).

Every figure is written twice with the same stem (:func:`save_figure`): a PDF (vector, for a
paper) and a 300-dpi PNG; the functions return the PNG's path. Axis labels carry physical units;
titles say what is drawn (which paper figure a plot reproduces is said in the docs' captions).

The curve arithmetic (moving averages, episodes to converge) is in :mod:`hoapcom.app.analysis`,
the figure writer and the axis helpers in :mod:`hoapcom.app.plotting`, the run folder's files
in :mod:`hoapcom.app.run_folder`.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hoapcom.app.analysis import moving_average, seed_curves
from hoapcom.app.plotting import (
    average_label,
    integer_ticks,
    plot_window,
    pyplot,
    save_figure,
)
from hoapcom.app.run_folder import RunFolder
from hoapcom.app.task_reference import PAPER_MOMENTA, paper_numbers, score_label, task_kind
from hoapcom.learn.config import EPISODIC_KINDS, RL_KINDS

__all__ = [
    "make_run_figures",
    "plot_learning_curve",
    "plot_policy_curve",
    "plot_policy_map",
    "plot_trajectory",
]


def plot_learning_curve(
    rows: Sequence[Mapping[str, Any]],
    path: str | Path,
    *,
    window: int = 50,
    baseline: float | None = None,
    learned: Mapping[int, float] | None = None,
    paper: tuple[float, float] | None = PAPER_MOMENTA,
    score: str = "ball momentum",
) -> Path:
    """Momentum and return vs. episode, per-seed moving averages, mean and spread (Fig. 4).

    ``rows`` are metrics rows (seed, episode, momentum, return); ``window`` the run's
    moving-average window, drawn as :func:`plot_window` adapts it to the run's length;
    ``baseline`` [kg m/s] the hold run; ``learned`` the deterministic final momentum per seed
    (drawn as markers at the end); ``paper`` the paper's (baseline, learned) momentum as dotted
    lines (None: omitted); ``score`` what the momentum is of (the task's
    :attr:`~hoapcom.sim.task.Task.score_label`). The return is the sum of the step rewards
    (the punch's: ``(t - 2.5 s) |v_ball|`` [m]; a fall or jump: -5). Writes ``path`` as PNG
    and PDF; returns the PNG's path.
    """
    plt = pyplot()
    path = Path(path)
    fig, axes = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    _, mom = seed_curves(rows, "momentum")
    w = plot_window(window, mom.shape[1] if mom.size else 0)
    for ax, key, label in ((axes[0], "momentum", f"{score} [kg m/s]"),
                           (axes[1], "return", "episode return [m]")):  # fmt: skip
        seeds, arr = seed_curves(rows, key)
        if not seeds or arr.shape[1] == 0:
            continue
        ep = np.arange(1, arr.shape[1] + 1)
        ma = np.array([moving_average(a, w) for a in arr])
        for s, m in zip(seeds, ma, strict=True):
            ax.plot(ep, m, lw=0.7, alpha=0.45, label=f"seed {s}")
        mean = np.nanmean(ma, axis=0)
        if len(seeds) > 1:
            ax.fill_between(
                ep,
                np.nanmin(ma, axis=0),
                np.nanmax(ma, axis=0),
                color="C0",
                alpha=0.15,
                label="spread (min-max)",
            )
        ax.plot(ep, mean, color="k", lw=1.8, label=f"mean of {len(seeds)} seeds")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if key == "momentum":
            if baseline is not None:
                ax.axhline(baseline, color="C3", ls="--", lw=1.2, label="hold baseline")
            if paper is not None:
                ax.axhline(paper[0], color="0.5", ls=":", lw=1.0, label=f"paper: hold {paper[0]:g}")
                ax.axhline(
                    paper[1], color="0.3", ls=":", lw=1.0, label=f"paper: learned {paper[1]:g}"
                )
            if learned:
                ax.plot(
                    [ep[-1]] * len(learned),
                    list(learned.values()),
                    "k^",
                    ms=6,
                    label="deterministic policy",
                )
            ax.set_title(f"{score} and return during learning, {average_label(w)}")
            ax.legend(fontsize=7, ncol=2, loc="best")
    axes[1].set_xlabel("episode")
    integer_ticks(axes[1].xaxis)
    fig.tight_layout()
    png, _ = save_figure(fig, path)
    plt.close(fig)
    return png


def plot_policy_curve(
    evals: Sequence[Mapping[str, Any]],
    path: str | Path,
    *,
    baseline: float | None = None,
    learned: Mapping[int, float] | None = None,
    paper: tuple[float, float] | None = PAPER_MOMENTA,
    score: str = "ball momentum",
) -> Path:
    """An episodic learner's curve: the mean policy's momentum per generation, per seed.

    ``evals`` are evals.csv rows (seed, episode = training episodes before the play,
    momentum, fell, jumped); a play that fell or jumped is drawn as a cross. ``learned``: the
    final mean's momentum per seed (markers at the end); ``score`` what the momentum is of.
    Returns the PNG's path (and writes
    the PDF).
    """
    plt = pyplot()
    path = Path(path)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    by_seed: dict[int, list[Mapping[str, Any]]] = {}
    for r in evals:
        by_seed.setdefault(int(r["seed"]), []).append(r)
    end = 0
    curves = []
    for i, (seed, rs) in enumerate(sorted(by_seed.items())):
        rs = sorted(rs, key=lambda r: int(r["episode"]))
        ep = np.array([int(r["episode"]) for r in rs])
        m = np.array([math.nan if r["momentum"] is None else float(r["momentum"]) for r in rs])
        bad = np.array([bool(r.get("fell") or r.get("jumped")) for r in rs])
        ax.plot(ep, m, lw=0.9, color=f"C{i % 10}", alpha=0.8, label=f"seed {seed}")
        if bad.any():
            ax.plot(ep[bad], m[bad], "x", color=f"C{i % 10}", ms=4)
        end = max(end, int(ep[-1]) if len(ep) else 0)
        curves.append((ep, m))
    if len(curves) > 1:
        n = min(len(c[1]) for c in curves)
        mean = np.nanmean(np.array([c[1][:n] for c in curves]), axis=0)
        ax.plot(curves[0][0][:n], mean, color="k", lw=1.8, label=f"mean of {len(curves)} seeds")
    if baseline is not None:
        ax.axhline(baseline, color="C3", ls="--", lw=1.2, label="hold baseline")
        ax.axhline(2.3 * baseline, color="C3", ls=":", lw=1.0, label="2.3 x hold")
    if paper is not None:
        ax.axhline(paper[1], color="0.3", ls=":", lw=1.0, label=f"paper: learned {paper[1]:g}")
    if learned:
        ax.plot([end] * len(learned), list(learned.values()), "k^", ms=6, label="final policy")
    ax.set_xlabel("training episodes")
    integer_ticks(ax.xaxis)
    ax.set_ylabel(f"{score} of the mean policy [kg m/s]")
    ax.set_title(f"{score} of the mean policy, played every generation (x: fell or jumped)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2, loc="best")
    fig.tight_layout()
    png, _ = save_figure(fig, path)
    plt.close(fig)
    return png


def plot_policy_map(
    learner_config: Any,
    theta: np.ndarray,
    x_range_m: tuple[float, float],
    path: str | Path,
    *,
    trajectory: Mapping[str, Sequence[Any]] | None = None,
    t_range: tuple[float, float] | None = None,
    title: str = "learned policy: mean target CoM x velocity",
    resolution: int = 120,
) -> Path:
    """The mean action, clipped, [m/s] over (t [s], CoM x [cm]) with the executed trajectory.

    (The paper's Fig. 5.) ``learner_config`` is the :class:`hoapcom.learn.LearnerConfig`
    (basis, clip); ``theta`` (n_features,) [m/s]; ``x_range_m`` the run's state range [m],
    mapped onto the learner's box (x_low, x_high) and drawn as dotted lines; ``trajectory`` a
    dict with ``t`` [s] and ``com_x_m`` [m] lists. Returns the PNG's path (and writes the PDF).
    """
    from hoapcom.learn import GaussianBasis

    plt = pyplot()
    path = Path(path)
    basis = GaussianBasis.from_config(learner_config)
    box = (learner_config.x_low, learner_config.x_high)
    gain = (box[1] - box[0]) / (x_range_m[1] - x_range_m[0])  # box units per metre
    t_lo, t_hi = t_range if t_range is not None else (learner_config.t_low, learner_config.t_high)
    x_lo, x_hi = x_range_m
    if trajectory is not None and trajectory.get("com_x_m"):
        xs = np.asarray(trajectory["com_x_m"], dtype=float)
        x_lo, x_hi = min(x_lo, float(xs.min())), max(x_hi, float(xs.max()))
    T, X = np.meshgrid(
        np.linspace(t_lo, t_hi, resolution), np.linspace(x_lo, x_hi, resolution), indexing="xy"
    )
    S = np.stack([box[0] + (X.ravel() - x_range_m[0]) * gain, T.ravel()], axis=1)
    mu = basis.batch(S) @ np.asarray(theta, dtype=float)
    mu = np.clip(mu, learner_config.action_low, learner_config.action_high).reshape(X.shape)
    lim = max(float(np.abs(mu).max()), 1e-6)
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    im = ax.pcolormesh(
        T, X * 100.0, mu, cmap="RdBu_r", vmin=-lim, vmax=lim, shading="auto", rasterized=True
    )  # rasterized: a small PDF
    fig.colorbar(im, ax=ax, label="mean target CoM x velocity [m/s]")
    if trajectory is not None and trajectory.get("t"):
        ax.plot(
            trajectory["t"],
            np.asarray(trajectory["com_x_m"], float) * 100.0,
            "k.-",
            ms=3,
            lw=1.2,
            label="executed CoM x (deterministic policy)",
        )
    ax.axhline(x_range_m[0] * 100.0, color="0.4", ls=":", lw=0.8, label="learner's state range")
    ax.axhline(x_range_m[1] * 100.0, color="0.4", ls=":", lw=0.8)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("CoM x from the support-polygon centre [cm]")
    ax.set_title(title)
    fig.tight_layout()
    png, _ = save_figure(fig, path)
    plt.close(fig)
    return png


def plot_trajectory(
    trajectory: Mapping[str, Sequence[Any]],
    path: str | Path,
    *,
    punch_start: float | None = None,
    title: str = "one punch episode",
) -> Path:
    """One episode per 50 ms step: CoM x [cm], target CoM x velocity [m/s], reward [m] over t.

    ``trajectory`` is :func:`hoapcom.app.rollouts.play`'s dict (``t`` [s], ``com_x_m`` [m],
    ``action`` [m/s] or None for hold, ``reward``); each command is drawn over its step, held
    steps are left blank. ``punch_start`` [s], if given, is marked. Returns the PNG's path (and
    writes the PDF).
    """
    plt = pyplot()
    t = np.asarray(trajectory["t"], dtype=float)
    act = np.array([math.nan if a is None else float(a) for a in trajectory["action"]])
    step = float(np.median(np.diff(t))) if t.size > 1 else 0.05
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 6.5), sharex=True)
    axes[0].plot(t, np.asarray(trajectory["com_x_m"], dtype=float) * 100.0, "k.-", ms=3)
    axes[0].set_ylabel("CoM x [cm]")
    on = np.isfinite(act)
    axes[1].hlines(act[on], t[on], t[on] + step, color="C0", lw=2)
    axes[1].axhline(0.0, color="0.6", lw=0.6)
    axes[1].set_ylabel("target CoM x\nvelocity [m/s]")
    note = {"va": "top", "fontsize": 8, "color": "0.3"}
    axes[1].text(0.01, 0.95, "blank: CoM held", transform=axes[1].transAxes, **note)
    axes[2].plot(t, np.asarray(trajectory["reward"], dtype=float), "C3.-", ms=3)
    axes[2].set_ylabel("step reward [m]")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        if punch_start is not None:
            ax.axvline(punch_start, color="0.4", ls="--", lw=0.8)
    if punch_start is not None:
        axes[0].text(punch_start, 0.95, " punch", transform=axes[0].get_xaxis_transform(), **note)
    axes[0].set_title(title)
    fig.tight_layout()
    png, _ = save_figure(fig, path)
    plt.close(fig)
    return png


def make_run_figures(run_dir: str | Path) -> list[Path]:
    """Learning curve and one policy map per seed for a run folder; returns the files written
    (each figure's PNG, then its PDF).

    Reads ``metrics.csv``, ``baseline.json``, ``summary.json`` (if present) and each
    ``seed_N/checkpoint.npz`` with its ``seed_N/final_eval.json``.
    """
    run = Path(run_dir)
    folder = RunFolder(run)
    written: list[Path] = []
    cfg = folder.config_dict()
    window = int(cfg["run"].get("moving_average_window", 50))
    baseline = folder.baseline_momentum()
    # the paper's momenta are the punch's: another task's figures go without them
    paper = PAPER_MOMENTA if paper_numbers(task_kind(cfg)) else None
    score = score_label(task_kind(cfg))
    learned: dict[int, float] = {}
    seeds = folder.seed_folders()
    for sf in seeds:
        if sf.final_eval_json.is_file():
            d = sf.final_eval()
            if d["outcome"].get("momentum") is not None:
                learned[int(d["seed"])] = float(d["outcome"]["momentum"])
    kind = cfg.get("learner", {}).get("kind", "actor_critic")
    episodic = kind in EPISODIC_KINDS  # its mean's plays; the others: their training episodes
    evals = [r for sf in seeds for r in sf.evals()]
    if episodic and evals:
        written += _both(
            plot_policy_curve(
                evals,
                run / "learning_curve.png",
                baseline=baseline,
                learned=learned or None,
                paper=paper,
                score=score,
            )
        )
    elif folder.metrics_csv.is_file():
        rows = folder.metrics()
        # markers only for the seeds whose curves are drawn: a seed folder left from an earlier
        # sitting (not in metrics.csv) was evaluated at another episode
        curve_seeds = {int(r["seed"]) for r in rows}
        learned = {s: m for s, m in learned.items() if s in curve_seeds}
        if rows:
            written += _both(
                plot_learning_curve(
                    rows,
                    run / "learning_curve.png",
                    window=window,
                    baseline=baseline,
                    learned=learned or None,
                    paper=paper,
                    score=score,
                )
            )
    from hoapcom.learn import LearnerConfig, load_checkpoint

    for sf in seeds:
        ck = sf.checkpoint
        if not ck.is_file() or kind in RL_KINDS:  # a policy map of the basis' weights only
            continue
        payload = load_checkpoint(ck)
        seed = int(payload["seed"])
        traj = sf.final_eval()["trajectory"] if sf.final_eval_json.is_file() else None
        from hoapcom.app.config import RunConfig

        task = RunConfig.from_dict(payload["run"], where=str(ck)).task
        written += _both(
            plot_policy_map(
                LearnerConfig.from_dict(payload["run"]["learner"]),
                np.asarray(payload["learner"]["theta"]),
                tuple(payload["run"]["run"]["state_x_range_m"]),
                run / f"policy_map_seed{seed}.png",
                trajectory=traj,
                t_range=(task.policy_start, task.episode_length),
                title=f"learned policy (seed {seed}, {payload['episode']} episodes): "
                "mean target CoM x velocity",
            )
        )
    return written


def _both(png: Path) -> list[Path]:
    """A figure's PNG and, if it was written, its PDF."""
    pdf = png.with_suffix(".pdf")
    return [png, pdf] if pdf.is_file() else [png]


def main(argv: list[str] | None = None) -> int:
    """``python -m hoapcom.figures RUN_DIR``: rebuild a run's figures from its files."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m hoapcom.figures", description=main.__doc__)
    p.add_argument("run_dir", help="a hoapcom.train output folder")
    args = p.parse_args(argv)
    run = Path(args.run_dir)
    if not (run / "config.json").is_file():
        print(
            f"hoapcom.figures: error: {run} is not a run folder (no config.json)", file=sys.stderr
        )
        return 2
    for path in make_run_figures(run):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
