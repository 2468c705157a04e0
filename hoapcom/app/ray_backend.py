"""The Ray backend of the training job (``python -m hoapcom.train --backend ray``).

Two things run on a Ray cluster, the same two the local process pool runs:

- an episodic learner's plays: :class:`RayExecutor` is a rollout executor
  (:class:`hoapcom.app.rollouts.RolloutExecutor`) whose workers are Ray actors, each of which
  builds one ``PunchEnv`` once (the local pool's player and env factory) and plays weight
  vectors; a batch comes back in order, so a run gives the bits of the local backend. An actor
  that dies mid-batch (:class:`ray.exceptions.RayActorError`: a killed process, a lost node) is
  replaced by a fresh one and its episode is played again there: the episode is
  deterministic, so the run still ends with the same bits;
- the actor-critic's whole seeds (and the hold baseline): :func:`run_jobs` runs each as one
  Ray task in a scratch run folder on whichever node it lands on. After every episode the task
  sends the files it wrote (the appended tail of a log, a new checkpoint) to the driver, which
  writes them into the real run folder: the driver alone writes the run folder, so the nodes
  need no shared file system, and a resume reads the driver's folder as with the local pool.

Ray is imported only here and only when the backend is ray (:func:`import_ray`). Errors: Ray
missing, or a cluster that cannot be reached, raise :class:`RayBackendError` (exit code 2)
before anything is written.

Longer than 400 lines: the backend's two halves (plays on actors, whole seeds as tasks with
the files sent back) share the connection, the lazy import and the handling of dead workers,
and are the one place the application meets Ray.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import socket
import sys
import tempfile
import uuid
from collections import deque
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from hoapcom.app.config import RunConfig
from hoapcom.app.events import Report
from hoapcom.app.jobs import Job, SeedFailure, run_job
from hoapcom.app.rollouts import (
    BatchExecutor,
    BatchResult,
    Entry,
    EnvFactory,
    Play,
    Player,
    as_entry,
)
from hoapcom.app.run_folder import (
    EXIT_USAGE,
    RunFolder,
    TrainError,
    seed_dir,
    write_bytes_atomic,
)

__all__ = ["RayBackendError", "RayExecutor", "cluster_cpus", "connect", "import_ray", "run_jobs"]

INSTALL_HINT = 'pip install "hoapcom[ray]"'
#: numpy's BLAS stays on one thread in every Ray worker (the cores belong to PyBullet)
WORKER_ENV = {v: "1" for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
#: how often one episode (or one seed job) is played again after its worker died
MAX_RESUBMITS = 3
#: a note on the console when no play of a batch finished for this long [s]
WAIT_NOTE_S = 300.0


class RayBackendError(TrainError):
    """``--backend ray`` cannot start: Ray is not installed, or the cluster is unreachable."""

    exit_code = EXIT_USAGE


def import_ray() -> Any:
    """The ``ray`` module, or RayBackendError naming the install command."""
    try:
        import ray
    except ImportError as exc:
        raise RayBackendError(
            f"--backend ray needs Ray, which is not installed here ({exc}): install it with "
            f"{INSTALL_HINT}, or run with --backend local"
        ) from None
    return ray


def _bootstrap_address(address: str) -> str | None:
    """HOST:PORT of ``address`` (``auto``: the cluster this machine knows of), None if unknown."""
    if address != "auto":
        return address.removeprefix("ray://")
    try:
        from ray._private.services import get_ray_address_from_environment
    except ImportError:  # pragma: no cover - a Ray without this helper: ray.init decides
        return None
    try:
        found = get_ray_address_from_environment("auto", None)
    except ConnectionError:
        found = None
    if not found:
        raise RayBackendError(
            "--ray-address auto: no running Ray cluster found on this machine (nor in "
            "RAY_ADDRESS): start one with `ray start --head`, or give its HOST:PORT"
        )
    return str(found)


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """A TCP connection to the cluster's head, so a wrong address fails now (ray.init would
    retry for minutes)."""
    target = _bootstrap_address(address)
    if target is None:
        return
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit():
        raise RayBackendError(
            f"--ray-address {address!r}: expected auto or HOST:PORT of the head node, e.g. "
            "10.0.0.1:6379"
        )
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise RayBackendError(
            f"--ray-address {address}: no Ray cluster answers at {host}:{port} ({exc}). Start "
            f"one there with `ray start --head --port {port}`, check the address and the "
            "firewall, or run with --backend local"
        ) from None


def connect(address: str | None = None) -> Any:
    """Connect this process to Ray (once) and return the module.

    ``address``: ``auto`` (the cluster started on this machine with ``ray start``), HOST:PORT
    of a head node, or None: RAY_ADDRESS if set, else a Ray instance started here for this run.
    A process already connected (``ray.init`` called before, as the tests do) stays connected.
    """
    ray = import_ray()
    address = address or os.environ.get("RAY_ADDRESS") or None
    if address and address != "local":
        _check_reachable(address)
    if ray.is_initialized():
        return ray
    try:  # "local": a new instance, not whatever cluster this machine last started
        ray.init(
            address=address or "local",
            runtime_env={"env_vars": WORKER_ENV},
            log_to_driver=False,
        )
    except (ConnectionError, ValueError, RuntimeError) as exc:
        where = f"--ray-address {address}" if address else "a local Ray instance"
        raise RayBackendError(f"{where}: cannot start Ray ({exc})") from None
    return ray


def cluster_cpus() -> int:
    """CPUs of the connected cluster (the default number of workers with ``--backend ray``)."""
    ray = import_ray()
    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def _say(text: str) -> None:
    print(f"hoapcom.train: ray: {text}", file=sys.stderr, flush=True)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}"


# ------------------------------------------------------------------------- rollouts (actors)
class _RolloutActor:
    """One Ray actor: one PunchEnv built at start (the local pool's player), plays thetas."""

    def __init__(self, config: RunConfig, env_factory: EnvFactory | None) -> None:
        self._player = Player(config, env_factory)

    def play(self, entry: Entry) -> Play:
        return self._player.play(as_entry(entry))


class RayExecutor(BatchExecutor):
    """Plays weight vectors on ``workers`` Ray actors, each with its own PunchEnv.

    Each actor plays one episode at a time and gets the next one as it finishes, from the
    batches in flight in the order they were submitted (each batch comes back in its own
    order). ``workers`` is capped at the cluster's CPUs (an actor holds one CPU; more would
    wait for ever). ``env_factory`` (RunConfig -> env) must be picklable and importable on
    every node when given.
    """

    def __init__(
        self,
        config: RunConfig,
        workers: int,
        env_factory: EnvFactory | None = None,
        log: Callable[[str], None] = _say,
    ) -> None:
        ray = connect()
        if workers < 1:
            raise ValueError(f"workers = {workers}: must be >= 1")
        super().__init__()
        cpus = cluster_cpus()
        if workers > cpus:
            log(f"{workers} workers asked for, the cluster has {cpus} CPUs: using {cpus}")
        self.workers = min(int(workers), cpus)
        self._ray = ray
        self._log = log
        self._config = config
        self._factory = env_factory
        self._cls = ray.remote(num_cpus=1, max_restarts=0, max_task_retries=0)(_RolloutActor)
        self._token = uuid.uuid4().hex[:8]
        self._made = 0
        self.replaced = 0  # actors replaced after a death (all batches)
        self._actors: list[Any] = [self._new_actor(i) for i in range(self.workers)]
        self._idle: deque[int] = deque(range(self.workers))
        self._todo: deque[tuple[int, int]] = deque()  # (ticket, index) not yet started
        self._thetas: dict[int, list[Entry]] = {}
        self._results: dict[int, list[Play | None]] = {}
        self._tries: dict[tuple[int, int], int] = {}
        self._inflight: dict[Any, tuple[int, int, int]] = {}  # ref -> (slot, ticket, index)

    def _new_actor(self, slot: int) -> Any:
        self._made += 1
        name = f"hoapcom-rollouts-{self._token}-{slot}-{self._made}"
        return self._cls.options(name=name).remote(self._config, self._factory)

    def _replace(self, slot: int, exc: BaseException) -> None:
        with contextlib.suppress(Exception):
            self._ray.kill(self._actors[slot], no_restart=True)
        self._actors[slot] = self._new_actor(slot)
        self.replaced += 1
        self._log(
            f"rollout worker {slot} died ({_first_line(exc)}); its episode is played again on "
            "a fresh worker"
        )

    def _enqueue(self, ticket: int, thetas: list[Entry]) -> None:
        if not self._actors:
            raise RuntimeError("submit() after close()")
        self._thetas[ticket] = thetas
        self._results[ticket] = [None] * len(thetas)
        self._todo.extend((ticket, i) for i in range(len(thetas)))

    def _drop(self, ticket: int) -> None:
        """Forget a batch: its queued plays, and its plays in flight (they run to their end)."""
        self._todo = deque(x for x in self._todo if x[0] != ticket)
        self._thetas.pop(ticket, None)
        self._results.pop(ticket, None)

    def _wait(self) -> tuple[int, BatchResult]:
        from ray.exceptions import RayActorError

        ray = self._ray
        for ticket, res in self._results.items():  # an empty batch is finished at once
            if all(p is not None for p in res):
                self._drop(ticket)
                return ticket, res  # type: ignore[return-value]
        if not self._todo and not self._inflight:
            raise RuntimeError("next_batch() with no batch in flight")
        while True:
            while self._todo and self._idle:
                slot = self._idle.popleft()
                ticket, i = self._todo.popleft()
                ref = self._actors[slot].play.remote(self._thetas[ticket][i])
                self._inflight[ref] = (slot, ticket, i)
            done, _ = ray.wait(list(self._inflight), num_returns=1, timeout=WAIT_NOTE_S)
            if not done:
                free = ray.available_resources().get("CPU", 0)
                self._log(
                    f"no episode finished in {WAIT_NOTE_S:.0f} s ({free:g} CPUs free on the "
                    "cluster): an actor waits for a CPU, or the cluster is slow"
                )
            for ref in done:
                slot, ticket, i = self._inflight.pop(ref)
                self._idle.append(slot)
                if ticket not in self._results:  # a dropped batch
                    continue
                try:
                    self._results[ticket][i] = ray.get(ref)
                except RayActorError as exc:
                    key = (ticket, i)
                    self._tries[key] = self._tries.get(key, 0) + 1
                    if self._tries[key] > MAX_RESUBMITS:
                        self._drop(ticket)
                        return ticket, RuntimeError(
                            f"episode {i} of a batch: its Ray worker died {self._tries[key]} "
                            f"times ({_first_line(exc)}); giving up"
                        )
                    self._replace(slot, exc)
                    self._todo.appendleft(key)
                    continue
                except Exception as exc:
                    self._drop(ticket)
                    return ticket, exc
                res = self._results[ticket]
                if all(p is not None for p in res):
                    self._drop(ticket)
                    return ticket, res  # type: ignore[return-value]

    def close(self) -> None:
        actors, self._actors = self._actors, []
        self._todo.clear()
        self._inflight.clear()
        for a in actors:
            with contextlib.suppress(Exception):
                self._ray.kill(a, no_restart=True)


# ---------------------------------------------------------------- whole seeds (tasks)


class _Mirror:
    """The changes of a scratch run folder since the last call: whole files or appended tails."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.seen: dict[str, tuple[int, int, int]] = {}

    def changes(self) -> list[tuple[Any, ...]]:
        out: list[tuple[Any, ...]] = []
        for p in sorted(self.root.rglob("*")):
            if p.name.startswith(".") or not p.is_file():  # locks, temporary files
                continue
            rel = p.relative_to(self.root).as_posix()
            st = p.stat()
            key = (st.st_ino, st.st_size, st.st_mtime_ns)
            old = self.seen.get(rel)
            if old == key:
                continue
            if old is not None and old[0] == st.st_ino and st.st_size > old[1]:
                with p.open("rb") as f:  # a log appended to: send the new tail only
                    f.seek(old[1])
                    out.append(("append", rel, old[1], f.read(st.st_size - old[1])))
            else:
                out.append(("put", rel, p.read_bytes()))
            self.seen[rel] = key
        return out


def _apply(out: Path, change: tuple[Any, ...]) -> None:
    """Write one change a task sent into the driver's run folder."""
    rel = Path(change[1])
    if rel.is_absolute() or ".." in rel.parts:
        raise ValueError(f"a job sent a path outside the run folder: {rel}")
    path = out / rel
    if change[0] == "put":
        write_bytes_atomic(path, change[2])
        return
    offset, data = change[2], change[3]
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("r+b" if path.exists() else "wb") as f:
        f.seek(offset)
        f.write(data)
        f.truncate()


def _stage_files(job: Job) -> dict[str, bytes]:
    """The driver's files of the job's seed folder (a resume continues from them)."""
    if job.kind != "seed":
        return {}
    out = Path(job.out)
    folder = seed_dir(out, int(job.seed))  # type: ignore[arg-type]
    if not folder.is_dir():
        return {}
    return {
        p.relative_to(out).as_posix(): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and not p.name.startswith(".")
    }


def _stage_init(job: Job) -> tuple[str, bytes] | None:
    """The run.init_from checkpoint a fresh seed starts from (read on the driver)."""
    config = job.config
    if job.kind != "seed" or not config.init_from:
        return None
    seed = int(job.seed)  # type: ignore[arg-type]
    if RunFolder(Path(job.out)).seed(seed).checkpoint.exists():
        return None
    source = RunFolder(Path(config.init_from)).seed(seed)
    src = source.policy(config.init_policy)
    if not src.is_file():
        return None  # the seed's own check names what is missing
    return str(src.relative_to(source.path.parent)), src.read_bytes()


@contextlib.contextmanager
def _init_from_staged(init: tuple[str, bytes] | None, scratch: Path) -> Iterator[None]:
    """Let the seed read its run.init_from checkpoint from the copy the driver sent.

    The run config keeps its own init_from (the checkpoint records it); only the read is
    pointed at the copy. A Ray worker runs one task at a time, so the swap is not seen by
    anything else.
    """
    if init is None:
        yield
        return
    from hoapcom.app import actor_critic_seed

    write_bytes_atomic(scratch / "init" / init[0], init[1])
    original = actor_critic_seed.read_init_source

    def read(config: RunConfig, seed: int) -> Any:
        return original(config.replace(init_from=str(scratch / "init")), seed)

    actor_critic_seed.read_init_source = read  # type: ignore[assignment]
    try:
        yield
    finally:
        actor_critic_seed.read_init_source = original  # type: ignore[assignment]


def _run_remote_job(
    job: Job, files: dict[str, bytes], init: tuple[str, bytes] | None, q: Any
) -> SeedFailure | None:
    """A Ray task: run one job in a scratch folder, sending its files and reports to q."""
    with tempfile.TemporaryDirectory(prefix="hoapcom-job-") as tmp:
        root = Path(tmp) / "run"
        root.mkdir()
        for rel, data in files.items():
            write_bytes_atomic(root / rel, data)
        mirror = _Mirror(root)
        mirror.changes()  # the driver has these
        buffer: list[tuple[str, Any]] = []

        def flush() -> None:
            batch = buffer + [("file", c) for c in mirror.changes()]
            buffer.clear()
            if batch:
                q.put((job.key, batch))

        hook = job.on_episode

        def on_episode(seed: int, episode: int) -> None:
            flush()
            if hook is not None:
                hook(seed, episode)

        local = dataclasses.replace(job, out=str(root), parent_pid=None, on_episode=on_episode)
        with _init_from_staged(init, Path(tmp)):
            failure = run_job(local, lambda msg: buffer.append(("report", msg)))
        flush()
        if failure is not None:
            failure.message = failure.message.replace(str(root), job.out)
        return failure


def run_jobs(jobs: list[Job], workers: int, report: Report) -> list[SeedFailure]:
    """Run the jobs as Ray tasks, at most ``workers`` at a time; the driver writes their files.

    A task whose worker or node died is submitted again (up to MAX_RESUBMITS times) from the
    files the driver has: the seed continues from its last checkpoint, bit for bit.
    """
    ray = connect()
    from ray.exceptions import RayError, RayTaskError
    from ray.util.queue import Queue

    q = Queue(actor_options={"num_cpus": 0})
    task = ray.remote(num_cpus=1, max_retries=0)(_run_remote_job)
    by_key = {j.key: j for j in jobs}
    pending = deque(jobs)
    running: dict[Any, Job] = {}
    lost: dict[str, int] = {}
    failures: list[SeedFailure] = []

    def drain() -> None:
        n = q.qsize()
        if not n:
            return
        for key, batch in q.get_nowait_batch(n):
            for kind, item in batch:
                if kind == "file":
                    _apply(Path(by_key[key].out), item)
                else:
                    report(item)

    try:
        while pending or running:
            while pending and len(running) < workers:
                job = pending.popleft()
                running[task.remote(job, _stage_files(job), _stage_init(job), q)] = job
            done, _ = ray.wait(list(running), num_returns=1, timeout=0.25)
            drain()
            for ref in done:
                job = running.pop(ref)
                try:
                    failure = ray.get(ref)
                except RayTaskError as exc:
                    failure = SeedFailure(job.seed, "crash", type(exc).__name__, str(exc))
                except RayError as exc:  # the worker process or its node died
                    lost[job.key] = lost.get(job.key, 0) + 1
                    if lost[job.key] <= MAX_RESUBMITS:
                        _say(
                            f"the worker of {job.key} died ({_first_line(exc)}); it continues "
                            "from its last checkpoint on another worker"
                        )
                        drain()
                        pending.appendleft(job)
                        continue
                    failure = SeedFailure(job.seed, "crash", "WorkerDied", _first_line(exc))
                if failure is not None:
                    failures.append(failure)
        drain()
    finally:
        for ref in running:
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)
        with contextlib.suppress(Exception):
            q.shutdown()
    return failures
