"""fit_weights: least-squares policy weights against closed forms and numpy's own solver."""

from __future__ import annotations

import numpy as np
import pytest
from hoapcom.learn import GaussianBasis, LearnerConfig, StateError, fit_weights


@pytest.fixture
def basis() -> GaussianBasis:
    return GaussianBasis.from_config(LearnerConfig())


def _states(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform([-1.0, 0.5], [0.0, 4.0], size=(n, 2))


def test_a_constant_is_reproduced_exactly(basis: GaussianBasis) -> None:
    # The features are a partition of unity, so theta = c everywhere gives mu = c: the fit of
    # a constant target has zero residual wherever the states are.
    X = _states(400)
    theta = fit_weights(basis, X, np.full(400, 0.07), ridge=1e-9)
    np.testing.assert_allclose(basis.batch(X) @ theta, 0.07, atol=1e-6)
    np.testing.assert_allclose(basis.batch(_states(50, seed=1)) @ theta, 0.07, atol=1e-4)


def test_weights_in_the_span_are_recovered(basis: GaussianBasis) -> None:
    rng = np.random.default_rng(2)
    true = rng.normal(0.0, 0.05, basis.n_features)
    X = _states(2000)
    theta = fit_weights(basis, X, basis.batch(X) @ true, ridge=0.0)
    np.testing.assert_allclose(basis.batch(X) @ theta, basis.batch(X) @ true, atol=1e-9)


def test_ridge_matches_the_normal_equations(basis: GaussianBasis) -> None:
    X = _states(60)  # fewer states than features: the ridge decides the unexcited weights
    y = np.sin(3.0 * X[:, 1]) * 0.05
    lam = 1e-3
    phi = basis.batch(X)
    expected = np.linalg.solve(phi.T @ phi + lam * np.eye(phi.shape[1]), phi.T @ y)
    np.testing.assert_allclose(fit_weights(basis, X, y, ridge=lam), expected, atol=1e-10)


def test_bad_input_names_the_problem(basis: GaussianBasis) -> None:
    X = _states(5)
    with pytest.raises(StateError, match="one per state"):
        fit_weights(basis, X, np.zeros(4))
    with pytest.raises(StateError, match="targets must be finite"):
        fit_weights(basis, X, np.array([0.0, np.nan, 0.0, 0.0, 0.0]))
    with pytest.raises(StateError, match="ridge"):
        fit_weights(basis, X, np.zeros(5), ridge=-1.0)
    with pytest.raises(StateError, match="shape"):
        fit_weights(basis, X[:, :1], np.zeros(5))
