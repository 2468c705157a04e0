"""A whole-body task, as the balanced episode plays it: the plug-in interface.

The episode (:class:`hoapcom.sim.episode.PunchEnv`) owns what every task shares: the world, the
balance controller with both feet fixed, the policy's 50 ms learning steps on the CoM x
velocity, the fall, jump and heel rules, the stand after the episode and the balance fields of
the :class:`~hoapcom.sim.outcome.Outcome`. A :class:`Task` adds what one task is, through a few
calls the episode makes at fixed points of every control tick and learning step:

===============================  ============================================================
``world_objects()``              the bodies it puts into the world (the punch: the ball)
``arm_frames(robot)``            the frames the null space tracks (the punch: the right fist)
``arm_targets(t, holds)``        their target positions and velocities at ``t`` (torso frame)
``before_physics(t, world)``     before each physics step: act on the task's objects
``after_tick(t, world, out)``    after it: read them (the punch: the first tick the ball moves)
``on_monitor(sensors, out)``     at every monitoring tick, with the world's sensors
``reward(t, world)``             a learning step's reward while the robot stands
``finish(world, out)``           at the episode's end, before the stand: the task's score
``target()``                     its target's position and velocity, for the recorders
===============================  ============================================================

A task instance plays in one env: :meth:`Task.world_objects` makes the objects that env's
world holds.

In the stand after the episode (``recovery_time``) the episode holds the arms at their targets
of ``t = episode_length`` with zero velocity; what the task reports is the episode's, not the
stand's. ``config`` is the :class:`~hoapcom.sim.config.TaskConfig` whose timing and rules the
episode reads; :meth:`Task.new_outcome` gives the outcome a task fills (its own subclass of
:class:`~hoapcom.sim.outcome.Outcome` for the fields only it reports).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from hoapcom.sim.config import TaskConfig
from hoapcom.sim.outcome import Outcome

from hoapcom.robot import Robot

if TYPE_CHECKING:
    from hoapcom.sim.world import Sensors, World, WorldObject

__all__ = ["ArmTarget", "Task"]

#: one arm's target: position (3,) m and velocity (3,) m/s in the torso frame
ArmTarget = tuple[np.ndarray, np.ndarray]


class Task(ABC):
    """A whole-body task of the balanced episode (module docstring)."""

    #: the task's name (``task.kind``)
    name: ClassVar[str]
    #: the world settings the task is made for (``world.*`` fields, e.g. its target's mass):
    #: an env built without a world configuration plays in ``WorldConfig(**world_settings)``
    world_settings: ClassVar[Mapping[str, Any]] = {}
    #: what the score (``outcome.momentum``) is the momentum of, as figures label it
    score_label: ClassVar[str] = "target momentum"

    def __init__(self, config: TaskConfig) -> None:
        self.config = config

    def new_outcome(self) -> Outcome:
        """A fresh outcome for an episode (a subclass adds the task's own fields)."""
        return Outcome()

    def world_objects(self) -> tuple[WorldObject, ...]:
        """The bodies the task puts into its env's world (none by default); called once."""
        return ()

    def target(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The target's position (3,) m and velocity (3,) m/s in the world now, for the
        recorders (None: the task has no target)."""
        return None

    @abstractmethod
    def arm_frames(self, robot: Robot) -> tuple[str, ...]:
        """The frames whose torso-frame positions the null space tracks."""

    @abstractmethod
    def arm_targets(self, t: float, holds: Sequence[np.ndarray]) -> list[ArmTarget]:
        """Per frame of :meth:`arm_frames`, its target at time ``t`` [s]; ``holds`` are the
        frames' positions when the episode started (torso frame)."""

    def before_physics(self, t: float, world: World) -> None:  # noqa: B027 - a hook
        """Before the physics of the control tick that starts at ``t`` (nothing by default)."""

    def after_tick(self, t: float, world: World, outcome: Outcome) -> None:  # noqa: B027
        """After the physics of a control tick; ``t`` is the time it ended at."""

    def on_monitor(self, sensors: Sensors, outcome: Outcome) -> None:  # noqa: B027
        """At a monitoring tick, with what the world's sensors read there."""

    @abstractmethod
    def reward(self, t: float, world: World) -> float:
        """The reward of the learning step that ended at ``t`` [s], the robot standing."""

    @abstractmethod
    def finish(self, world: World, outcome: Outcome) -> None:
        """The episode ended (at its length, or by a fall or jump): write the task's score
        (``outcome.momentum`` and the task's own fields)."""
