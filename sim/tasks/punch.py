"""The paper's task: a right-fist punch at a soft ball floating before the fist.

The fist's x follows the punch reference of :class:`~hoapcom.sim.config.TaskConfig` (the
paper's ``p sin(2 pi f (t - t_punch)) + q`` in the torso frame, y and z held); the ball is
intangible until the punch starts and the fist is behind it (:meth:`World.hold_or_release_ball
<hoapcom.sim.world.World.hold_or_release_ball>`); the reward of a learning step is
``(t - 2.5 s) |v_ball|`` (docs/method.md 5) and the score the ball's momentum at the end of the
episode.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pybullet as pb
from hoapcom.sim.outcome import Outcome
from hoapcom.sim.task import ArmTarget, Task

from hoapcom.robot import Robot

if TYPE_CHECKING:
    from hoapcom.sim.world import Sensors, World

__all__ = ["PunchOutcome", "PunchTask"]


@dataclass
class PunchOutcome(Outcome):
    """A punch's outcome: the balance fields, the ball's momentum, and the ball's speed."""

    ball_speed: float = 0.0  # m/s, at the end of the episode
    ball_speed_max: float = 0.0  # m/s, maximum over the episode


def _ball_speed(world: World) -> float:
    bv, _ = pb.getBaseVelocity(world.ball, physicsClientId=world.client)
    return math.sqrt(bv[0] ** 2 + bv[1] ** 2 + bv[2] ** 2)


class PunchTask(Task):
    """The right-fist punch at the floating ball (module docstring)."""

    name = "punch"

    def new_outcome(self) -> PunchOutcome:
        return PunchOutcome()

    def arm_frames(self, robot: Robot) -> tuple[str, ...]:
        return (robot.hand,)

    def arm_targets(self, t: float, holds: Sequence[np.ndarray]) -> list[ArmTarget]:
        cfg, hold = self.config, holds[0]
        target = np.array([cfg.fist_reference(t), hold[1], hold[2]])
        return [(target, np.array([cfg.fist_reference_velocity(t), 0.0, 0.0]))]

    def before_physics(self, t: float, world: World) -> None:
        world.hold_or_release_ball(t, self.config.punch_start)

    def after_tick(self, t: float, world: World, outcome: Outcome) -> None:
        if world.ball_released and not outcome.hit:
            # the ball rests until something touches it: the first tick it moves is the hit (a
            # stiff contact can begin and end between two ticks, so contacts alone miss it)
            bv = pb.getBaseVelocity(world.ball, physicsClientId=world.client)[0]
            if bv[0] * bv[0] + bv[1] * bv[1] + bv[2] * bv[2] > 1e-8:
                outcome.hit = True
                outcome.hit_time = t

    def on_monitor(self, sensors: Sensors, outcome: Outcome) -> None:
        assert isinstance(outcome, PunchOutcome)
        speed = float(np.linalg.norm(sensors.ball_velocity))
        outcome.ball_speed_max = max(outcome.ball_speed_max, speed)

    def reward(self, t: float, world: World) -> float:
        return (t - self.config.reward_time_offset) * _ball_speed(world)

    def finish(self, world: World, outcome: Outcome) -> None:
        assert isinstance(outcome, PunchOutcome)
        speed = _ball_speed(world)
        outcome.ball_speed = speed
        outcome.momentum = world.config.ball_mass * speed
