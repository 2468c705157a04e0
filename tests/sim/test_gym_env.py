"""The Gymnasium environment: API check, stepping, actions, registration, optional import."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402
from hoapcom.sim.config import TaskConfig  # noqa: E402
from hoapcom.sim.errors import PolicyError  # noqa: E402
from hoapcom.sim.gym_env import ENV_ID, PunchGymEnv, register  # noqa: E402

CFG = TaskConfig(episode_length=3.6)


@pytest.fixture(scope="module")
def env() -> PunchGymEnv:
    register()
    e = gym.make(ENV_ID, task=CFG).unwrapped
    yield e
    e.close()


def test_registered_once() -> None:
    assert register() and register()
    assert ENV_ID in gym.registry
    assert gym.registry[ENV_ID].entry_point == "hoapcom.sim.gym_env:PunchGymEnv"


def test_check_env_passes_without_warnings(env: PunchGymEnv) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)  # includes the rgb_array render mode through the spec
    msgs = [str(w.message) for w in caught if "gymnasium" in w.filename]
    assert msgs == []


def test_reset_step_loop_finite(env: PunchGymEnv) -> None:
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.float64 and obs.shape == (2,)
    assert obs[1] == pytest.approx(CFG.policy_start) and info["reason"] is None
    for k in range(1, 6):
        obs, r, term, trunc, info = env.step(np.array([0.05]))
        assert np.all(np.isfinite(obs)) and obs in env.observation_space
        assert isinstance(r, float) and np.isfinite(r)
        assert term is False and trunc is False and info["reason"] is None
        assert obs[1] == pytest.approx(CFG.policy_start + k * CFG.learning_dt)


def test_episode_terminates_at_the_end_with_outcome(env: PunchGymEnv) -> None:
    env.reset()
    n, term, trunc = 0, False, False
    while not (term or trunc):
        _, _, term, trunc, info = env.step(np.zeros(1))
        n += 1
    assert n == CFG.n_actions and term and not trunc
    assert info["reason"] == "end" and info["t"] == pytest.approx(CFG.episode_length)
    out = info["outcome"]
    assert out["fell"] is False and out["jumped"] is False and out["momentum"] >= 0.0


def test_actions_are_clipped_to_the_box(env: PunchGymEnv) -> None:
    env.reset()
    big = env.step(np.array([5.0]))[0]
    env.reset()
    edge = env.step(np.array([0.3]))[0]
    env.reset()
    still = env.step(np.array([0.0]))[0]
    assert np.array_equal(big, edge)
    assert not np.array_equal(edge, still)


def test_bad_actions_raise_policy_error(env: PunchGymEnv) -> None:
    env.reset()
    with pytest.raises(PolicyError, match="non-finite action"):
        env.step(np.array([np.nan]))
    env.reset()
    with pytest.raises(PolicyError, match="one target CoM x velocity"):
        env.step(np.array([0.1, 0.2]))


def test_bad_construction_and_options(env: PunchGymEnv) -> None:
    with pytest.raises(ValueError, match="render_mode"):
        PunchGymEnv(CFG, render_mode="human")
    with pytest.raises(ValueError, match="action_bound"):
        PunchGymEnv(CFG, action_bound=-1.0)
    with pytest.raises(ValueError, match="reads no options"):
        env.reset(options={"ball_gap": 0.01})


def test_sim_imports_without_gymnasium() -> None:
    code = (
        "import sys; sys.modules['gymnasium'] = None\n"
        "import hoapcom.sim, hoapcom.sim.episode, hoapcom.sim.render\n"
        "try:\n    import hoapcom.sim.gym_env\nexcept ImportError:\n    print('ok')\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "ok"


def test_importing_hoapcom_sim_registers_the_env_and_nothing_else_does(tmp_path) -> None:
    code = (
        "import gymnasium as gym\n"
        "import hoapcom, hoapcom.kinematics, hoapcom.control.balance\n"
        "print('hoapcom/Punch-v0' in gym.registry)\n"
        "import hoapcom.sim\n"
        "print('hoapcom/Punch-v0' in gym.registry)\n"
        "env = gym.make('hoapcom/Punch-v0', normalize_actions=True)\n"
        "print(env.action_space.low[0], env.action_space.high[0])\n"
        "env.close()\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["False", "True", "-1.0", "1.0"]


def test_normalised_actions_are_scaled_to_the_bound() -> None:
    a = PunchGymEnv(CFG, normalize_actions=True, action_bound=0.2)
    b = PunchGymEnv(CFG, action_bound=0.2)
    try:
        a.reset()
        b.reset()
        assert np.array_equal(a.step(np.array([0.5]))[0], b.step(np.array([0.1]))[0])
        a.reset()
        b.reset()
        assert np.array_equal(a.step(np.array([3.0]))[0], b.step(np.array([0.2]))[0])  # clipped
    finally:
        a.close()
        b.close()


def test_async_vector_envs_step_as_single_envs_bit_for_bit() -> None:
    """gymnasium.make_vec(..., vectorization_mode="async"): each sub-env is a process with its
    own PyBullet client; two of them, stepped together to an episode's end, give what two single
    envs give."""
    register()
    kw = {
        "task": TaskConfig(episode_length=1.6, punch_start=1.0, reward_time_offset=0.5),
        "normalize_actions": True,
    }
    actions = np.random.default_rng(0).uniform(-0.3, 0.3, size=(22, 2, 1))
    venv = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="async", **kw)
    try:
        obs, _ = venv.reset(seed=[3, 4])
        vec = [(obs.copy(), np.zeros(2), np.zeros(2, dtype=bool))]
        for a in actions:
            o, r, term, trunc, _ = venv.step(a)
            vec.append((o.copy(), r.copy(), term.copy()))
            assert not trunc.any()
    finally:
        venv.close()
    for i in range(2):
        e = gym.make(ENV_ID, **kw)
        try:
            o, _ = e.reset(seed=3 + i)
            assert np.array_equal(vec[0][0][i], o)
            for k, a in enumerate(actions, start=1):
                o, r, term, _, _ = e.step(a[i])
                assert np.array_equal(vec[k][0][i], o) and vec[k][1][i] == r, (i, k)
                assert vec[k][2][i] == term
        finally:
            e.close()
    assert vec[-1][2].all() and not vec[-2][2].any()  # both end at 1.6 s, on the 22nd step


def _make_short_env() -> PunchGymEnv:
    """A sub-env factory for SB3's SubprocVecEnv (module level: picklable)."""
    return PunchGymEnv(
        TaskConfig(episode_length=1.6, punch_start=1.0, reward_time_offset=0.5),
        normalize_actions=True,
    )


def test_sb3_subproc_vector_envs_step_as_single_envs_bit_for_bit() -> None:
    """Stable-Baselines3's SubprocVecEnv (the [rl] extra): two sub-env processes, each with its
    own PyBullet client, stepped together over an episode (SB3 resets a finished sub-env by
    itself), give what two single envs give."""
    vec_env = pytest.importorskip(
        "stable_baselines3.common.vec_env", reason='needs the [rl] extra: pip install "hoapcom[rl]"'
    )
    actions = np.random.default_rng(1).uniform(-1.0, 1.0, size=(22, 2, 1)).astype(np.float32)
    venv = vec_env.SubprocVecEnv([_make_short_env, _make_short_env], start_method="spawn")
    try:
        venv.seed(7)
        rows = [venv.reset().copy()]
        rewards, dones = [], []
        for a in actions:
            o, r, d, infos = venv.step(a)
            rows.append(np.stack([i["terminal_observation"] if di else oi
                                  for oi, di, i in zip(o, d, infos, strict=True)]))  # fmt: skip
            rewards.append(r.copy())
            dones.append(d.copy())
    finally:
        venv.close()
    for i in range(2):
        e = _make_short_env()
        try:
            o, _ = e.reset(seed=7 + i)
            assert np.array_equal(rows[0][i], o)
            for k, a in enumerate(actions):
                o, r, term, _, _ = e.step(a[i])
                assert np.array_equal(rows[k + 1][i], o) and rewards[k][i] == r, (i, k)
                assert dones[k][i] == term
                if term:
                    break
        finally:
            e.close()


def test_random_actions_end_episodes_and_never_raise() -> None:
    """A random policy (what an RL user starts with): a balance QP the actions make infeasible
    ends the episode as a fall, with the fall penalty, instead of an exception."""
    env = gym.make("hoapcom/Punch-v0", task=TaskConfig(recovery_time=1.0), normalize_actions=True)
    try:
        env.action_space.seed(1)
        env.reset(seed=1)  # with these actions the balance QP loses its solution
        done, steps, info, reward = False, 0, {}, 0.0
        while not done:
            _, reward, terminated, truncated, info = env.step(env.action_space.sample())
            done, steps = terminated or truncated, steps + 1
        assert info["reason"] == "fell" and info["outcome"]["fell"]
        assert reward == TaskConfig().jump_penalty and steps < 80
        env.reset(seed=2)  # and the env goes on
        _, _, terminated, _, _ = env.step(np.zeros(1))
        assert not terminated
    finally:
        env.close()


def test_each_task_has_its_id_and_the_id_decides_the_task() -> None:
    from hoapcom.sim.gym_env import gym_id

    assert gym_id("punch") == ENV_ID and gym_id("two_hand_push") == "hoapcom/TwoHandPush-v0"
    register()
    assert gym.registry[ENV_ID].kwargs == {"kind": "punch"}
    reach = "tests.sim.test_task:Reach"
    with pytest.raises(ValueError, match="for the env of the task 'punch'"):
        PunchGymEnv(CFG.replace(kind=reach), kind="punch")
    env = PunchGymEnv(CFG, kind=reach)  # a task of the default kind takes the id's
    try:
        assert env.task.kind == reach and type(env._env.task).__name__ == "Reach"
    finally:
        env.close()


def test_a_task_instance_of_your_own_plays_in_the_gym_env() -> None:
    import gymnasium as gym
    from hoapcom.sim.tasks.punch import PunchTask

    class Own(PunchTask):
        name = "own"

    config = TaskConfig(episode_length=3.7, punch_start=3.5)
    task = Own(config)
    env = PunchGymEnv(task=task)
    try:
        assert env.task == config and env.punch_env.task is task
        env.reset(seed=0)
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(np.zeros(1))
            done = terminated or truncated
        assert info["outcome"]["momentum"] == 0.0 and not info["outcome"]["fell"]  # ends at 3.7 s
    finally:
        env.close()
    # an id decides its task: a task instance of another name is refused with the way out
    with pytest.raises(ValueError, match=r"Own \(task 'own'\) for the env of the task 'punch'"):
        gym.make(ENV_ID, task=Own(config))
