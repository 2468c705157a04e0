"""Scheduling a training run: jobs (a seed, the hold baseline), workers, failures.

The actor-critic trains one seed per job, in this process or in spawned worker processes
(:func:`run_in_workers`); an episodic learner trains all its seeds at once on one rollout
executor: every seed's generation is in flight together, their plays share the workers, and
each seed is told its own plays in order (:func:`run_episodic`), so the result is the same
bits as with the seeds in turn and any number of workers. A failed seed comes back as a
:class:`SeedFailure` and the others go on; only Ctrl-C stops the run. Where the workers run is
a :class:`hoapcom.app.backends.Backend` (this machine, or a Ray cluster with the same bits).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue as queue_mod
import signal
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hoapcom.app.actor_critic_seed import train_actor_critic_seed
from hoapcom.app.adapters import build_env
from hoapcom.app.config import USER_ERRORS, RunConfig
from hoapcom.app.episodic_seed import evaluate_seed, seed_generations, training_config
from hoapcom.app.events import BaselinePlayed, Report
from hoapcom.app.rollouts import RolloutExecutor, play
from hoapcom.app.run_folder import RunFolder, checkpoint_path, finite_json, write_json_atomic
from hoapcom.app.seed_loop import Batches
from hoapcom.learn import CheckpointError, DivergenceError

EnvFactory = Callable[[RunConfig], Any]
#: a backend's executor for an episodic run's plays: (config, workers, env_factory) -> executor
#: (:meth:`hoapcom.app.backends.Backend.executor`)
ExecutorFactory = Callable[[RunConfig, int, "EnvFactory | None"], RolloutExecutor]


@dataclass
class SeedFailure:
    """One seed's failure: kind is 'divergence', 'checkpoint' (also the run folder's
    filesystem), 'config' or 'crash'."""

    seed: int | None
    kind: str
    error_type: str
    message: str


@dataclass
class Job:
    """A unit of work: train (and evaluate) one seed, or play the hold baseline."""

    kind: str  # "seed" or "baseline"
    seed: int | None
    out: str
    config: RunConfig
    evaluate: bool = True
    parent_pid: int | None = None  # set in subprocesses: exit if the parent dies
    env_factory: EnvFactory | None = None
    on_episode: Callable[[int, int], None] | None = None  # tests: called after each episode

    @property
    def key(self) -> str:
        if self.kind == "baseline":
            return "baseline"
        return RunFolder(Path(self.out)).seed(int(self.seed)).path.name  # type: ignore[arg-type]

    def make_env(self, config: RunConfig) -> Any:
        return self.env_factory(config) if self.env_factory is not None else build_env(config)


def play_baseline(job: Job, report: Report) -> None:
    """The hold baseline (deterministic, shared by all seeds) into OUT/baseline.json."""
    from hoapcom.sim.policies import HoldPolicy

    config = job.config
    env = job.make_env(config)
    try:
        o, traj = play(env, HoldPolicy())
    finally:
        env.close()
    write_json_atomic(
        Path(job.out) / "baseline.json",
        finite_json(
            {
                "policy": "hold",
                "outcome": o,
                "trajectory": traj,
                **config.baseline_settings(),
            }
        ),
    )
    report(BaselinePlayed(o.get("momentum")))


def run_job(job: Job, report: Report) -> SeedFailure | None:
    """Run an actor-critic seed or the baseline; a failure becomes a SeedFailure."""
    if job.kind == "baseline":
        return run_guarded(None, Path(job.out), lambda: play_baseline(job, report))

    def work() -> None:
        config = job.config
        if config.learner.rl:  # Stable-Baselines3's PPO or SAC (the [rl] extra)
            from hoapcom.app.sb3_seed import train_sb3_seed

            train_sb3_seed(
                Path(job.out),
                config,
                int(job.seed),  # type: ignore[arg-type]
                report,
                evaluate=job.evaluate,
                parent_pid=job.parent_pid,
                on_episode=job.on_episode,
            )
            return
        train_actor_critic_seed(
            Path(job.out),
            config,
            int(job.seed),  # type: ignore[arg-type]
            job.make_env,
            report,
            evaluate=job.evaluate,
            parent_pid=job.parent_pid,
            on_episode=job.on_episode,
        )

    return run_guarded(job.seed, Path(job.out), work)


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
    except OSError as exc:  # the run folder: the disk full, read-only, a file in the way
        ck = checkpoint_path(out, seed) if seed is not None else None
        kept = f"; the last checkpoint {ck} is intact" if ck is not None and ck.exists() else ""
        return SeedFailure(
            seed,
            "checkpoint",
            type(exc).__name__,
            f"cannot write to the run folder: {exc.strerror or exc} ({exc.filename or out})"
            f"{kept}. Free space or fix the folder's permissions, then continue with "
            f"--resume {out}",
        )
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


def run_in_process(jobs: list[Job], report: Report) -> list[SeedFailure]:
    """Run the jobs one after the other in this process."""
    failures = []
    for job in jobs:
        f = run_job(job, report)
        if f is not None:
            failures.append(f)
    return failures


def run_in_workers(jobs: list[Job], workers: int, report: Report) -> list[SeedFailure]:
    """Run jobs in up to `workers` spawned processes; each builds its PunchEnv."""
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
            if not isinstance(msg, tuple):  # a progress event of the job
                report(msg)
            elif msg[0] == "done":  # the worker's own end: ("done", key) or ("failed", key, why)
                finished.add(msg[1])
            else:
                finished.add(msg[1])
                failures.append(msg[2])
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
                    target=worker_main, args=(job, q), name=f"hoapcom-{job.key}", daemon=True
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


def run_episodic(
    jobs: list[Job],
    config: RunConfig,
    workers: int,
    report: Report,
    env_factory: EnvFactory | None,
    on_generation: Callable[[int, int], None] | None,
    make_executor: ExecutorFactory,
    seeds_at_once: int | None = None,
) -> list[SeedFailure]:
    """An episodic learner's run: the baseline, then every seed's generations on one executor
    (``make_executor``'s, a backend's :meth:`~hoapcom.app.backends.Backend.executor`), then
    each seed's evaluation.

    ``seeds_at_once`` seeds train together (None: all of them; 1: the seeds in turn): each
    has its current generation's batch in flight, and the executor's workers take the plays
    of all of them in the order they were submitted, so no worker waits for the end of one
    seed's generation while another seed has plays to give.
    """
    failures = run_in_process([j for j in jobs if j.kind == "baseline"], report)
    seeds = [j for j in jobs if j.kind == "seed"]
    if not seeds:
        return failures
    # the candidates' rules (a tilt-constrained run plays them without the heel rule)
    rules = training_config(config)
    executor = make_executor(rules, workers, env_factory)
    try:
        trained = _train_seeds(seeds, config, executor, report, on_generation, seeds_at_once)
        failures += [f for f in trained.values() if f is not None]
        for j in seeds:
            if trained[j.key] is None and j.evaluate:
                f = run_guarded(
                    j.seed,
                    Path(j.out),
                    lambda j=j: evaluate_seed(  # type: ignore[misc]
                        Path(j.out), config, int(j.seed), executor, env_factory
                    ),
                )
                if f is not None:
                    failures.append(f)
    finally:
        executor.close()
    return failures


def _train_seeds(
    seeds: list[Job],
    config: RunConfig,
    executor: RolloutExecutor,
    report: Report,
    on_generation: Callable[[int, int], None] | None,
    at_once: int | None,
) -> dict[str, SeedFailure | None]:
    """Drive the seeds' :func:`seed_generations` together; each seed's failure or None."""
    waiting = list(seeds)
    result: dict[str, SeedFailure | None] = {}
    running: dict[int, tuple[Job, Batches]] = {}  # ticket -> (job, its generator)
    limit = len(seeds) if at_once is None else max(1, at_once)

    def advance(job: Job, steps: Batches, sent: Any) -> None:
        """Send the plays (or the error) in, submit the next batch or finish the seed."""
        request: list[Any] | None = None

        def work() -> None:
            nonlocal request
            try:
                if sent is None:
                    request = next(steps)
                elif isinstance(sent, BaseException):
                    request = steps.throw(sent)
                else:
                    request = steps.send(sent)
            except StopIteration:
                request = None

        failure = run_guarded(job.seed, Path(job.out), work)
        if failure is not None or request is None:
            steps.close()
            result[job.key] = failure
        else:
            running[executor.submit(request)] = (job, steps)

    def start() -> None:
        while waiting and len({j.key for j, _ in running.values()}) < limit:
            job = waiting.pop(0)
            steps = seed_generations(
                Path(job.out),
                config,
                int(job.seed),  # type: ignore[arg-type]
                report,
                workers=executor.workers,
                on_generation=on_generation,
            )
            advance(job, steps, None)

    try:
        start()
        while running:
            ticket, plays = executor.next_batch()
            job, steps = running.pop(ticket)
            advance(job, steps, plays)
            start()
    finally:
        for _, steps in running.values():  # Ctrl-C: release every seed folder's lock
            steps.close()
    return result
