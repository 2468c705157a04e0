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

Batches can also be in flight together: :meth:`BatchExecutor.submit` queues one and returns
a ticket, :meth:`BatchExecutor.next_batch` waits for the next batch that is complete (the
oldest first) and returns its ticket and plays. The plays of all batches share the workers
in the order they were submitted, so the seeds of a run keep every core busy
(:func:`hoapcom.app.jobs.run_episodic`); :meth:`BatchExecutor.play` is one batch, waited for.

A batch entry is a weight vector, played in the run's own world, or an :class:`InWorld` (a
weight vector and another :class:`~hoapcom.sim.config.WorldConfig`: a robust objective's draw);
every worker keeps a few such worlds built (:data:`WORLDS_KEPT`), so the plays of one world in a
row build it once.

This is the seam a distributed backend plugs into: a :class:`BatchExecutor` with ``submit``,
``next_batch``, ``workers`` and ``close()`` (:class:`RolloutExecutor`).
"""

from __future__ import annotations

import os
import signal
import threading
import time
from abc import ABC, abstractmethod
from collections import OrderedDict, deque
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from hoapcom.app.adapters import LearnedPolicy, build_env, make_scaler
from hoapcom.app.config import RunConfig
from hoapcom.app.run_folder import finite_json, plain_values
from hoapcom.learn import DeterministicPolicy
from hoapcom.sim.config import WorldConfig

EnvFactory = Callable[[RunConfig], Any]

#: the worlds other than the run's own that a worker keeps built (least recently used goes)
WORLDS_KEPT = 4


@dataclass(frozen=True)
class InWorld:
    """A weight vector ``theta`` (n,) to play in ``world`` instead of the run's own world."""

    theta: np.ndarray
    world: WorldConfig


#: a batch entry: a weight vector (the run's world) or a weight vector in another world
Entry = np.ndarray | InWorld


def as_entry(x: Any) -> Entry:
    """A batch entry as an executor keeps it: a float copy of the weights (and its world)."""
    if isinstance(x, InWorld):
        return InWorld(np.array(x.theta, dtype=float), x.world)
    return np.array(x, dtype=float)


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


#: what a finished batch holds: its plays in order, or the error one of them raised
BatchResult = list[Play] | BaseException


class RolloutExecutor(Protocol):
    """Plays batches of weight vectors and returns their plays in order."""

    workers: int

    def play(self, thetas: Sequence[Entry]) -> list[Play]: ...

    def submit(self, thetas: Sequence[Entry]) -> int: ...

    def next_batch(self) -> tuple[int, BatchResult]: ...

    def close(self) -> None: ...


class BatchExecutor(ABC):
    """The batch bookkeeping of every executor: tickets, finished batches, :meth:`play`.

    Subclasses implement :meth:`_enqueue` (start playing a batch) and :meth:`_wait` (block
    until some batch in flight is finished and return it).
    """

    workers: int = 1

    def __init__(self) -> None:
        self._tickets = 0
        self._finished: dict[int, BatchResult] = {}  # finished, not yet handed out

    def submit(self, thetas: Sequence[Entry]) -> int:
        """Queue the batch ``thetas`` (each (n,) m/s, or an :class:`InWorld`); returns its
        ticket."""
        ticket = self._tickets
        self._tickets += 1
        self._enqueue(ticket, [as_entry(t) for t in thetas])
        return ticket

    def next_batch(self) -> tuple[int, BatchResult]:
        """The next finished batch, the oldest first: (ticket, its plays in order, or the
        exception one of its plays raised). Blocks until one is finished."""
        if not self._finished:
            ticket, result = self._wait()
            self._finished[ticket] = result
        ticket = min(self._finished)
        return ticket, self._finished.pop(ticket)

    def play(self, thetas: Sequence[Entry]) -> list[Play]:
        """Play one batch and wait for it (other batches in flight go on and stay queued)."""
        ticket = self.submit(thetas)
        while ticket not in self._finished:
            done, result = self._wait()
            self._finished[done] = result
        result = self._finished.pop(ticket)
        if isinstance(result, BaseException):
            raise result
        return result

    @abstractmethod
    def _enqueue(self, ticket: int, thetas: list[Entry]) -> None: ...

    @abstractmethod
    def _wait(self) -> tuple[int, BatchResult]: ...

    @abstractmethod
    def close(self) -> None: ...


class Player:
    """One PunchEnv, the run's basis and state scaling: plays weight vectors (and, in a few
    other worlds it keeps built, :class:`InWorld` entries)."""

    def __init__(self, config: RunConfig, env_factory: EnvFactory | None = None) -> None:
        self.config = config
        self.env_factory = env_factory
        self.env = self._build(config)
        self.scaler = make_scaler(config)
        self.others: OrderedDict[WorldConfig, Any] = OrderedDict()

    def _build(self, config: RunConfig) -> Any:
        return self.env_factory(config) if self.env_factory is not None else build_env(config)

    def _env(self, world: WorldConfig) -> Any:
        if world == self.config.world:
            return self.env
        if world in self.others:
            self.others.move_to_end(world)
            return self.others[world]
        if len(self.others) >= WORLDS_KEPT:
            self.others.popitem(last=False)[1].close()
        env = self.others[world] = self._build(self.config.replace(world=world))
        return env

    def play(self, entry: Entry) -> Play:
        t0 = time.perf_counter()
        theta, env = entry, self.env
        if isinstance(entry, InWorld):
            theta, env = entry.theta, self._env(entry.world)
        policy = LearnedPolicy(DeterministicPolicy(self.config.learner, theta), self.scaler)
        outcome, trajectory = play(env, policy)
        return Play(finite_json(outcome), trajectory, time.perf_counter() - t0)

    def close(self) -> None:
        self.env.close()
        while self.others:
            self.others.popitem()[1].close()


class InProcessExecutor(BatchExecutor):
    """Plays every weight vector in this process, on one PunchEnv built at the first play;
    batches in flight are played whole, in the order they were submitted."""

    workers = 1

    def __init__(self, config: RunConfig, env_factory: EnvFactory | None = None) -> None:
        super().__init__()
        self.config = config
        self.env_factory = env_factory
        self._player: Player | None = None
        self._queue: deque[tuple[int, list[Entry]]] = deque()

    def _enqueue(self, ticket: int, thetas: list[Entry]) -> None:
        self._queue.append((ticket, thetas))

    def _wait(self) -> tuple[int, BatchResult]:
        if not self._queue:
            raise RuntimeError("next_batch() with no batch in flight")
        ticket, thetas = self._queue.popleft()
        if self._player is None:
            self._player = Player(self.config, self.env_factory)
        try:
            return ticket, [self._player.play(t) for t in thetas]
        except Exception as exc:  # the caller's: it raises it where its batch was asked for
            return ticket, exc

    def close(self) -> None:
        self._queue.clear()
        if self._player is not None:
            self._player.close()
            self._player = None


_WORKER: Player | None = None


def _watch_parent(parent: int) -> None:
    """Exit this worker when the process that started it is gone (a kill -9 of the driver)."""
    while True:
        if os.getppid() != parent:
            os._exit(0)
        time.sleep(1.0)


def _init_worker(config: RunConfig, env_factory: EnvFactory | None, parent: int) -> None:
    global _WORKER
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the driver coordinates Ctrl-C
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    _WORKER = Player(config, env_factory)


def _play_in_worker(entry: Entry) -> Play:
    assert _WORKER is not None, "the worker's initializer did not run"
    return _WORKER.play(entry)


class ProcessExecutor(BatchExecutor):
    """Plays weight vectors over ``workers`` spawned processes, each with its own PunchEnv.

    Every play of every batch in flight is one task of the pool, taken by the next free
    worker in the order the batches were submitted. ``env_factory`` (RunConfig -> env) must
    be picklable (a module-level function) when given.
    """

    def __init__(
        self, config: RunConfig, workers: int, env_factory: EnvFactory | None = None
    ) -> None:
        import multiprocessing as mp

        if workers < 1:
            raise ValueError(f"workers = {workers}: must be >= 1")
        super().__init__()
        self.workers = int(workers)
        self._pool: ProcessPoolExecutor | None = ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=mp.get_context("spawn"),
            initializer=_init_worker,
            initargs=(config, env_factory, os.getpid()),
        )
        self._batches: dict[int, list[Future]] = {}

    def _enqueue(self, ticket: int, thetas: list[Entry]) -> None:
        if self._pool is None:
            raise RuntimeError("submit() after close()")
        self._batches[ticket] = [self._pool.submit(_play_in_worker, t) for t in thetas]

    def _wait(self) -> tuple[int, BatchResult]:
        if not self._batches:
            raise RuntimeError("next_batch() with no batch in flight")
        while True:
            for ticket, futures in self._batches.items():
                if all(f.done() for f in futures):
                    del self._batches[ticket]
                    try:
                        return ticket, [f.result() for f in futures]
                    except Exception as exc:
                        return ticket, exc
            pending = [f for fs in self._batches.values() for f in fs if not f.done()]
            wait(pending, return_when=FIRST_COMPLETED)

    def close(self) -> None:
        pool, self._pool = self._pool, None
        self._batches.clear()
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
