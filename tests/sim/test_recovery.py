"""The recovery stand after the episode (``sim.recovery_time``): does the robot stay up?

A late forward lunge ends the 4.5 s episode upright but past saving. The stand after the episode
must count it as a fall, leave every other number of the episode as it was, and agree with the
linear-inverted-pendulum prediction: a capture point ``x + v / omega`` past the toe edge falls.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hoapcom.sim.config import TaskConfig
from hoapcom.sim.episode import PunchEnv, run_episode
from hoapcom.sim.errors import SimConfigError
from hoapcom.sim.policies import ConstantPolicy, HoldPolicy

from hoapcom.control.pendulum import capture_point
from hoapcom.errors import NoSolutionFound

RECOVERY = 1.0  # s
# The CoM driven forward at V m/s over the last 0.4 s: 0.1 passes the toe at the end, 0.03 not.
LUNGE, GENTLE = ConstantPolicy(0.1, 4.1, 4.5), ConstantPolicy(0.03, 4.1, 4.5)


@pytest.fixture(scope="module")
def envs():
    plain, stand = PunchEnv(), PunchEnv(TaskConfig(recovery_time=RECOVERY))
    yield plain, stand
    plain.close()
    stand.close()


def _capture_point_past_toe(env: PunchEnv, transitions) -> bool:
    """LIP prediction from the plain episode's last 50 ms: capture point beyond the toe edge."""
    x_end = float(env.state()[0])  # m, CoM x rel. to the polygon centre at t = 4.5 s
    v = (x_end - transitions[-1].com_x) / env.task.config.learning_dt
    toe = float(env.polygon[:, 0].max()) - env.poly_centre_x
    return capture_point(x_end, v, float(env.com0[2])) > toe  # the soles are at z = 0


def test_hold_stands_and_keeps_the_episode(envs) -> None:
    plain, stand = envs
    tr0, out0 = run_episode(plain, HoldPolicy())
    tr1, out1 = run_episode(stand, HoldPolicy())
    assert not out1.fell and not out1.jumped and not out1.fell_in_recovery
    assert out1.sim_seconds == pytest.approx(4.5 + RECOVERY)
    assert len(tr1) == len(tr0) == 80
    assert out1.momentum == out0.momentum  # the ball speed is read at 4.5 s, before the stand
    assert [t.reward for t in tr1] == [t.reward for t in tr0]
    assert out1.episode_return == out0.episode_return


@pytest.mark.parametrize("policy, falls", [(LUNGE, True), (GENTLE, False)])
def test_a_late_lunge_falls_in_the_stand_as_the_pendulum_predicts(envs, policy, falls) -> None:
    plain, stand = envs
    tr0, out0 = run_episode(plain, policy)
    assert not out0.fell and not out0.jumped  # the paper's episode cannot see it
    past_toe = _capture_point_past_toe(plain, tr0)
    tr1, out1 = run_episode(stand, policy)
    assert out0.com_x_end == out1.com_x_end == float(plain.state()[0])  # read before the stand
    assert past_toe is falls  # the independent prediction
    assert out1.fell is falls and out1.fell_in_recovery is falls
    assert out1.momentum == out0.momentum
    rewards0, rewards1 = [t.reward for t in tr0], [t.reward for t in tr1]
    assert rewards1[:-1] == rewards0[:-1]
    if falls:
        assert rewards1[-1] == stand.task.config.jump_penalty
        assert 4.5 < out1.sim_seconds < 4.5 + RECOVERY
        np.testing.assert_allclose(
            out1.episode_return, out0.episode_return - rewards0[-1] + stand.task.config.jump_penalty
        )
    else:
        assert rewards1[-1] == rewards0[-1]
        assert out1.sim_seconds == pytest.approx(4.5 + RECOVERY)


@pytest.mark.parametrize("bad", [-0.1, 10.5, math.nan, True, "1"])
def test_recovery_time_out_of_range_is_refused(bad) -> None:
    with pytest.raises(SimConfigError, match="recovery_time"):
        TaskConfig(recovery_time=bad)


def test_recovery_is_off_by_default() -> None:
    assert TaskConfig().recovery_time == 0.0


def test_a_balance_qp_failure_is_a_fall_in_the_stand_and_in_the_episode(
    envs, monkeypatch: pytest.MonkeyPatch
) -> None:
    _, stand = envs
    tick = stand.controller.tick

    def failing_after(t_fail: float):
        def fake(*args, **kwargs):
            if stand.t >= t_fail:
                raise NoSolutionFound("QP backend 'test' found no solution")
            return tick(*args, **kwargs)

        return fake

    monkeypatch.setattr(stand.controller, "tick", failing_after(4.7))
    _, out = run_episode(stand, HoldPolicy())
    assert out.fell and out.fell_in_recovery and out.sim_seconds == pytest.approx(4.7, abs=0.006)
    monkeypatch.setattr(stand.controller, "tick", failing_after(4.0))
    transitions, out = run_episode(stand, HoldPolicy())
    assert out.fell and not out.fell_in_recovery
    assert out.sim_seconds == pytest.approx(4.0, abs=0.006)
    assert transitions[-1].done and transitions[-1].reward == stand.task.config.jump_penalty
