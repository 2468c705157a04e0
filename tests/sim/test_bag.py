"""The second task, a strike at a hanging bag: the string is a pendulum of its length (closed
form), the score is the swing's (energy along the swing), the held CoM strikes it and stands,
and it is reached by name, preset and Gymnasium id."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pybullet as pb
import pytest
from hoapcom.sim.config import TaskConfig, WorldConfig
from hoapcom.sim.episode import PunchEnv, run_episode
from hoapcom.sim.errors import SimConfigError
from hoapcom.sim.policies import HoldPolicy
from hoapcom.sim.tasks import make_task, task_names
from hoapcom.sim.tasks.bag import BagTask, HangingBag

from hoapcom.robot import GRAVITY

BAG_WORLD = WorldConfig(ball_mass=0.5, ball_radius=0.06, merge_fixed_links=True)


@pytest.fixture(scope="module")
def bag_env():
    env = PunchEnv(
        TaskConfig(kind="bag", recovery_time=1.0, max_foot_tilt_deg=2.0), world=BAG_WORLD
    )
    yield env
    env.close()


def test_the_bag_is_a_pendulum_of_its_string_and_keeps_its_swing_energy(bag_env) -> None:
    env = bag_env
    world, bag = env.world, env.task.bag
    assert isinstance(bag, HangingBag)
    world.reset()
    # at rest where it was built, and it stays there (the string holds it, no lift)
    p0 = bag.position()
    for _ in range(40):
        world.step()
    assert np.linalg.norm(bag.position() - p0) < 1e-5
    assert bag.swing_speed() < 1e-3
    # a small push away from the robot (it cannot touch the robot before the release)
    v0 = 0.05
    pb.resetBaseVelocity(bag.body, [v0, 0.0, 0.0], [0, 0, 0], physicsClientId=world.client)
    xs, speeds, ts = [], [], []
    for _ in range(int(4.2 / world.config.control_dt)):
        world.step()
        xs.append(bag.position()[0] - p0[0])
        speeds.append(bag.swing_speed())
        ts.append(world.t)
    x = np.array(xs)
    # the crossings of the rest position, linearly interpolated: half a period apart
    i = np.nonzero(np.sign(x[:-1]) != np.sign(x[1:]))[0]
    t = np.array(ts)
    cross = t[i] + (t[i + 1] - t[i]) * x[i] / (x[i] - x[i + 1])
    # a point mass on a massless string, small amplitude: T = 2 pi sqrt(L / g); the amplitude
    # v0 sqrt(L / g) = 1.6 cm lengthens it by less than 0.01 %
    want = 2.0 * math.pi * math.sqrt(bag.string_length / GRAVITY)
    assert len(cross) >= 3  # 4.2 s: the crossings at T/2, T, 3T/2 and 2T
    period = 2.0 * float(np.mean(np.diff(cross)))
    assert period == pytest.approx(want, rel=0.01)
    # the swing speed (energy along the swing) is the push's, at every tick
    assert np.allclose(speeds, v0, rtol=0.01)


def test_the_held_com_strikes_the_bag_and_stands(bag_env) -> None:
    _, out = run_episode(bag_env, HoldPolicy())
    assert out.hit and not out.fell and not out.jumped
    assert 3.5 < out.hit_time < 4.0  # the stroke starts at 3.5 s
    # the score is the swing's momentum: five times the ball's mass, a slower bag
    assert out.momentum == pytest.approx(0.5 * out.ball_speed)
    assert 0.1 < out.momentum < 0.2
    assert out.ball_speed == pytest.approx(out.ball_speed_max, rel=0.01)
    # struck once: after the episode nothing of the robot touches it
    assert not bag_env.task.bag.touched()
    # the next episode starts as the first (the bag touchable again at the release)
    _, again = run_episode(bag_env, HoldPolicy())
    assert again.momentum == out.momentum


def test_the_bag_is_known_by_name_preset_and_gym_id() -> None:
    from hoapcom.sim.gym_env import gym_id

    from hoapcom.app.sources import PRESETS, preset_config

    assert "bag" in task_names()
    assert isinstance(make_task(TaskConfig(kind="bag")), BagTask)
    config = preset_config("bag")
    assert config.task.kind == "bag" and config.world.ball_mass == 0.5
    # the default's learner, rule and budget: only the task and the bag differ
    default = preset_config("cmaes")
    assert dataclasses.replace(default, task=config.task, world=config.world) == config
    assert dataclasses.replace(config.task, kind="punch") == default.task
    assert dataclasses.replace(config.world, ball_mass=0.1, ball_radius=0.04) == default.world
    # the task's own world settings are the preset's bag
    assert dataclasses.replace(default.world, **BagTask.world_settings) == config.world
    assert "bag" in PRESETS
    assert gym_id("bag") == "hoapcom/Bag-v0"


def test_a_string_that_swings_back_into_the_robot_within_the_episode_is_refused() -> None:
    class ShortString(BagTask):
        string_length = 0.5  # half a swing: pi sqrt(0.5 / g) = 0.71 s

    with pytest.raises(
        SimConfigError, match=r"ShortString.string_length = 0.5 m .* 0.71 s\) .* 1.00 s\)"
    ):
        ShortString(TaskConfig(kind="bag"))
    ShortString(TaskConfig(kind="bag", episode_length=4.2))  # 0.7 s after the stroke: fits
    with pytest.raises(SimConfigError, match=r"L >= 2.24 m"):
        BagTask(TaskConfig(kind="bag", episode_length=5.0))  # the 1 m string, 1.5 s


def test_an_env_of_the_bag_built_without_a_world_plays_the_bag_of_its_world_settings() -> None:
    gym = pytest.importorskip("gymnasium")
    import hoapcom.sim  # noqa: F401 - registers the ids

    env = gym.make("hoapcom/Bag-v0")
    try:
        world = env.unwrapped.punch_env.world_config
        assert (world.ball_mass, world.ball_radius) == (0.5, 0.06)
    finally:
        env.close()
    plain = PunchEnv(TaskConfig(kind="bag"), world=WorldConfig())  # a world given is kept
    try:
        assert plain.world_config.ball_mass == 0.1
    finally:
        plain.close()


def test_world_settings_that_the_world_does_not_have_are_refused() -> None:
    class Odd(BagTask):
        world_settings = {"bag_mass": 0.5}

    with pytest.raises(
        SimConfigError, match=r"Odd.world_settings: unknown WorldConfig field.*bag_mass"
    ):
        PunchEnv(Odd(TaskConfig(kind="bag")))


def test_a_run_of_the_bag_in_another_world_is_warned_of_with_the_fix() -> None:
    from hoapcom.app.sources import load_run_config, preset_config
    from hoapcom.app.train import _world_note

    assert _world_note(preset_config("bag")) is None
    assert _world_note(preset_config("cmaes")) is None  # the punch asks for no world
    config = load_run_config(overrides=["task.kind=bag"], base=preset_config("cmaes"))
    note = _world_note(config)
    assert note is not None and "world.ball_mass = 0.5" in note and "= 0.1" in note
    assert "--preset bag" in note and "--set world.ball_mass=0.5" in note
