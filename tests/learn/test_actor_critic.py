"""ActorCritic: the update equations, learning problems with known optima, determinism, errors."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hoapcom.learn import (
    ActorCritic,
    DivergenceError,
    EpisodicEnv,
    LearnConfigError,
    LearnerConfig,
    LearnError,
    StateError,
)

from tests.learn import ContextBandit, LinearQuadraticEnv, bandit_optimum

SMALL = LearnerConfig(n_basis_x=3, n_basis_t=4, sigma=0.1, eta=2.0, alpha_v=0.3, beta=0.9)


def _snapshot(ac: ActorCritic) -> tuple[np.ndarray, ...]:
    return ac.theta.copy(), ac.w.copy(), ac.trace.copy()


def _assert_same(ac: ActorCritic, snap: tuple[np.ndarray, ...]) -> None:
    for now, before in zip(_snapshot(ac), snap, strict=True):
        np.testing.assert_array_equal(now, before)


# ------------------------------------------------------------------ the update equations
@pytest.mark.parametrize("use_critic", [True, False])
def test_two_transitions_follow_method_section_6(use_critic: bool) -> None:
    cfg = SMALL.replace(use_critic=use_critic)
    ac = ActorCritic(cfg, np.random.default_rng(8))
    ac.load_state_dict(
        {**ac.state_dict(), "w": np.linspace(-1.0, 1.0, 12), "theta": np.linspace(0, 0.2, 12)}
    )
    b, s2 = cfg.beta, cfg.sigma**2
    x0, x1, x2 = np.array([-0.7, 1.0]), np.array([-0.6, 1.5]), np.array([-0.5, 2.0])
    phi0, phi1 = ac.basis(x0), ac.basis(x1)
    theta, w = ac.theta.copy(), ac.w.copy()

    def V(phi: np.ndarray, w: np.ndarray) -> float:
        return float(w @ phi) if use_critic else 0.0

    ac.begin_episode()
    rng_copy = np.random.default_rng(8)
    a0 = ac.act(x0)
    mu0 = float(theta @ phi0)
    assert a0 == pytest.approx(mu0 + cfg.sigma * rng_copy.standard_normal(), rel=1e-14)
    delta0 = ac.observe(0.5, x1, done=False)
    assert delta0 == pytest.approx(0.5 + b * V(phi1, w) - V(phi0, w), rel=1e-13)
    D = (a0 - mu0) / s2 * phi0
    w = w + cfg.alpha_v * delta0 * phi0 if use_critic else w
    theta = theta + cfg.alpha_theta * delta0 * D
    np.testing.assert_allclose(ac.trace, D, rtol=1e-13)
    np.testing.assert_allclose(ac.theta, theta, rtol=1e-13)
    np.testing.assert_allclose(ac.w, w, rtol=1e-13)  # without critic: w untouched

    a1 = ac.act(x1)
    mu1 = float(theta @ phi1)
    delta1 = ac.observe(-0.2, x2, done=True)  # terminal: V(x') = 0, critic already updated
    assert delta1 == pytest.approx(-0.2 - V(phi1, w), rel=1e-13)
    D = b * D + (a1 - mu1) / s2 * phi1
    theta = theta + cfg.alpha_theta * delta1 * D
    np.testing.assert_allclose(ac.trace, D, rtol=1e-13)
    np.testing.assert_allclose(ac.theta, theta, rtol=1e-13)
    w = w + cfg.alpha_v * delta1 * phi1 if use_critic else w
    np.testing.assert_allclose(ac.w, w, rtol=1e-13)
    assert ac.episode == 1 and not ac.in_episode
    ac.begin_episode()
    np.testing.assert_array_equal(ac.trace, 0.0)  # D reset each episode


def test_initial_mean_everywhere_and_deterministic_act() -> None:
    ac = ActorCritic(LearnerConfig(initial_mean=0.05), np.random.default_rng(9))
    X = np.random.default_rng(10).uniform([-3, -2], [2, 8], size=(200, 2))
    np.testing.assert_allclose(ac.basis.batch(X) @ ac.theta, 0.05, rtol=1e-12)
    ac.begin_episode()
    assert ac.act(np.array([-0.5, 1.0]), deterministic=True) == pytest.approx(0.05)
    ac.observe(1.0, np.array([-0.5, 1.05]), done=False)
    np.testing.assert_array_equal(ac.trace, 0.0)  # a = mu: no actor credit
    assert ac.mean_action(np.array([-0.5, 1.0])) == pytest.approx(0.05)


# ------------------------------------------------------------------ known optima
GRID = np.stack(
    np.meshgrid(np.linspace(-0.9, -0.1, 5), np.linspace(0.8, 3.7, 5), indexing="ij"), -1
).reshape(-1, 2)


@pytest.mark.parametrize("use_critic", [True, False])
def test_solves_a_contextual_bandit(use_critic: bool) -> None:
    """One-step episodes, reward -(a - a*(x))^2: mu(x) must approach a*(x) on a grid."""
    cfg = LearnerConfig(
        n_basis_x=5, n_basis_t=5, sigma=0.05, eta=10.0, alpha_v=0.5, use_critic=use_critic
    )
    ac = ActorCritic(cfg, np.random.default_rng(1))
    env = ContextBandit()
    target = bandit_optimum(GRID)

    def errors() -> np.ndarray:
        return ac.basis.batch(GRID) @ ac.theta - target

    e0 = errors()
    assert np.abs(e0).max() > 0.1 and np.sqrt(np.mean(e0**2)) > 0.05  # untrained: far off
    for _ in range(5000):
        ac.run_episode(env)
    e = errors()
    assert np.abs(e).max() < 0.025
    assert np.sqrt(np.mean(e**2)) < 0.012


@pytest.mark.parametrize(
    ("use_critic", "eta", "episodes", "tol_max", "tol_rms"),
    [(True, 1.0, 3000, 0.05, 0.02), (False, 0.3, 6000, 0.15, 0.05)],
)
def test_solves_a_multistep_linear_quadratic_problem(
    use_critic: bool, eta: float, episodes: int, tol_max: float, tol_rms: float
) -> None:
    """8-step scalar LQ problem: mu along optimal paths must approach -K_k (s - g)."""
    beta = 0.95
    cfg = LearnerConfig(
        n_basis_x=5,
        n_basis_t=8,  # one t centre per decision time 0.5, 1.0, ..., 4.0 s
        sigma=0.1,
        eta=eta,
        alpha_v=0.3,
        beta=beta,
        use_critic=use_critic,
        action_low=-2.0,
        action_high=2.0,
    )
    ac = ActorCritic(cfg, np.random.default_rng(2))
    env = LinearQuadraticEnv()
    paths = [LinearQuadraticEnv.optimal_path(beta, s0) for s0 in (-0.9, -0.75, -0.6)]

    def errors() -> np.ndarray:
        return np.concatenate([[ac.mean_action(x) for x in S] - A for S, A in paths])

    e0 = errors()
    assert np.abs(e0).max() > 2 * tol_max and np.sqrt(np.mean(e0**2)) > 2 * tol_rms
    for _ in range(episodes):
        stats = ac.run_episode(env)
    assert stats.n_steps == LinearQuadraticEnv.T and ac.episode == episodes
    e = errors()
    assert np.abs(e).max() < tol_max
    assert np.sqrt(np.mean(e**2)) < tol_rms


# ------------------------------------------------------------------ determinism
def _train(seed: int, episodes: int = 200) -> ActorCritic:
    ac = ActorCritic(SMALL.replace(n_basis_t=8), np.random.default_rng(seed))
    env = LinearQuadraticEnv()
    for _ in range(episodes):
        ac.run_episode(env)
    return ac


def test_same_seed_gives_bit_identical_parameters() -> None:
    a, b, c = _train(11), _train(11), _train(12)
    np.testing.assert_array_equal(a.theta, b.theta)
    np.testing.assert_array_equal(a.w, b.w)
    assert not np.array_equal(a.theta, c.theta)


def test_run_episode_reports_return_steps_info() -> None:
    ac = ActorCritic(SMALL.replace(n_basis_t=8), np.random.default_rng(13))
    env = LinearQuadraticEnv()
    assert isinstance(env, EpisodicEnv)
    stats = ac.run_episode(env, seed=5)
    assert stats.n_steps == 8 and stats.episode == 0
    assert stats.info["s"] == env.s
    assert stats.episode_return < 0.0 and math.isfinite(stats.episode_return)


def test_evaluate_episode_runs_mu_and_learns_nothing() -> None:
    ac = _train(19, episodes=50)
    before = (*_snapshot(ac), ac.episode, ac.rng.bit_generator.state)  # type: ignore[union-attr]
    stats = ac.evaluate_episode(LinearQuadraticEnv(), seed=3)
    env, ret = LinearQuadraticEnv(), 0.0
    x, done = env.reset(3), False
    while not done:
        x, r, done, _ = env.step(ac.mean_action(x))
        ret += r
    assert stats.episode_return == ret and stats.n_steps == 8
    after = (*_snapshot(ac), ac.episode, ac.rng.bit_generator.state)  # type: ignore[union-attr]
    for u, v in zip(before[:3], after[:3], strict=True):
        np.testing.assert_array_equal(u, v)
    assert before[3:] == after[3:]
    with pytest.raises(LearnError, match="max_steps"):
        ac.evaluate_episode(_NeverDone(), seed=0, max_steps=3)


# ------------------------------------------------------------------ divergence
def test_nan_reward_raises_and_leaves_parameters_unchanged() -> None:
    ac = _train(14, episodes=20)
    ac.begin_episode()
    ac.act(np.array([-0.5, 1.0]))
    ac.observe(-0.1, np.array([-0.5, 1.5]), done=False)
    ac.act(np.array([-0.5, 1.5]))
    snap = _snapshot(ac)
    with pytest.raises(DivergenceError) as err:
        ac.observe(math.nan, np.array([-0.5, 2.0]), done=False)
    assert err.value.quantity == "reward" and err.value.episode == 20 and err.value.step == 1
    assert "reward" in str(err.value) and "episode 20" in str(err.value)
    assert isinstance(err.value, FloatingPointError)
    _assert_same(ac, snap)
    ac.abort_episode()  # the last good parameters can be checkpointed and training resumed
    d = ac.state_dict()
    np.testing.assert_array_equal(d["theta"], snap[0])
    assert d["episode"] == 20 and not ac.in_episode
    ac.run_episode(LinearQuadraticEnv())
    assert ac.episode == 21


def test_nan_state_raises_divergence() -> None:
    ac = ActorCritic(SMALL, np.random.default_rng(15))
    ac.begin_episode()
    ac.act(np.array([-0.5, 1.0]))
    snap = _snapshot(ac)
    with pytest.raises(DivergenceError, match="next state"):
        ac.observe(0.0, np.array([np.inf, 1.5]), done=False)
    _assert_same(ac, snap)


@pytest.mark.parametrize(
    ("changes", "quantities"),
    [
        ({"eta": 1e305}, {"actor weights theta"}),
        ({"alpha_v": 1e300}, {"critic weights w", "TD error delta"}),
    ],
)
def test_exploding_step_size_raises_before_commit(
    changes: dict[str, Any], quantities: set[str]
) -> None:
    ac = ActorCritic(SMALL.replace(**changes), np.random.default_rng(16))
    x = np.array([-0.5, 1.0])
    for _ in range(200):
        ac.begin_episode()
        ac.act(x)
        snap = _snapshot(ac)
        try:
            ac.observe(-1e6, x, done=False)
        except DivergenceError as err:
            assert err.quantity in quantities and err.quantity in str(err)
            assert "lower" in str(err)
            _assert_same(ac, snap)
            assert np.isfinite(ac.theta).all() and np.isfinite(ac.w).all()
            return
    pytest.fail("the learner never detected its divergence")


# ------------------------------------------------------------------ API misuse
def test_call_order_is_enforced() -> None:
    ac = ActorCritic(SMALL, np.random.default_rng(17))
    x = np.array([-0.5, 1.0])
    with pytest.raises(LearnError, match="begin_episode"):
        ac.act(x)
    ac.begin_episode()
    with pytest.raises(LearnError, match="act"):
        ac.observe(0.0, x, done=False)
    ac.act(x)
    with pytest.raises(LearnError, match="observe"):
        ac.act(x)
    with pytest.raises(StateError):
        ac.observe(0.0, None, done=False)
    with pytest.raises(StateError):
        ac.observe(0.0, np.zeros(3), done=False)
    ac.observe(0.0, None, done=True)  # next_state may be None at the end
    assert ac.episode == 1


def test_sampling_without_a_generator_is_refused() -> None:
    ac = ActorCritic(SMALL)
    ac.begin_episode()
    with pytest.raises(LearnError, match="Generator"):
        ac.act(np.array([-0.5, 1.0]))
    assert ac.act(np.array([-0.5, 1.0]), deterministic=True) == 0.0


class _NeverDone:
    def reset(self, seed: int) -> np.ndarray:
        return np.array([-0.5, 1.0])

    def step(self, action: float) -> tuple[np.ndarray, float, bool, dict[str, Any]]:
        return np.array([-0.5, 1.0]), 0.0, False, {}


def test_env_that_never_ends_is_reported() -> None:
    ac = ActorCritic(SMALL, np.random.default_rng(18))
    with pytest.raises(LearnError, match="max_steps"):
        ac.run_episode(_NeverDone(), max_steps=5)


# ------------------------------------------------------------------ warm start
def test_warm_start_copies_another_learners_weights_and_starts_at_episode_0() -> None:
    """A second phase with a smaller sigma starts where the first one ended, and learns on."""
    cfg = LearnerConfig(n_basis_x=5, n_basis_t=5, sigma=0.05, eta=10.0, alpha_v=0.5)
    first = ActorCritic(cfg, np.random.default_rng(1))
    env = ContextBandit()
    for _ in range(300):
        first.run_episode(env)
    second = ActorCritic(
        LearnerConfig(**{**cfg.to_dict(), "sigma": 0.02}), np.random.default_rng(2)
    )
    second.warm_start(first.theta, first.w)
    assert second.episode == 0 and not second.trace.any()
    np.testing.assert_array_equal(second.theta, first.theta)
    np.testing.assert_array_equal(second.w, first.w)
    theta0 = second.theta.copy()
    second.run_episode(env)  # its own updates: the first learner's arrays are not shared
    assert not np.array_equal(second.theta, theta0)
    np.testing.assert_array_equal(first.theta, theta0)


def test_warm_start_refuses_bad_weights_and_a_used_learner() -> None:
    ac = ActorCritic(SMALL, np.random.default_rng(0))
    n = ac.basis.n_features
    with pytest.raises(StateError, match=rf"shape \({n},\)"):
        ac.warm_start(np.zeros(n + 1), np.zeros(n))
    with pytest.raises(StateError, match="non-finite"):
        ac.warm_start(np.zeros(n), np.full(n, np.nan))
    assert not ac.theta.any() and not ac.w.any()  # nothing committed
    ac.run_episode(ContextBandit())
    with pytest.raises(LearnError, match="fresh learner"):
        ac.warm_start(np.zeros(n), np.zeros(n))


# ------------------------------------------------------------------ sigma decay
DECAY = SMALL.replace(sigma_final=0.025, sigma_decay_episodes=4)


def test_sigma_decay_schedule_closed_form() -> None:
    c = DECAY
    assert c.sigma_at(0) == c.sigma
    assert c.sigma_at(2) == pytest.approx(math.sqrt(c.sigma * c.sigma_final), rel=1e-14)
    assert c.sigma_at(4) == pytest.approx(c.sigma_final, rel=1e-14)
    assert c.sigma_at(400) == c.sigma_at(4)  # constant after the decay
    # The mean's step per unit of TD error and score stays eta * sigma (phase-2/3 by hand).
    for k in (0, 1, 3, 9):
        assert c.alpha_theta_at(k) / c.sigma_at(k) == pytest.approx(c.eta * c.sigma, rel=1e-14)
    # Without a decay: the paper's fixed sigma and alpha_theta, bit for bit.
    assert SMALL.sigma_at(10_000) == SMALL.sigma
    assert SMALL.alpha_theta_at(10_000) == SMALL.alpha_theta
    # step_follows_sigma=False: the same sigma schedule, alpha_theta = eta sigma**2 throughout.
    f = DECAY.replace(step_follows_sigma=False)
    for k in (0, 1, 3, 9):
        assert f.sigma_at(k) == c.sigma_at(k)
        assert f.alpha_theta_at(k) == pytest.approx(f.eta * f.sigma**2, rel=1e-14)
    assert f.alpha_theta_at(3) > c.alpha_theta_at(3)


@pytest.mark.parametrize("follows", [True, False])
def test_decayed_episode_follows_method_section_6_with_sigma_k(follows: bool) -> None:
    cfg = DECAY.replace(step_follows_sigma=follows)
    ac = ActorCritic(cfg, np.random.default_rng(8))
    k = 3
    ac.load_state_dict({**ac.state_dict(), "theta": np.linspace(0, 0.2, 12), "episode": k})
    s_k = cfg.sigma * (cfg.sigma_final / cfg.sigma) ** (k / cfg.sigma_decay_episodes)
    alpha_k = cfg.eta * cfg.sigma * (s_k if follows else cfg.sigma)
    assert s_k < cfg.sigma
    x0, x1 = np.array([-0.7, 1.0]), np.array([-0.6, 1.5])
    phi0, theta = ac.basis(x0), ac.theta.copy()
    ac.begin_episode()
    a0 = ac.act(x0)
    mu0 = float(theta @ phi0)
    assert a0 == pytest.approx(mu0 + s_k * np.random.default_rng(8).standard_normal(), rel=1e-14)
    delta = ac.observe(0.5, x1, done=True)
    np.testing.assert_allclose(ac.trace, (a0 - mu0) / s_k**2 * phi0, rtol=1e-13)
    np.testing.assert_allclose(
        ac.theta, theta + alpha_k * delta * (a0 - mu0) / s_k**2 * phi0, rtol=1e-13
    )


@pytest.mark.parametrize("follows", [True, False])
def test_decay_resumes_bit_identically_from_a_state_dict(follows: bool) -> None:
    env = LinearQuadraticEnv()
    cfg = DECAY.replace(n_basis_t=8, sigma_decay_episodes=60, step_follows_sigma=follows)
    whole = ActorCritic(cfg, np.random.default_rng(5))
    for _ in range(100):
        whole.run_episode(env)
    first = ActorCritic(cfg, np.random.default_rng(5))
    for _ in range(37):  # stop inside the decay
        first.run_episode(env)
    resumed = ActorCritic.from_state_dict(first.state_dict())
    for _ in range(63):
        resumed.run_episode(env)
    np.testing.assert_array_equal(resumed.theta, whole.theta)
    np.testing.assert_array_equal(resumed.w, whole.w)
    assert not np.array_equal(whole.theta, _train(5, 100).theta)  # the decay changed something


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"sigma_final": 0.2}, "sigma_final"),  # above sigma = 0.1
        ({"sigma_final": -0.01}, "sigma_final"),
        ({"sigma_final": 0.05, "sigma_decay_episodes": 0}, "sigma_decay_episodes"),
        ({"sigma_decay_episodes": 2.5}, "sigma_decay_episodes"),
        ({"step_follows_sigma": 1}, "step_follows_sigma"),
    ],
)
def test_bad_decay_settings_name_the_field(changes: dict[str, Any], field: str) -> None:
    with pytest.raises(LearnConfigError, match=field) as err:
        SMALL.replace(**changes)
    assert err.value.field == field


class _QuadraticAtOneState:
    """One-step episodes at a fixed state, reward -(a - target)^2."""

    def __init__(self, x: np.ndarray, target: float) -> None:
        self.x, self.target = x, target

    def reset(self, seed: int) -> np.ndarray:
        return self.x.copy()

    def step(self, action: float) -> tuple[np.ndarray, float, bool, dict[str, Any]]:
        return self.x.copy(), -((action - self.target) ** 2), True, {}


@pytest.mark.parametrize("sigma", [0.02, 0.005])
def test_expected_step_of_the_mean_is_alpha_theta_times_the_gradient(sigma: float) -> None:
    """E[delta mu] = alpha_theta |phi|^2 dJ/dmu at any sigma (GPOMDP, Stein's lemma).

    The gradient of J(mu) = E[-(a - target)^2], a ~ N(mu, sigma^2), is -2 (mu - target), free
    of sigma: so the learner's expected progress per update is set by alpha_theta alone, and a
    sigma decay with alpha_theta = eta sigma sigma_k slows it by sigma_k / sigma.
    """
    alpha = 1e-7  # so small that mu moves by under 0.1 % of its distance to the target
    cfg = LearnerConfig(n_basis_x=3, n_basis_t=4, sigma=sigma, eta=alpha / sigma**2)
    cfg = cfg.replace(use_critic=False, action_low=-1.0, action_high=1.0)
    ac = ActorCritic(cfg, np.random.default_rng(11))
    x = np.array([-0.4, 2.0])
    phi = ac.basis(x)
    mu0 = float(ac.theta @ phi)
    env = _QuadraticAtOneState(x, target=mu0 + 0.1)
    steps = []
    for k in range(20_000):
        before = float(ac.theta @ phi)
        ac.run_episode(env, seed=k)
        steps.append((float(ac.theta @ phi) - before) / (alpha * float(phi @ phi)))
    g, se = float(np.mean(steps)), float(np.std(steps) / math.sqrt(len(steps)))
    assert se < 0.02  # the estimate is tight enough to tell 0.2 from 0.2 * sigma_k / sigma
    assert abs(g - 0.2) < 4 * se, (g, se)


def test_eta_zero_freezes_the_actor_and_the_critic_learns_the_policy_value() -> None:
    """eta = 0 (policy evaluation): theta stays bit for bit, V(x) -> E[r] in closed form.

    One-step episodes at a fixed state with r = -(a - target)^2, a ~ N(mu, sigma^2): the TD(0)
    fixed point of V(x) = w^T phi(x) is E[r] = -((mu - target)^2 + sigma^2).
    """
    sigma, d = 0.1, 0.1
    cfg = LearnerConfig(n_basis_x=3, n_basis_t=4, sigma=sigma, eta=0.0, alpha_v=0.2)
    ac = ActorCritic(cfg.replace(action_low=-1.0, action_high=1.0), np.random.default_rng(5))
    x = np.array([-0.4, 2.0])
    phi = ac.basis(x)
    theta0 = ac.theta.copy()
    env = _QuadraticAtOneState(x, target=float(theta0 @ phi) + d)
    values = []
    for k in range(5000):
        ac.run_episode(env, seed=k)
        values.append(float(ac.w @ phi))
    np.testing.assert_array_equal(ac.theta, theta0)
    assert np.any(ac.w != 0.0)
    expected = -(d * d + sigma * sigma)  # -0.02; r has std 0.024
    assert abs(np.mean(values[1000:]) - expected) < 0.002, (np.mean(values[1000:]), expected)
