"""The one seed loop every learner kind trains through, and a seed's final evaluation.

A seed trains as :func:`run_seed`: lock the seed folder, read its checkpoint (or start fresh),
rewrite the live tables from it, then take *steps* until the learner has its episodes. What a
step is comes from the learner kind, a :class:`SeedStrategy`:

- the actor-critic (:mod:`hoapcom.app.actor_critic_seed`): one episode, played in this
  process, the learner updating online, and every ``run.eval_every`` episodes a
  deterministic play;
- an episodic learner (:mod:`hoapcom.app.episodic_seed`): one generation, whose weight
  vectors the step *yields* as a batch for a rollout executor and whose plays it is sent
  back.

So :func:`run_seed` is a generator of batches: an episodic seed's driver keeps the batches of
all seeds in flight on one executor, and an actor-critic seed, whose steps ask for no batch,
is run by :func:`consume`. After every step the loop adds the step's rows to the tables, tells
its callbacks (:class:`SeedCallback`, for example the best-play record of
:mod:`hoapcom.app.best_play`), writes the checkpoint when the strategy says it is due, appends
the rows to the live CSVs and reports the step's progress event. The checkpoint holds the
learner, both tables, the wall time and every callback's state, so a resume continues bit for
bit.

When a seed has its episodes, :func:`finish_seed` writes ``seed_N/final_eval.json`` (the one
writer of it, :func:`write_final_eval`) and hands the seed to the run's selections.
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Generator, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from hoapcom.app.checkpoints import Restorer, SeedState, load_seed_state, save_seed_state
from hoapcom.app.config import RunConfig
from hoapcom.app.events import ProgressEvent, Report, SeedStarted
from hoapcom.app.rollouts import Entry, Play
from hoapcom.app.run_folder import (
    EVAL_COLUMNS,
    METRICS_COLUMNS,
    RunFolder,
    csv_text,
    finite_json,
    flock,
    fmt_cell,
    read_play_record,
    seed_dir,
    write_json_atomic,
    write_text_atomic,
)
from hoapcom.app.selections import PlayFn, SeedRecord, selections_done, write_selections

__all__ = [
    "Batches",
    "PlayedPolicy",
    "SeedCallback",
    "SeedStrategy",
    "Step",
    "consume",
    "final_eval_done",
    "finish_seed",
    "run_seed",
    "seed_done",
    "seed_folder",
    "write_final_eval",
]

#: a seed's training as a generator: yields the batches of weight vectors it wants played, is
#: sent their plays in the same order
Batches = Generator[list[Entry], list[Play], None]


@dataclass(frozen=True)
class PlayedPolicy:
    """One play of known weights, as an evals.csv row (what a callback may keep)."""

    theta: Any  # the policy's weights
    row: list[Any]  # EVAL_COLUMNS; episode = the play's training-episode index
    what: str  # "candidate" or "mean"


@dataclass
class Step:
    """What one step of a seed added: its table rows, its time, its event."""

    rows: list[list[Any]]  # new metrics.csv rows
    evals: list[list[Any]]  # new evals.csv rows
    wall: float  # its share of the training wall time [s]
    events: list[ProgressEvent]  # reported after the step's checkpoint
    index: int  # the episode's index (actor-critic) or the generation count (episodic)
    plays: list[PlayedPolicy] = field(default_factory=list)  # plays of known weights
    eval_learners: list[dict[str, Any] | None] = field(default_factory=list)  # per eval row


class SeedCallback(Protocol):
    """Told every step of a seed; its state goes into the seed's checkpoint under ``key``."""

    key: str

    def on_step(self, step: Step) -> None:
        """A step was taken (before its checkpoint is written)."""

    def state(self) -> Any:
        """What to keep in the checkpoint (None: nothing)."""


class SeedStrategy(Restorer, Protocol):
    """A learner kind's part of the seed loop (its fresh learner and a checkpoint's restore
    are :class:`hoapcom.app.checkpoints.Restorer`'s)."""

    def done(self, state: SeedState) -> bool:
        """Whether the seed has trained all its episodes."""

    def step(self, state: SeedState) -> Generator[list[Entry], list[Play], Step]:
        """Train one step; yields the batches it wants played (none: it plays in-process)."""

    def checkpoint_due(self, state: SeedState, step: Step) -> bool:
        """Whether the checkpoint is written after this step."""


@contextmanager
def seed_folder(out: Path, seed: int) -> Iterator[Path]:
    """The seed's folder, created and locked for the duration (a second process waits 60 s)."""
    sdir = seed_dir(out, seed)
    sdir.mkdir(parents=True, exist_ok=True)
    with flock(sdir / ".lock", f"seed folder {sdir}", wait_s=60.0):
        yield sdir


def _append(path: Path, rows: list[list[Any]]) -> None:
    if not rows:
        return
    with path.open("a", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        for r in rows:
            w.writerow([fmt_cell(v) for v in r])


def run_seed(
    out: Path,
    config: RunConfig,
    seed: int,
    strategy: SeedStrategy,
    report: Report,
    *,
    learner_type: type,
    callbacks: Callable[[SeedState], list[SeedCallback]] = lambda st: [],
    live_evals: bool = True,
    stop: Callable[[], bool] | None = None,
    on_step: Callable[[int, int], None] | None = None,
) -> Batches:
    """Train seed ``seed`` to its episodes from its checkpoint, one step at a time.

    ``callbacks(state)`` builds the seed's callbacks from the state read (each restores its own
    part of the checkpoint). ``live_evals``: keep ``seed_N/evals.csv`` live (the actor-critic
    without ``run.eval_every`` writes none). ``stop()`` is asked before each step (True: end
    here, the checkpoint is on disk). ``on_step(seed, step.index)`` is called after each step
    (tests). The seed folder stays locked until the generator ends or is closed.
    """
    with seed_folder(out, seed):
        st = load_seed_state(out, config, seed, strategy, learner_type)
        kept = callbacks(st)
        # The live tables restart from the checkpoint: rows after it are replayed identically.
        own = RunFolder(out).seed(seed)
        write_text_atomic(own.metrics_csv, csv_text(METRICS_COLUMNS, st.rows))
        if live_evals:
            write_text_atomic(own.evals_csv, csv_text(EVAL_COLUMNS, st.evals))
        report(SeedStarted(seed, st.episodes))
        while not strategy.done(st):
            if stop is not None and stop():
                return
            step = yield from strategy.step(st)
            st.rows += step.rows
            st.evals += step.evals
            st.eval_learners += step.eval_learners
            st.wall += step.wall
            for cb in kept:
                cb.on_step(step)
            if strategy.checkpoint_due(st, step):
                kept_states = {cb.key: cb.state() for cb in kept}
                save_seed_state(out, config, seed, st, kept_states)
            _append(own.metrics_csv, step.rows)
            _append(own.evals_csv, step.evals)
            for event in step.events:
                report(event)
            if on_step is not None:
                on_step(seed, step.index)


def consume(steps: Batches) -> None:
    """Run a seed whose steps play in this process (they ask for no batch)."""
    for batch in steps:  # a strategy bug
        steps.close()
        raise RuntimeError(f"an in-process seed asked for a batch of {len(batch)} plays")


def write_final_eval(
    out: Path,
    config: RunConfig,
    seed: int,
    episode: int,
    played: tuple[dict[str, Any], dict[str, list[Any]]],
    paper_rule: dict[str, Any] | None = None,
) -> None:
    """``seed_N/final_eval.json``: the final policy's play (outcome, trajectory) under the run's
    rules, and, if given, its play under the paper's own rule (``paper_rule``)."""
    outcome, trajectory = played
    record: dict[str, Any] = {
        "seed": seed,
        "episode": episode,
        "outcome": outcome,
        "trajectory": trajectory,
        "state_x_range_m": list(config.state_x_range_m),
        **config.play_settings(),
    }
    if paper_rule is not None:
        record["paper_rule"] = paper_rule
    write_json_atomic(RunFolder(out).seed(seed).final_eval_json, finite_json(record))


def final_eval_done(
    out: Path, config: RunConfig, seed: int, episode: int, *, paper_rule: bool = False
) -> bool:
    """Whether final_eval.json is there for this episode count and these settings (and, with
    ``paper_rule``, holds the play under the paper's rule)."""
    path = RunFolder(out).seed(seed).final_eval_json
    d = read_play_record(path, episode, config.play_settings())
    return d is not None and (not paper_rule or "paper_rule" in d)


def seed_done(
    out: Path, config: RunConfig, seed: int, episode: int, *, paper_rule: bool = False
) -> bool:
    """Whether the final evaluation and every selection are written for this episode count."""
    return final_eval_done(out, config, seed, episode, paper_rule=paper_rule) and selections_done(
        out, config, seed, episode
    )


def finish_seed(
    out: Path,
    config: RunConfig,
    seed: int,
    st: SeedState,
    play: PlayFn,
    *,
    final_policy: Any,
    evaluate: bool = True,
    paper_rule: Callable[[Any], dict[str, Any]] | None = None,
    best_play: dict[str, Any] | None = None,
) -> None:
    """A trained seed's end: with ``evaluate``, ``play(final_policy)`` becomes its final
    evaluation (if it is not there yet), with ``paper_rule(final_policy)`` (the play under the
    paper's rule, as final_eval.json's ``paper_rule`` record) beside it when given; then the
    run's selections get the seed (without ``evaluate``: only those that play no episode);
    ``best_play``: the seed's best standing play, as :mod:`hoapcom.app.best_play` keeps it."""
    paper = paper_rule is not None
    if evaluate and not final_eval_done(out, config, seed, st.episodes, paper_rule=paper):
        played = play(final_policy)
        record = None if paper_rule is None else paper_rule(final_policy)
        write_final_eval(out, config, seed, st.episodes, played, record)
    rec = SeedRecord(
        out,
        config,
        seed,
        st.learner.state_dict(),
        st.rows,
        st.evals,
        st.wall,
        play,
        eval_learners=st.eval_learners,
        best_play=best_play,
    )
    write_selections(rec, evaluate)
