"""The punch episode in PyBullet: baseline stands and hits, determinism, jump/fall endings."""

from __future__ import annotations

import math
import resource

import numpy as np
import pytest
from hoapcom.sim.config import TaskConfig, WorldConfig, check_timing, split_sim
from hoapcom.sim.episode import PunchEnv, run_episode
from hoapcom.sim.errors import PolicyError, SimConfigError
from hoapcom.sim.policies import ConstantPolicy, HoldPolicy, parse_policy

# Calibrated baseline (docs/sim.md): the hold policy's ball momentum with the frozen constants.
BASELINE_MOMENTUM = 0.0348  # kg m/s at the 5 ms control tick; paper 0.037


@pytest.fixture(scope="module")
def env() -> PunchEnv:
    e = PunchEnv()
    yield e
    e.close()


@pytest.fixture(scope="module")
def baseline(env: PunchEnv):
    return run_episode(env, HoldPolicy())


def test_baseline_stands_balances_and_hits(baseline) -> None:
    transitions, out = baseline
    assert not out.fell and not out.jumped
    assert out.sim_seconds == pytest.approx(4.5)
    assert len(transitions) == 80 and transitions[-1].done
    assert out.zmp_margin_min > 0.01  # measured ZMP stays 1 cm inside the support polygon
    assert out.foot_tilt_max_deg < 1.0
    assert out.foot_slip_max_m < 1e-3
    assert out.hit and 3.7 < out.hit_time < 4.0  # in the forward stroke
    assert out.ball_speed > 0.2  # the ball flies off
    assert abs(out.com_x_max) < 0.005 and abs(out.com_x_min) < 0.005  # CoM held


def test_baseline_momentum_regression(baseline) -> None:
    _, out = baseline
    assert out.momentum == pytest.approx(BASELINE_MOMENTUM, abs=0.001)
    assert out.momentum == pytest.approx(0.037, rel=0.1)  # the paper's baseline


def test_reward_is_eq26(baseline, env: PunchEnv) -> None:
    transitions, out = baseline
    rewards = np.array([tr.reward for tr in transitions])
    assert np.all(rewards[[tr.t + 0.05 < 2.5 for tr in transitions]] <= 1e-12)
    # after the ball has left the fist its speed is constant: r = (t - 2.5) * v
    t_end = np.array([tr.t + 0.05 for tr in transitions])
    late = t_end > 4.2
    np.testing.assert_allclose(rewards[late], (t_end[late] - 2.5) * out.ball_speed, rtol=1e-6)
    assert out.episode_return == pytest.approx(rewards.sum())


def test_same_actions_same_episode_bit_for_bit(env: PunchEnv, baseline) -> None:
    policy = ConstantPolicy(0.02, 3.4, 3.8)
    tr1, out1 = run_episode(env, policy)
    tr2, out2 = run_episode(env, policy)
    assert [t.reward for t in tr1] == [t.reward for t in tr2]
    assert out1.momentum == out2.momentum and out1.zmp_margin_min == out2.zmp_margin_min
    # and the hold episode after them is the same as the first one (no state leaks)
    tr3, out3 = run_episode(env, HoldPolicy())
    assert out3.momentum == baseline[1].momentum
    assert [t.reward for t in tr3] == [t.reward for t in baseline[0]]


def test_fresh_env_matches_reused_env(env: PunchEnv, baseline) -> None:
    fresh = PunchEnv()
    try:
        tr, out = run_episode(fresh, HoldPolicy())
    finally:
        fresh.close()
    assert out.momentum == baseline[1].momentum
    assert [t.com_x for t in tr] == [t.com_x for t in baseline[0]]


def test_jump_gives_penalty_and_ends(env: PunchEnv) -> None:
    def lift(t: float, world) -> None:
        if t > 1.0:  # a strong upward pull on the torso: both feet leave the floor
            world.apply_force((0.0, 0.0, 300.0))

    env.disturbance = lift
    try:
        tr, out = run_episode(env, HoldPolicy())
    finally:
        env.disturbance = None
    assert out.jumped and tr[-1].done
    assert tr[-1].reward == -5.0
    assert out.sim_seconds < 1.5


def test_fall_ends_episode(env: PunchEnv) -> None:
    def push(t: float, world) -> None:  # 30 N forward on the torso for 0.2 s
        if 1.0 < t < 1.2:
            world.apply_force((30.0, 0.0, 0.0))

    env.disturbance = push
    try:
        tr, out = run_episode(env, HoldPolicy())
    finally:
        env.disturbance = None
    assert out.fell and tr[-1].done and tr[-1].reward == -5.0
    assert out.sim_seconds < 4.0


def test_opt_in_foot_tilt_limit_turns_a_heel_lift_into_a_fall(env: PunchEnv) -> None:
    """sim.max_foot_tilt_deg (off by default): a sole tilting past it ends the episode as a fall.

    6 cm/s forward in the stroke lifts a heel 6.5 deg without falling (measured); under a 2 deg
    limit the same actions end as a fall with the -5 reward, before the episode's end.
    """
    spec = "constant:0.06@3.4-3.8"
    tr, free = run_episode(env, parse_policy(spec))
    assert not free.fell and not free.jumped and free.foot_tilt_max_deg > 5.0
    assert tr[-1].reward > 0.0 and free.sim_seconds == pytest.approx(4.5, abs=0.06)
    limited = PunchEnv(TaskConfig(max_foot_tilt_deg=2.0))
    try:
        tr2, out = run_episode(limited, parse_policy(spec))
        _, hold = run_episode(limited, HoldPolicy())
    finally:
        limited.close()
    assert out.fell and tr2[-1].done and tr2[-1].reward == -5.0
    # ended at the first monitor sample past the limit: well before the free run's peak tilt
    assert 2.0 < out.foot_tilt_max_deg < free.foot_tilt_max_deg
    assert out.sim_seconds < free.sim_seconds
    # up to the fall the two runs are the same episode
    n = len(tr2) - 1
    assert [x.reward for x in tr2[:n]] == [x.reward for x in tr[:n]]
    # standing and the held punch keep the feet flat (0.2 deg): the limit leaves them alone
    assert not hold.fell and hold.foot_tilt_max_deg < 1.0


def test_opt_in_zmp_margin_rule_turns_an_unloaded_heel_into_a_fall(env: PunchEnv) -> None:
    """task.min_zmp_margin (off by default): the measured ZMP nearer than it to the support
    polygon's edge, at any tick, ends the episode as a fall.

    The held punch keeps the measured ZMP 27 mm inside (measured); a rule below the free run's
    own minimum leaves the episode as it was, one above it makes a fall, at the first tick the
    ZMP crosses it.
    """
    _, free = run_episode(env, HoldPolicy())
    assert not free.fell and 0.02 < free.zmp_margin_min < 0.035
    below = PunchEnv(TaskConfig(min_zmp_margin=free.zmp_margin_min - 1e-4))
    above = PunchEnv(TaskConfig(min_zmp_margin=free.zmp_margin_min + 1e-3))
    try:
        tr_b, out_b = run_episode(below, HoldPolicy())
        tr_a, out_a = run_episode(above, HoldPolicy())
    finally:
        below.close()
        above.close()
    assert not out_b.fell and out_b.zmp_margin_min == free.zmp_margin_min
    assert out_b.momentum == free.momentum
    assert out_a.fell and tr_a[-1].done and tr_a[-1].reward == -5.0
    # it ended at the crossing: the ZMP passed the rule, and the two runs were one until then
    assert free.zmp_margin_min <= out_a.zmp_margin_min < free.zmp_margin_min + 1e-3
    n = len(tr_a) - 1
    assert [x.reward for x in tr_a[:n]] == [x.reward for x in tr_b[:n]]
    assert out_a.sim_seconds < free.sim_seconds
    with pytest.raises(SimConfigError, match="min_zmp_margin"):
        TaskConfig(min_zmp_margin=-0.001)


def test_non_finite_action_is_rejected(env: PunchEnv) -> None:
    env.reset()
    with pytest.raises(PolicyError, match="non-finite"):
        env.step(math.nan)


def test_policy_specs() -> None:
    assert isinstance(parse_policy("hold"), HoldPolicy)
    p = parse_policy("constant:0.1@3.5-4.0")
    assert p(0.0, 3.6) == 0.1 and p(0.0, 3.4) is None and p(0.0, 4.0) is None
    assert parse_policy("constant:-0.05")(0.0, 1.0) == -0.05
    two = parse_policy("constant:-0.03@3.0-3.5+0.06@3.5-3.8")
    assert [two(0.0, t) for t in (2.9, 3.0, 3.49, 3.5, 3.79, 3.8)] == [
        None,
        -0.03,
        -0.03,
        0.06,
        0.06,
        None,
    ]
    for bad in (
        "constant:fast",
        "constant:0.1@4-3",
        "wiggle",
        "constant:nan",
        "constant:0.1@3-4+0.2@3.5-3.8",  # overlapping windows
        "constant:0.1@3-4+",
    ):
        with pytest.raises(PolicyError):
            parse_policy(bad)


def test_sim_config_validation() -> None:
    with pytest.raises(SimConfigError, match="control_dt"):
        WorldConfig(control_dt=0.0003)
    with pytest.raises(SimConfigError, match="episode_length"):
        TaskConfig(episode_length=3.0)
    with pytest.raises(SimConfigError, match="ball_mass"):
        WorldConfig(ball_mass=-1.0)
    with pytest.raises(SimConfigError, match="max_foot_tilt_deg"):
        TaskConfig(max_foot_tilt_deg=90.0)
    with pytest.raises(SimConfigError, match="max_foot_tilt_deg"):
        TaskConfig(max_foot_tilt_deg=-1.0)
    with pytest.raises(SimConfigError, match="unknown"):
        WorldConfig.from_dict({"ball_colour": "red"})
    with pytest.raises(SimConfigError, match="unknown"):
        split_sim({"ball_colour": "red"})
    assert split_sim({"pd_kp": 250.0, "recovery_time": 1.0}) == (
        {"pd_kp": 250.0},
        {"recovery_time": 1.0},
    )
    assert WorldConfig().substeps == 25 and check_timing(WorldConfig(), TaskConfig()) == 10
    with pytest.raises(SimConfigError, match="learning_dt"):
        check_timing(WorldConfig(control_dt=0.004), TaskConfig(learning_dt=0.05))
    assert WorldConfig(control_dt=0.001).substeps == 5


@pytest.mark.slow
def test_many_short_episodes_do_not_grow_memory() -> None:
    """500 resets in a row (short episodes) keep the resident memory flat."""
    task = TaskConfig(policy_start=0.5, punch_start=0.55, episode_length=0.6)
    e = PunchEnv(task, world=WorldConfig(settle_time=0.05))
    try:
        rss = []
        for k in range(500):
            run_episode(e, HoldPolicy())
            if k in (99, 499):
                rss.append(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)  # KiB
    finally:
        e.close()
    assert rss[1] - rss[0] < 20_000  # < 20 MB over 400 episodes


def test_forward_com_velocity_in_the_stroke_beats_hold(env: PunchEnv, baseline) -> None:
    """There is something to learn: moving the CoM forward during the stroke hits harder."""
    _, out = run_episode(env, parse_policy("constant:0.04@3.5-3.8"))
    assert not out.fell and not out.jumped
    assert out.momentum > 1.3 * baseline[1].momentum
    assert out.com_x_max > 0.01  # the CoM did move forward
