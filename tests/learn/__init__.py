"""Tests of the ``hoapcom.learn`` package, and the toy environments with known optima they share."""

from __future__ import annotations

from typing import Any

import numpy as np


def bandit_optimum(s: np.ndarray) -> np.ndarray:
    """Optimal action of :class:`ContextBandit` at states s (..., 2) [box units, s] -> (...) m/s."""
    s = np.asarray(s, dtype=float)
    return 0.1 + 0.08 * s[..., 0] + 0.02 * (s[..., 1] - 2.25)


class ContextBandit:
    """One-step episodes: state uniform in the paper's box, reward -(a - a*(x))^2, done at once."""

    def __init__(self) -> None:
        self.s = np.zeros(2)

    def reset(self, seed: int) -> np.ndarray:
        r = np.random.default_rng(seed)
        self.s = np.array([r.uniform(-1.0, 0.0), r.uniform(0.5, 4.0)])
        return self.s.copy()

    def step(self, action: float) -> tuple[np.ndarray, float, bool, dict[str, Any]]:
        err = action - float(bandit_optimum(self.s))
        return self.s.copy(), -(err**2), True, {"err": err}


class LinearQuadraticEnv:
    """Finite-horizon scalar LQ problem: s' = s + a dt, r = -q (s' - g)^2 - lam a^2.

    T steps at t_k = 0.5 + dt k (inside the paper's t box); start s0 ~ U(-0.9, -0.6). The optimum
    of the discounted criterion the learner follows (return of each action discounted by beta) is
    the linear feedback a_k = -K_k (s - g) from :meth:`gains` (scalar Riccati recursion).
    """

    T = 8
    dt = 0.5
    goal = -0.3
    q = 1.0
    lam = 2.0

    def __init__(self) -> None:
        self.k = 0
        self.s = 0.0

    def reset(self, seed: int) -> np.ndarray:
        self.k = 0
        self.s = float(np.random.default_rng(seed).uniform(-0.9, -0.6))
        return np.array([self.s, 0.5])

    def step(self, action: float) -> tuple[np.ndarray, float, bool, dict[str, Any]]:
        self.s += action * self.dt
        self.k += 1
        r = -self.q * (self.s - self.goal) ** 2 - self.lam * action * action
        return np.array([self.s, 0.5 + self.dt * self.k]), r, self.k == self.T, {"s": self.s}

    @classmethod
    def gains(cls, beta: float) -> np.ndarray:
        """Optimal feedback gains K_k, k = 0..T-1, for discount beta: (T,) [1/s]."""
        K = np.zeros(cls.T)
        P = 0.0
        for k in reversed(range(cls.T)):
            M = cls.q + beta * P
            K[k] = M * cls.dt / (M * cls.dt**2 + cls.lam)
            P = M * (1.0 - K[k] * cls.dt) ** 2 + cls.lam * K[k] ** 2
        return K

    @classmethod
    def optimal_path(cls, beta: float, s0: float) -> tuple[np.ndarray, np.ndarray]:
        """States (T, 2) and optimal actions (T,) along the optimal trajectory from s0."""
        K = cls.gains(beta)
        states, actions = [], []
        s = s0
        for k in range(cls.T):
            a = -K[k] * (s - cls.goal)
            states.append([s, 0.5 + cls.dt * k])
            actions.append(a)
            s += a * cls.dt
        return np.array(states), np.array(actions)
