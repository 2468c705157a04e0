"""The paper's task: a right-fist punch at a soft ball floating before the fist.

The fist's x follows the punch reference of :class:`~hoapcom.sim.config.TaskConfig` (the
paper's ``p sin(2 pi f (t - t_punch)) + q`` in the torso frame, y and z held); the ball
(:class:`~hoapcom.sim.ball.FloatingBall`) is intangible until the punch starts and the fist is
behind it; the reward of a learning step is ``(t - 2.5 s) |v_ball|`` (docs/method.md 5) and
the score the ball's momentum at the end of the episode.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pybullet as pb
from hoapcom.sim.ball import FloatingBall
from hoapcom.sim.config import TaskConfig
from hoapcom.sim.errors import SimConfigError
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


class PunchTask(Task):
    """The right-fist punch at the floating ball (module docstring)."""

    name = "punch"
    score_label = "ball momentum"

    def __init__(self, config: TaskConfig) -> None:
        super().__init__(config)
        self.ball = FloatingBall()

    def new_outcome(self) -> PunchOutcome:
        return PunchOutcome()

    def world_objects(self) -> tuple[FloatingBall, ...]:
        if self.ball.world is not None:
            raise SimConfigError(
                "this PunchTask already plays in a world: give each env its own task "
                "(PunchTask(config))"
            )
        return (self.ball,)

    def target(self) -> tuple[np.ndarray, np.ndarray]:
        return self.ball.position(), self.ball.velocity()

    def _ball_speed(self) -> float:
        bv, _ = pb.getBaseVelocity(self.ball.body, physicsClientId=self.ball.client)
        return math.sqrt(bv[0] ** 2 + bv[1] ** 2 + bv[2] ** 2)

    def arm_frames(self, robot: Robot) -> tuple[str, ...]:
        return (robot.hand,)

    def arm_targets(self, t: float, holds: Sequence[np.ndarray]) -> list[ArmTarget]:
        cfg, hold = self.config, holds[0]
        target = np.array([cfg.fist_reference(t), hold[1], hold[2]])
        return [(target, np.array([cfg.fist_reference_velocity(t), 0.0, 0.0]))]

    def before_physics(self, t: float, world: World) -> None:
        self.ball.hold_or_release(t, self.config.punch_start)

    def after_tick(self, t: float, world: World, outcome: Outcome) -> None:
        if self.ball.released and not outcome.hit:
            # the ball rests until something touches it: the first tick it moves is the hit (a
            # stiff contact can begin and end between two ticks, so contacts alone miss it)
            bv = pb.getBaseVelocity(self.ball.body, physicsClientId=world.client)[0]
            if bv[0] * bv[0] + bv[1] * bv[1] + bv[2] * bv[2] > 1e-8:
                outcome.hit = True
                outcome.hit_time = t

    def on_monitor(self, sensors: Sensors, outcome: Outcome) -> None:
        assert isinstance(outcome, PunchOutcome)
        speed = float(np.linalg.norm(self.ball.velocity()))
        outcome.ball_speed_max = max(outcome.ball_speed_max, speed)

    def reward(self, t: float, world: World) -> float:
        return (t - self.config.reward_time_offset) * self._ball_speed()

    def finish(self, world: World, outcome: Outcome) -> None:
        assert isinstance(outcome, PunchOutcome)
        speed = self._ball_speed()
        outcome.ball_speed = speed
        outcome.momentum = world.config.ball_mass * speed
