"""One deterministic punch episode of a policy, written to a folder: the library half of
``python -m hoapcom.evaluate`` (the command line is :mod:`hoapcom.app.evaluate_cli`).

Usage::

    python -m hoapcom.evaluate --policy hold --out runs/eval_hold
    python -m hoapcom.evaluate --policy constant:0.05@3.0-4.0 --out runs/eval_c
    python -m hoapcom.evaluate --policy runs/paper/seed_0/checkpoint.npz --out runs/e0 --snapshots

``--policy`` is ``hold`` (the paper's baseline: the CoM held at its initial point),
``constant:V`` / ``constant:V@T0-T1`` (target CoM x velocity V m/s, optionally only in a time
window) or the path of a checkpoint written by ``hoapcom.train`` (its learned policy run
deterministically: the mean action, no exploration noise). Writes ``OUT/summary.json`` with the
episode's outcome (``momentum`` kg m/s, ``fell``, ``jumped``, ``zmp_margin_min`` m,
``foot_tilt_max_deg``, ``foot_slip_max_m`` m, ``sim_seconds``, ``wall_seconds``, ...) and the
executed trajectory, and prints a readable summary. ``--snapshots`` also writes
``OUT/snapshots.png``, the paper's Fig. 6 strip (needs ``hoapcom.sim.render.snapshot_strip``).

Looking at the play (docs/viewing.md): ``--video`` writes ``OUT/video.mp4`` and a small
``OUT/video.gif`` of the episode and the stand after it (``--versus hold`` puts another policy's
play on the left of the same frames: ``OUT/versus.mp4``, ``OUT/versus.gif``); ``--html`` writes
``OUT/replay.html``, a 3D replay that opens offline in a browser; ``--traces`` writes
``OUT/traces.pdf`` and ``OUT/traces.png``, the CoM, ZMP, margins, velocities, fist, ball and
sole tilt of the play. These replay the episode with recorders attached and check that it is
the same episode, bit for bit.

"""

from __future__ import annotations

import importlib
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from hoapcom.app.adapters import LearnedPolicy, build_env, make_scaler
from hoapcom.app.checkpoints import SeedCheckpoint, read_seed_checkpoint
from hoapcom.app.config import RunConfig
from hoapcom.app.looks import LookRequest, look_at_play, policy_label
from hoapcom.app.rollouts import play
from hoapcom.app.run_folder import (
    SUMMARY_KEYS,
    finite_json,
    write_json_atomic,
)
from hoapcom.app.sources import load_run_config
from hoapcom.app.task_reference import paper_numbers, score_label, task_kind
from hoapcom.errors import HoapcomError
from hoapcom.learn import ActorCritic, DeterministicPolicy

__all__ = ["EvaluateError", "checkpoint_run_config", "evaluate", "format_outcome"]


class EvaluateError(HoapcomError):
    """Bad input to the evaluation (policy spec, missing renderer, ...)."""


def format_outcome(outcome: dict[str, Any]) -> str:
    """A readable multi-line summary of an outcome dict (an evaluation's summary: the paper's
    momenta beside a punch's)."""

    def num(v: Any, fmt: str) -> str:
        return "n/a" if v is None else format(v, fmt)

    kind = task_kind(outcome.get("config"))
    numbers = paper_numbers(kind)
    paper = (
        f"   (paper: hold {numbers['baseline_momentum']:g}, learned "
        f"{numbers['learned_momentum']:g})"
        if numbers
        else ""
    )
    lines = [
        f"  {score_label(kind):<19}{num(outcome.get('momentum'), '.4f')} kg m/s{paper}",
        f"  hit                {outcome.get('hit')}  at t = "
        f"{num(outcome.get('hit_time'), '.3f')} s",
        f"  fell / jumped      {outcome.get('fell')} / {outcome.get('jumped')}"
        + ("  (in the stand after the episode)" if outcome.get("fell_in_recovery") else ""),
        f"  ZMP margin (min)   {num(_mm(outcome.get('zmp_margin_min')), '.1f')} mm",
        f"  foot tilt (max)    {num(outcome.get('foot_tilt_max_deg'), '.3f')} deg",
        f"  foot slip (max)    {num(_mm(outcome.get('foot_slip_max_m')), '.3f')} mm",
        f"  episode return     {num(outcome.get('episode_return'), '.3f')}",
        f"  simulated / wall   {num(outcome.get('sim_seconds'), '.2f')} s / "
        f"{num(outcome.get('wall_seconds'), '.2f')} s",
    ]
    return "\n".join(lines)


def _mm(v: float | None) -> float | None:
    return None if v is None else 1000.0 * v


#: files that mark a folder as a training run's (python -m hoapcom.train)
RUN_FOLDER_MARKERS = ("config.json", "sittings.jsonl", "metrics.csv", ".lock")


def check_out_folder(out: Path, overwrite: bool) -> None:
    """Refuse an ``--out`` that would overwrite a training run or, unasked, an evaluation."""
    if out.exists() and not out.is_dir():
        raise EvaluateError(f"--out {out} is a file: give a folder")
    marks = [m for m in RUN_FOLDER_MARKERS if (out / m).exists()]
    if marks or any(out.glob("seed_*")):
        raise EvaluateError(
            f"--out {out} is a training run's folder ({', '.join(marks) or 'seed_N/'}): an "
            f"evaluation would replace its summary.json; give a new folder, e.g. {out / 'eval'}"
        )
    if (out / "summary.json").exists() and not overwrite:
        raise EvaluateError(
            f"--out {out} already holds an evaluation (summary.json): give a new folder, or "
            "--overwrite to replace it"
        )


def _is_policy_spec(spec: str) -> bool:
    return spec == "hold" or spec.startswith("constant:")


def checkpoint_run_config(
    ckpt: SeedCheckpoint, config_path: str | None, overrides: list[str] | tuple[str, ...]
) -> RunConfig:
    """The checkpoint's run configuration with ``--config`` / ``--set`` applied on top.

    The sim, balance and run sections may change; the learner comes from the checkpoint, so a
    change to ``[learner]`` is an :class:`EvaluateError`.
    """
    bad = [o for o in overrides if o.strip().startswith("learner.")]
    if bad:
        raise EvaluateError(
            f"--set {bad[0]}: the learner comes from the checkpoint and cannot be changed"
        )
    config = load_run_config(config_path, overrides, base=ckpt.config)
    if config.learner != ckpt.config.learner:
        raise EvaluateError(
            "--config changes the [learner] section: the learner comes from the checkpoint"
        )
    return config


def evaluate(
    policy_spec: str,
    out_dir: str | os.PathLike[str],
    *,
    config_path: str | None = None,
    overrides: list[str] | tuple[str, ...] = (),
    snapshots: bool = False,
    gui: bool = False,
    overwrite: bool = False,
    video: bool = False,
    versus: str | None = None,
    html: bool = False,
    traces: bool = False,
    fps: float = 30.0,
    label: str | None = None,
) -> dict[str, Any]:
    """Run the evaluation and write ``out_dir/summary.json``; returns the summary dict.

    ``out_dir`` may not be a training run's folder; an evaluation already there is replaced only
    with ``overwrite`` (:class:`EvaluateError` otherwise).
    """
    from hoapcom.sim.policies import parse_policy

    out = Path(out_dir)
    check_out_folder(out, overwrite)
    if versus is not None and not video:
        raise EvaluateError("--versus POLICY needs --video: it puts two plays in one video")
    looks = LookRequest(video=video, versus=versus, html=html, traces=traces, fps=fps)
    looks.check()
    learner: ActorCritic | DeterministicPolicy | None = None
    ckpt: SeedCheckpoint | None = None
    if _is_policy_spec(policy_spec):
        config = load_run_config(config_path, overrides)
        policy = parse_policy(policy_spec)
    else:
        path = Path(policy_spec)
        if path.is_dir():
            raise EvaluateError(
                f"--policy {policy_spec} is a folder: give a checkpoint file, e.g. "
                f"{path / 'seed_0' / 'checkpoint.npz'}"
            )
        if not path.exists() and path.suffix != ".npz":
            raise EvaluateError(
                f"--policy {policy_spec!r} is neither 'hold', 'constant:V' nor an existing "
                "checkpoint file (.npz)"
            )
        ckpt = read_seed_checkpoint(path)
        config = checkpoint_run_config(ckpt, config_path, overrides)
        learner = ckpt.policy()
        policy = LearnedPolicy(learner, make_scaler(config))
    snapshot_fn = _snapshot_strip() if snapshots else None
    times = [t for t in config.snapshot_times if t <= config.task.episode_length]
    if snapshots and not times:
        raise EvaluateError(
            f"--snapshots: none of run.snapshot_times {list(config.snapshot_times)} is within "
            f"the episode (0-{config.task.episode_length} s): set them with --set "
            "run.snapshot_times=[...]"
        )
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    env = build_env(config, gui=gui)
    try:
        outcome, trajectory = play(env, policy)
        strip = None
        if snapshot_fn is not None:
            strip = snapshot_fn(env, policy, times, out / "snapshots.png")
        looked = (
            look_at_play(
                env,
                policy,
                trajectory,
                out,
                looks,
                config,
                label=label or policy_label(policy_spec, ckpt),
            )
            if looks.any()
            else {}
        )
    finally:
        env.close()
    summary: dict[str, Any] = {k: outcome.get(k) for k in SUMMARY_KEYS}
    summary.update(
        {k: v for k, v in outcome.items() if k not in summary},
    )
    summary.update(
        {
            "policy": policy_spec,
            "checkpoint_seed": None if ckpt is None else ckpt.seed,
            "checkpoint_episode": None if ckpt is None else ckpt.episode,
            "snapshots": None if strip is None else str(Path(strip).name),
            **looked,
            "total_wall_seconds": time.perf_counter() - t0,
            "trajectory": trajectory,
            "config": config.to_dict(),
        }
    )
    summary = finite_json(summary)
    write_json_atomic(out / "summary.json", summary)
    if learner is not None and hasattr(learner, "theta"):  # a basis policy (not an SB3 model)
        try:
            from hoapcom.app.figures import plot_policy_map

            plot_policy_map(
                learner.config,
                np.asarray(learner.theta),
                (config.state_x_range_m[0], config.state_x_range_m[1]),
                out / "policy_map.png",
                trajectory=trajectory,
                t_range=(config.task.policy_start, config.task.episode_length),
                title=f"learned policy, seed {ckpt.seed if ckpt else '?'}",
            )
        except ImportError:  # pragma: no cover - matplotlib is a dependency
            pass
    return summary


def _snapshot_strip() -> Any:
    """hoapcom.sim.render.snapshot_strip, imported lazily; EvaluateError if it is not available."""
    try:
        render = importlib.import_module("hoapcom.sim.render")
    except ImportError as exc:
        raise EvaluateError(
            "--snapshots needs hoapcom.sim.render.snapshot_strip, which cannot be imported "
            f"({exc}); "
            "run without --snapshots"
        ) from None
    fn = getattr(render, "snapshot_strip", None)
    if fn is None:
        raise EvaluateError(
            "--snapshots needs hoapcom.sim.render.snapshot_strip(env, policy, times, path), which "
            "this "
            "installation's hoapcom.sim.render does not define; run without --snapshots"
        )
    return fn
