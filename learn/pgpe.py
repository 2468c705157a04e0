"""PGPE: parameter-exploring policy gradients with symmetric sampling (Sehnke et al. 2010).

The search distribution is ``N(mu, diag(sigma^2))`` over the policy weights. Each generation
draws ``N = population / 2`` perturbations ``eps_n ~ N(0, diag(sigma^2))`` and plays the pairs
``mu + eps_n``, ``mu - eps_n`` (symmetric sampling: the pair's difference cancels the
baseline, its mean measures the curvature). With shaped returns ``f+_n``, ``f-_n``:

- mean: ``mu += lr_mean * (1/N) sum_n eps_n (f+_n - f-_n) / 2`` (an optional momentum on it);
- std, per weight, by its own gradient: ``sigma += lr_sigma * (1/N) sum_n (fbar_n - b)
  (eps_n^2 - sigma^2) / sigma`` with ``fbar_n = (f+_n + f-_n) / 2``, the change of each
  ``sigma_j`` bounded to a fraction ``sigma_max_change`` of its value per generation.

Two shapings of the returns:

- ``"ranks"`` (default): centred ranks over the generation, in [-0.5, 0.5], baseline ``b = 0``;
  invariant to the reward's scale and to the size of a fall's penalty.
- ``"baseline"``: Sehnke et al.'s reward normalisation: ``f+ - f-`` divided by ``2 m - r+ - r-``
  and ``fbar - b`` by ``m - b``, with ``m`` the largest return seen so far and ``b`` a moving
  average (0.9 / 0.1) of the generations' mean returns.

The sums are averaged over the N pairs (the paper sums them), so the step sizes do not depend
on the population.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hoapcom.learn.checkpoint import rng_from_state, rng_state
from hoapcom.learn.config import SHAPINGS
from hoapcom.learn.episodic import EpisodicLearner, centered_ranks
from hoapcom.learn.errors import CheckpointError, LearnConfigError

_SIGMA_FLOOR = 1e-12


class PGPE(EpisodicLearner):
    """Symmetric-sampling PGPE with a per-weight std adapted by its own gradient."""

    kind = "pgpe"
    format = "learn.PGPE"

    def __init__(
        self,
        n: int,
        population: int,
        sigma: float,
        rng: np.random.Generator,
        theta0: np.ndarray | None = None,
        *,
        lr_mean: float = 3.0,
        lr_sigma: float = 0.2,
        sigma_max_change: float = 0.2,
        momentum: float = 0.0,
        shaping: str = "ranks",
    ) -> None:
        """See the module docstring; ``population`` must be even (pairs)."""
        super().__init__(n, population, sigma, rng, theta0)
        if self.population % 2:
            raise LearnConfigError(
                f"population = {population} is out of range: PGPE needs an even number "
                "(symmetric pairs mu + eps, mu - eps)",
                field="population",
                value=population,
            )
        for name, value, lo, hi in (
            ("lr_mean", lr_mean, 0.0, math.inf),
            ("lr_sigma", lr_sigma, 0.0, math.inf),
            ("sigma_max_change", sigma_max_change, 0.0, 1.0),
        ):
            if not (isinstance(value, int | float) and lo < value < hi or value == hi == 1.0):
                raise LearnConfigError(
                    f"pgpe_{name} = {value!r} is out of range: allowed is {lo} < value"
                    f"{' <= 1' if hi == 1.0 else ''} (finite)",
                    field=f"pgpe_{name}",
                    value=value,
                )
        if not (isinstance(momentum, int | float) and 0.0 <= momentum < 1.0):
            raise LearnConfigError(
                f"pgpe_momentum = {momentum!r} is out of range: allowed is 0 <= value < 1",
                field="pgpe_momentum",
                value=momentum,
            )
        if shaping not in SHAPINGS:
            raise LearnConfigError(
                f"pgpe_shaping = {shaping!r} is not known: allowed is one of {SHAPINGS}",
                field="pgpe_shaping",
                value=shaping,
            )
        self.lr_mean = float(lr_mean)
        self.lr_sigma = float(lr_sigma)
        self.sigma_max_change = float(sigma_max_change)
        self.momentum = float(momentum)
        self.shaping = shaping
        self._mu = self._theta0.copy()
        self._sigma = np.full(self.n, self.sigma0)
        self._velocity = np.zeros(self.n)
        self._eps: np.ndarray | None = None
        self._baseline = math.nan  # moving average of the mean returns ("baseline" shaping)
        self._best = -math.inf  # largest return seen ("baseline" shaping)

    @property
    def theta(self) -> np.ndarray:
        v = self._mu.view()
        v.flags.writeable = False
        return v

    @property
    def search_std(self) -> np.ndarray:
        v = self._sigma.view()
        v.flags.writeable = False
        return v

    def _sample(self) -> np.ndarray:
        half = self.population // 2
        eps = self.rng.standard_normal((half, self.n)) * self._sigma
        self._eps = eps
        cand = np.empty((self.population, self.n))
        cand[0::2] = self._mu + eps
        cand[1::2] = self._mu - eps
        return cand

    def _update(self, candidates: np.ndarray, returns: np.ndarray) -> None:
        eps = self._eps
        assert eps is not None  # set by _sample, which ask() called
        r_plus, r_minus = returns[0::2], returns[1::2]
        if self.shaping == "ranks":
            f = centered_ranks(returns)
            diff = f[0::2] - f[1::2]  # in [-1, 1]
            centred = 0.5 * (f[0::2] + f[1::2])  # baseline 0: the ranks' mean
        else:
            self._best = max(self._best, float(returns.max()))
            mean = float(returns.mean())
            b = mean if math.isnan(self._baseline) else self._baseline
            m = self._best
            diff = (r_plus - r_minus) / np.maximum(2.0 * m - r_plus - r_minus, 1e-12)
            centred = (0.5 * (r_plus + r_minus) - b) / max(m - b, 1e-12)
            self._baseline = mean if math.isnan(self._baseline) else 0.9 * b + 0.1 * mean
        half = len(diff)
        step = self.lr_mean * (diff @ eps) / (2.0 * half)
        sigma = self._sigma
        grad_sigma = (centred @ ((eps * eps - sigma * sigma) / sigma)) / half
        bound = self.sigma_max_change * sigma
        new_sigma = sigma + np.clip(self.lr_sigma * grad_sigma, -bound, bound)
        self._velocity = self.momentum * self._velocity + step
        self._mu = self._mu + self._velocity
        self._sigma = np.maximum(new_sigma, _SIGMA_FLOOR)
        self._eps = None

    def _settings(self) -> dict[str, Any]:
        return {
            "lr_mean": self.lr_mean,
            "lr_sigma": self.lr_sigma,
            "sigma_max_change": self.sigma_max_change,
            "momentum": self.momentum,
            "shaping": self.shaping,
        }

    def _state(self) -> dict[str, Any]:
        return {
            "mu": self._mu.copy(),
            "sigma": self._sigma.copy(),
            "velocity": self._velocity.copy(),
            "baseline": None if math.isnan(self._baseline) else self._baseline,
            "best": None if self._best == -math.inf else self._best,
            "rng": rng_state(self.rng),
        }

    def _load_state(self, state: Any, generation: int) -> None:
        if not isinstance(state, dict):
            raise CheckpointError("PGPE checkpoint has no 'state' table")
        try:
            arrays = {
                k: self._weights(f"checkpoint '{k}'", state[k], CheckpointError)
                for k in ("mu", "sigma", "velocity")
            }
            rng = rng_from_state(state["rng"])
            baseline = math.nan if state["baseline"] is None else float(state["baseline"])
            best = -math.inf if state["best"] is None else float(state["best"])
        except (KeyError, TypeError, ValueError) as exc:
            raise CheckpointError(f"PGPE checkpoint state is incomplete ({exc!r})") from None
        if not (arrays["sigma"] > 0).all():
            raise CheckpointError("PGPE checkpoint: sigma must be > 0 everywhere")
        self._mu, self._sigma, self._velocity = arrays["mu"], arrays["sigma"], arrays["velocity"]
        self._baseline, self._best = baseline, best
        self.rng = rng
        self._eps = None
