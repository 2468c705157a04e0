"""The traces a controls person reads, one figure per play: :func:`plot_traces`.

Six panels on one time axis, all from the episode's own records
(:class:`hoapcom.sim.trace.RecordedEpisode`):

1. the measured CoM x and ZMP x against the support polygon's front and back edges;
2. the ZMP's and the CoM's margins to the polygon's edge (the fall line at ``-task.fall_margin``);
3. the learner's action (the commanded CoM x velocity), the velocity the balance stack commanded
   and the measured CoM x velocity (central differences of the measured CoM);
4. the fist's and the ball's x, with the hit;
5. each sole's tilt from flat and the heel rule's line (``task.max_foot_tilt_deg``);
6. the verdict: the momentum, standing or the fall (when, in the episode or the stand).

A dashed line marks the episode's end, after which the stand (``task.recovery_time``) runs.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from hoapcom.app.run_folder import write_bytes_atomic
from hoapcom.sim.trace import RecordedEpisode

__all__ = ["plot_traces", "trace_verdict"]

_MM = 1000.0


def trace_verdict(recorded: RecordedEpisode) -> str:
    """One line: the momentum, the hit and whether the robot stood, as the outcome says."""
    o = recorded.outcome
    t_end = recorded.trace.monitors[-1].t if recorded.trace.monitors else math.nan
    if o.fell or o.jumped:
        what = "jumped" if o.jumped and not o.fell else "fell"
        where = "in the stand after the episode" if o.fell_in_recovery else "in the episode"
        stand = f"{what} at t = {t_end:.2f} s, {where}"
    else:
        stand = "stood" + (
            f" through the {recorded.recovery_time:g} s stand" if recorded.recovery_time else ""
        )
    hit = f"hit at {o.hit_time:.3f} s" if o.hit else "no hit"
    return f"{recorded.score_label} {o.momentum:.4f} kg m/s, {hit}; {stand}"


def plot_traces(recorded: RecordedEpisode, path: str | Path, title: str = "") -> tuple[Path, Path]:
    """Draw the six panels; writes ``path`` with the suffixes .pdf and .png (300 dpi).

    Returns the (pdf, png) paths.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    a = recorded.trace.arrays()
    tt, tm = a["tick_t"], a["mon_t"]
    poly = np.asarray(recorded.polygon)
    x_back, x_front = float(poly[:, 0].min()), float(poly[:, 0].max())
    com = a["mon_com"]
    com_v = np.gradient(com[:, 0], tm) if len(tm) > 1 else np.zeros(len(tm))
    fig = Figure(figsize=(8.0, 11.0), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(6, 1, sharex=True, height_ratios=[1, 1, 1, 1, 1, 0.35])

    ax = axes[0]
    ax.axhspan(x_back * _MM, x_front * _MM, color="0.92", label="support polygon (x)")
    ax.plot(tm, com[:, 0] * _MM, color="C0", label="CoM x (measured)")
    ax.plot(tt, a["tick_zmp"][:, 0] * _MM, color="C1", lw=0.8, label="ZMP x (measured)")
    ax.plot(tt, a["tick_p_obj"][:, 0] * _MM, color="C2", lw=0.8, ls=":", label="ZMP objective x")
    ax.set_ylabel("x [mm], world")
    ax.legend(loc="upper left", fontsize=7, ncol=2)

    ax = axes[1]
    ax.plot(tt, a["tick_zmp_margin"] * _MM, color="C1", lw=0.8, label="ZMP margin")
    ax.plot(tm, a["mon_com_margin"] * _MM, color="C0", label="CoM margin")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.axhline(-recorded.fall_margin * _MM, color="C3", ls="--", lw=0.8, label="fall (CoM margin)")
    ax.set_ylabel("to the edge [mm]")
    ax.legend(loc="upper left", fontsize=7, ncol=3)

    ax = axes[2]
    ax.plot(tt, a["tick_v_ref_x"] * _MM, color="C3", label="action (learner)")
    ax.plot(tt, a["tick_com_vel_cmd"][:, 0] * _MM, color="C2", lw=0.8, label="commanded (stack)")
    ax.plot(tm, com_v * _MM, color="C0", lw=0.8, label="measured")
    ax.set_ylabel("CoM x velocity [mm/s]")
    ax.legend(loc="upper left", fontsize=7, ncol=3)

    ax = axes[3]
    ax.plot(tm, a["mon_fist"][:, 0] * _MM, color="C4", label="fist x")
    ax.plot(tm, a["mon_ball"][:, 0] * _MM, color="C1", label="ball x")
    if recorded.outcome.hit:
        ax.axvline(recorded.outcome.hit_time, color="C1", ls=":", lw=0.8, label="hit")
    # the ball flies off after the hit: keep the fist and the ball's first 0.1 m in view
    near = np.concatenate([a["mon_fist"][:, 0], a["mon_ball"][:1, 0] + 0.1]) * _MM
    ax.set_ylim(float(near.min()) - 20.0, float(near.max()) + 20.0)
    ax.set_ylabel("x [mm], world")
    ax.legend(loc="upper left", fontsize=7, ncol=3)

    ax = axes[4]
    tilt = a["mon_tilt_deg"]
    ax.plot(tm, tilt[:, 0], color="C0", label="left sole")
    ax.plot(tm, tilt[:, 1], color="C4", label="right sole")
    if recorded.max_foot_tilt_deg > 0:
        ax.axhline(recorded.max_foot_tilt_deg, color="C3", ls="--", lw=0.8, label="heel rule")
    ax.set_ylabel("tilt [deg]")
    ax.legend(loc="upper left", fontsize=7, ncol=3)

    ax = axes[5]
    ax.set_yticks([])
    ax.text(0.01, 0.5, trace_verdict(recorded), transform=ax.transAxes, va="center", fontsize=9)
    ax.set_xlabel("t [s]")
    for ax in axes:
        if recorded.recovery_time > 0 and tm[-1] > recorded.episode_length:
            ax.axvline(recorded.episode_length, color="0.4", ls="--", lw=0.7)
        ax.grid(True, alpha=0.3)
    axes[0].set_xlim(float(min(tt[0], tm[0])), float(max(tt[-1], tm[-1])))
    if title:
        fig.suptitle(title, fontsize=11)
    stem = Path(path).with_suffix("")
    stem.parent.mkdir(parents=True, exist_ok=True)
    pdf, png = stem.with_suffix(".pdf"), stem.with_suffix(".png")
    for target, dpi in ((pdf, None), (png, 300)):
        buf = io.BytesIO()
        fig.savefig(buf, format=target.suffix[1:], dpi=dpi)
        write_bytes_atomic(target, buf.getvalue())  # whole or not at all
    return pdf, png
