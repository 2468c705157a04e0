"""The numbers an episode hands its recorders at every tick: :class:`TickRecord` and
:class:`MonitorRecord`, and the :class:`Recorder` protocol that takes them.

The episode (:mod:`hoapcom.sim.episode`) builds the records from the numbers it computed for its
own verdicts; a recorder only reads them (:mod:`hoapcom.sim.trace` keeps them all,
:mod:`hoapcom.sim.video` draws frames).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

__all__ = ["MonitorRecord", "Recorder", "TickRecord"]


@dataclass(frozen=True)
class TickRecord:
    """One control tick as the episode saw it, after the physics step."""

    t: float  # s, the world's time after the tick
    v_ref_x: float  # m/s, the learner's action (NaN: hold, the CoM held by the outer loop)
    com_vel_cmd: np.ndarray  # (2,) m/s, world: the CoM velocity the balance stack commanded
    p_obj: np.ndarray  # (2,) m, world: the PID's ZMP objective
    zmp: np.ndarray  # (2,) m, world: the measured ZMP (NaN: no sole on the floor)
    zmp_margin: float  # m, its signed distance to the support polygon's edge (NaN: none)


@dataclass(frozen=True)
class MonitorRecord:
    """One monitoring tick (every ``env.monitor_every`` ticks): the measured robot and the
    task's target (:meth:`hoapcom.sim.task.Task.target`; the punch: the ball)."""

    t: float  # s
    com: np.ndarray  # (3,) m, world: the measured CoM
    com_margin: float  # m, its signed distance to the support polygon's edge (< -fall_margin: fell)
    tilt_deg: np.ndarray  # (2,) deg: the left and right soles' tilt from flat
    fist: np.ndarray  # (3,) m, world: the right fist
    ball: np.ndarray  # (3,) m, world: the target's centre (NaN: the task has none)
    ball_velocity: np.ndarray  # (3,) m/s, world
    q: np.ndarray  # (n,) rad: the measured joint angles (the robot's joint order)
    base_position: np.ndarray  # (3,) m, world: the torso's link frame
    base_quaternion: np.ndarray  # (4,) x, y, z, w


class Recorder(Protocol):
    """What the episode calls when recorders are attached (``env.recorders``); ``env`` is the
    :class:`~hoapcom.sim.episode.PunchEnv` that plays."""

    def on_tick(self, env: Any, record: TickRecord) -> None: ...

    def on_monitor(self, env: Any, record: MonitorRecord) -> None: ...
