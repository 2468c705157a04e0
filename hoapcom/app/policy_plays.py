"""Seed policies played under ``--set`` overrides: one JSON line per play.

:func:`play_seed_rows` plays the policy files of several seeds (``RUN/seed_N/checkpoint.npz``,
``best.npz``, ``averaged.npz``) deterministically, each in its run's configuration with its
own overrides on top (:func:`play_rows`: the same overrides for all), and describes each play
as one JSON-ready dict: the momentum, whether the robot stands, where it fell, the largest sole
tilt and the linear-inverted-pendulum capture point ``x + v / omega`` of the CoM at the end of
the episode. ``python -m hoapcom.robustness`` (:mod:`hoapcom.app.robustness`) plays its
perturbations with it, and the held-out worlds and sweeps (:mod:`hoapcom.app.held_out`) their
drawn worlds."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from hoapcom.app.adapters import LearnedPolicy, build_env, make_scaler
from hoapcom.app.checkpoints import read_seed_checkpoint
from hoapcom.app.evaluate import checkpoint_run_config
from hoapcom.app.run_folder import finite_json
from hoapcom.control.pendulum import capture_point
from hoapcom.learn import CheckpointError
from hoapcom.sim.config import TaskConfig

__all__ = ["play_row", "play_rows", "play_seed_rows", "seed_files", "stand_rule"]


def play_row(path: Path, overrides: list[str], config_path: str | None = None) -> dict[str, Any]:
    """Play the policy of one seed file under overrides; its JSON line."""
    return play_rows([path], overrides, config_path)[0]


def play_rows(
    paths: list[Path], overrides: list[str], config_path: str | None = None
) -> list[dict[str, Any]]:
    """Play the policies of several seed files under the same overrides; their JSON lines."""
    return play_seed_rows([(path, overrides) for path in paths], config_path)


def play_seed_rows(
    plays: list[tuple[Path, list[str]]], config_path: str | None = None
) -> list[dict[str, Any]]:
    """Play each seed file under its own overrides; their JSON lines, in the order given.

    Plays whose configurations come out the same (the seeds of one run, under the same
    overrides) share one PunchEnv (and its shared start); another configuration gets its own.
    Each play is the one a fresh PunchEnv gives (the shared start is restored bit for bit).
    """
    from hoapcom.sim.episode import run_episode

    envs: dict[str, Any] = {}
    rows = []
    try:
        for path, overrides in plays:
            t0 = time.perf_counter()
            ckpt = read_seed_checkpoint(path)
            config = checkpoint_run_config(ckpt, config_path, overrides)
            key = json.dumps(config.to_dict(), sort_keys=True)
            if key not in envs:
                envs[key] = build_env(config)
            env = envs[key]
            policy = LearnedPolicy(ckpt.policy(), make_scaler(config))
            transitions, out = run_episode(env, policy)
            z_com = float(env.com0[2])  # m, the soles are on the floor (z = 0)
            toe = float(env.polygon[:, 0].max()) - env.poly_centre_x
            rows.append(_row(ckpt, path, config, overrides, transitions, out, z_com, toe, t0))
    finally:
        for env in envs.values():
            env.close()
    return rows


def _row(
    ckpt: Any, path: Path, config: Any, overrides: list[str], transitions: list[Any], out: Any,
    z_com: float, toe: float, t0: float,
) -> dict[str, Any]:  # fmt: skip
    # the capture point at the end of the episode, from its last 50 ms (NaN, written as null,
    # if the robot fell inside the episode)
    v_end = (out.com_x_end - transitions[-1].com_x) / config.task.learning_dt
    return finite_json(
        {
            "seed": ckpt.seed,
            "episode": ckpt.episode,
            "checkpoint": path.name,
            "recovery_time": config.task.recovery_time,
            "max_foot_tilt_deg_rule": config.task.max_foot_tilt_deg,
            "momentum": out.momentum,
            "stands": not (out.fell or out.jumped),
            "fell_in_recovery": out.fell_in_recovery,
            "fell_in_episode": (out.fell or out.jumped) and not out.fell_in_recovery,
            "end_seconds": out.sim_seconds,
            "com_x_end_m": out.com_x_end,
            "com_vx_end_m_s": v_end,
            "capture_point_end_m": capture_point(out.com_x_end, v_end, z_com),
            "toe_edge_m": toe,
            "foot_tilt_max_deg": out.foot_tilt_max_deg,
            "overrides": overrides,
            "wall_seconds": time.perf_counter() - t0,
        }
    )


def seed_files(run: Path, checkpoint: str) -> list[Path]:
    """Every ``seed_N/CHECKPOINT`` of a run, in seed order; a folder without any is refused."""
    paths = sorted(run.glob(f"seed_*/{checkpoint}"))
    if not paths:
        raise CheckpointError(
            f"{run}: no seed_N/{checkpoint} in it: give a hoapcom.train run folder"
            + ("" if checkpoint == "checkpoint.npz" else f" that keeps {checkpoint}")
        )
    return paths


def stand_rule(recovery: float, max_tilt: float) -> list[str]:
    """The from-zero target's rule as overrides: the stand after the episode, the heel rule.
    A training-only rule (``TaskConfig.TRAINING_ONLY``: the ZMP rule) is not part of it: it is
    switched off."""
    return [
        f"task.recovery_time={recovery}",
        f"task.max_foot_tilt_deg={max_tilt}",
        *(f"task.{k}={v}" for k, v in TaskConfig.TRAINING_ONLY.items()),
    ]
