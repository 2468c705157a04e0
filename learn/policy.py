"""Gaussian policy with a linear mean over basis features (paper eq. 25).

``a ~ N(mu, sigma^2)``, ``mu = theta^T phi(x)``; ``a`` and ``mu`` in m/s, ``phi`` dimensionless.
"""

from __future__ import annotations

import math

import numpy as np
from hoapcom.learn.basis import GaussianBasis
from hoapcom.learn.config import LearnerConfig
from hoapcom.learn.errors import LearnConfigError, StateError

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


class GaussianPolicy:
    """Gaussian policy ``N(theta^T phi, sigma^2)`` with an optional clip of the executed action.

    The clip ``[action_low, action_high]`` applies only to the action sent to the robot
    (:meth:`clip`). :meth:`sample` returns the *unclipped* draw and :meth:`grad_log_prob` /
    :meth:`log_prob` must be given that draw: it is what the Gaussian produced, so the score
    ``(a - mu) / sigma^2 * phi`` stays an unbiased likelihood-ratio term. (With the default
    sigma = 0.02 m/s and a 0.3 m/s clip, clipping matters only when mu itself is near the bound.)
    """

    def __init__(
        self,
        basis: GaussianBasis,
        sigma: float,
        theta: np.ndarray | None = None,
        action_low: float | None = None,
        action_high: float | None = None,
    ) -> None:
        """Build the policy. sigma > 0 [m/s]; theta (n_features,) [m/s], default zeros."""
        if not (math.isfinite(sigma) and sigma > 0.0):
            raise LearnConfigError(
                f"GaussianPolicy.sigma = {sigma!r} is out of range: allowed is a finite number > 0",
                field="sigma",
                value=sigma,
            )
        lo = -math.inf if action_low is None else float(action_low)
        hi = math.inf if action_high is None else float(action_high)
        if not lo < hi:
            raise LearnConfigError(
                f"GaussianPolicy.action_low = {lo!r} is out of range: allowed is < action_high "
                f"= {hi!r}",
                field="action_low",
                value=lo,
            )
        self.basis = basis
        self.sigma = float(sigma)
        self.action_low = lo
        self.action_high = hi
        self._theta = np.zeros(basis.n_features)
        if theta is not None:
            self.theta = theta

    @property
    def n_features(self) -> int:
        """Length of theta and phi."""
        return self.basis.n_features

    @property
    def theta(self) -> np.ndarray:
        """Mean weights (n_features,) [m/s], a read-only view; assign to replace (copied)."""
        v = self._theta.view()
        v.flags.writeable = False
        return v

    @theta.setter
    def theta(self, value: np.ndarray) -> None:
        value = np.array(value, dtype=float)  # copy
        if value.shape != (self.n_features,):
            raise StateError(f"theta must have shape ({self.n_features},), got {value.shape}")
        self._theta = value

    def _check_phi(self, phi: np.ndarray) -> None:
        if phi.shape != (self.n_features,):
            raise StateError(f"phi must have shape ({self.n_features},), got {phi.shape}")

    def mean(self, phi: np.ndarray) -> float:
        """Mean action mu = theta^T phi [m/s]; phi (n_features,)."""
        self._check_phi(phi)
        return float(self._theta @ phi)

    def sample(self, phi: np.ndarray, rng: np.random.Generator) -> tuple[float, float]:
        """Draw one action: returns (a, mu) [m/s], ``a`` unclipped; one normal draw from rng."""
        mu = self.mean(phi)
        return mu + self.sigma * float(rng.standard_normal()), mu

    def clip(self, a: float) -> float:
        """Executed action: a clipped to [action_low, action_high] [m/s]."""
        return min(max(a, self.action_low), self.action_high)

    def log_prob(self, phi: np.ndarray, a: float) -> float:
        """Log density of the (unclipped) action a [m/s] at features phi (n_features,)."""
        z = (a - self.mean(phi)) / self.sigma
        return -0.5 * z * z - math.log(self.sigma) - _LOG_SQRT_2PI

    def grad_log_prob(self, phi: np.ndarray, a: float, out: np.ndarray | None = None) -> np.ndarray:
        """Score d log pi / d theta = (a - mu) / sigma^2 * phi: (n_features,) [1/(m/s)].

        ``a`` must be the unclipped sample. With ``out`` the result is written there.
        """
        coeff = (a - self.mean(phi)) / (self.sigma * self.sigma)
        if out is None:
            return coeff * phi
        return np.multiply(phi, coeff, out=out)

    def __repr__(self) -> str:
        return (
            f"GaussianPolicy(n_features={self.n_features}, sigma={self.sigma}, "
            f"clip=[{self.action_low}, {self.action_high}])"
        )


class DeterministicPolicy:
    """The deterministic policy ``clip(theta^T phi(x))`` of a weight vector (no exploration).

    What an episodic learner's candidates and mean are played as, and what every learner is
    evaluated as: the same arithmetic as :meth:`hoapcom.learn.ActorCritic.mean_action`. ``episode``
    records how many training episodes produced ``theta`` (for reports).

    On a basis with a compact time support (``learner.t_support``) the action is exactly
    ``0.0`` m/s before :attr:`zero_until`, whatever theta is (every feature is 0 there).
    """

    def __init__(self, config: LearnerConfig, theta: np.ndarray, episode: int = 0) -> None:
        """config: the basis and the action clip; theta (n_features,) [m/s]."""
        self.config = config
        self.basis = GaussianBasis.from_config(config)
        self.policy = GaussianPolicy(
            self.basis,
            config.sigma,
            theta=theta,
            action_low=config.action_low,
            action_high=config.action_high,
        )
        if not np.isfinite(self.policy.theta).all():
            raise StateError("theta must be finite")
        self.episode = int(episode)
        self._phi = np.empty(self.basis.n_features)
        self._zero_until = self.basis.support_start

    @property
    def zero_until(self) -> float:
        """Time [s] before which the action is exactly 0.0 m/s (-inf: no such time)."""
        return self._zero_until

    @property
    def theta(self) -> np.ndarray:
        """The weights (n_features,) [m/s], read-only."""
        return self.policy.theta

    def mean_action(self, state: np.ndarray) -> float:
        """clip(theta^T phi(state)) [m/s]; state (2,) = (s_x [box units], t [s])."""
        if state[1] < self._zero_until:
            return 0.0  # every feature is 0: exactly 0.0 (not -0.0, whatever theta's signs)
        return self.policy.clip(self.policy.mean(self.basis(state, out=self._phi)))

    def __repr__(self) -> str:
        return f"DeterministicPolicy({self.basis!r}, episode={self.episode})"
