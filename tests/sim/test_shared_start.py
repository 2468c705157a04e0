"""The episodes' shared start: a policy whose action is exactly 0 m/s before a time plays from
a snapshot taken there, and gives the transitions and outcome of the same policy played from
the start, bit for bit (PunchEnv.reset_shared, run_episode)."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from hoapcom.learn import DeterministicPolicy, LearnerConfig
from hoapcom.learn.basis import AffineStateScaler
from hoapcom.sim.config import TaskConfig, WorldConfig
from hoapcom.sim.episode import SHARED_STARTS_KEPT, PunchEnv, SharedStartWarning, run_episode

from hoapcom.app.adapters import LearnedPolicy
from hoapcom.app.sources import preset_config

# the shortened task of the app tests: the punch at 1.0 s, episodes of 1.6 s, a 0.5 s stand
SHORT = TaskConfig(
    punch_start=1.0,
    episode_length=1.6,
    reward_time_offset=0.5,
    recovery_time=0.5,
    max_foot_tilt_deg=2.0,
)
# four time Gaussians over [1.0, 1.5] s cut at 2 widths: the action is 0 before 0.667 s
BASIS = LearnerConfig(
    n_basis_x=3, n_basis_t=4, t_low=1.0, t_high=1.5, normalized=False, t_support=2.0
)
SCALER = AffineStateScaler((-0.047, 0.047))


class FromTheStart:
    """The same policy without its ``zero_until``: run_episode plays it from the start."""

    def __init__(self, policy: LearnedPolicy) -> None:
        self.policy = policy

    def __call__(self, com_x: float, t: float) -> float:
        return self.policy(com_x, t)


def _policy(theta: np.ndarray, basis: LearnerConfig = BASIS) -> LearnedPolicy:
    return LearnedPolicy(DeterministicPolicy(basis, theta), SCALER)


def _record(episode: tuple) -> tuple[list, dict]:
    transitions, outcome = episode
    d = outcome.to_dict()
    d.pop("wall_seconds")
    return [dataclasses.astuple(tr) for tr in transitions], d


@pytest.fixture(scope="module")
def env() -> PunchEnv:
    e = PunchEnv(SHORT)
    yield e
    e.close()


def _thetas(n: int, scale: float = 0.02) -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    return [rng.normal(0.0, scale, 12) for _ in range(n)]


def test_a_shared_start_gives_the_play_from_the_start_bit_for_bit(env: PunchEnv) -> None:
    a, b = _thetas(2)
    first = _record(run_episode(env, _policy(a)))  # builds the shared start
    assert list(env._shared) == [_policy(a).zero_until]
    again = _record(run_episode(env, _policy(a)))
    other = _record(run_episode(env, _policy(b)))
    full_a = _record(run_episode(env, FromTheStart(_policy(a))))
    full_b = _record(run_episode(env, FromTheStart(_policy(b))))
    assert first == again == full_a
    assert other == full_b
    assert first != other  # the policies differ after the shared part
    # the shared part: the steps before 0.667 s, with the action exactly 0.0, in every play
    n = sum(1 for tr in first[0] if tr[0] < _policy(a).zero_until)
    assert n == 4 and first[0][:n] == other[0][:n]
    assert all(tr[2] == 0.0 for tr in first[0][:n])


def test_the_default_task_and_world_share_their_start_bit_for_bit() -> None:
    config = preset_config("cmaes")  # the default: merged links, 5 x 12 basis cut at 2 widths
    env = PunchEnv(config.task, config.balance, config.world)
    try:
        theta = np.random.default_rng(3).normal(0.0, 0.004, 60)
        pol = LearnedPolicy(DeterministicPolicy(config.learner, theta), SCALER)
        assert pol.zero_until == pytest.approx(2.0 - 4.0 / 11.0)
        shared = _record(run_episode(env, pol))
        assert len(env._shared) == 1
        assert shared == _record(run_episode(env, FromTheStart(pol)))
        assert not shared[1]["fell"] and shared[1]["sim_seconds"] == pytest.approx(
            5.5
        )  # + the stand
    finally:
        env.close()


def test_a_disturbance_plays_from_the_start_and_says_so_once() -> None:
    env = PunchEnv(SHORT, disturbance=lambda t, world: None)
    try:
        (theta,) = _thetas(1)
        assert env.shared_start_blocker() is not None
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("default")
            got = [_record(run_episode(env, _policy(theta))) for _ in range(2)]
        said = [w for w in caught if issubclass(w.category, SharedStartWarning)]
        assert len(said) == 1 and "disturbance" in str(said[0].message)
        assert not env._shared
        assert got[0] == got[1] == _record(run_episode(env, FromTheStart(_policy(theta))))
    finally:
        env.close()


def test_an_online_learner_plays_from_the_start(env: PunchEnv) -> None:
    (theta,) = _thetas(1, 0.0)
    env._shared.clear()
    seen = []
    tr, _ = run_episode(env, _policy(theta), observe=lambda r, s, d: seen.append(r))
    assert not env._shared  # observe sees every step, so nothing is skipped
    assert len(seen) == len(tr) and tr[0].t == pytest.approx(SHORT.policy_start)


def test_the_env_keeps_a_few_shared_starts(env: PunchEnv) -> None:
    env._shared.clear()
    starts = []
    for k in range(SHARED_STARTS_KEPT + 1):  # supports from 0.667 s to 0.773 s
        pol = _policy(np.zeros(12), dataclasses.replace(BASIS, t_low=1.0 + 0.02 * k))
        starts.append(pol.zero_until)
        run_episode(env, pol)
    assert list(env._shared) == starts[1:]  # the oldest was dropped (and its state freed)


def test_a_warm_started_solver_cannot_share() -> None:
    from hoapcom.control.balance import BalanceConfig
    from hoapcom.control.redundancy import RedundancyConfig
    from hoapcom.robot import load_hoap2

    robot = load_hoap2()
    osqp = dataclasses.replace(RedundancyConfig.paper(robot), qp_backend="osqp")
    env = PunchEnv(SHORT, BalanceConfig(redundancy=osqp), WorldConfig())
    try:
        assert "warm" in (env.shared_start_blocker() or "")
    finally:
        env.close()
