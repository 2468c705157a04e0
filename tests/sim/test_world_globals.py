"""hoapcom.sim.world: Bullet's process-global engine settings (contactBreakingThreshold) are set
by every World, so what another PyBullet client of the process sets does not change its
episodes."""

from __future__ import annotations

import pybullet as pb
import pytest
from hoapcom.sim.config import TaskConfig
from hoapcom.sim.episode import PunchEnv, run_episode
from hoapcom.sim.policies import HoldPolicy
from hoapcom.sim.world import PROCESS_GLOBALS

# a short hold episode that still strikes the ball (the contact the threshold matters most for)
SHORT = TaskConfig(policy_start=0.05, punch_start=0.1, episode_length=0.5)


def _momentum(env: PunchEnv) -> float:
    _, outcome = run_episode(env, HoldPolicy())
    assert outcome.hit and not (outcome.fell or outcome.jumped)
    return outcome.momentum


@pytest.fixture
def other_client():
    """A third PyBullet client of the process, as another library would open."""
    c = pb.connect(pb.DIRECT)
    yield c
    pb.setPhysicsEngineParameter(**PROCESS_GLOBALS, physicsClientId=c)  # leave the defaults
    pb.disconnect(c)


def _change_the_global(client: int) -> None:
    pb.setPhysicsEngineParameter(contactBreakingThreshold=0.001, physicsClientId=client)


def test_the_process_globals_are_bullets_defaults() -> None:
    assert PROCESS_GLOBALS == {"contactBreakingThreshold": 0.02, "enableFileCaching": 1}


def test_a_global_set_by_another_client_does_not_change_what_a_world_plays(other_client) -> None:
    first = PunchEnv(SHORT)
    try:
        before = _momentum(first)
        _change_the_global(other_client)
        second = PunchEnv(SHORT)  # built (and settled) after the change
        try:
            assert _momentum(second) == before
        finally:
            second.close()
        # the first world sets the globals again when its next episode starts
        _change_the_global(other_client)
        assert _momentum(first) == before
        # the check of the test: changed during the episode, the threshold does change it
        first.disturbance = lambda t, w: _change_the_global(other_client)
        assert _momentum(first) != before
        first.disturbance = None
        assert _momentum(first) == before
    finally:
        first.close()
