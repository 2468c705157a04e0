"""The punch's ball: a soft sphere floating before the right fist (docs/method.md 4, docs/sim.md).

A :class:`FloatingBall` is a world object (:class:`hoapcom.sim.world.WorldObject`): the world
builds it after the robot and before the settle, calls it at every physics step, and keeps its
state in every snapshot. The ball is intangible until the punch starts and the fist is behind
it (:meth:`FloatingBall.hold_or_release`); until then nothing touches it, and a lift that
cancels its weight (``world.ball_gravity_compensation``) keeps it where it is. Its mass,
radius, contact and gap are the ``world.ball_*`` settings.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar

import numpy as np
import pybullet as pb

from hoapcom.robot import GRAVITY

if TYPE_CHECKING:
    from hoapcom.sim.world import World

__all__ = ["FloatingBall"]

#: the robot links that can touch the ball (they get a collision shape)
STRIKER_LINKS = ("r_forearm", "r_hand")


class FloatingBall:
    """The soft ball before the fist (module docstring); ``body`` is its PyBullet body."""

    contact_links = STRIKER_LINKS
    #: whether the lift that cancels the ball's weight acts (where
    #: ``world.ball_gravity_compensation`` asks for it); a ball held otherwise sets it False
    lifted: ClassVar[bool] = True

    def __init__(self) -> None:
        self.world: World | None = None
        self.body = -1
        self.home = np.zeros(3)
        self.released = False
        self._lift: list[float] | None = None
        self._c = -1
        self._rest: tuple[float, ...] | None = None

    # -- the world object's part -------------------------------------------------------------
    def build(self, world: World) -> None:
        """Create the ball in ``world``, its surface ``ball_gap`` before the fist tip."""
        self.world = world
        cfg, c, robot = world.config, world.client, world.robot
        self._c = c
        world.kin.update(robot.standing, world.base_position0)
        fist = world.kin.position(robot.hand)
        self.home = fist + np.array([cfg.ball_gap + cfg.ball_radius, 0.0, 0.0])
        sphere = pb.createCollisionShape(pb.GEOM_SPHERE, radius=cfg.ball_radius, physicsClientId=c)
        self.body = pb.createMultiBody(
            cfg.ball_mass, sphere, basePosition=self.home, physicsClientId=c
        )
        pb.changeDynamics(
            self.body,
            -1,
            linearDamping=0.0,
            angularDamping=0.0,
            contactStiffness=cfg.ball_stiffness,
            contactDamping=cfg.ball_damping,
            lateralFriction=0.5,
            physicsClientId=c,
        )
        # The ball is intangible until the punch starts and the fist is behind it (release):
        # whatever the body does before the stroke cannot touch it (docs/sim.md).
        self._fist_link = world.carrier(robot.hand)
        off = world.frames[robot.hand][1][:3, 3]
        # the fist tip in its carrier link's frame (None: it is that link's origin)
        self._fist_offset = [float(x) for x in off] if off.any() else None
        self._strikers = tuple(sorted({world.carrier(n) for n in self.contact_links}))
        self.released = False
        world.set_object_mask(self.body, touches_robot=False)
        lift = cfg.ball_gravity_compensation and self.lifted
        self._lift = [0.0, 0.0, cfg.ball_mass * GRAVITY] if lift else None
        # Until the release nothing touches the ball and the lift cancels its weight exactly
        # (the same product m g on both sides), so it rests where it is: its position, read
        # once, is where the lift acts (bit-identical to reading it every physics step).
        self._rest_here()

    def on_physics_step(self) -> None:
        """The lift that cancels the ball's weight, at every physics step (if configured)."""
        if self._lift is not None:
            c = self._c
            pos = self._rest
            if pos is None:  # released: the ball may move, read where it is
                pos = pb.getBasePositionAndOrientation(self.body, physicsClientId=c)[0]
            pb.applyExternalForce(self.body, -1, self._lift, pos, pb.WORLD_FRAME, physicsClientId=c)

    def save(self) -> bool:
        """The part of a world snapshot that PyBullet's saveState does not hold: released?"""
        return self.released

    def restore(self, released: bool) -> None:
        """After PyBullet restored the physics: the collision mask and the lift's point."""
        assert self.world is not None
        self.world.set_object_mask(self.body, touches_robot=released)
        self.released = released
        self._rest_here()

    # -- the punch's part ------------------------------------------------------------------------
    def hold_or_release(self, t: float, punch_start: float) -> bool:
        """Release the ball (make it collide with fist and forearm) once ``t >= punch_start``, the
        fist tip is behind the ball's surface and no striker shape overlaps the ball; returns
        whether it is released.

        The overlap test matters: the fist tip is a point, the fist and forearm are boxes. A body
        that leans forward before the stroke puts the fist inside the (intangible) ball; when the
        fist draws back, its tip crosses the surface while the box still penetrates it, and a
        release then would let the contact spring launch the ball with the fist moving backward
        (a learner found and exploited exactly this, docs/reproduction.md).
        """
        if self.released:
            return True
        if t < punch_start:
            return False
        assert self.world is not None
        world, c = self.world, self.client
        st = pb.getLinkState(world.body, self._fist_link, physicsClientId=c)
        if self._fist_offset is None:
            fist_x = st[4][0]
        else:
            fist_x = pb.multiplyTransforms(st[4], st[5], self._fist_offset, [0, 0, 0, 1])[0][0]
        if fist_x < self.home[0] - world.config.ball_radius and self.clearance() > 0.0:
            world.set_object_mask(self.body, touches_robot=True)
            self.released = True
            self._rest = None
        return self.released

    def clearance(self, within: float = 0.0) -> float:
        """Smallest signed distance [m] between the ball and the striker links (fist, forearm).

        Negative: they overlap. Computed whatever the collision masks are; when nothing is closer
        than ``within`` [m] it returns ``inf`` (the ball is clear by more than that).
        """
        assert self.world is not None
        pts = pb.getClosestPoints(self.body, self.world.body, within, physicsClientId=self.client)
        d = [cp[8] for cp in pts if cp[4] in self._strikers]
        return min(d) if d else math.inf

    def position(self) -> np.ndarray:
        """(3,) m, world."""
        return np.array(pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)[0])

    def velocity(self) -> np.ndarray:
        """(3,) m/s, world."""
        return np.array(pb.getBaseVelocity(self.body, physicsClientId=self.client)[0])

    def touched(self) -> bool:
        """Whether the robot touches the ball now (distance <= 0: Bullet also reports points
        within its contact margin)."""
        assert self.world is not None
        cps = pb.getContactPoints(self.world.body, self.body, physicsClientId=self.client)
        return any(cp[8] <= 0.0 for cp in cps)

    @property
    def client(self) -> int:
        """The PyBullet client of its world."""
        assert self.world is not None
        return self.world.client

    def _rest_here(self) -> None:
        """Cache the position of a ball that is held (not released), else clear the cache."""
        self._rest = (
            None
            if self.released
            else pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)[0]
        )
