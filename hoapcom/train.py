"""Train the CoM-velocity policy on the punch task: ``python -m hoapcom.train``.

The composition root: it wires the simulator (:class:`sim.episode.PunchEnv`, states in metres)
to the learner (:class:`learn.ActorCritic`, states in box units) through
:class:`hoapcom.evaluate.LearnerEnv`, runs every seed (in parallel processes with
``--workers``), checkpoints, evaluates the learned policies deterministically against the
``hold`` baseline and writes the run folder::

    OUT/config.json          the resolved configuration (reload it with --config OUT/config.json)
    OUT/metrics.csv          one row per episode and seed (merged from the seed_N/ files)
    OUT/summary.json         baseline vs. learned momentum, ratio, convergence, falls, wall time
    OUT/baseline.json        the hold episode's outcome
    OUT/learning_curve.png   paper Fig. 4;  OUT/policy_map_seedN.png  paper Fig. 5
    OUT/snapshots.png        paper Fig. 6 (the median seed's learned punch; needs sim.render)
    OUT/sittings.jsonl       one line per sitting (start, elapsed, workers, interrupted?)
    OUT/seed_N/metrics.csv   live per-episode log of seed N (appended and flushed per episode)
    OUT/seed_N/checkpoint.npz   atomic checkpoint every run.checkpoint_every episodes
    OUT/seed_N/final_eval.json  the deterministic policy's outcome and trajectory
    OUT/seed_N/evals.csv     periodic deterministic evaluations (run.eval_every > 0)

Usage::

    python -m hoapcom.train                          # the paper: 3000 episodes x 5 seeds
    python -m hoapcom.train --episodes 200 --seeds 0,1 --workers 2 --out runs/try
    python -m hoapcom.train --config my.toml --set learner.eta=0.1 --out runs/eta01
    python -m hoapcom.train --resume runs/try        # continue after Ctrl-C or a kill
    python -m hoapcom.train --resume runs/try --episodes 400 --seeds 0-4  # extend a run

Resuming continues each seed from its checkpoint (learner parameters, random-generator state and
the metrics so far) and gives bit for bit the result of an uninterrupted run: the simulator is
deterministic and every random draw comes from the seed's saved generator. Only the fields
that do not change what a seed learns may differ on resume (episodes, seeds, checkpoint_every,
eval_every, the analysis settings).

Exit codes: 0 done; 2 bad configuration or usage; 3 missing / corrupt checkpoint or run folder;
4 the learner diverged (NaN); 1 a seed crashed; 130 interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import math
import multiprocessing as mp
import os
import platform
import queue as queue_mod
import signal
import statistics
import sys
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from hoapcom.config import (
    USER_ERRORS,
    RunConfig,
    RunConfigError,
    add_config_arguments,
    load_run_config,
    parse_seeds,
)
from hoapcom.errors import HoapcomError
from hoapcom.evaluate import (
    CHECKPOINT_KIND,
    CHECKPOINT_VERSION,
    LearnedPolicy,
    LearnerEnv,
    SeedCheckpoint,
    build_env,
    make_scaler,
    read_seed_checkpoint,
    rollout,
    write_json_atomic,
)
from hoapcom.figures import CONVERGENCE_DEFINITION, episodes_to_converge, moving_average
from learn import ActorCritic, CheckpointError, DivergenceError, LearnError, save_checkpoint

__all__ = [
    "METRICS_COLUMNS",
    "RunFailed",
    "SeedFailure",
    "TrainError",
    "main",
    "run_training",
]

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
EVAL_COLUMNS = ("seed", "episode", "return", "momentum", "fell", "jumped", "wall_seconds")
PAPER = {
    "baseline_momentum": 0.037,
    "learned_momentum": 0.085,
    "learned_std": 0.005,
    "ratio": 2.3,
    "episodes_to_converge": 3000,
}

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


@dataclass
class SeedFailure:
    """One seed's failure: kind is 'divergence', 'checkpoint', 'config' or 'crash'."""

    seed: int | None
    kind: str
    error_type: str
    message: str


class RunFailed(TrainError):
    """One or more seeds failed; the others finished. ``failures`` lists them."""

    def __init__(self, failures: list[SeedFailure]) -> None:
        self.failures = failures
        lines = [
            f"{'baseline' if f.seed is None else f'seed {f.seed}'}: {f.error_type}: {f.message}"
            for f in failures
        ]
        super().__init__("\n".join(lines))
        kinds = {f.kind for f in failures}
        self.exit_code = (
            EXIT_DIVERGED
            if "divergence" in kinds
            else EXIT_CHECKPOINT
            if "checkpoint" in kinds
            else EXIT_USAGE
            if "config" in kinds
            else EXIT_CRASH
        )


class _Terminated(KeyboardInterrupt):
    """SIGTERM, turned into an interrupt so workers are stopped and files merged."""


# ------------------------------------------------------------------------------ files
def seed_dir(out: Path, seed: int) -> Path:
    return out / f"seed_{seed}"


def checkpoint_path(out: Path, seed: int) -> Path:
    return seed_dir(out, seed) / "checkpoint.npz"


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(int(v))
    if isinstance(v, float | np.floating):
        return repr(float(v)) if math.isfinite(v) else ""
    return str(int(v)) if isinstance(v, np.integer) else str(v)


def _csv_text(columns: tuple[str, ...], rows: list[list[Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_fmt(v) for v in r])
    return buf.getvalue()


def _write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


@contextlib.contextmanager
def _flock(path: Path, what: str, wait_s: float = 0.0) -> Iterator[None]:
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
                    raise TrainError(
                        f"{what} is in use by another hoapcom.train process ({path} is locked): "
                        "wait for it to finish or stop it, then retry"
                    ) from None
                time.sleep(0.5)
        yield
    finally:
        f.close()


# ------------------------------------------------------------------------------ one seed
@dataclass
class Job:
    """A unit of work for a worker: train (and evaluate) one seed, or the hold baseline."""

    kind: str  # "seed" or "baseline"
    seed: int | None
    out: str
    config: dict[str, Any]  # RunConfig.to_dict()
    evaluate: bool = True
    parent_pid: int | None = None  # set in subprocesses: exit if the parent dies
    env_factory: Callable[[RunConfig], Any] | None = None
    on_episode: Callable[[int, int], None] | None = None  # tests: called after each episode

    @property
    def key(self) -> str:
        return "baseline" if self.kind == "baseline" else f"seed_{self.seed}"


def _new_learner(config: RunConfig, seed: int) -> ActorCritic:
    return ActorCritic(config.learner, np.random.default_rng(seed))


def _check_checkpoint(ck: SeedCheckpoint, config: RunConfig, seed: int) -> None:
    """The checkpoint must belong to this seed and this run's learning configuration."""
    if ck.seed != seed:
        raise CheckpointError(
            f"{ck.path} belongs to seed {ck.seed}, not seed {seed}: restore the right file or "
            f"delete {ck.path.parent} to retrain seed {seed}"
        )
    diffs = config.result_differences(ck.config)
    if diffs:
        raise CheckpointError(
            f"{ck.path} was trained with a different configuration ({', '.join(diffs)}): "
            "resume with the run's own config.json, or train into a new --out folder"
        )
    if ck.episode > config.episodes:
        raise CheckpointError(
            f"seed {seed} has already trained {ck.episode} episodes, more than run.episodes = "
            f"{config.episodes}: resume with --episodes {ck.episode} or more"
        )


def _load_seed_state(
    out: Path, config: RunConfig, seed: int
) -> tuple[ActorCritic, list[list[Any]], list[list[Any]], float]:
    """Learner, metrics rows, eval rows and training wall time from the checkpoint (or fresh)."""
    path = checkpoint_path(out, seed)
    if not path.exists():
        _check_missing_checkpoint(out, config, seed)
        return _new_learner(config, seed), [], [], 0.0
    ck = read_seed_checkpoint(path)
    _check_checkpoint(ck, config, seed)
    try:
        learner = ck.learner()
        rows = [list(r) for r in ck.payload["metrics"]["rows"]]
        evals = [list(r) for r in ck.payload["evals"]["rows"]]
        wall = float(ck.payload["train_wall_seconds"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(
            f"checkpoint {path} is incomplete ({exc!r}): delete {path.parent} to retrain seed "
            f"{seed}, or restore the file"
        ) from None
    if len(rows) != ck.episode or (rows and rows[-1][1] != ck.episode - 1):
        raise CheckpointError(
            f"checkpoint {path} is inconsistent ({len(rows)} metrics rows for {ck.episode} "
            f"episodes): delete {path.parent} to retrain seed {seed}"
        )
    return learner, rows, evals, wall


def _check_missing_checkpoint(out: Path, config: RunConfig, seed: int) -> None:
    """No checkpoint: fine unless the seed's log shows it should have written one."""
    log = seed_dir(out, seed) / "metrics.csv"
    if not log.is_file():
        return
    with log.open() as f:
        n = max(0, sum(1 for _ in f) - 1)
    if n > config.checkpoint_every:
        raise CheckpointError(
            f"{checkpoint_path(out, seed)} is missing although {log} shows {n} episodes: "
            f"restore the checkpoint, or delete {seed_dir(out, seed)} to retrain seed {seed} "
            "from scratch"
        )


def _metrics_row(
    seed: int, episode: int, ret: float, n_steps: int, outcome: dict[str, Any], wall: float
) -> list[Any]:
    return [
        seed,
        episode,
        float(ret),
        outcome.get("momentum"),
        int(bool(outcome.get("fell"))),
        int(bool(outcome.get("jumped"))),
        int(bool(outcome.get("hit"))),
        int(n_steps),
        outcome.get("zmp_margin_min"),
        outcome.get("foot_tilt_max_deg"),
        outcome.get("foot_slip_max_m"),
        float(wall),
    ]


def _outcome_dict(env: Any) -> dict[str, Any]:
    out = getattr(env, "outcome", None)
    if out is None:
        return {}
    d = out.to_dict() if hasattr(out, "to_dict") else dict(out)
    clean: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, np.generic):
            v = v.item()
        clean[k] = None if isinstance(v, float) and not math.isfinite(v) else v
    return clean


def _make_env(job: Job, config: RunConfig) -> Any:
    return job.env_factory(config) if job.env_factory is not None else build_env(config)


def _save_seed_checkpoint(
    out: Path,
    config: RunConfig,
    seed: int,
    learner: ActorCritic,
    rows: list[list[Any]],
    evals: list[list[Any]],
    wall: float,
) -> None:
    payload = {
        "kind": CHECKPOINT_KIND,
        "version": CHECKPOINT_VERSION,
        "seed": seed,
        "episode": learner.episode,
        "learner": learner.state_dict(),
        "run": config.to_dict(),
        "metrics": {"columns": list(METRICS_COLUMNS), "rows": rows},
        "evals": {"columns": list(EVAL_COLUMNS), "rows": evals},
        "train_wall_seconds": wall,
        "written": datetime.now().isoformat(timespec="seconds"),
    }
    save_checkpoint(checkpoint_path(out, seed), payload)


def _train_seed(job: Job, report: Callable[[tuple], None]) -> None:
    """Train seed job.seed to config.episodes from its checkpoint, then evaluate it."""
    config = RunConfig.from_dict(job.config, where="run config")
    out = Path(job.out)
    seed = int(job.seed)  # type: ignore[arg-type]
    sdir = seed_dir(out, seed)
    sdir.mkdir(parents=True, exist_ok=True)
    with _flock(sdir / ".lock", f"seed folder {sdir}", wait_s=60.0):
        learner, rows, evals, wall = _load_seed_state(out, config, seed)
        # The live logs restart from the checkpoint: rows after it are replayed identically.
        log_path, eval_path = sdir / "metrics.csv", sdir / "evals.csv"
        _write_text_atomic(log_path, _csv_text(METRICS_COLUMNS, rows))
        if config.eval_every:
            _write_text_atomic(eval_path, _csv_text(EVAL_COLUMNS, evals))
        final_path = sdir / "final_eval.json"
        needs_eval = job.evaluate and not _final_eval_done(final_path, learner.episode, config)
        report(("start", seed, learner.episode))
        if learner.episode >= config.episodes and not needs_eval:
            return
        env = _make_env(job, config)
        try:
            scaler = make_scaler(config)
            lenv = LearnerEnv(env, scaler)
            with log_path.open("a", newline="") as log:
                writer = csv.writer(log, lineterminator="\n")
                while learner.episode < config.episodes:
                    if job.parent_pid is not None and os.getppid() != job.parent_pid:
                        return  # the parent died (kill -9): stop, the checkpoint is on disk
                    idx = learner.episode
                    t0 = time.perf_counter()
                    try:
                        stats = learner.run_episode(lenv, seed=idx)
                    except DivergenceError:
                        learner.abort_episode()
                        raise
                    dt = time.perf_counter() - t0
                    wall += dt
                    outcome = _outcome_dict(lenv)
                    row = _metrics_row(seed, idx, stats.episode_return, stats.n_steps, outcome, dt)
                    rows.append(row)
                    writer.writerow([_fmt(v) for v in row])
                    log.flush()
                    if config.eval_every and (idx + 1) % config.eval_every == 0:
                        evals.append(_periodic_eval(env, learner, scaler, seed, idx + 1))
                        with eval_path.open("a", newline="") as ef:
                            csv.writer(ef, lineterminator="\n").writerow(
                                [_fmt(v) for v in evals[-1]]
                            )
                    if (idx + 1) % config.checkpoint_every == 0 or idx + 1 == config.episodes:
                        _save_seed_checkpoint(out, config, seed, learner, rows, evals, wall)
                    report(
                        (
                            "episode",
                            seed,
                            idx,
                            outcome.get("momentum"),
                            stats.episode_return,
                            row[4],
                            row[5],
                        )
                    )
                    if job.on_episode is not None:
                        job.on_episode(seed, idx)
            if job.evaluate and not _final_eval_done(final_path, learner.episode, config):
                o, traj = rollout(env, LearnedPolicy(learner, scaler))
                write_json_atomic(
                    final_path,
                    _finite(
                        {
                            "seed": seed,
                            "episode": learner.episode,
                            "outcome": o,
                            "trajectory": traj,
                            "state_x_range_m": list(config.state_x_range_m),
                            "sim": config.sim.to_dict(),
                        }
                    ),
                )
        finally:
            env.close()


def _final_eval_done(path: Path, episode: int, config: RunConfig) -> bool:
    if not path.is_file():
        return False
    try:
        d = json.loads(path.read_text())
        return d.get("episode") == episode and d.get("sim") == json.loads(
            json.dumps(config.sim.to_dict())
        )
    except (OSError, ValueError):
        return False


def _periodic_eval(env: Any, learner: ActorCritic, scaler: Any, seed: int, episode: int) -> list:
    t0 = time.perf_counter()
    o, traj = rollout(env, LearnedPolicy(learner, scaler))
    ret = float(sum(traj["reward"]))
    return [
        seed,
        episode,
        ret,
        o.get("momentum"),
        int(bool(o.get("fell"))),
        int(bool(o.get("jumped"))),
        time.perf_counter() - t0,
    ]


def _baseline(job: Job, report: Callable[[tuple], None]) -> None:
    """The hold baseline (deterministic, shared by all seeds) into OUT/baseline.json."""
    from sim.policies import HoldPolicy

    config = RunConfig.from_dict(job.config, where="run config")
    env = _make_env(job, config)
    try:
        o, traj = rollout(env, HoldPolicy())
    finally:
        env.close()
    write_json_atomic(
        Path(job.out) / "baseline.json",
        _finite(
            {
                "policy": "hold",
                "outcome": o,
                "trajectory": traj,
                "sim": config.sim.to_dict(),
                "balance": config.to_dict()["balance"],
            }
        ),
    )
    report(("baseline", o.get("momentum")))


def _finite(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    return obj


def _run_job(job: Job, report: Callable[[tuple], None]) -> SeedFailure | None:
    """Run a job; a failure becomes a SeedFailure (KeyboardInterrupt propagates)."""
    try:
        if job.kind == "baseline":
            _baseline(job, report)
        else:
            _train_seed(job, report)
    except DivergenceError as exc:
        ck = checkpoint_path(Path(job.out), job.seed) if job.seed is not None else None
        where = (
            f" The last good checkpoint {ck} is intact (nothing is written after a NaN); a "
            "resume would repeat the same episodes, so start a new run (new --out) with a "
            "smaller learner.eta or learner.alpha_v."
            if ck is not None and ck.exists()
            else " No checkpoint was written for this seed."
        )
        return SeedFailure(job.seed, "divergence", type(exc).__name__, f"{exc}{where}")
    except CheckpointError as exc:
        return SeedFailure(job.seed, "checkpoint", type(exc).__name__, str(exc))
    except USER_ERRORS as exc:
        return SeedFailure(job.seed, "config", type(exc).__name__, str(exc))
    except Exception as exc:  # a bug or a simulator failure: keep the traceback
        tb = traceback.format_exc(limit=8)
        return SeedFailure(job.seed, "crash", type(exc).__name__, f"{exc}\n{tb}")
    return None


def _worker_main(job: Job, q: Any) -> None:
    """Entry point of a spawned worker process: run the job, report through q."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent coordinates Ctrl-C
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    failure = _run_job(job, q.put)
    q.put(("failed", job.key, failure) if failure is not None else ("done", job.key))


# ------------------------------------------------------------------------------ progress
class _Progress:
    """tqdm bar over all episodes of all seeds, with the running ball momentum."""

    def __init__(self, total: int, initial: int, enabled: bool, window: int) -> None:
        from tqdm import tqdm

        self.window = window
        self.recent: dict[int, list[float]] = {}
        self.falls = 0
        self.baseline: float | None = None
        self.bar = tqdm(
            total=total,
            initial=initial,
            unit="ep",
            disable=not enabled,
            dynamic_ncols=True,
            smoothing=0.05,
            desc="training",
        )

    def handle(self, msg: tuple) -> None:
        kind = msg[0]
        if kind == "episode":
            _, seed, _idx, momentum, _ret, fell, jumped = msg
            buf = self.recent.setdefault(seed, [])
            if momentum is not None:
                buf.append(float(momentum))
                del buf[: -self.window]
            self.falls += int(fell or jumped)
            self.bar.update(1)
            means = [sum(b) / len(b) for b in self.recent.values() if b]
            post = {
                "p": f"{sum(means) / len(means):.4f} kg m/s" if means else "-",
                "last": f"s{seed} {momentum:.4f}" if momentum is not None else "-",
                "fall/jump": self.falls,
            }
            if self.baseline:
                post["hold"] = f"{self.baseline:.4f}"
            self.bar.set_postfix(post, refresh=False)
        elif kind == "baseline":
            self.baseline = msg[1]

    def write(self, text: str) -> None:
        self.bar.write(text, file=sys.stderr)

    def close(self) -> None:
        self.bar.close()


# ------------------------------------------------------------------------------ scheduling
def _run_in_process(jobs: list[Job], progress: _Progress) -> list[SeedFailure]:
    failures = []
    for job in jobs:
        f = _run_job(job, progress.handle)
        if f is not None:
            failures.append(f)
    return failures


def _run_in_workers(jobs: list[Job], workers: int, progress: _Progress) -> list[SeedFailure]:
    """Run jobs in up to `workers` spawned processes; a worker builds its own PunchEnv."""
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    pending = list(jobs)
    running: dict[str, Any] = {}
    finished: set[str] = set()
    failures: list[SeedFailure] = []
    seed_of = {j.key: j.seed for j in jobs}

    def drain(block: bool) -> None:
        try:
            msg = q.get(timeout=0.25) if block else q.get_nowait()
        except queue_mod.Empty:
            return
        while True:
            if msg[0] == "done":
                finished.add(msg[1])
            elif msg[0] == "failed":
                finished.add(msg[1])
                failures.append(msg[2])
            else:
                progress.handle(msg)
            try:
                msg = q.get_nowait()
            except queue_mod.Empty:
                return

    try:
        while pending or running:
            while pending and len(running) < workers:
                job = pending.pop(0)
                job.parent_pid = os.getpid()
                p = ctx.Process(
                    target=_worker_main, args=(job, q), name=f"hoapcom-{job.key}", daemon=True
                )
                p.start()
                running[job.key] = p
            drain(block=True)
            for key, p in list(running.items()):
                if p.is_alive():
                    continue
                p.join()
                drain(block=False)
                if key not in finished:
                    failures.append(
                        SeedFailure(
                            seed_of[key],
                            "crash",
                            "WorkerDied",
                            f"the worker process exited with code {p.exitcode} without a result",
                        )
                    )
                del running[key]
    finally:
        for p in running.values():
            if p.is_alive():
                p.terminate()
        for p in running.values():
            p.join(timeout=10)
        q.close()
    return failures


# ------------------------------------------------------------------------------ the run
def _prepare_folder(
    out: Path,
    config: RunConfig,
    resume: bool,
    resume_overrides: Callable[[RunConfig], RunConfig] | None,
) -> RunConfig:
    cfg_path = out / "config.json"
    if resume:
        if not cfg_path.is_file():
            raise RunFolderError(
                f"nothing to resume in {out}: no config.json (the folder holds no run). Check "
                "the path, or start a new run without --resume"
            )
        try:
            stored = RunConfig.from_dict(json.loads(cfg_path.read_text()), where=str(cfg_path))
        except ValueError as exc:
            if isinstance(exc, RunConfigError):
                raise
            raise RunFolderError(f"{cfg_path} is corrupt ({exc}): cannot resume") from None
        new = resume_overrides(stored) if resume_overrides is not None else stored
        diffs = new.result_differences(stored)
        if diffs:
            raise RunConfigError(
                f"cannot resume {out} with a different learning configuration "
                f"({', '.join(diffs)}): these change what a seed learns. Resume without them, "
                "or start a new run with another --out"
            )
        config = new
    else:
        if cfg_path.exists() or any(out.glob("seed_*/checkpoint.npz")):
            raise RunFolderError(
                f"{out} already holds a run: continue it with --resume {out}, or choose "
                "another --out"
            )
    return config


def _seed_done(out: Path, config: RunConfig, seed: int, evaluate: bool) -> tuple[int, bool]:
    """(episodes in the checkpoint, nothing left to do); validates the checkpoint."""
    path = checkpoint_path(out, seed)
    if not path.exists():
        _check_missing_checkpoint(out, config, seed)
        return 0, False
    ck = read_seed_checkpoint(path)
    _check_checkpoint(ck, config, seed)
    done = ck.episode >= config.episodes and (
        not evaluate
        or _final_eval_done(seed_dir(out, seed) / "final_eval.json", ck.episode, config)
    )
    return ck.episode, done


def _baseline_done(out: Path, config: RunConfig) -> bool:
    path = out / "baseline.json"
    if not path.is_file():
        return False
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    want = json.loads(
        json.dumps({"sim": config.sim.to_dict(), "balance": config.to_dict()["balance"]})
    )
    return d.get("sim") == want["sim"] and d.get("balance") == want["balance"]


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
    _write_text_atomic(path, "".join(parts))
    return path


def _machine() -> dict[str, Any]:
    return {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
    }


def build_summary(out: Path, config: RunConfig) -> dict[str, Any]:
    """summary.json of a finished run (every seed trained and evaluated)."""
    baseline = json.loads((out / "baseline.json").read_text())["outcome"]
    b = baseline["momentum"]
    learned: dict[int, dict[str, Any]] = {}
    all_rows: list[list[Any]] = []
    train_wall = 0.0
    curves = []
    for s in config.seeds:
        ck = read_seed_checkpoint(checkpoint_path(out, s))
        rows = ck.payload["metrics"]["rows"]
        all_rows += rows
        train_wall += float(ck.payload["train_wall_seconds"])
        curves.append([math.nan if r[3] is None else float(r[3]) for r in rows])
        learned[s] = json.loads((seed_dir(out, s) / "final_eval.json").read_text())["outcome"]
    n = min(len(c) for c in curves)
    mean_curve = np.nanmean(np.array([c[:n] for c in curves]), axis=0)
    w, frac = config.moving_average_window, config.converge_fraction
    per_seed_conv = {
        str(s): episodes_to_converge(c, w, frac) for s, c in zip(config.seeds, curves, strict=True)
    }
    moms = [float(learned[s]["momentum"]) for s in config.seeds]
    mean = statistics.fmean(moms)
    std = statistics.pstdev(moms) if len(moms) > 1 else 0.0
    n_ep = len(all_rows)
    falls = sum(int(r[4]) for r in all_rows)
    jumps = sum(int(r[5]) for r in all_rows)
    both = sum(int(r[4] or r[5]) for r in all_rows)
    sittings = _read_sittings(out)
    wall_total = sum(float(s.get("elapsed_seconds", 0.0)) for s in sittings)
    final_ma = [float(moving_average(c, w)[-1]) for c in curves if c]
    return _finite(
        {
            "baseline_momentum": b,
            "learned_momentum_mean": mean,
            "learned_momentum_std": std,
            "learned_momentum_std_definition": "population std (ddof=0) over seeds",
            "learned_momentum_per_seed": {
                str(s): m for s, m in zip(config.seeds, moms, strict=True)
            },
            "ratio": mean / b if b else None,
            "episodes_to_converge": episodes_to_converge(mean_curve, w, frac),
            "episodes_to_converge_per_seed": per_seed_conv,
            "episodes_to_converge_definition": CONVERGENCE_DEFINITION.format(
                window=w, fraction=frac
            ),
            "training_momentum_last_window_mean": statistics.fmean(final_ma) if final_ma else None,
            "fall_share": falls / n_ep if n_ep else None,
            "jump_share": jumps / n_ep if n_ep else None,
            "fall_or_jump_share": both / n_ep if n_ep else None,
            "fall_or_jump_share_definition": "share of all training episodes (all seeds) ended "
            "by a fall or by both feet off the ground (reward -5)",
            "final_policy_falls": sum(bool(learned[s]["fell"]) for s in config.seeds),
            "final_policy_jumps": sum(bool(learned[s]["jumped"]) for s in config.seeds),
            "final_policy_zmp_margin_min": min(
                (
                    learned[s]["zmp_margin_min"]
                    for s in config.seeds
                    if learned[s]["zmp_margin_min"] is not None
                ),
                default=None,
            ),
            "baseline": {
                k: baseline.get(k)
                for k in (
                    "momentum",
                    "fell",
                    "jumped",
                    "zmp_margin_min",
                    "foot_tilt_max_deg",
                    "foot_slip_max_m",
                )
            },
            "episodes": config.episodes,
            "seeds": list(config.seeds),
            "training_episodes_total": n_ep,
            "train_wall_seconds": train_wall,
            "episodes_per_minute_per_process": 60.0 * n_ep / train_wall if train_wall else None,
            "wall_seconds": wall_total,
            "sittings": len(sittings),
            "machine": _machine(),
            "paper": PAPER,
        }
    )


def _read_sittings(out: Path) -> list[dict[str, Any]]:
    path = out / "sittings.jsonl"
    if not path.is_file():
        return []
    items = []
    for line in path.read_text().splitlines():
        with contextlib.suppress(ValueError):
            items.append(json.loads(line))
    return items


def _append_sitting(out: Path, record: dict[str, Any]) -> None:
    with (out / "sittings.jsonl").open("a") as f:
        f.write(json.dumps(record) + "\n")


def _figures(out: Path, config: RunConfig, log: Callable[[str], None]) -> list[str]:
    from hoapcom.figures import make_run_figures

    written = [p.name for p in make_run_figures(out)]
    strip = _snapshots(out, config, log)
    if strip:
        written.append(strip)
    return written


def _snapshots(out: Path, config: RunConfig, log: Callable[[str], None]) -> str | None:
    """Fig. 6 for the seed with the median learned momentum, if sim.render is available."""
    times = [t for t in config.snapshot_times if t <= config.sim.episode_length]
    if not times:
        return None
    try:
        from sim.render import snapshot_strip
    except ImportError as exc:
        log(f"note: snapshots.png skipped: sim.render.snapshot_strip is not available ({exc})")
        return None
    moms = {}
    for s in config.seeds:
        d = json.loads((seed_dir(out, s) / "final_eval.json").read_text())
        moms[s] = d["outcome"]["momentum"] or 0.0
    order = sorted(moms, key=lambda s: moms[s])
    seed = order[len(order) // 2]
    ck = read_seed_checkpoint(checkpoint_path(out, seed))
    env = build_env(config)
    try:
        snapshot_strip(
            env, LearnedPolicy(ck.learner(), make_scaler(config)), times, out / "snapshots.png"
        )
    finally:
        env.close()
    return "snapshots.png"


def run_training(
    config: RunConfig,
    out: str | os.PathLike[str],
    *,
    resume: bool = False,
    resume_overrides: Callable[[RunConfig], RunConfig] | None = None,
    workers: int = 1,
    progress: bool = True,
    evaluate: bool = True,
    figures: bool = True,
    env_factory: Callable[[RunConfig], Any] | None = None,
    on_episode: Callable[[int, int], None] | None = None,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Train every seed of config into the folder out; returns summary.json's content.

    ``resume`` continues the run stored in out (its config.json; ``resume_overrides`` maps it
    to the config to continue with, e.g. more episodes). ``workers`` > 1 runs the seeds (and
    the hold baseline) in that many spawned processes. ``evaluate=False`` skips the baseline,
    the deterministic evaluations, the summary and the figures (returns {}). ``env_factory``
    (RunConfig -> env, picklable for workers > 1) replaces the PunchEnv, ``on_episode(seed,
    episode)`` is called after each episode in the process that runs it (tests).

    Raises RunConfigError / RunFolderError / CheckpointError before anything runs, RunFailed
    if a seed failed (the others finish), KeyboardInterrupt when interrupted.
    """
    out = Path(out)
    say = log or (lambda s: print(s, file=sys.stderr))
    if workers < 1:
        raise RunConfigError(f"--workers {workers}: must be >= 1")
    started = time.time()
    t0 = time.perf_counter()
    if resume and not (out / "config.json").is_file():
        raise RunFolderError(
            f"nothing to resume in {out}: no config.json (the folder holds no run). Check the "
            "path, or start a new run without --resume"
        )
    out.mkdir(parents=True, exist_ok=True)
    with _flock(out / ".lock", f"run folder {out}"):
        config = _prepare_folder(out, config, resume, resume_overrides)
        status = {s: _seed_done(out, config, s, evaluate) for s in config.seeds}
        write_json_atomic(out / "config.json", config.to_dict())  # after the checks passed
        jobs: list[Job] = []

        def job(kind: str, seed: int | None) -> Job:
            return Job(
                kind, seed, str(out), config.to_dict(), evaluate, None, env_factory, on_episode
            )

        if evaluate and not _baseline_done(out, config):
            jobs.append(job("baseline", None))
        jobs += [job("seed", s) for s in config.seeds if not status[s][1]]
        done_eps = sum(min(status[s][0], config.episodes) for s in config.seeds)
        total = config.episodes * len(config.seeds)
        n_workers = max(1, min(workers, len(jobs)))
        say(
            f"hoapcom.train: {config.describe()} -> {out} ({n_workers} worker"
            f"{'s' if n_workers > 1 else ''}; {done_eps}/{total} episodes done)"
        )
        bar = _Progress(total, done_eps, progress, config.moving_average_window)
        interrupted = False
        try:
            if n_workers == 1 or not jobs:
                failures = _run_in_process(jobs, bar)
            else:
                failures = _run_in_workers(jobs, n_workers, bar)
        except KeyboardInterrupt:
            interrupted = True
            raise
        finally:
            bar.close()
            merge_metrics(out, config.seeds)
            _append_sitting(
                out,
                {
                    "started": datetime.fromtimestamp(started).isoformat(timespec="seconds"),
                    "elapsed_seconds": time.perf_counter() - t0,
                    "workers": n_workers,
                    "seeds": list(config.seeds),
                    "episodes": config.episodes,
                    "interrupted": interrupted,
                    "machine": _machine(),
                },
            )
        if failures:
            raise RunFailed(failures)
        if not evaluate:
            return {}
        summary = build_summary(out, config)
        write_json_atomic(out / "summary.json", summary)
        if figures:
            summary_figs = _figures(out, config, say)
            say(f"figures: {', '.join(summary_figs)}")
        return summary


# ------------------------------------------------------------------------------ CLI
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m hoapcom.train",
        description="Learn the forward CoM velocity of the HOAP-2 punch (Matsubara et al., "
        "ICRA 2007). Defaults reproduce the paper: 3000 episodes x 5 seeds.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Precedence: defaults < --config FILE < --set < --episodes/--seeds. "
        "Exit codes: 0 ok, 2 bad input, 3 checkpoint/run-folder problem, 4 divergence (NaN), "
        "1 crash, 130 interrupted.",
    )
    p.add_argument("--episodes", type=int, help="episodes per seed (run.episodes; paper 3000)")
    p.add_argument("--seeds", help="seeds, e.g. 0,1,2 or 0-4 (run.seeds; paper 5 seeds)")
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="parallel worker processes, one seed each (default: the number of CPUs)",
    )
    p.add_argument("--out", help="run folder (default runs/<YYYYmmdd-HHMMSS>)")
    p.add_argument(
        "--resume",
        nargs="?",
        const=True,
        default=False,
        metavar="DIR",
        help="continue the run in DIR (or --out) from its checkpoints; --episodes/--seeds may "
        "extend it",
    )
    add_config_arguments(p, "TOML file: [run] [learner] [sim] [balance]", "learner.eta=0.1")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-figures", action="store_true", help="do not draw the PNG figures")
    return p


def _apply_cli(config: RunConfig, args: argparse.Namespace, base_given: bool) -> RunConfig:
    """--config and --set onto config (when base_given), then --episodes / --seeds."""
    if base_given:
        config = load_run_config(args.config, args.overrides, base=config)
    changes: dict[str, Any] = {}
    if args.episodes is not None:
        changes["episodes"] = args.episodes
    if args.seeds is not None:
        changes["seeds"] = parse_seeds(args.seeds)
    if changes:
        try:
            config = config.replace(**changes)
        except RunConfigError as exc:
            raise RunConfigError(f"command line: {exc}", field=exc.field) from None
    return config


def _on_sigterm(signum: int, frame: Any) -> None:
    raise _Terminated()


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code (see the module docstring)."""
    args = _parser().parse_args(argv)
    # Children inherit this: numpy's BLAS threads would steal the cores from PyBullet.
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    if args.resume is not False:
        out = args.resume if isinstance(args.resume, str) else args.out
        if out is None:
            print(
                "hoapcom.train: error: --resume needs the run folder: --resume DIR or --out DIR",
                file=sys.stderr,
            )
            return EXIT_USAGE
        if isinstance(args.resume, str) and args.out and Path(args.out) != Path(args.resume):
            print(
                f"hoapcom.train: error: --resume {args.resume} and --out {args.out} disagree",
                file=sys.stderr,
            )
            return EXIT_USAGE
    else:
        out = args.out or str(Path("runs") / datetime.now().strftime("%Y%m%d-%H%M%S"))
    old_handler = None
    if _in_main_thread():
        old_handler = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        if args.resume is not False:
            config = RunConfig()  # replaced by the stored one

            def overrides(stored: RunConfig) -> RunConfig:
                return _apply_cli(stored, args, base_given=bool(args.config or args.overrides))
        else:
            config = _apply_cli(RunConfig(), args, base_given=True)
            overrides = None  # type: ignore[assignment]
        workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
        summary = run_training(
            config,
            out,
            resume=args.resume is not False,
            resume_overrides=overrides,
            workers=workers,
            progress=not args.no_progress,
            figures=not args.no_figures,
        )
    except KeyboardInterrupt:
        print(
            f"hoapcom.train: interrupted; every seed keeps its last checkpoint (at most "
            f"run.checkpoint_every episodes lost). Continue with: python -m hoapcom.train "
            f"--resume {out}",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    except RunFailed as exc:
        for line in str(exc).splitlines():
            print(f"hoapcom.train: error: {line}", file=sys.stderr)
        return exc.exit_code
    except TrainError as exc:
        print(f"hoapcom.train: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except CheckpointError as exc:
        print(f"hoapcom.train: checkpoint error: {exc}", file=sys.stderr)
        return EXIT_CHECKPOINT
    except DivergenceError as exc:
        print(f"hoapcom.train: error: {exc}", file=sys.stderr)
        return EXIT_DIVERGED
    except (*USER_ERRORS, LearnError) as exc:  # type: ignore[misc]
        print(f"hoapcom.train: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    finally:
        if old_handler is not None:
            signal.signal(signal.SIGTERM, old_handler)
    _print_summary(summary, Path(out))
    return EXIT_OK


def _in_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _print_summary(s: dict[str, Any], out: Path) -> None:
    def f(v: Any, fmt: str) -> str:
        return "n/a" if v is None else format(v, fmt)

    print(f"run folder: {out}")
    print(
        f"  hold baseline momentum   {f(s.get('baseline_momentum'), '.4f')} kg m/s   (paper 0.037)"
    )
    print(
        f"  learned momentum         {f(s.get('learned_momentum_mean'), '.4f')} +- "
        f"{f(s.get('learned_momentum_std'), '.4f')} kg m/s over {len(s.get('seeds', []))} "
        "seeds   (paper 0.085 +- 0.005)"
    )
    print(f"  ratio                    {f(s.get('ratio'), '.2f')}   (paper 2.3)")
    print(f"  episodes to converge     {f(s.get('episodes_to_converge'), 'd')}   (paper ~3000)")
    print(
        f"  falls / jumps (training) {f(s.get('fall_share'), '.1%')} / "
        f"{f(s.get('jump_share'), '.1%')};  final policies: {s.get('final_policy_falls')} "
        f"falls, {s.get('final_policy_jumps')} jumps"
    )
    print(
        f"  wall time                {f(s.get('wall_seconds'), '.0f')} s "
        f"({f(s.get('episodes_per_minute_per_process'), '.1f')} episodes/min per process)"
    )


if __name__ == "__main__":
    from hoapcom.train import main as _main

    sys.exit(_main())
