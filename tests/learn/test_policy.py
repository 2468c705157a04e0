"""GaussianPolicy: score function vs finite differences, log density, sampling, clipping."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hoapcom.learn import GaussianBasis, GaussianPolicy, LearnConfigError, StateError


@pytest.fixture
def policy() -> GaussianPolicy:
    basis = GaussianBasis(n_x=4, n_t=5)
    theta = np.random.default_rng(5).normal(0.0, 0.1, basis.n_features)
    return GaussianPolicy(basis, sigma=0.03, theta=theta, action_low=-0.3, action_high=0.3)


@pytest.mark.parametrize("state", [(-0.3, 1.2), (-0.9, 3.7), (0.4, 0.1)])
def test_grad_log_prob_matches_central_differences(
    policy: GaussianPolicy, state: tuple[float, float]
) -> None:
    phi = policy.basis(np.array(state))
    a = policy.mean(phi) + 0.7 * policy.sigma
    grad = policy.grad_log_prob(phi, a)
    h = 1e-6
    fd = np.empty_like(grad)
    theta0 = policy.theta.copy()
    for i in range(theta0.size):
        tp, tm = theta0.copy(), theta0.copy()
        tp[i] += h
        tm[i] -= h
        policy.theta = tp
        lp = policy.log_prob(phi, a)
        policy.theta = tm
        lm = policy.log_prob(phi, a)
        fd[i] = (lp - lm) / (2 * h)
    policy.theta = theta0
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-6 * np.abs(grad).max())
    np.testing.assert_allclose(grad, (a - policy.mean(phi)) / policy.sigma**2 * phi, rtol=1e-14)
    out = np.empty_like(grad)
    assert policy.grad_log_prob(phi, a, out=out) is out
    np.testing.assert_array_equal(out, grad)


def test_log_prob_is_the_normal_density(policy: GaussianPolicy) -> None:
    phi = policy.basis(np.array([-0.5, 2.0]))
    mu, s = policy.mean(phi), policy.sigma
    for a in (mu, mu + s, mu - 2.5 * s):
        expected = math.log(math.exp(-0.5 * ((a - mu) / s) ** 2) / (s * math.sqrt(2 * math.pi)))
        assert policy.log_prob(phi, a) == pytest.approx(expected, rel=1e-12)


def test_samples_have_mean_mu_and_std_sigma(policy: GaussianPolicy) -> None:
    phi = policy.basis(np.array([-0.5, 2.0]))
    rng = np.random.default_rng(6)
    draws = np.array([policy.sample(phi, rng) for _ in range(20000)])
    a, mu = draws[:, 0], draws[:, 1]
    np.testing.assert_array_equal(mu, policy.mean(phi))
    assert a.mean() == pytest.approx(policy.mean(phi), abs=4 * policy.sigma / math.sqrt(20000))
    assert a.std() == pytest.approx(policy.sigma, rel=0.03)


def test_clip_applies_to_the_executed_action_only(policy: GaussianPolicy) -> None:
    assert policy.clip(0.5) == 0.3 and policy.clip(-1.0) == -0.3 and policy.clip(0.1) == 0.1
    policy.theta = np.full(policy.n_features, 0.29)  # mu = 0.29 (normalised basis)
    phi = policy.basis(np.array([-0.5, 2.0]))
    rng = np.random.default_rng(7)
    raw = [policy.sample(phi, rng)[0] for _ in range(200)]
    assert max(raw) > 0.3  # the Gaussian draw itself is not clipped
    assert all(policy.clip(a) <= 0.3 for a in raw)


def test_theta_is_read_only_and_validated(policy: GaussianPolicy) -> None:
    with pytest.raises(ValueError):
        policy.theta[0] = 1.0
    with pytest.raises(StateError):
        policy.theta = np.zeros(3)
    with pytest.raises(StateError):
        policy.mean(np.zeros(3))
    with pytest.raises(LearnConfigError, match="sigma"):
        GaussianPolicy(policy.basis, sigma=0.0)
    with pytest.raises(LearnConfigError, match="action_low"):
        GaussianPolicy(policy.basis, sigma=0.1, action_low=0.2, action_high=0.1)


def test_a_compact_basis_policy_is_exactly_zero_before_its_support() -> None:
    from hoapcom.learn import DeterministicPolicy, LearnerConfig

    cfg = LearnerConfig(
        n_basis_x=5, n_basis_t=12, t_low=2.0, t_high=4.0, normalized=False, t_support=2.0
    )
    negative = -np.abs(np.random.default_rng(2).normal(0.1, 0.05, 60))  # every product -0.0
    pol = DeterministicPolicy(cfg, negative)
    assert pol.zero_until == pytest.approx(2.0 - 2.0 * 2.0 / 11.0)
    for t in (0.5, 1.0, pol.zero_until - 1e-12):
        a = pol.mean_action(np.array([-0.5, t]))
        assert a == 0.0 and math.copysign(1.0, a) == 1.0  # +0.0, not -0.0
    later = np.array([-0.5, 2.5])
    phi = pol.basis(later)
    assert pol.mean_action(later) == min(max(float(negative @ phi), -0.3), 0.3) < 0.0
    # a basis without a support has no such time
    assert DeterministicPolicy(LearnerConfig(), np.zeros(100)).zero_until == -math.inf
