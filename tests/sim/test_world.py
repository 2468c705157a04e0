"""hoapcom.sim.world: the simulated gravity is the controller's (one constant,
hoapcom.robot.GRAVITY)."""

from __future__ import annotations

import math

import pybullet as pb
from hoapcom.sim.ball import FloatingBall
from hoapcom.sim.world import World

from hoapcom.control.balance import G
from hoapcom.control.pendulum import capture_point


def test_the_world_falls_with_the_controllers_gravity() -> None:
    world = World()
    try:
        p = pb.getPhysicsEngineParameters(physicsClientId=world.client)
    finally:
        world.close()
    assert (p["gravityAccelerationX"], p["gravityAccelerationY"]) == (0.0, 0.0)
    assert p["gravityAccelerationZ"] == -G
    # the capture point's default g is the same: x + v sqrt(h / g)
    assert capture_point(0.0, 1.0, G) == 1.0
    assert capture_point(0.0, 1.0, 0.25) == math.sqrt(0.25 / G)


def test_the_held_ball_rests_exactly_where_it_was_placed() -> None:
    """World.step reads the held ball's position once: it must not move until its release
    (the lift cancels its weight to the last bit, nothing touches it)."""
    ball = FloatingBall()
    world = World(objects=(ball,))
    try:
        world.reset()
        home = pb.getBasePositionAndOrientation(ball.body, physicsClientId=world.client)
        for _ in range(200):  # 1 s of ticks with the ball held
            world.step()
            assert not ball.released
        now = pb.getBasePositionAndOrientation(ball.body, physicsClientId=world.client)
        vel = pb.getBaseVelocity(ball.body, physicsClientId=world.client)
    finally:
        world.close()
    assert now == home  # bit for bit, position and orientation
    assert vel == ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
