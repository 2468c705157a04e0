"""Configuration of the learner (``learner.*``): one frozen dataclass of documented fields.

Defaults are the paper's values where it gives one (Matsubara et al., ICRA 2007, section IV) and
otherwise the choices of docs/method.md section 6. Every field says its source; validation,
the dict form and the field list come from :mod:`hoapcom.configs`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from hoapcom.learn.errors import LearnConfigError

from hoapcom.configs import Config, document, setting

#: learner.kind: the paper's actor-critic, an episodic learner (hoapcom.learn.episodic), or a
#: deep-RL baseline of Stable-Baselines3 (trained by the application, hoapcom.app.sb3_seed)
LEARNER_KINDS = ("actor_critic", "pgpe", "cmaes", "ppo", "sac")
EPISODIC_KINDS = ("pgpe", "cmaes")
RL_KINDS = ("ppo", "sac")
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
    "t_support",
)


@document
@dataclass(frozen=True)
class LearnerConfig(Config):
    """Hyper-parameters of the basis, the policy and the learner (``learner.*``).

    State units are the basis' normalised units (s_x in the paper's -1..0 box, t in seconds);
    actions are CoM x velocities in m/s. Defaults are the paper's values where it gives one,
    otherwise the choices of docs/method.md section 6.
    """

    _error: ClassVar[type[Exception]] = LearnConfigError

    # --- features: 10 x 10 normalised Gaussians on an even grid (paper, section IV) ---
    n_basis_x: int = setting(10, ge=2, doc="Gaussians along CoM x (paper: 10 x 10 grid)")
    n_basis_t: int = setting(10, ge=2, doc="Gaussians along t (paper: 10 x 10 grid)")
    x_low: float = setting(-1.0, unit="box units", doc="lower edge of the CoM-x box (paper: -1)")
    x_high: float = setting(0.0, unit="box units", doc="upper edge of the CoM-x box (paper: 0)")
    t_low: float = setting(0.5, unit="s", doc="lower edge of the time box (paper: 0.5 s)")
    t_high: float = setting(4.0, unit="s", doc="upper edge of the time box (paper: 4.0 s)")
    width_scale: float = setting(
        1.0, gt=0.0, doc="Gaussian width in grid spacings (choose: 1, docs/method.md)"
    )
    normalized: bool = setting(
        True,
        doc="features normalised to sum to 1 (choose: yes for the paper; no: each Gaussian on "
        "its own, the action 0 far from the box)",
    )
    t_support: float = setting(
        0.0,
        ge=0.0,
        unit="widths",
        doc="unnormalised features only: each time Gaussian cut to exactly 0 beyond this many "
        "widths from its centre (shifted to stay continuous), so the action is exactly 0 before "
        "the first one's support and the episodes share that part; 0 = Gaussians everywhere",
    )
    # --- policy (paper eq. 25) ---
    sigma: float = setting(
        0.02,
        gt=0.0,
        unit="m/s",
        doc="exploration std: the actor-critic's action noise (paper ~0.02); an episodic "
        "learner's initial search std of every weight",
    )
    sigma_final: float = setting(
        0.0,
        ge=0.0,
        unit="m/s",
        doc="actor-critic: 0 = sigma fixed (paper); > 0: sigma decays geometrically to this "
        "over sigma_decay_episodes, then stays",
    )
    sigma_decay_episodes: int = setting(3000, ge=1, doc="actor-critic: episodes of the decay")
    step_follows_sigma: bool = setting(
        True,
        doc="actor-critic with a decay: alpha_theta = eta sigma sigma_k (True) or eta sigma^2 "
        "throughout (False)",
    )
    action_low: float = setting(-0.3, unit="m/s", doc="clip of the executed action (choose)")
    action_high: float = setting(0.3, unit="m/s", doc="clip of the executed action (choose)")
    initial_mean: float = setting(
        0.0, unit="m/s", doc="the policy mean everywhere at the start (0: the CoM held still)"
    )
    # --- actor-critic (Kimura & Kobayashi; docs/method.md section 6) ---
    beta: float = setting(
        0.95, ge=0.0, lt=1.0, doc="actor-critic: trace decay and critic discount (choose: 0.95)"
    )
    alpha_v: float = setting(0.2, gt=0.0, doc="actor-critic: critic step (choose: 0.1-0.3)")
    eta: float = setting(
        0.05,
        ge=0.0,
        doc="actor-critic: alpha_theta = eta sigma^2 (choose: 0.01-0.1); 0 = actor frozen, only "
        "the critic learns",
    )
    use_critic: bool = setting(True, doc="actor-critic: False = GPOMDP/OLPOMDP (V = 0, delta = r)")
    # --- which learner (docs/learning.md) ---
    kind: str = setting(
        "actor_critic",
        choices=LEARNER_KINDS,
        doc="actor_critic: the paper's per-step actor-critic; pgpe or cmaes: episodic search "
        "over the weights of the deterministic policy, each candidate one episode; ppo or sac: "
        'Stable-Baselines3\'s (pip install "hoapcom[rl]"), an MLP on the normalised state',
    )
    population: int = setting(
        16,
        ge=2,
        doc="episodic learners: candidates per generation (even for pgpe: symmetric pairs)",
    )
    cmaes_covariance: str = setting(
        "auto",
        choices=COVARIANCES,
        doc="cmaes: full, diagonal (separable CMA-ES), auto = diagonal from 100 weights on",
    )
    tilt_constraint_deg: float = setting(
        0.0,
        ge=0.0,
        unit="deg",
        doc="cmaes: > 0 makes the largest sole tilt of an episode a constraint of the search, "
        "tilt <= this, handled by cma's augmented Lagrangian; the candidates are then played "
        "without the heel rule (task.max_foot_tilt_deg), which still judges every reported "
        "play; 0 = off (a heel past the rule is a fall in the return)",
    )
    restart_episodes: int = setting(
        0,
        ge=0,
        doc="cmaes: after this many training episodes (rounded up to whole generations), "
        "restart CMA-ES around the best standing play so far, a local search whose mean is "
        "then the policy; 0 = off",
    )
    restart_sigma_factor: float = setting(
        0.1,
        gt=0.0,
        le=1.0,
        doc="cmaes restart: the local search's initial step, this factor times each weight's "
        "search std at the restart",
    )
    pgpe_lr_mean: float = setting(
        3.0,
        gt=0.0,
        doc="pgpe: step of the mean per generation, in units of the rank-weighted "
        "perturbations (choose: as fast as separable CMA-ES on a 200-weight quadratic)",
    )
    pgpe_lr_sigma: float = setting(
        0.2, gt=0.0, doc="pgpe: step of each weight's search std along its gradient"
    )
    pgpe_sigma_max_change: float = setting(
        0.2, gt=0.0, le=1.0, doc="pgpe: bound on each search std's relative change per generation"
    )
    pgpe_momentum: float = setting(
        0.0, ge=0.0, lt=1.0, doc="pgpe: momentum on the mean's step (0 = off)"
    )
    pgpe_shaping: str = setting(
        "ranks",
        choices=SHAPINGS,
        doc="pgpe: ranks (centred ranks) or baseline (Sehnke et al.'s reward normalisation)",
    )

    # --- the deep-RL baselines (Stable-Baselines3; docs/learning.md) ---
    rl_learning_rate: float = setting(
        3e-4, gt=0.0, doc="ppo and sac: Adam's step (SB3's default for both)"
    )
    rl_n_steps: int = setting(
        2048,
        ge=8,
        doc="ppo: environment steps per rollout (SB3's default; about 26 episodes of 80 "
        "steps); a checkpoint after every rollout",
    )
    rl_batch_size: int = setting(
        0, ge=0, doc="ppo and sac: minibatch; 0 = SB3's default (ppo 64, sac 256)"
    )
    rl_learning_starts: int = setting(
        100, ge=0, doc="sac: uniform random steps before learning starts (SB3's default)"
    )
    rl_chunk_steps: int = setting(
        2048,
        ge=1,
        doc="sac: environment steps between checkpoints (ppo: one rollout, rl_n_steps)",
    )
    rl_log_std_init: float = setting(
        0.0,
        ge=-20.0,
        le=2.0,
        doc="ppo: initial log std of the Gaussian in normalised action units (SB3's default "
        "0: a 0.3 m/s spread; the ppo preset's -2.7 is 0.02 m/s, the paper's exploration std)",
    )
    rl_net_arch: tuple[int, ...] = setting(
        (),
        ge=1,
        doc="ppo and sac: hidden layers of the policy and value nets; [] = SB3's default "
        "(ppo 64 x 64, sac 256 x 256)",
    )

    def _validate(self) -> None:
        """The rules between fields."""
        if self.kind in RL_KINDS and not 0.0 < self.action_high <= 1.0:
            self._fail(
                "action_high",
                self.action_high,
                f"a value in (0, 1] m/s for learner.kind = {self.kind!r} (the Gym env's bound)",
            )
        if self.kind == "ppo" and self.rl_batch_size == 1:
            self._fail("rl_batch_size", 1, "0 (SB3's default) or at least 2 for ppo")
        if self.kind in RL_KINDS and self.action_low != -self.action_high:
            self._fail(
                "action_low",
                self.action_low,
                f"-action_high = {-self.action_high} for learner.kind = {self.kind!r} (the "
                "normalised action box [-1, 1] is symmetric)",
            )
        if self.tilt_constraint_deg > 0.0 and self.kind != "cmaes":
            self._fail(
                "tilt_constraint_deg",
                self.tilt_constraint_deg,
                f"0 for learner.kind = {self.kind!r} (the tilt constraint is a cmaes option)",
            )
        if self.restart_episodes and self.kind != "cmaes":
            self._fail(
                "restart_episodes",
                self.restart_episodes,
                f"0 for learner.kind = {self.kind!r} (the restart is a cmaes option)",
            )
        if self.t_support and self.t_support < 1.0:
            self._fail("t_support", self.t_support, "0 (off) or a number of widths >= 1")
        if self.t_support and self.normalized:
            self._fail(
                "t_support",
                self.t_support,
                "0 with normalized = true (normalised features never vanish; set normalized = "
                "false for a compact time support)",
            )
        if self.kind == "pgpe" and self.population % 2:
            self._fail("population", self.population, "an even integer for pgpe (symmetric pairs)")
        for lo, hi in (("x_low", "x_high"), ("t_low", "t_high"), ("action_low", "action_high")):
            if not getattr(self, lo) < getattr(self, hi):
                self._fail(lo, getattr(self, lo), f"a number < {hi} = {getattr(self, hi)!r}")
        if self.eta == 0.0 and not self.use_critic:
            self._fail(
                "eta",
                self.eta,
                "a number > 0 when use_critic is False (eta = 0 without the critic learns nothing)",
            )
        if not self.sigma_final <= self.sigma:
            self._fail(
                "sigma_final",
                self.sigma_final,
                f"0 (off) or 0 < sigma_final <= sigma = {self.sigma}",
            )
        if not self.action_low <= self.initial_mean <= self.action_high:
            self._fail(
                "initial_mean",
                self.initial_mean,
                f"[action_low, action_high] = [{self.action_low}, {self.action_high}]",
            )
        if not math.isfinite(self.alpha_theta):
            self._fail("eta", self.eta, "a number with eta * sigma**2 < inf")

    @property
    def restart_generation(self) -> int:
        """The generation before which CMA-ES restarts (0: no restart)."""
        return -(-self.restart_episodes // self.population) if self.restart_episodes else 0

    @property
    def rl(self) -> bool:
        """True for Stable-Baselines3's ppo and sac."""
        return self.kind in RL_KINDS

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

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> LearnerConfig:
        """Build from a mapping; missing keys take defaults, unknown keys are refused."""
        return super().from_dict(d)
