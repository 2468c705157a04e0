"""A task is a plug-in of the episode: the hooks are called where hoapcom.sim.task says, the
punch played through them is the paper's episode, and a task that is not a punch plays too."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pybullet as pb
import pytest
from hoapcom.sim.config import TaskConfig, WorldConfig
from hoapcom.sim.episode import PunchEnv, run_episode
from hoapcom.sim.outcome import Outcome
from hoapcom.sim.policies import HoldPolicy
from hoapcom.sim.task import ArmTarget, Task
from hoapcom.sim.tasks.punch import PunchOutcome, PunchTask

from hoapcom.robot import Robot

SHORT = TaskConfig(episode_length=3.7, punch_start=3.5, recovery_time=0.2)


class CallLog(PunchTask):
    """The punch, logging the hooks' calls (it changes nothing)."""

    def __init__(self, config: TaskConfig) -> None:
        super().__init__(config)
        self.calls: list[tuple[str, float]] = []

    def before_physics(self, t, world) -> None:
        self.calls.append(("before", t))
        super().before_physics(t, world)

    def after_tick(self, t, world, outcome) -> None:
        self.calls.append(("after", t))
        super().after_tick(t, world, outcome)

    def reward(self, t, world) -> float:
        self.calls.append(("reward", t))
        return super().reward(t, world)

    def finish(self, world, outcome) -> None:
        self.calls.append(("finish", world.t))
        super().finish(world, outcome)


def test_the_hooks_are_called_once_per_tick_and_step_and_the_score_before_the_stand() -> None:
    log = CallLog(SHORT)
    env = PunchEnv(log)
    try:
        transitions, out = run_episode(env, HoldPolicy())
        dt = env.control_dt
    finally:
        env.close()
    plain = PunchEnv(SHORT)
    try:
        _, want = run_episode(plain, HoldPolicy())
    finally:
        plain.close()
    assert isinstance(out, PunchOutcome) and out.to_dict() | {
        "wall_seconds": 0
    } == want.to_dict() | {"wall_seconds": 0}
    calls = [c for c in log.calls if c[0] in ("before", "after")]
    # the episode's ticks from the standing start and the stand's, each a before and an after
    # one control tick apart
    pairs = list(zip(calls[::2], calls[1::2], strict=True))
    assert all(a[0] == "before" and b[0] == "after" for a, b in pairs)
    assert all(b[1] == pytest.approx(a[1] + dt) for a, b in pairs)
    n_ticks = round((SHORT.episode_length + SHORT.recovery_time) / dt)
    assert len(calls) == 2 * n_ticks
    rewards = [t for name, t in log.calls if name == "reward"]
    assert len(rewards) == len(transitions)  # one per learning step, the robot standing
    (finish,) = [i for i, c in enumerate(log.calls) if c[0] == "finish"]
    # the score is read at the episode's end, before the stand's ticks
    assert log.calls[finish][1] == pytest.approx(SHORT.episode_length)
    stand = [c for c in log.calls[finish:] if c[0] == "before"]
    assert len(stand) == round(SHORT.recovery_time / dt)


class Reach(Task):
    """Not a punch: the left fist reaches 2 cm forward and is scored by how close it gets."""

    name = "reach"

    def arm_frames(self, robot: Robot) -> tuple[str, ...]:
        return ("l_fist",)

    def arm_targets(self, t: float, holds: Sequence[np.ndarray]) -> list[ArmTarget]:
        return [(holds[0] + np.array([0.02, 0.0, 0.0]), np.zeros(3))]

    def reward(self, t: float, world) -> float:
        return -float(np.linalg.norm(self._fist(world) - self.goal))

    def finish(self, world, outcome: Outcome) -> None:
        outcome.momentum = 0.0

    def _fist(self, world) -> np.ndarray:
        link = world.carrier("l_fist")
        return np.array(pb.getLinkState(world.body, link, physicsClientId=world.client)[4])


def test_a_task_that_is_not_a_punch_plays_through_the_same_episode() -> None:
    """The measured left hand (PyBullet's link state, not the controller's model) moves 2 cm
    forward and stays there; the ball is never released, the right arm is not tracked."""
    task = Reach(TaskConfig(episode_length=1.5, punch_start=1.2, recovery_time=0.0))
    env = PunchEnv(task, world=WorldConfig())
    try:
        # where the fist stands in the settled world, before the episode's first tick (the
        # arms follow the task from t = 0); the torso does not turn
        start = task._fist(env.world)
        task.goal = start + np.array([0.02, 0.0, 0.0])
        transitions, out = run_episode(env, HoldPolicy())
        assert env.controller.arms == ("l_fist",)
        end = task._fist(env.world)
    finally:
        env.close()
    assert not out.fell and not out.jumped and not out.hit
    assert type(out) is Outcome and out.momentum == 0.0
    assert np.linalg.norm(end - task.goal) < 2e-3  # within 2 mm of the 2 cm reach
    assert -transitions[-1].reward == pytest.approx(np.linalg.norm(end - task.goal))


def test_a_world_without_objects_has_no_ball_and_only_the_soles_touch_anything() -> None:
    from hoapcom.sim.world import World

    with World() as w:
        shaped = {
            w.link_names[link]
            for link in range(-1, pb.getNumJoints(w.body, physicsClientId=w.client))
            if pb.getCollisionShapeData(w.body, link, physicsClientId=w.client)
        }
        assert shaped == {"l_sole", "r_sole"} and w.tool_links == ()
        assert pb.getNumBodies(physicsClientId=w.client) == 2  # the floor and the robot
        snap = w.save()
        assert snap[2] == ()  # no object state in a snapshot
        w.restore(snap)


def test_a_task_plays_in_one_env() -> None:
    from hoapcom.sim.errors import SimConfigError

    task = PunchTask(SHORT)
    env = PunchEnv(task)
    try:
        with pytest.raises(SimConfigError, match="give each env its own task"):
            PunchEnv(task)
    finally:
        env.close()


def test_tasks_are_found_by_name_or_import_path_and_an_unknown_one_lists_the_known() -> None:
    from hoapcom.sim.tasks import UnknownTaskError, check_kind, make_task, task_class, task_names

    assert "punch" in task_names() and task_class("punch") is PunchTask
    check_kind("punch")
    check_kind("tests.sim.test_task:Reach")
    with pytest.raises(UnknownTaskError, match=r"known: (\w+, )*punch\b"):
        check_kind("box")
    assert isinstance(make_task(TaskConfig()), PunchTask)
    assert task_class("tests.sim.test_task:Reach") is Reach
    with pytest.raises(UnknownTaskError, match=r"'box': no such task; known: (\w+, )*punch\b"):
        task_class("box")
    with pytest.raises(UnknownTaskError, match="cannot import it"):
        task_class("tests.sim.test_task:Nothing")
    with pytest.raises(UnknownTaskError, match="not a hoapcom.sim.task.Task subclass"):
        task_class("tests.sim.test_task:SHORT")
    env = PunchEnv(
        TaskConfig(kind="tests.sim.test_task:Reach", episode_length=1.0, punch_start=0.8)
    )
    try:
        assert isinstance(env.task, Reach) and env.controller.arms == ("l_fist",)
    finally:
        env.close()
