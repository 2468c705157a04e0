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
from hoapcom.learn.errors import LearnConfigError

_INT = (int, np.integer)
_REAL = (int, float, np.integer, np.floating)


#: learner.kind: the paper's actor-critic, or an episodic learner (hoapcom.learn.episodic)
LEARNER_KINDS = ("actor_critic", "pgpe", "cmaes")
EPISODIC_KINDS = ("pgpe", "cmaes")
COVARIANCES = ("auto", "full", "diagonal")  # hoapcom.learn.cmaes
SHAPINGS = ("ranks", "baseline")  # hoapcom.learn.pgpe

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
    # --- which learner (docs/learning.md) ---
    kind: str = "actor_critic"  # "actor_critic": the paper's per-step actor-critic (the fields
    #   above); "pgpe" or "cmaes": episodic search over the weights of the deterministic policy
    #   clip(theta^T phi), each candidate played as one episode (hoapcom.learn.pgpe,
    #   hoapcom.learn.cmaes). The
    #   episodic learners use sigma as the initial search std of every weight [m/s] and
    #   initial_mean as the start of theta; beta, alpha_v, eta, use_critic and the sigma decay
    #   are the actor-critic's only
    population: int = 16  # choose (episodic learners): candidates per generation, >= 2 (even
    #   for pgpe: symmetric pairs); 16 = two rounds of 8 on 8 workers, near cma's default
    #   4 + 3 ln(n) = 18 for 200 weights
    cmaes_covariance: str = "auto"  # choose: "full" CMA-ES, "diagonal" (separable CMA-ES, for
    #   100 or more weights), "auto" = diagonal from 100 weights on
    pgpe_lr_mean: float = 3.0  # choose: step of the mean per generation, in units of the
    #   shaped-return-weighted perturbations (hoapcom.learn.pgpe); 3 reaches a 200-weight quadratic
    #   with 40 active weights as fast as separable CMA-ES (docs/learning.md)
    pgpe_lr_sigma: float = 0.2  # choose: step of each weight's search std along its gradient
    pgpe_sigma_max_change: float = 0.2  # choose: bound on the relative change of each search std
    #   per generation (0 < value <= 1)
    pgpe_momentum: float = 0.0  # choose: momentum on the mean's step, 0 <= value < 1 (0 = off)
    pgpe_shaping: str = "ranks"  # choose: "ranks" (centred ranks) or "baseline" (Sehnke et
    #   al.'s normalisation by the best return and a moving-average baseline)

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
            elif f.type in ("str", str):
                if not isinstance(value, str):
                    _fail(f.name, value, "a string")
        if self.kind not in LEARNER_KINDS:
            _fail("kind", self.kind, f"one of {', '.join(LEARNER_KINDS)}")
        if self.population < 2:
            _fail("population", self.population, "an integer >= 2 (candidates per generation)")
        if self.kind == "pgpe" and self.population % 2:
            _fail("population", self.population, "an even integer for pgpe (symmetric pairs)")
        if self.cmaes_covariance not in COVARIANCES:
            _fail("cmaes_covariance", self.cmaes_covariance, f"one of {', '.join(COVARIANCES)}")
        if self.pgpe_shaping not in SHAPINGS:
            _fail("pgpe_shaping", self.pgpe_shaping, f"one of {', '.join(SHAPINGS)}")
        for name in ("pgpe_lr_mean", "pgpe_lr_sigma"):
            if not getattr(self, name) > 0.0:
                _fail(name, getattr(self, name), "a finite number > 0")
        if not 0.0 < self.pgpe_sigma_max_change <= 1.0:
            _fail("pgpe_sigma_max_change", self.pgpe_sigma_max_change, "0 < value <= 1")
        if not 0.0 <= self.pgpe_momentum < 1.0:
            _fail("pgpe_momentum", self.pgpe_momentum, "0 <= value < 1")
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
    def episodic(self) -> bool:
        """True for the episodic learners (pgpe, cmaes), False for the actor-critic."""
        return self.kind in EPISODIC_KINDS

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
