"""Where a run's workers run, as one object each: :class:`LocalBackend` (spawned processes on
this machine) and :class:`RayBackend` (a Ray cluster, :mod:`hoapcom.app.ray_backend`).

A backend connects (and fails before anything is written), counts its CPUs for the default
``--workers``, runs whole-seed jobs (the actor-critic, the hold baseline) and builds the rollout
executor an episodic learner plays its generations on. ``backend_named("ray")`` is what
``--backend ray`` resolves to; every backend gives the same bits.
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod

from hoapcom.app.config import RunConfig, RunConfigError
from hoapcom.app.events import Report
from hoapcom.app.jobs import Job, SeedFailure, run_in_process, run_in_workers
from hoapcom.app.rollouts import EnvFactory, RolloutExecutor, make_executor

__all__ = ["BACKENDS", "Backend", "LocalBackend", "RayBackend", "backend_named"]


class Backend(ABC):
    """Runs a training run's jobs and plays; one instance per run."""

    name: str = ""

    def connect(self, address: str | None = None) -> None:  # noqa: B027 - nothing for local
        """Reach the workers (``address``: the backend's own), or raise a typed error."""

    @abstractmethod
    def cpus(self) -> int:
        """The CPUs the workers have: the default ``--workers``."""

    @abstractmethod
    def run_jobs(self, jobs: list[Job], workers: int, report: Report) -> list[SeedFailure]:
        """Run whole-seed jobs on up to ``workers`` workers; the failures, the others done."""

    @abstractmethod
    def executor(
        self, config: RunConfig, workers: int, env_factory: EnvFactory | None
    ) -> RolloutExecutor:
        """The rollout executor an episodic learner's plays go to."""

    def describe(self) -> str:
        """`` on Ray`` or nothing, for the run's first line."""
        return ""


class LocalBackend(Backend):
    """Spawned worker processes on this machine (or this process, with one worker)."""

    name = "local"

    def cpus(self) -> int:
        return os.cpu_count() or 1

    def run_jobs(self, jobs: list[Job], workers: int, report: Report) -> list[SeedFailure]:
        if workers == 1 or not jobs:
            return run_in_process(jobs, report)
        return run_in_workers(jobs, workers, report)

    def executor(
        self, config: RunConfig, workers: int, env_factory: EnvFactory | None
    ) -> RolloutExecutor:
        return make_executor(config, workers, env_factory)


class RayBackend(Backend):
    """A Ray cluster: the seeds as Ray tasks, the plays on Ray actors (``hoapcom[ray]``)."""

    name = "ray"

    def connect(self, address: str | None = None) -> None:
        from hoapcom.app.ray_backend import connect

        connect(address)

    def cpus(self) -> int:
        from hoapcom.app.ray_backend import cluster_cpus

        return cluster_cpus()

    def run_jobs(self, jobs: list[Job], workers: int, report: Report) -> list[SeedFailure]:
        from hoapcom.app.ray_backend import run_jobs

        return run_jobs(jobs, workers, report)

    def executor(
        self, config: RunConfig, workers: int, env_factory: EnvFactory | None
    ) -> RolloutExecutor:
        from hoapcom.app.ray_backend import RayExecutor

        return RayExecutor(config, workers, env_factory)

    def describe(self) -> str:
        return " on Ray"


#: ``--backend`` names and their classes
BACKENDS: dict[str, type[Backend]] = {"local": LocalBackend, "ray": RayBackend}


def backend_named(name: str | Backend) -> Backend:
    """The backend called ``name`` (a :class:`Backend` passes through); RunConfigError lists
    the known ones."""
    if isinstance(name, Backend):
        return name
    cls = BACKENDS.get(name)
    if cls is None:
        raise RunConfigError(f"--backend {name!r}: must be one of {', '.join(BACKENDS)}")
    return cls()
