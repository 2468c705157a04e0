"""The episode's traces (hoapcom.sim.trace): the same episode, bit for bit, and its own numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hoapcom.sim.config import TaskConfig
from hoapcom.sim.episode import PunchEnv, run_episode
from hoapcom.sim.trace import EpisodeTrace, record_episode


class LateLean:
    """0 m/s before ``zero_until`` (so run_episode shares the start), then a forward lean."""

    zero_until = 2.0

    def __call__(self, com_x: float, t: float) -> float:
        return 0.0 if t < self.zero_until else 0.04 * math.sin(3.0 * (t - 2.0))


@pytest.fixture(scope="module")
def env() -> PunchEnv:
    e = PunchEnv(TaskConfig(episode_length=4.0, recovery_time=0.3, max_foot_tilt_deg=2.0))
    yield e
    e.close()


@pytest.fixture(scope="module")
def plays(env: PunchEnv):
    plain = run_episode(env, LateLean())  # from the shared start
    transitions, outcome = plain
    plain = (list(transitions), outcome.to_dict())
    rec = record_episode(env, LateLean())
    again = run_episode(env, LateLean())  # after a recorded one: still the same
    return plain, rec, (list(again[0]), again[1].to_dict())


def _no_wall(d: dict) -> dict:
    return {k: v for k, v in d.items() if k != "wall_seconds"}


def test_a_recorded_episode_is_the_same_episode_bit_for_bit(plays) -> None:
    (tr, out), rec, (tr2, out2) = plays
    assert rec.transitions == tr  # dataclass equality: every float bit for bit
    assert _no_wall(rec.outcome.to_dict()) == _no_wall(out)
    assert tr2 == tr and _no_wall(out2) == _no_wall(out)
    assert out["hit"] and out["momentum"] > 0.01  # a real punch, not an empty episode


def test_the_trace_holds_the_numbers_the_outcome_was_made_of(plays, env: PunchEnv) -> None:
    (_, out), rec, _ = plays
    a = rec.trace.arrays()
    # the ZMP margin's minimum and the largest sole tilt are the outcome's, exactly
    assert np.nanmin(a["tick_zmp_margin"]) == out["zmp_margin_min"]
    assert float(a["mon_tilt_deg"].max()) == out["foot_tilt_max_deg"]
    # the CoM's extremes relative to the start, as the outcome measured them
    dx = a["mon_com"][:, 0] - rec.com0[0]
    assert float(dx.max()) == out["com_x_max"]
    assert float(dx.min()) == out["com_x_min"]
    # control ticks every control_dt from the first tick after policy_start to the stand's end
    dt = np.diff(a["tick_t"])
    assert np.allclose(dt, env.control_dt, atol=1e-9)
    assert a["tick_t"][0] == pytest.approx(env.task.config.policy_start + env.control_dt)
    assert a["tick_t"][-1] == pytest.approx(4.3)
    # the action is NaN only in the stand (held); the policy's value in the episode
    in_ep = a["tick_t"] <= 4.0 + 1e-9
    assert np.isfinite(a["tick_v_ref_x"][in_ep]).all()
    assert np.isnan(a["tick_v_ref_x"][~in_ep]).all()
    # the ball rests until the hit, then moves forward
    hit = out["hit_time"]
    before = a["mon_t"] < hit - 1e-9
    assert np.ptp(a["mon_ball"][before, 0]) < 1e-9
    assert a["mon_ball"][-1, 0] > a["mon_ball"][0, 0] + 0.05


def test_the_measured_com_is_the_model_com_of_the_recorded_pose(plays, env: PunchEnv) -> None:
    """Independent check: Pinocchio's CoM of the recorded joint angles and base pose."""
    _, rec, _ = plays
    m = rec.trace.monitors[len(rec.trace.monitors) // 2]
    kin = env.world.kin.__class__(env.robot, floating=True)
    com = kin.update(m.q, m.base_position, m.base_quaternion).com
    np.testing.assert_allclose(com, m.com, atol=1e-12)


def test_arrays_of_an_empty_trace_say_what_to_do() -> None:
    with pytest.raises(ValueError, match="play an episode first"):
        EpisodeTrace().arrays()


def test_recorders_are_removed_after_the_episode(env: PunchEnv) -> None:
    assert env.recorders == ()
