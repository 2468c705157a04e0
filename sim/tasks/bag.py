"""A right-fist strike at a hanging bag: a heavy pendulum target, scored by its swing.

The stroke is the punch's (the fist's x follows ``TaskConfig``'s punch reference, y and z
held), the target is not: a sphere hung on a string of :attr:`BagTask.string_length` from a
fixed point above it, at rest before the fist. Its mass, radius, contact and gap are the
world's ``ball_*`` settings, so the preset (``--preset bag``: a 0.5 kg bag, as in
:attr:`BagTask.world_settings`, the world of an env built without one) and the
``[uncertainty]`` ranges act on it as on the ball; the ball's lift that cancels gravity
(``world.ball_gravity_compensation``) is never applied, the string holds the bag.

A bag five times the ball's mass pushes back on the fist, and a pendulum's speed changes with
its swing, so the score is the swing's, not the speed at one instant: the momentum the bag has
at the bottom of its swing, ``m sqrt(|v|^2 + 2 g (z - z_rest))`` (energy conserved along the
swing, no air drag), read at the end of the episode. The reward of a learning step is the
paper's with this swing speed in place of the ball's, ``(t - 2.5 s) sqrt(|v|^2 + 2 g dz)``.

The bag is struck once. Half a swing must outlast the episode after the stroke starts (with the
1 m string, 1.00 s against 4.5 s - 3.5 s; a string too short for the episode is refused), and
from the episode's end on the bag no longer touches the robot, so a bag swinging back does not
strike the robot in the stand. ``ball_speed`` is the swing's speed at the end, as the score;
``ball_speed_max`` the bag's highest instantaneous speed, which the swing's bottom can lie
below. Gymnasium id: ``hoapcom/Bag-v0``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import pybullet as pb
from hoapcom.sim.ball import FloatingBall
from hoapcom.sim.errors import SimConfigError
from hoapcom.sim.outcome import Outcome
from hoapcom.sim.tasks.punch import PunchTask

from hoapcom.robot import GRAVITY

if TYPE_CHECKING:
    from hoapcom.sim.config import TaskConfig
    from hoapcom.sim.world import World

__all__ = ["BagTask", "HangingBag"]


class HangingBag(FloatingBall):
    """The ball's sphere, hung from a fixed point ``string_length`` above its rest position by
    a point-to-point constraint (a massless string that is never slack: the swing here stays
    far below the pivot's height), with no lift: the string holds it."""

    lifted = False

    def __init__(self, string_length: float) -> None:
        super().__init__()
        self.string_length = float(string_length)
        self.string = -1
        self.z_rest = 0.0

    def build(self, world: World) -> None:
        super().build(world)
        pivot = self.home + np.array([0.0, 0.0, self.string_length])
        self.string = pb.createConstraint(
            self.body,
            -1,
            -1,
            -1,
            pb.JOINT_POINT2POINT,
            [0.0, 0.0, 0.0],
            [0.0, 0.0, self.string_length],
            pivot.tolist(),
            physicsClientId=world.client,
        )
        self.z_rest = float(self.home[2])

    def swing_speed(self) -> float:
        """The bag's speed at the bottom of its swing [m/s]: ``sqrt(|v|^2 + 2 g (z - z_rest))``."""
        v = self.velocity()
        dz = self.position()[2] - self.z_rest
        return math.sqrt(max(0.0, float(v @ v) + 2.0 * GRAVITY * dz))


class BagTask(PunchTask):
    """The punch's stroke at a :class:`HangingBag` (module docstring)."""

    name = "bag"
    score_label = "bag swing momentum"
    #: a 0.5 kg bag of 6 cm radius, five times the ball's mass (the ``bag`` preset's world)
    world_settings: ClassVar[Mapping[str, Any]] = {"ball_mass": 0.5, "ball_radius": 0.06}
    #: the string's length [m]: half a swing (1.00 s) outlasts the episode after the stroke
    #: starts (1.0 s), so the bag does not come back within the episode
    string_length: ClassVar[float] = 1.0

    def __init__(self, config: TaskConfig) -> None:
        super().__init__(config)
        # the bag is struck after the stroke starts and comes back half a swing later: that
        # must not be within the episode (a second blow would enter the score)
        length = self.string_length
        half = math.pi * math.sqrt(length / GRAVITY) if length > 0 else 0.0
        window = config.episode_length - config.punch_start
        if not half >= window:
            raise SimConfigError(
                f"{type(self).__name__}.string_length = {length!r} m is out of range: half a swing "
                f"(pi sqrt(L / g) = {half:.2f} s) must outlast the episode after the stroke "
                f"starts (episode_length - punch_start = {window:.2f} s); allowed is "
                f"L >= {GRAVITY * (window / math.pi) ** 2:.2f} m, or a shorter episode",
                field="string_length",
                value=length,
            )
        self.ball = self.bag = HangingBag(self.string_length)

    def _ball_speed(self) -> float:
        return self.bag.swing_speed()

    def finish(self, world: World, outcome: Outcome) -> None:
        super().finish(world, outcome)  # the punch's score, with the swing speed (_ball_speed)
        # struck once: the bag swinging back does not strike the robot in the stand
        world.set_object_mask(self.bag.body, touches_robot=False)
