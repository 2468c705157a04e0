"""What a played episode looked like, tick by tick: :class:`EpisodeTrace`.

A recorder is attached to a :class:`~hoapcom.sim.episode.PunchEnv` (``env.recorders``) and the
episode hands it, at every control tick and at every monitoring tick, the numbers it computed
itself for its verdicts: the measured ZMP and its margin to the support polygon, the learner's
action and the CoM velocity the balance stack commanded, the measured CoM and its margin, each
sole's tilt, the fist and the ball, the joint angles and the base pose. Nothing is recomputed:
the traces are the episode's own numbers, and a recorder only reads them, so an episode with
recorders is the same episode, bit for bit, as one without (it is played from its start rather
than from the shared start, with the same numbers).

:func:`record_episode` plays one episode with an :class:`EpisodeTrace` attached and returns it
with the transitions and the outcome; :mod:`hoapcom.sim.video` and the figures read it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from hoapcom.sim.episode import PunchEnv, run_episode
from hoapcom.sim.records import MonitorRecord, Recorder, TickRecord

if TYPE_CHECKING:
    from hoapcom.sim.outcome import Outcome, Transition
    from hoapcom.sim.policies import Policy

__all__ = ["EpisodeTrace", "Recorder", "TickRecord", "MonitorRecord", "record_episode"]


@dataclass
class EpisodeTrace:
    """Every tick of one episode; arrays by :meth:`arrays`. Attach with ``env.recorders``."""

    ticks: list[TickRecord] = field(default_factory=list)
    monitors: list[MonitorRecord] = field(default_factory=list)

    def on_tick(self, env: PunchEnv, record: TickRecord) -> None:
        self.ticks.append(record)

    def on_monitor(self, env: PunchEnv, record: MonitorRecord) -> None:
        self.monitors.append(record)

    def arrays(self) -> dict[str, np.ndarray]:
        """The records as arrays: ``tick_*`` (one row per control tick) and ``mon_*`` (one per
        monitoring tick), named after the record fields."""
        if not self.ticks or not self.monitors:
            raise ValueError("EpisodeTrace.arrays: nothing recorded (play an episode first)")
        out: dict[str, np.ndarray] = {}
        for prefix, rows in (("tick", self.ticks), ("mon", self.monitors)):
            for name in rows[0].__dataclass_fields__:
                out[f"{prefix}_{name}"] = np.array([getattr(r, name) for r in rows], dtype=float)
        return out


@dataclass(frozen=True)
class RecordedEpisode:
    """:func:`record_episode`'s result: the trace, the transitions, the outcome and the frame."""

    trace: EpisodeTrace
    transitions: list[Transition]
    outcome: Outcome
    polygon: np.ndarray  # (m, 2) m, world: the support polygon the margins are measured to
    com0: np.ndarray  # (3,) m, world: the measured CoM at t = 0
    episode_length: float  # s: after it, the stand (task.recovery_time)
    recovery_time: float  # s
    max_foot_tilt_deg: float  # deg: the heel rule (0: off)
    fall_margin: float  # m
    extra: dict[str, Any] = field(default_factory=dict)
    score_label: str = "ball momentum"  # what outcome.momentum is of (the task's score_label)


def record_episode(
    env: PunchEnv, policy: Policy, recorders: tuple[Recorder, ...] = ()
) -> RecordedEpisode:
    """Play one episode of ``env`` with ``policy``, traced, plus any other ``recorders``.

    The episode is played through :func:`hoapcom.sim.episode.run_episode`, from its start (a
    recorder sees every tick), and gives the same transitions and outcome as without recorders.
    """
    trace = EpisodeTrace()
    before = env.recorders
    env.recorders = (trace, *recorders)
    try:
        transitions, outcome = run_episode(env, policy)
    finally:
        env.recorders = before
    task = env.task.config
    return RecordedEpisode(
        trace=trace,
        transitions=transitions,
        outcome=outcome,
        polygon=np.array(env.polygon, dtype=float),
        com0=np.array(env.com0, dtype=float),
        episode_length=float(task.episode_length),
        recovery_time=float(task.recovery_time),
        max_foot_tilt_deg=float(task.max_foot_tilt_deg),
        fall_margin=float(task.fall_margin),
        score_label=env.task.score_label,
    )
