"""Playing episodes: :func:`play` (one policy, one episode) and the rollout executors.

:func:`play` is the application's one way to play an episode: it runs the simulator's episode
loop (:func:`hoapcom.sim.episode.run_episode`) and returns the outcome and the trajectory as
JSON values.

An executor takes a batch of weight vectors ``theta`` and returns one :class:`Play` per vector,
in order. Each is played as one deterministic episode of the run's punch task, so the result
of a batch does not depend on how it is spread over workers:

- :class:`InProcessExecutor` plays them one after the other on one ``PunchEnv``;
- :class:`ProcessExecutor` spreads them over spawned worker processes, each of which builds
  its ``PunchEnv`` once and keeps it.

This is the seam a distributed backend plugs into: anything with ``play(thetas) ->
list[Play]``, ``workers`` and ``close()`` (:class:`RolloutExecutor`).
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from hoapcom.app.adapters import LearnedPolicy, build_env, make_scaler
from hoapcom.app.config import RunConfig
from hoapcom.app.run_folder import finite_json, plain_values
from hoapcom.learn import DeterministicPolicy

EnvFactory = Callable[[RunConfig], Any]


def play(
    env: Any,
    policy: Any,
    observe: Callable[[float, Any, bool], object] | None = None,
) -> tuple[dict[str, Any], dict[str, list[Any]]]:
    """Play one episode of env with policy; returns (outcome dict, trajectory).

    The trajectory holds, per 50 ms step, the time ``t`` [s] at its start, the state's CoM x
    ``com_x_m`` [m] and the ``action`` [m/s] (None: hold) and ``reward``. ``observe`` is
    passed on to :func:`hoapcom.sim.episode.run_episode` (an online learner's update).
    """
    from hoapcom.sim.episode import run_episode

    transitions, outcome = run_episode(env, policy, observe)
    trajectory: dict[str, list[Any]] = {
        "t": [float(tr.t) for tr in transitions],
        "com_x_m": [float(tr.com_x) for tr in transitions],
        "action": [None if tr.action is None else float(tr.action) for tr in transitions],
        "reward": [float(tr.reward) for tr in transitions],
    }
    return plain_values(outcome.to_dict()), trajectory


@dataclass
class Play:
    """One deterministic episode of one weight vector."""

    outcome: dict[str, Any]  # the episode's Outcome as JSON values (None for non-finite)
    trajectory: dict[str, list[Any]]  # per 50 ms step: t, com_x_m, action, reward
    wall_seconds: float  # s, wall time of the episode in the process that played it

    @property
    def episode_return(self) -> float:
        """Undiscounted return (the paper's eq. 26, with the run's fall and stand rules)."""
        return float(sum(self.trajectory["reward"]))

    @property
    def n_steps(self) -> int:
        """50 ms learning steps played."""
        return len(self.trajectory["t"])


class RolloutExecutor(Protocol):
    """Plays a batch of weight vectors and returns their plays in order."""

    workers: int

    def play(self, thetas: Sequence[np.ndarray]) -> list[Play]: ...

    def close(self) -> None: ...


class _Player:
    """One PunchEnv, the run's basis and state scaling: plays weight vectors."""

    def __init__(self, config: RunConfig, env_factory: EnvFactory | None = None) -> None:
        self.config = config
        self.env = env_factory(config) if env_factory is not None else build_env(config)
        self.scaler = make_scaler(config)

    def play(self, theta: np.ndarray) -> Play:
        t0 = time.perf_counter()
        policy = LearnedPolicy(DeterministicPolicy(self.config.learner, theta), self.scaler)
        outcome, trajectory = play(self.env, policy)
        return Play(finite_json(outcome), trajectory, time.perf_counter() - t0)

    def close(self) -> None:
        self.env.close()


class InProcessExecutor:
    """Plays every weight vector in this process, on one PunchEnv built at the first play."""

    workers = 1

    def __init__(self, config: RunConfig, env_factory: EnvFactory | None = None) -> None:
        self.config = config
        self.env_factory = env_factory
        self._player: _Player | None = None

    def play(self, thetas: Sequence[np.ndarray]) -> list[Play]:
        if self._player is None:
            self._player = _Player(self.config, self.env_factory)
        return [self._player.play(np.asarray(t, dtype=float)) for t in thetas]

    def close(self) -> None:
        if self._player is not None:
            self._player.close()
            self._player = None


_WORKER: _Player | None = None


def _watch_parent(parent: int) -> None:
    """Exit this worker when the process that started it is gone (a kill -9 of the driver)."""
    while True:
        if os.getppid() != parent:
            os._exit(0)
        time.sleep(1.0)


def _init_worker(config: dict[str, Any], env_factory: EnvFactory | None, parent: int) -> None:
    global _WORKER
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the driver coordinates Ctrl-C
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    _WORKER = _Player(RunConfig.from_dict(config, where="run config"), env_factory)


def _play_in_worker(theta: np.ndarray) -> Play:
    assert _WORKER is not None, "the worker's initializer did not run"
    return _WORKER.play(theta)


class ProcessExecutor:
    """Plays weight vectors over ``workers`` spawned processes, each with its own PunchEnv.

    ``env_factory`` (RunConfig -> env) must be picklable (a module-level function) when given.
    """

    def __init__(
        self, config: RunConfig, workers: int, env_factory: EnvFactory | None = None
    ) -> None:
        import multiprocessing as mp

        if workers < 1:
            raise ValueError(f"workers = {workers}: must be >= 1")
        self.workers = int(workers)
        self._pool: ProcessPoolExecutor | None = ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=mp.get_context("spawn"),
            initializer=_init_worker,
            initargs=(config.to_dict(), env_factory, os.getpid()),
        )

    def play(self, thetas: Sequence[np.ndarray]) -> list[Play]:
        if self._pool is None:
            raise RuntimeError("play() after close()")
        return list(self._pool.map(_play_in_worker, [np.asarray(t) for t in thetas]))

    def close(self) -> None:
        pool, self._pool = self._pool, None
        if pool is None:
            return
        procs = list(getattr(pool, "_processes", {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:  # an episode in flight would otherwise run to its end
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=10)


def make_executor(
    config: RunConfig, workers: int, env_factory: EnvFactory | None = None
) -> InProcessExecutor | ProcessExecutor:
    """In this process for one worker, else a pool of ``workers`` processes."""
    if workers <= 1:
        return InProcessExecutor(config, env_factory)
    return ProcessExecutor(config, workers, env_factory)
