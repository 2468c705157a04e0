"""A task is refused when its env is built if its arm references leave the arms' reach or
its objects overlap the robot at t = 0; the punch and the bag fit."""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest
from hoapcom.sim.config import TaskConfig, WorldConfig
from hoapcom.sim.episode import PunchEnv
from hoapcom.sim.errors import SimConfigError
from hoapcom.sim.task_checks import REACH_SLACK, arm_reach
from hoapcom.sim.tasks.punch import PunchTask

SHORT = TaskConfig(episode_length=3.7, punch_start=3.5)


def test_the_arm_reach_is_the_data_sheets_and_the_punch_aims_past_it_within_the_slack() -> None:
    env = PunchEnv(TaskConfig())  # the paper's punch, to 4.5 s
    try:
        ctl = env.controller
        joint, reach = arm_reach(ctl, "r_fist")
        # upper arm 0.101 m, forearm 0.1 m and the fist tip 0.048 m beyond the wrist
        assert ctl.kin.model.names[joint] == "r_shoulder_pitch"
        assert reach == pytest.approx(0.101 + 0.148, abs=1e-9)
        _, left = arm_reach(ctl, "l_fist")
        assert left == pytest.approx(reach, abs=1e-9)  # the mirrored arm
        root = ctl.torso_rotation.T @ ctl.kin.data.oMi[joint].translation
        holds = ctl.arm_holds
        farthest = max(
            np.linalg.norm(env.task.arm_targets(t, holds)[0][0] - root)
            for t in np.arange(0.0, 4.5, env.control_dt)
        )
    finally:
        env.close()
    # the punch reference peaks at q - p = 0.24 m (torso x) at the shoulder's y and z, and
    # the shoulder is at x = -0.034 m: 0.274 m from it, 1.10 x the reach, inside the slack
    assert farthest == pytest.approx(0.24 + 0.034, abs=1e-4)
    assert farthest / reach < REACH_SLACK


class Far(PunchTask):
    """The punch, its target scaled by ``scale`` from t > 3.6 s (mm taken for m, say)."""

    scale = 1000.0

    def arm_targets(self, t, holds):
        ((p, v),) = super().arm_targets(t, holds)
        return [(p * (self.scale if t > 3.6 else 1.0), v)]


class NotANumber(Far):
    scale = math.nan


class TwoTargets(PunchTask):
    def arm_targets(self, t, holds):
        return 2 * super().arm_targets(t, holds)


def test_a_reference_out_of_reach_or_not_a_number_or_miscounted_is_refused() -> None:
    with pytest.raises(SimConfigError, match=r"'r_fist' at t = 3.60\d s is 2\d\d\.\d+ m .*reach"):
        PunchEnv(Far(SHORT))
    with pytest.raises(SimConfigError, match=r"'r_fist' at t = 3.60\d s is position \[nan"):
        PunchEnv(NotANumber(SHORT))
    with pytest.raises(SimConfigError, match="2 targets for its 1 arm frames"):
        PunchEnv(TwoTargets(SHORT))


class BoxAtTheFist:
    """A world object that can touch the fist from the start, its centre at the fist tip."""

    contact_links = ("r_hand",)

    def build(self, world):
        world.kin.update(world.robot.standing, world.base_position0)
        tip = world.kin.position(world.robot.hand)
        c = world.client
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.01] * 3, physicsClientId=c)
        self.body = pb.createMultiBody(0.0, shape, basePosition=tip, physicsClientId=c)

    def on_physics_step(self):
        pass

    def save(self):
        return None

    def restore(self, state):
        pass


class Overlapping(PunchTask):
    def world_objects(self):
        return (*super().world_objects(), BoxAtTheFist())


def test_an_object_overlapping_the_robot_at_the_start_is_refused() -> None:
    with pytest.raises(SimConfigError, match=r"overlaps the robot's link 'r_\w+' by \d+\.\d mm"):
        PunchEnv(Overlapping(SHORT))


def test_an_intangible_object_may_overlap_the_robot_the_ball_at_a_gap_of_zero() -> None:
    env = PunchEnv(SHORT, world=WorldConfig(ball_gap=0.0))
    try:
        ball = env.task.ball
        assert ball.clearance(0.01) < 0.0  # the forearm's box reaches into it
        assert not env.world.touches_robot(ball.body)
    finally:
        env.close()


class BadShape(PunchTask):
    def arm_targets(self, t, holds):
        ((p, v),) = super().arm_targets(t, holds)
        return [(p[:2], v)]


class InfiniteVelocity(PunchTask):
    def arm_targets(self, t, holds):
        ((p, v),) = super().arm_targets(t, holds)
        return [(p, v + np.array([math.inf, 0.0, 0.0]) if t > 3.6 else v)]


def test_a_target_of_the_wrong_shape_or_not_finite_is_refused_by_name() -> None:
    with pytest.raises(SimConfigError, match=r"'r_fist' at t = 0.000 s .* give each as 3 finite"):
        PunchEnv(BadShape(SHORT))
    with pytest.raises(SimConfigError, match=r"at t = 3.60\d s .*velocity \[inf, "):
        PunchEnv(InfiniteVelocity(SHORT))
