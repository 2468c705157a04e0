"""Train the CoM-velocity policy on the punch task: ``python -m hoapcom.train``.

Longer than 400 lines: the one function that owns the run folder's life cycle (checks, lock,
scheduling, summary, figures) and the checks that keep a resume from changing what it means.

The training job: it prepares the run folder, schedules the seeds (:mod:`hoapcom.app.jobs`),
shows the progress, and writes the summary and the figures::

    OUT/config.json          the resolved configuration (reload it with --config OUT/config.json)
    OUT/metrics.csv          one row per training episode and seed (merged from seed_N/)
    OUT/summary.json         baseline vs. learned momentum, ratio, convergence, falls, wall time
    OUT/baseline.json        the hold episode's outcome
    OUT/learning_curve.png   the learning curve;  OUT/policy_map_seedN.png  the learned policy
    OUT/snapshots.png        the median seed's learned punch (hoapcom.sim.render)
    OUT/sittings.jsonl       one line per sitting (start, elapsed, workers, interrupted?)
    OUT/seed_N/metrics.csv   live per-episode log of seed N (appended and flushed per episode)
    OUT/seed_N/checkpoint.npz   atomic checkpoint (every generation of an episodic learner,
                             every run.checkpoint_every episodes of the actor-critic)
    OUT/seed_N/final_eval.json  the deterministic policy's outcome and trajectory
    OUT/seed_N/evals.csv     deterministic plays: an episodic learner's mean every generation,
                             the actor-critic's every run.eval_every episodes
    OUT/seed_N/best.npz      the best standing play (hoapcom.app.selections), with
                             OUT/seed_N/best_eval.json its row
    OUT/seed_N/averaged.npz  the actor-critic's tail-averaged policy (run.eval_every > 0,
                             run.average_tail > 0), with OUT/seed_N/averaged_eval.json its play

Usage::

    python -m hoapcom.train                          # the default: CMA-ES from zero, 5 seeds
    python -m hoapcom.train --preset paper           # the paper's protocol: 3000 x 5 seeds
    python -m hoapcom.train --episodes 200 --seeds 0,1 --workers 2 --out runs/try
    python -m hoapcom.train --config my.toml --set learner.eta=0.1 --out runs/eta01
    python -m hoapcom.train --resume runs/try        # continue after Ctrl-C or a kill
    python -m hoapcom.train --resume runs/try --episodes 400 --seeds 0-4  # extend a run
    python -m hoapcom.train --init-from runs/try --set learner.sigma=0.01 --out runs/phase2
    python -m hoapcom.train --backend ray --ray-address auto  # a Ray cluster: docs/distributed.md

Resuming continues each seed from its checkpoint (learner parameters, random-generator state and
the metrics so far) and gives bit for bit the result of an uninterrupted run: the simulator is
deterministic and every random draw comes from the seed's saved generator. Only the fields
that do not change what a seed learns may differ on resume (episodes, seeds, checkpoint_every,
eval_every, the analysis settings).

The job's modules (all in :mod:`hoapcom.app`): this one (the run folder's preparation and life
cycle), :mod:`~hoapcom.app.train_cli` (the command line), :mod:`~hoapcom.app.progress` (the
progress bar), :mod:`~hoapcom.app.jobs` (scheduling), :mod:`~hoapcom.app.backends` (where the
workers run), :mod:`~hoapcom.app.actor_critic_seed`
and :mod:`~hoapcom.app.episodic_seed` (one seed of each kind of learner),
:mod:`~hoapcom.app.checkpoints` (the seed checkpoints), :mod:`~hoapcom.app.run_folder` (paths,
CSV, the atomic writer, locks, exit codes), :mod:`~hoapcom.app.selections` (``best.npz``,
``averaged.npz``) and :mod:`~hoapcom.app.summary` (``summary.json``).

Exit codes: 0 done; 2 bad configuration or usage (also: ``--backend ray`` without Ray
installed, or a ``--ray-address`` nothing answers at); 3 missing / corrupt checkpoint or run
folder; 4 the learner diverged (NaN); 1 a seed crashed; 130 interrupted.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable
from datetime import datetime
from pathlib import Path
from typing import Any

from hoapcom.app import actor_critic_seed, episodic_seed, rl_extra
from hoapcom.app.adapters import LearnedPolicy, build_env, make_scaler
from hoapcom.app.backends import Backend, backend_named
from hoapcom.app.checkpoints import (
    check_checkpoint,
    check_missing_checkpoint,
    read_init_source,
    read_seed_checkpoint,
)
from hoapcom.app.config import LATER_FIELDS, RunConfig, RunConfigError
from hoapcom.app.jobs import Job, SeedFailure, run_episodic
from hoapcom.app.progress import Progress
from hoapcom.app.run_folder import (
    EXIT_CHECKPOINT,
    EXIT_CRASH,
    EXIT_DIVERGED,
    EXIT_USAGE,
    METRICS_COLUMNS,
    RunFolder,
    RunFolderError,
    TrainError,
    append_sitting,
    checkpoint_path,
    flock,
    machine_info,
    merge_metrics,
    seed_dir,
    write_json_atomic,
)
from hoapcom.app.summary import build_summary

__all__ = [
    "METRICS_COLUMNS",
    "RunFailed",
    "RunFolderError",
    "SeedFailure",
    "TrainError",
    "build_summary",
    "merge_metrics",
    "run_training",
]


#: where the workers run: spawned processes on this machine, or a Ray cluster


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


# ------------------------------------------------------------------------------ the run
def _lost_config(out: Path) -> RunFolderError | None:
    """The error for a run folder with seed checkpoints but no config.json, else None."""
    orphans = sorted(p.parent.name for p in out.glob("seed_*/checkpoint.npz"))
    if (out / "config.json").is_file() or not orphans:
        return None
    return RunFolderError(
        f"{out} holds seed checkpoints ({', '.join(orphans)}) but no config.json, so it can be "
        "neither resumed nor restarted. To continue it, put its configuration back as "
        f"{out / 'config.json'} (a copy, or the config.json of a new run started with the same "
        "preset, --config and --set); to start afresh, move the seed_N folders away or choose "
        "another --out"
    )


def _prepare_folder(
    out: Path,
    config: RunConfig,
    resume: bool,
    resume_overrides: Callable[[RunConfig], RunConfig] | None,
) -> RunConfig:
    cfg_path = out / "config.json"
    lost = _lost_config(out)
    if lost is not None:
        raise lost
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
        dropped = [seed for seed in stored.seeds if seed not in new.seeds]
        if dropped:
            keep = ",".join(
                str(seed)
                for seed in (
                    *stored.seeds,
                    *(seed for seed in new.seeds if seed not in stored.seeds),
                )
            )
            raise RunConfigError(
                f"--resume {out} --seeds {','.join(map(str, new.seeds))} would drop seeds "
                f"{dropped} of the run (run.seeds; its metrics and summary would then cover "
                f"the others alone): resume with all of them (--seeds {keep}) or without --seeds",
                field="run.seeds",
                value=list(new.seeds),
            )
        # the restart fields are checked per seed, against its checkpoint
        diffs = [d for d in new.result_differences(stored) if d not in LATER_FIELDS]
        if "task.kind" in diffs:
            raise RunConfigError(
                f"{out} holds a run of the task {stored.task.kind!r}; it cannot be resumed as "
                f"{new.task.kind!r}. Resume it as {stored.task.kind!r}, or start the "
                f"{new.task.kind!r} run with another --out",
                field="task.kind",
                value=new.task.kind,
            )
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
        check_missing_checkpoint(out, config, seed)
        return 0, False
    ck = read_seed_checkpoint(path)
    check_checkpoint(ck, config, seed)
    loop = episodic_seed if config.learner.episodic else actor_critic_seed
    evaluated = loop.seed_done(out, config, seed, ck.episode)
    done = ck.episode >= config.episodes_to_train and (not evaluate or evaluated)
    return ck.episode, done


def _world_note(config: RunConfig) -> str | None:
    """A warning when the run's world is not the one its task is made for
    (``Task.world_settings``, e.g. the bag's mass): the run goes on, the user may mean it."""
    from hoapcom.sim.tasks import task_class

    wanted = task_class(config.task.kind).world_settings
    differ = {k: v for k, v in wanted.items() if getattr(config.world, k) != v}
    if not differ:
        return None
    have = ", ".join(f"world.{k} = {getattr(config.world, k)!r}" for k in differ)
    sets = " ".join(f"--set world.{k}={v!r}" for k, v in differ.items())
    return (
        f"warning: the task {config.task.kind!r} is made for "
        f"{', '.join(f'world.{k} = {v!r}' for k, v in differ.items())}; this run has {have}. "
        f"For the task's world start from its preset (--preset {config.task.kind}, if it has "
        f"one) or add {sets}"
    )


def _figures(out: Path, config: RunConfig, log: Callable[[str], None]) -> list[str]:
    from hoapcom.app.figures import make_run_figures

    written = [p.name for p in make_run_figures(out)]
    strip = _snapshots(out, config, log)
    if strip:
        written.append(strip)
    return written


def _snapshots(out: Path, config: RunConfig, log: Callable[[str], None]) -> str | None:
    """Fig. 6 for the seed with the median learned momentum, if hoapcom.sim.render is available."""
    times = [t for t in config.snapshot_times if t <= config.task.episode_length]
    if not times:
        return None
    try:
        from hoapcom.sim.render import snapshot_strip
    except ImportError as exc:
        log(
            "note: snapshots.png skipped: hoapcom.sim.render.snapshot_strip is not available "
            f"({exc})"
        )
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
            env, LearnedPolicy(ck.policy(), make_scaler(config)), times, out / "snapshots.png"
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
    backend: str | Backend = "local",
    ray_address: str | None = None,
    seeds_at_once: int | None = None,
) -> dict[str, Any]:
    """Train every seed of config into the folder out; returns summary.json's content.

    ``resume`` continues the run stored in out (its config.json; ``resume_overrides`` maps it
    to the config to continue with, e.g. more episodes). ``workers`` > 1 runs the seeds (and
    the hold baseline) in that many spawned processes. ``evaluate=False`` skips the baseline,
    the deterministic evaluations, the summary and the figures (returns {}). ``env_factory``
    (RunConfig -> env, picklable for workers > 1) replaces the PunchEnv, ``on_episode(seed,
    episode)`` is called after each episode in the process that runs it (tests).
    ``backend="ray"`` (or a :class:`~hoapcom.app.backends.Backend`) runs the workers on a Ray
    cluster (:mod:`hoapcom.app.ray_backend`;
    ``ray_address``: ``auto``, HOST:PORT, or None for RAY_ADDRESS / a local instance) with
    the same bits; this process still writes the run folder. An episodic learner trains
    ``seeds_at_once`` seeds together (None: all; 1: the seeds in turn), with the same bits.

    Raises RunConfigError / RunFolderError / CheckpointError before anything runs, RunFailed
    if a seed failed (the others finish), KeyboardInterrupt when interrupted.
    """
    out = Path(out)
    say = log or (lambda s: print(s, file=sys.stderr))
    if workers < 1:
        raise RunConfigError(f"--workers {workers}: must be >= 1")
    where = backend_named(backend)
    where.connect(ray_address)  # fail before anything is written
    started = time.time()
    t0 = time.perf_counter()
    if resume and not (out / "config.json").is_file():
        raise _lost_config(out) or RunFolderError(
            f"nothing to resume in {out}: no config.json (the folder holds no run). Check the "
            "path, or start a new run without --resume"
        )
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    with flock(out / ".lock", f"run folder {out}"):
        try:
            config = _prepare_folder(out, config, resume, resume_overrides)
            if config.learner.rl:  # the [rl] extra, before anything is written
                rl_extra.require()
                if env_factory is not None:
                    raise RunConfigError(
                        f"env_factory with learner.kind = {config.learner.kind!r}: a "
                        "Stable-Baselines3 baseline learns on the Gym env of the run's config; "
                        "leave env_factory out",
                        field="learner.kind",
                    )
            status = {s: _seed_done(out, config, s, evaluate) for s in config.seeds}
            if config.init_from:  # fail now, not in a worker after the others started
                for s in config.seeds:
                    if status[s][0] == 0:
                        read_init_source(config, s)
        except BaseException:
            if created and [p.name for p in out.iterdir()] == [".lock"]:
                (out / ".lock").unlink()  # refused before anything was written: leave no trace
                out.rmdir()
            raise
        note = _world_note(config)
        if note:
            say(note)
        baseline_due = evaluate and not RunFolder(out).baseline_current(config.baseline_settings())
        write_json_atomic(out / "config.json", config.to_dict())  # after the checks passed
        jobs: list[Job] = []

        def job(kind: str, seed: int | None) -> Job:
            return Job(kind, seed, str(out), config, evaluate, None, env_factory, on_episode)

        if baseline_due:
            jobs.append(job("baseline", None))
        jobs += [job("seed", s) for s in config.seeds if not status[s][1]]
        done_eps = sum(min(status[s][0], config.episodes_to_train) for s in config.seeds)
        total = config.episodes_to_train * len(config.seeds)
        if config.learner.episodic:  # the seeds in turn, each generation over the workers
            n_workers = max(1, workers)
        else:  # one seed per worker
            n_workers = max(1, min(workers, len(jobs)))
        say(
            f"hoapcom.train: {config.describe()} -> {out} ({n_workers} worker"
            f"{'s' if n_workers > 1 else ''}{where.describe()}; "
            f"{done_eps}/{total} episodes done)"
        )
        bar = Progress(total, done_eps, progress, config.moving_average_window)
        interrupted = False
        try:
            if config.learner.episodic:
                failures = run_episodic(
                    jobs,
                    config,
                    n_workers,
                    bar.handle,
                    env_factory,
                    on_episode,
                    where.executor,
                    seeds_at_once,
                )
            else:
                failures = where.run_jobs(jobs, n_workers, bar.handle)
        except KeyboardInterrupt:
            interrupted = True
            raise
        finally:
            bar.close()
            pending = sys.exc_info()[1]  # an error on the way out: keep it the one reported
            try:
                merge_metrics(out, config.seeds)
                append_sitting(
                    out,
                    {
                        "started": datetime.fromtimestamp(started).isoformat(timespec="seconds"),
                        "elapsed_seconds": time.perf_counter() - t0,
                        "workers": n_workers,
                        "backend": where.name,
                        "seeds": list(config.seeds),
                        "episodes": config.episodes,
                        "interrupted": interrupted,
                        "machine": machine_info(),
                    },
                )
            except OSError as exc:
                if pending is None:
                    raise
                say(
                    f"note: metrics.csv / sittings.jsonl not updated ({exc}); every seed keeps "
                    "its last checkpoint"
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
