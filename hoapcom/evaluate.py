"""Run one deterministic punch episode with a policy: ``python -m hoapcom.evaluate``.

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

This module also holds the pieces ``hoapcom.train`` shares: the metre-to-box state adapter
between :class:`hoapcom.sim.episode.PunchEnv` and the learner, the learned policy as a
:class:`hoapcom.sim.policies.Policy`, the rollout that records a trajectory, and the reader of the
training checkpoints.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import sys
import tempfile

if __name__ == "__main__":  # the CLI: one thread for numpy's BLAS, the cores are PyBullet's
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hoapcom.config import USER_ERRORS, RunConfig, add_config_arguments, load_run_config
from hoapcom.errors import HoapcomError
from hoapcom.learn import (
    ActorCritic,
    AffineStateScaler,
    CheckpointError,
    DeterministicPolicy,
    EpisodicLearner,
    LearnError,
    episodic_learner_from_state,
    load_checkpoint,
)

__all__ = [
    "CHECKPOINT_KIND",
    "EvaluateError",
    "LearnedPolicy",
    "LearnerEnv",
    "SeedCheckpoint",
    "checkpoint_run_config",
    "finite_json",
    "plain_values",
    "make_scaler",
    "read_seed_checkpoint",
    "rollout",
    "main",
]

CHECKPOINT_KIND = "hoapcom.train.seed"
CHECKPOINT_VERSION = 1

#: what an episode's outcome says about the punch and the balance (also train's summary.json)
OUTCOME_KEYS = (
    "momentum",
    "fell",
    "jumped",
    "zmp_margin_min",
    "foot_tilt_max_deg",
    "foot_slip_max_m",
)
#: keys of summary.json that every evaluation writes (issue 4)
SUMMARY_KEYS = (*OUTCOME_KEYS, "sim_seconds", "wall_seconds")


class EvaluateError(HoapcomError):
    """Bad input to the evaluation (policy spec, missing renderer, ...)."""


# ------------------------------------------------------------------------------ adapters
def make_scaler(config: RunConfig) -> AffineStateScaler:
    """CoM x [m] (relative to the support-polygon centre) -> the learner's box (x_low, x_high)."""
    return AffineStateScaler(
        x_range_m=config.state_x_range_m, box=(config.learner.x_low, config.learner.x_high)
    )


class LearnerEnv:
    """A :class:`hoapcom.sim.episode.PunchEnv` seen as a ``hoapcom.learn.EpisodicEnv``: states
    in box units.

    ``reset(seed)`` / ``step(action)`` forward to the wrapped env and map its state
    ``(CoM x [m], t [s])`` to ``(s_x [box units], t [s])`` with ``scaler``.
    """

    def __init__(self, env: Any, scaler: AffineStateScaler) -> None:
        self.env = env
        self.scaler = scaler

    def reset(self, seed: int) -> np.ndarray:
        s = self.env.reset(seed)
        return self.scaler.state(s[0], s[1])

    def step(self, action: float) -> tuple[np.ndarray, float, bool, dict[str, Any]]:
        s, r, done, info = self.env.step(action)
        return self.scaler.state(s[0], s[1]), r, done, info

    @property
    def outcome(self) -> Any:
        return self.env.outcome


class LearnedPolicy:
    """A trained learner's deterministic policy clip(mu) as a ``hoapcom.sim.policies.Policy``.

    Called with CoM x [m] (relative to the support-polygon centre) and t [s]; returns the
    target CoM x velocity [m/s]. ``learner`` is anything with ``mean_action(state)`` (an
    :class:`hoapcom.learn.ActorCritic`, a :class:`hoapcom.learn.DeterministicPolicy`). Touches no
    learner state
    and no random generator.
    """

    def __init__(
        self, learner: ActorCritic | DeterministicPolicy, scaler: AffineStateScaler
    ) -> None:
        self.learner = learner
        self.scaler = scaler

    def __call__(self, com_x: float, t: float) -> float:
        return self.learner.mean_action(self.scaler.state(com_x, t))

    def __repr__(self) -> str:
        return f"LearnedPolicy(episode={self.learner.episode}, {self.scaler!r})"


def rollout(env: Any, policy: Any) -> tuple[dict[str, Any], dict[str, list[Any]]]:
    """Play one episode of env with policy; returns (outcome dict, trajectory).

    The trajectory holds, per 50 ms step, the time ``t`` [s] at its start, the state's CoM x
    ``com_x_m`` [m] and the ``action`` [m/s] (None: hold) and ``reward``.
    """
    from hoapcom.sim.episode import run_episode

    transitions, outcome = run_episode(env, policy)
    trajectory: dict[str, list[Any]] = {
        "t": [float(tr.t) for tr in transitions],
        "com_x_m": [float(tr.com_x) for tr in transitions],
        "action": [None if tr.action is None else float(tr.action) for tr in transitions],
        "reward": [float(tr.reward) for tr in transitions],
    }
    return plain_values(outcome.to_dict()), trajectory


def plain_values(d: dict[str, Any]) -> dict[str, Any]:
    """The dict with numpy scalars turned into Python ones (for JSON and checkpoints)."""
    return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in d.items()}


def build_env(config: RunConfig, gui: bool = False) -> Any:
    """A fresh :class:`hoapcom.sim.episode.PunchEnv` for config's sim and balance settings."""
    from hoapcom.sim.episode import PunchEnv

    return PunchEnv(config.sim, config.balance, gui=gui)


# ------------------------------------------------------------------------------ checkpoints
@dataclass
class SeedCheckpoint:
    """A training checkpoint of one seed, read and checked."""

    path: Path
    seed: int
    episode: int  # episodes completed
    config: RunConfig  # the run configuration it was trained with
    learner_state: dict[str, Any]
    payload: dict[str, Any]

    def learner(self) -> ActorCritic | EpisodicLearner:
        """The learner with its saved parameters and generator (of its ``learner.kind``)."""
        if self.config.learner.episodic:
            return episodic_learner_from_state(self.config.learner, self.learner_state)
        return ActorCritic.from_state_dict(self.learner_state)

    def policy(self) -> ActorCritic | DeterministicPolicy:
        """What the checkpoint plays deterministically: anything with ``mean_action(state)``.

        The actor-critic itself (its ``mean_action``), or an episodic learner's mean as a
        :class:`hoapcom.learn.DeterministicPolicy`.
        """
        if not self.config.learner.episodic:
            return ActorCritic.from_state_dict(self.learner_state)
        theta = np.asarray(self.learner_state.get("theta"))
        try:
            return DeterministicPolicy(self.config.learner, theta, episode=self.episode)
        except LearnError as exc:
            raise CheckpointError(f"{self.path}: its policy weights are unusable ({exc})") from None


def read_seed_checkpoint(path: str | os.PathLike[str]) -> SeedCheckpoint:
    """Load and check a checkpoint written by ``hoapcom.train``; CheckpointError if unusable."""
    path = Path(path)
    payload = load_checkpoint(path)
    if not isinstance(payload, dict) or payload.get("kind") != CHECKPOINT_KIND:
        raise CheckpointError(
            f"{path} is a learn checkpoint but not a hoapcom.train seed checkpoint (kind "
            f"{payload.get('kind') if isinstance(payload, dict) else None!r}): give the "
            "seed_N/checkpoint.npz of a training run"
        )
    if payload.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(
            f"{path} has training-checkpoint version {payload.get('version')!r}; this code reads "
            f"{CHECKPOINT_VERSION}: use the matching hoapcom version"
        )
    try:
        config = RunConfig.from_dict(payload["run"], where=f"{path} (run config)")
        seed = int(payload["seed"])
        episode = int(payload["episode"])
        learner_state = payload["learner"]
    except (KeyError, TypeError, ValueError, *USER_ERRORS) as exc:  # type: ignore[misc]
        raise CheckpointError(
            f"checkpoint {path} is incomplete or corrupt ({exc}): delete it and resume from "
            "scratch for that seed, or restore it from a backup"
        ) from None
    if not isinstance(learner_state, dict) or learner_state.get("episode") != episode:
        raise CheckpointError(
            f"checkpoint {path} is inconsistent (learner state does not match episode "
            f"{episode}): delete it and retrain that seed, or restore it from a backup"
        )
    return SeedCheckpoint(path, seed, episode, config, learner_state, payload)


# ------------------------------------------------------------------------------ files
def read_play_record(path: Path, episode: int, config: RunConfig) -> dict[str, Any] | None:
    """A play's JSON written by a run (final_eval.json, averaged_eval.json), or None if it is
    missing, unreadable, or for another episode count or other sim settings."""
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(d, dict) or d.get("episode") != episode:
        return None
    return d if d.get("sim") == json.loads(json.dumps(config.sim.to_dict())) else None


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write obj as indented JSON to path via a temp file and os.replace."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(obj, f, indent=2, allow_nan=False)
            f.write("\n")
        os.chmod(tmp, 0o644)  # mkstemp creates 0600
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def format_outcome(outcome: dict[str, Any]) -> str:
    """A readable multi-line summary of an outcome dict."""

    def num(v: Any, fmt: str) -> str:
        return "n/a" if v is None else format(v, fmt)

    lines = [
        f"  ball momentum      {num(outcome.get('momentum'), '.4f')} kg m/s"
        f"   (paper: hold 0.037, learned 0.085)",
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


# ------------------------------------------------------------------------------ CLI
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m hoapcom.evaluate",
        description="Run one deterministic punch episode with a policy and write summary.json.",
    )
    p.add_argument(
        "--policy",
        required=True,
        help="hold | constant:V | constant:V@T0-T1 | PATH to a hoapcom.train checkpoint (.npz)",
    )
    p.add_argument("--out", required=True, help="output folder (summary.json, snapshots.png)")
    p.add_argument(
        "--snapshots",
        action="store_true",
        help="also write OUT/snapshots.png: frames at run.snapshot_times (paper Fig. 6)",
    )
    add_config_arguments(
        p,
        "TOML (or a run's config.json) for the sim / balance settings; with a checkpoint its own "
        "run configuration is the base",
        "sim.episode_length=4.0",
    )
    p.add_argument("--gui", action="store_true", help="open the PyBullet GUI (needs a display)")
    return p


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
) -> dict[str, Any]:
    """Run the evaluation and write ``out_dir/summary.json``; returns the summary dict."""
    from hoapcom.sim.policies import parse_policy

    out = Path(out_dir)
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
    times = [t for t in config.snapshot_times if t <= config.sim.episode_length]
    if snapshots and not times:
        raise EvaluateError(
            f"--snapshots: none of run.snapshot_times {list(config.snapshot_times)} is within "
            f"the episode (0-{config.sim.episode_length} s): set them with --set "
            "run.snapshot_times=[...]"
        )
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    env = build_env(config, gui=gui)
    try:
        outcome, trajectory = rollout(env, policy)
        strip = None
        if snapshot_fn is not None:
            strip = snapshot_fn(env, policy, times, out / "snapshots.png")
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
            "total_wall_seconds": time.perf_counter() - t0,
            "trajectory": trajectory,
            "config": config.to_dict(),
        }
    )
    summary = finite_json(summary)
    write_json_atomic(out / "summary.json", summary)
    if learner is not None:
        try:
            from hoapcom.figures import plot_policy_map

            plot_policy_map(
                learner.config,
                np.asarray(learner.theta),
                config.state_x_range_m,
                out / "policy_map.png",
                trajectory=trajectory,
                t_range=(config.sim.policy_start, config.sim.episode_length),
                title=f"learned policy, seed {ckpt.seed if ckpt else '?'}",
            )
        except ImportError:  # pragma: no cover - matplotlib is a dependency
            pass
    return summary


def finite_json(obj: Any) -> Any:
    """Replace non-finite floats by None (strict JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite_json(v) for v in obj]
    return obj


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


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code (0 ok, 2 bad input, 3 checkpoint problem)."""
    args = _parser().parse_args(argv)
    try:
        summary = evaluate(
            args.policy,
            args.out,
            config_path=args.config,
            overrides=args.overrides,
            snapshots=args.snapshots,
            gui=args.gui,
        )
    except CheckpointError as exc:
        print(f"hoapcom.evaluate: checkpoint error: {exc}", file=sys.stderr)
        return 3
    except (*USER_ERRORS, LearnError) as exc:  # type: ignore[misc]
        print(f"hoapcom.evaluate: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hoapcom.evaluate: interrupted", file=sys.stderr)
        return 130
    print(f"policy {args.policy}:")
    print(format_outcome(summary))
    print(f"wrote {Path(args.out) / 'summary.json'}")
    if summary.get("snapshots"):
        print(f"wrote {Path(args.out) / summary['snapshots']}")
    return 0


if __name__ == "__main__":
    from hoapcom.evaluate import main as _main

    sys.exit(_main())
