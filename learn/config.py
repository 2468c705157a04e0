"""Configuration of the learner: one frozen dataclass, validated on construction.

Defaults are the paper's values where it gives one (Matsubara et al., ICRA 2007, section IV) and
otherwise the suggestions of METHOD.md section 6 (marked "choose"). Every field names its source.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NoReturn

import numpy as np

from learn.errors import LearnConfigError

_INT = (int, np.integer)
_REAL = (int, float, np.integer, np.floating)


# The fields that define the features: weights trained under one value of these mean something
# else under another (ActorCritic.warm_start from another run needs them equal).
BASIS_FIELDS = (
    "n_basis_x",
    "n_basis_t",
    "x_low",
    "x_high",
    "t_low",
    "t_high",
    "width_scale",
    "normalized",
)


@dataclass(frozen=True)
class LearnerConfig:
    """Hyper-parameters of the basis, the Gaussian policy and the actor-critic.

    State units are the basis' normalised units (s_x in the paper's -1..0 box, t in seconds);
    actions are CoM x velocities in m/s.
    """

    # --- features: 10 x 10 normalised Gaussians on an even grid (paper, section IV) ---
    n_basis_x: int = 10  # paper: 10 x 10 grid
    n_basis_t: int = 10  # paper: 10 x 10 grid
    x_low: float = -1.0  # paper's box, s_x lower edge [box units]
    x_high: float = 0.0  # paper's box, s_x upper edge [box units]
    t_low: float = 0.5  # paper's box, t lower edge [s]
    t_high: float = 4.0  # paper's box, t upper edge [s]
    width_scale: float = 1.0  # METHOD.md suggestion (choose): Gaussian width = 1 grid spacing
    normalized: bool = True  # METHOD.md suggestion (choose): features sum to 1
    # --- policy (paper eq. 25) ---
    sigma: float = 0.02  # METHOD.md "choose", about 0.02 [m/s]: exploration std
    sigma_final: float = 0.0  # choose: 0 = sigma fixed (paper). > 0: sigma decays geometrically
    #   from sigma to sigma_final over sigma_decay_episodes episodes, then stays (sigma_at); by
    #   default alpha_theta = eta sigma sigma_k keeps the mean's step eta sigma delta per unit
    #   of trace (what the phase-2/3 runs did by hand: half sigma, twice eta). The expected step
    #   of the mean is alpha_theta dJ/dmu, so this slows the expected progress by sigma_k /
    #   sigma (docs/learning.md, "Step size at small sigma"); step_follows_sigma=False does not
    sigma_decay_episodes: int = 3000  # choose: episodes of the decay (with sigma_final > 0)
    step_follows_sigma: bool = True  # choose, with a decay: True = alpha_theta = eta sigma sigma_k
    #   (above); False = alpha_theta = eta sigma**2 throughout, so the expected step of the mean
    #   alpha_theta dJ/dmu does not shrink with sigma_k (docs/learning.md, "Step size at small
    #   sigma"). Without a decay both are the paper's fixed step.
    action_low: float = -0.3  # choose: clip of the executed action [m/s]
    action_high: float = 0.3  # choose: clip of the executed action [m/s]
    initial_mean: float = 0.0  # choose: mu everywhere at start [m/s] (CoM held still = baseline)
    # --- actor-critic (Kimura & Kobayashi; METHOD.md section 6) ---
    beta: float = 0.95  # METHOD.md suggestion (choose): trace decay and critic discount, [0, 1)
    alpha_v: float = 0.2  # METHOD.md suggestion 0.1-0.3 (choose): critic step
    eta: float = 0.05  # METHOD.md suggestion 0.01-0.1 (choose): alpha_theta = eta * sigma**2;
    #   0 = the actor is frozen and only the critic learns (policy evaluation: it gives a
    #   warm-started policy, e.g. a fitted demonstration, its critic before it learns)
    use_critic: bool = True  # METHOD.md switch: False = GPOMDP/OLPOMDP (V = 0, delta = r)

    def __post_init__(self) -> None:
        """Coerce numbers to their field types and check every range."""
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.type in ("int", int):
                if isinstance(value, bool) or not isinstance(value, _INT):
                    _fail(f.name, value, "an integer")
                object.__setattr__(self, f.name, int(value))
            elif f.type in ("float", float):
                if isinstance(value, bool) or not isinstance(value, _REAL):
                    _fail(f.name, value, "a finite real number")
                value = float(value)
                if not math.isfinite(value):
                    _fail(f.name, value, "a finite real number")
                object.__setattr__(self, f.name, value)
            elif f.type in ("bool", bool):
                if not isinstance(value, bool | np.bool_):
                    _fail(f.name, value, "True or False")
                object.__setattr__(self, f.name, bool(value))
        for name in ("n_basis_x", "n_basis_t"):
            if getattr(self, name) < 2:
                _fail(name, getattr(self, name), "an integer >= 2 (a grid needs a spacing)")
        for lo, hi in (("x_low", "x_high"), ("t_low", "t_high"), ("action_low", "action_high")):
            if not getattr(self, lo) < getattr(self, hi):
                _fail(
                    lo,
                    getattr(self, lo),
                    f"a number < {hi} = {getattr(self, hi)!r}",
                )
        for name in ("width_scale", "sigma", "alpha_v"):
            if not getattr(self, name) > 0.0:
                _fail(name, getattr(self, name), "a finite number > 0")
        if self.eta < 0.0:
            _fail(
                "eta", self.eta, "a finite number >= 0 (0 = actor frozen, only the critic learns)"
            )
        if self.eta == 0.0 and not self.use_critic:
            _fail(
                "eta",
                self.eta,
                "a number > 0 when use_critic is False (eta = 0 without the critic learns nothing)",
            )
        if not 0.0 <= self.sigma_final <= self.sigma:
            _fail(
                "sigma_final",
                self.sigma_final,
                f"0 (off) or 0 < sigma_final <= sigma = {self.sigma}",
            )
        if self.sigma_decay_episodes < 1:
            _fail("sigma_decay_episodes", self.sigma_decay_episodes, "an integer >= 1 (episodes)")
        if not 0.0 <= self.beta < 1.0:
            _fail("beta", self.beta, "0 <= beta < 1")
        if not self.action_low <= self.initial_mean <= self.action_high:
            _fail(
                "initial_mean",
                self.initial_mean,
                f"[action_low, action_high] = [{self.action_low}, {self.action_high}]",
            )
        if not math.isfinite(self.alpha_theta):
            _fail("eta", self.eta, "a number with eta * sigma**2 < inf")

    @property
    def alpha_theta(self) -> float:
        """Actor step size alpha_theta = eta * sigma**2 [(m/s)^2 per unit of eta] (at sigma)."""
        return self.eta * self.sigma**2

    def sigma_at(self, episode: int) -> float:
        """Exploration std [m/s] in episode ``episode`` (0-based) of this learner.

        ``sigma`` when ``sigma_final`` is 0; otherwise ``sigma (sigma_final / sigma)^f`` with
        ``f = min(episode / sigma_decay_episodes, 1)``: a geometric decay, then constant.
        """
        if self.sigma_final == 0.0:
            return self.sigma
        f = min(episode / self.sigma_decay_episodes, 1.0)
        return self.sigma * (self.sigma_final / self.sigma) ** f

    def alpha_theta_at(self, episode: int) -> float:
        """Actor step size in episode ``episode`` (0-based).

        Equals :attr:`alpha_theta` without a decay, and throughout one when
        ``step_follows_sigma`` is False (the expected step of the mean, ``alpha_theta dJ/dmu``,
        then stays the same as sigma shrinks). With a decay and ``step_follows_sigma`` True, the
        step of the mean per unit of TD error and trace, ``alpha_theta (a - mu) / sigma_k^2 ~
        eta sigma``, stays constant instead.
        """
        if self.sigma_final == 0.0 or not self.step_follows_sigma:
            return self.alpha_theta  # fixed step: without a decay, the paper's path bit for bit
        return self.eta * self.sigma * self.sigma_at(episode)

    def to_dict(self) -> dict[str, Any]:
        """Return the fields as a plain, JSON-serialisable dict."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> LearnerConfig:
        """Build a config from a mapping; missing keys take defaults, unknown keys are refused."""
        valid = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(d) - set(valid))
        if unknown:
            raise LearnConfigError(
                f"unknown LearnerConfig key(s) {unknown}; valid keys are {valid}",
                field=unknown[0],
                value=d[unknown[0]],
            )
        return cls(**dict(d))

    def replace(self, **changes: Any) -> LearnerConfig:
        """Return a copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


def _fail(name: str, value: object, allowed: str) -> NoReturn:
    raise LearnConfigError(
        f"LearnerConfig.{name} = {value!r} is out of range: allowed is {allowed}",
        field=name,
        value=value,
    )
