"""One unit of training work, run in-process or in a spawned worker: a seed or the baseline.

:func:`run_job` trains one seed from its checkpoint to ``run.episodes`` (logging every episode,
checkpointing atomically every ``run.checkpoint_every``) and evaluates its deterministic policy,
or plays the ``hold`` baseline; failures come back as :class:`SeedFailure`, never as a crash of
the whole run. :func:`worker_main` is the entry point of a spawned worker process.
"""

from __future__ import annotations

import csv
import os
import signal
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from hoapcom.best_policy import (
    best_parts,
    best_path,
    select_best,
    write_best_eval,
)
from hoapcom.config import USER_ERRORS, RunConfig
from hoapcom.evaluate import (
    CHECKPOINT_KIND,
    CHECKPOINT_VERSION,
    LearnedPolicy,
    LearnerEnv,
    SeedCheckpoint,
    build_env,
    finite_json,
    make_scaler,
    plain_values,
    read_play_record,
    read_seed_checkpoint,
    rollout,
    write_json_atomic,
)
from hoapcom.learn import ActorCritic, CheckpointError, DivergenceError, save_checkpoint
from hoapcom.run_folder import (
    EVAL_COLUMNS,
    METRICS_COLUMNS,
    checkpoint_path,
    csv_text,
    flock,
    fmt_cell,
    seed_dir,
    table_rows,
    write_text_atomic,
)
from hoapcom.tail_average import (
    averaged_eval_done,
    averaged_path,
    averaged_state,
    tail_states,
    write_averaged_eval,
)


@dataclass
class SeedFailure:
    """One seed's failure: kind is 'divergence', 'checkpoint', 'config' or 'crash'."""

    seed: int | None
    kind: str
    error_type: str
    message: str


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


def read_init_source(config: RunConfig, seed: int) -> SeedCheckpoint:
    """The checkpoint ``run.init_from`` and ``run.init_policy`` name for ``seed``, checked
    (CheckpointError if unusable).

    Its learner must have the same basis and the same CoM-x scaling: the weights mean
    something else under other features.
    """
    folder = Path(config.init_from)
    path = seed_dir(folder, seed) / config.init_policy
    if not path.is_file():
        if not folder.is_dir():
            what = "no such folder"
        elif config.init_policy != "checkpoint.npz" and checkpoint_path(folder, seed).is_file():
            what = (
                f"no {path.relative_to(folder)} there (that run has no {config.init_policy}: "
                'it needs run.eval_every > 0; run.init_policy = "checkpoint.npz" starts from '
                "its final policy)"
            )
        else:
            what = f"no {path.relative_to(folder)} there"
        raise CheckpointError(
            f"run.init_from = {config.init_from!r}: {what}. Give the folder of a finished "
            f'training run that has seed {seed}, or run.init_from = "" to start from zero'
        )
    src = read_seed_checkpoint(path)
    diffs = config.feature_differences(src.config)
    if diffs:
        raise CheckpointError(
            f"run.init_from: {path} was trained with other features ({', '.join(diffs)}); its "
            "weights mean something else here. Use the source run's values for these fields"
        )
    return src


def _new_learner(config: RunConfig, seed: int) -> ActorCritic:
    learner = ActorCritic(config.learner, np.random.default_rng(seed))
    if config.init_from:
        src = read_init_source(config, seed)
        learner.warm_start(src.learner_state["theta"], src.learner_state["w"])
    return learner


def check_checkpoint(ck: SeedCheckpoint, config: RunConfig, seed: int) -> None:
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
    if ck.episode > config.episodes_to_train:
        raise CheckpointError(
            f"seed {seed} has already trained {ck.episode} episodes, more than run.episodes = "
            f"{config.episodes}: resume with --episodes {ck.episode} or more"
        )


@dataclass
class SeedState:
    """What a seed checkpoint holds besides the run config."""

    learner: ActorCritic
    rows: list[list[Any]]  # metrics.csv rows
    evals: list[list[Any]]  # evals.csv rows
    eval_learners: list[dict[str, Any] | None]  # the learner state of each eval row, if kept
    wall: float  # training wall time [s]


def _load_seed_state(out: Path, config: RunConfig, seed: int) -> SeedState:
    """The seed's state from its checkpoint (or a fresh one)."""
    path = checkpoint_path(out, seed)
    if not path.exists():
        check_missing_checkpoint(out, config, seed)
        return SeedState(_new_learner(config, seed), [], [], [], 0.0)
    ck = read_seed_checkpoint(path)
    check_checkpoint(ck, config, seed)
    try:
        learner = ck.learner()
        rows = table_rows(ck.payload["metrics"], METRICS_COLUMNS)
        evals = table_rows(ck.payload["evals"], EVAL_COLUMNS)
        # checkpoints written before session 11 kept no learner states for their evaluations,
        # except that an evaluation at the checkpoint's own episode played this very learner
        kept = ck.payload.get("eval_learners")
        if kept is None:
            kept = [None] * len(evals)
            if evals and evals[-1][EVAL_COLUMNS.index("episode")] == ck.episode:
                kept[-1] = learner.state_dict()
        eval_learners = [d if isinstance(d, dict) else None for d in kept]
        wall = float(ck.payload["train_wall_seconds"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(
            f"checkpoint {path} cannot be read ({exc!r}): delete {path.parent} to retrain seed "
            f"{seed}, or restore the file"
        ) from None
    if len(rows) != ck.episode or (rows and rows[-1][1] != ck.episode - 1):
        raise CheckpointError(
            f"checkpoint {path} is inconsistent ({len(rows)} metrics rows for {ck.episode} "
            f"episodes): delete {path.parent} to retrain seed {seed}"
        )
    if len(eval_learners) != len(evals):
        raise CheckpointError(
            f"checkpoint {path} is inconsistent ({len(eval_learners)} kept learner states for "
            f"{len(evals)} evaluations): delete {path.parent} to retrain seed {seed}"
        )
    return SeedState(learner, rows, evals, eval_learners, wall)


def check_missing_checkpoint(out: Path, config: RunConfig, seed: int) -> None:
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


_FLAGS = ("fell", "jumped", "hit")


def _outcome_row(columns: tuple[str, ...], outcome: dict[str, Any], **fields: Any) -> list[Any]:
    """One CSV row: the outcome's values (flags as 0/1) under their column names, then fields."""
    cells = {**outcome, **{k: int(bool(outcome.get(k))) for k in _FLAGS}, **fields}
    return [cells.get(c) for c in columns]


def _metrics_row(
    seed: int, episode: int, ret: float, n_steps: int, outcome: dict[str, Any], wall: float
) -> list[Any]:
    return _outcome_row(
        METRICS_COLUMNS,
        outcome,
        seed=seed,
        episode=episode,
        n_steps=int(n_steps),
        wall_seconds=float(wall),
        **{"return": float(ret)},
    )


def _outcome_dict(env: Any) -> dict[str, Any]:
    out = getattr(env, "outcome", None)
    if out is None:
        return {}
    # a non-finite value becomes None: an empty cell (checkpoints refuse NaN)
    return finite_json(plain_values(out.to_dict() if hasattr(out, "to_dict") else dict(out)))


def _make_env(job: Job, config: RunConfig) -> Any:
    return job.env_factory(config) if job.env_factory is not None else build_env(config)


def _seed_payload(
    config: RunConfig,
    seed: int,
    learner_state: dict[str, Any],
    rows: list[list[Any]],
    evals: list[list[Any]],
    eval_learners: list[dict[str, Any] | None],
    wall: float,
) -> dict[str, Any]:
    return {
        "kind": CHECKPOINT_KIND,
        "version": CHECKPOINT_VERSION,
        "seed": seed,
        "episode": learner_state["episode"],
        "learner": learner_state,
        "run": config.to_dict(),
        "metrics": {"columns": list(METRICS_COLUMNS), "rows": rows},
        "evals": {"columns": list(EVAL_COLUMNS), "rows": evals},
        "eval_learners": eval_learners,
        "train_wall_seconds": wall,
        "written": datetime.now().isoformat(timespec="seconds"),
    }


def _save_seed_checkpoint(out: Path, config: RunConfig, seed: int, st: SeedState) -> None:
    payload = _seed_payload(
        config, seed, st.learner.state_dict(), st.rows, st.evals, st.eval_learners, st.wall
    )
    save_checkpoint(checkpoint_path(out, seed), payload)


def _write_best(out: Path, config: RunConfig, seed: int, st: SeedState) -> None:
    """seed_N/best.npz and best_eval.json (hoapcom.best_policy) from the kept evaluations."""
    i = select_best(st.evals, st.eval_learners)
    path = best_path(out, seed)
    if i is None:
        path.unlink(missing_ok=True)  # a stale one, e.g. from before a change of eval_every
    else:
        parts = best_parts(st.rows, st.evals, st.eval_learners, i)
        save_checkpoint(path, _seed_payload(config, seed, **parts))
    n = sum(s is not None for s in st.eval_learners)
    write_best_eval(out, seed, None if i is None else st.evals[i], n)


def _write_averaged(
    out: Path, config: RunConfig, seed: int, st: SeedState, env: Any, scaler: Any
) -> None:
    """seed_N/averaged.npz and averaged_eval.json (hoapcom.tail_average), played on env."""
    episode = st.learner.episode
    states = tail_states(st.evals, st.eval_learners, episode, config.average_tail)
    path = averaged_path(out, seed)
    if not states:  # no evaluation in the tail, or none kept (checkpoints before session 11)
        path.unlink(missing_ok=True)
        write_averaged_eval(out, config, seed, episode, [], None, None)
        return
    avg = averaged_state(st.learner.state_dict(), states)
    o, traj = rollout(env, LearnedPolicy(ActorCritic.from_state_dict(avg), scaler))
    save_checkpoint(
        path, _seed_payload(config, seed, avg, st.rows, st.evals, st.eval_learners, st.wall)
    )
    averaged = [int(s["episode"]) for s in states]
    write_averaged_eval(out, config, seed, episode, averaged, finite_json(o), finite_json(traj))


def _train_seed(job: Job, report: Callable[[tuple], None]) -> None:
    """Train seed job.seed to config.episodes from its checkpoint, then evaluate it."""
    config = RunConfig.from_dict(job.config, where="run config")
    out = Path(job.out)
    seed = int(job.seed)  # type: ignore[arg-type]
    sdir = seed_dir(out, seed)
    sdir.mkdir(parents=True, exist_ok=True)
    with flock(sdir / ".lock", f"seed folder {sdir}", wait_s=60.0):
        st = _load_seed_state(out, config, seed)
        learner, rows, evals = st.learner, st.rows, st.evals
        # The live logs restart from the checkpoint: rows after it are replayed identically.
        log_path, eval_path = sdir / "metrics.csv", sdir / "evals.csv"
        write_text_atomic(log_path, csv_text(METRICS_COLUMNS, rows))
        if config.eval_every:
            write_text_atomic(eval_path, csv_text(EVAL_COLUMNS, evals))
        final_path = sdir / "final_eval.json"
        needs_eval = job.evaluate and not final_eval_done(final_path, learner.episode, config)
        needs_avg = job.evaluate and not averaged_eval_done(out, seed, learner.episode, config)
        report(("start", seed, learner.episode))
        if learner.episode >= config.episodes and not (needs_eval or needs_avg):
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
                    st.wall += dt
                    outcome = _outcome_dict(lenv)
                    row = _metrics_row(seed, idx, stats.episode_return, stats.n_steps, outcome, dt)
                    rows.append(row)
                    writer.writerow([fmt_cell(v) for v in row])
                    log.flush()
                    if config.eval_every and (idx + 1) % config.eval_every == 0:
                        evals.append(_periodic_eval(env, learner, scaler, seed, idx + 1))
                        st.eval_learners.append(learner.state_dict())
                        with eval_path.open("a", newline="") as ef:
                            csv.writer(ef, lineterminator="\n").writerow(
                                [fmt_cell(v) for v in evals[-1]]
                            )
                    if (idx + 1) % config.checkpoint_every == 0 or idx + 1 == config.episodes:
                        _save_seed_checkpoint(out, config, seed, st)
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
            if config.eval_every:
                _write_best(out, config, seed, st)
            if job.evaluate and not final_eval_done(final_path, learner.episode, config):
                o, traj = rollout(env, LearnedPolicy(learner, scaler))
                write_json_atomic(
                    final_path,
                    finite_json(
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
            if job.evaluate and not averaged_eval_done(out, seed, learner.episode, config):
                _write_averaged(out, config, seed, st, env, scaler)
        finally:
            env.close()


def final_eval_done(path: Path, episode: int, config: RunConfig) -> bool:
    return read_play_record(path, episode, config) is not None


def _periodic_eval(env: Any, learner: ActorCritic, scaler: Any, seed: int, episode: int) -> list:
    t0 = time.perf_counter()
    o, traj = rollout(env, LearnedPolicy(learner, scaler))
    return _outcome_row(
        EVAL_COLUMNS,
        o,  # Outcome.to_dict already turned non-finite values into None
        seed=seed,
        episode=episode,
        wall_seconds=time.perf_counter() - t0,
        **{"return": float(sum(traj["reward"]))},
    )


def _baseline(job: Job, report: Callable[[tuple], None]) -> None:
    """The hold baseline (deterministic, shared by all seeds) into OUT/baseline.json."""
    from hoapcom.sim.policies import HoldPolicy

    config = RunConfig.from_dict(job.config, where="run config")
    env = _make_env(job, config)
    try:
        o, traj = rollout(env, HoldPolicy())
    finally:
        env.close()
    write_json_atomic(
        Path(job.out) / "baseline.json",
        finite_json(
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


def run_job(job: Job, report: Callable[[tuple], None]) -> SeedFailure | None:
    """Run a job; a failure becomes a SeedFailure (KeyboardInterrupt propagates)."""
    if job.kind == "baseline":
        return run_guarded(None, Path(job.out), lambda: _baseline(job, report))
    return run_guarded(job.seed, Path(job.out), lambda: _train_seed(job, report))


def run_guarded(seed: int | None, out: Path, work: Callable[[], None]) -> SeedFailure | None:
    """Run one seed's (or the baseline's) work; a failure becomes a SeedFailure.

    KeyboardInterrupt propagates.
    """
    try:
        work()
    except DivergenceError as exc:
        ck = checkpoint_path(out, seed) if seed is not None else None
        where = (
            f" The last good checkpoint {ck} is intact (nothing is written after a NaN); a "
            "resume would repeat the same episodes, so start a new run (new --out) with a "
            "smaller learner.eta or learner.alpha_v."
            if ck is not None and ck.exists()
            else " No checkpoint was written for this seed."
        )
        return SeedFailure(seed, "divergence", type(exc).__name__, f"{exc}{where}")
    except CheckpointError as exc:
        return SeedFailure(seed, "checkpoint", type(exc).__name__, str(exc))
    except USER_ERRORS as exc:
        return SeedFailure(seed, "config", type(exc).__name__, str(exc))
    except Exception as exc:  # a bug or a simulator failure: keep the traceback
        tb = traceback.format_exc(limit=8)
        return SeedFailure(seed, "crash", type(exc).__name__, f"{exc}\n{tb}")
    return None


def worker_main(job: Job, q: Any) -> None:
    """Entry point of a spawned worker process: run the job, report through q."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent coordinates Ctrl-C
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    failure = run_job(job, q.put)
    q.put(("failed", job.key, failure) if failure is not None else ("done", job.key))
