"""Kimura & Kobayashi actor-critic with an eligibility trace (docs/method.md section 6).

Per transition ``(x, a, r, x')`` with features ``phi = phi(x)``, ``phi' = phi(x')``:

- critic ``V(x) = w^T phi``; TD(0) error ``delta = r + beta V(x') - V(x)``, ``V(x') = 0`` after
  the last step; ``w += alpha_v delta phi``;
- actor trace ``D = beta D + (a - mu) / sigma^2 phi`` (``D = 0`` at the start of each episode),
  ``theta += alpha_theta delta D`` with ``alpha_theta = eta sigma^2`` (with a sigma decay,
  ``LearnerConfig.sigma_final``: sigma_k and ``alpha_theta = eta sigma sigma_k`` per episode k).

With ``use_critic=False`` the critic is off (``V = 0``, ``delta = r``): GPOMDP/OLPOMDP
(Baxter & Bartlett 2001). The trace is updated before the actor step, so the action just taken
is credited with the reward it earned. All updates of one transition are computed into new
arrays, checked for NaN/inf, and only then committed.

Longer than 400 lines: one learner, whose docstrings carry the update equations and
whose checks keep its parameters at their last good values on a NaN.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hoapcom.learn.basis import GaussianBasis
from hoapcom.learn.checkpoint import rng_from_state, rng_state
from hoapcom.learn.config import LearnerConfig
from hoapcom.learn.errors import (
    CheckpointError,
    LearnConfigError,
    LearnError,
    StateError,
    divergence,
)
from hoapcom.learn.interface import EpisodeStats, EpisodicEnv
from hoapcom.learn.policy import GaussianPolicy

STATE_DICT_FORMAT = "learn.ActorCritic"
STATE_DICT_VERSION = 1


class ActorCritic:
    """Online actor-critic learner of a 1-D action (target CoM x velocity, m/s).

    Drive it step by step (``begin_episode``, then ``act`` / ``observe`` alternately until
    ``done``) or with :meth:`run_episode`. ``rng`` given here is the learner's own generator, used
    whenever a call gets ``rng=None``; it is saved in :meth:`state_dict`.
    """

    def __init__(self, config: LearnerConfig, rng: np.random.Generator | None = None) -> None:
        """Build basis, policy (mu = initial_mean everywhere) and zero critic from config."""
        if not isinstance(config, LearnerConfig):
            raise TypeError(f"config must be a LearnerConfig, got {type(config).__name__}")
        self.config = config
        self.rng = rng
        self.basis = GaussianBasis.from_config(config)
        # theta = initial_mean gives mu = initial_mean exactly when the basis is normalised.
        self.policy = GaussianPolicy(
            self.basis,
            config.sigma,
            theta=np.full(self.basis.n_features, config.initial_mean),
            action_low=config.action_low,
            action_high=config.action_high,
        )
        n = self.basis.n_features
        self._w = np.zeros(n)
        self._trace = np.zeros(n)
        self.episode = 0  # number of completed episodes
        self._in_episode = False
        self._step = 0
        self._pending = False
        self._phi = np.zeros(n)
        self._mu = 0.0
        self._a = 0.0
        self.last_delta = math.nan  # TD error of the last observed transition
        self._alpha_theta = config.alpha_theta  # this episode's actor step (begin_episode)

    # ---------------------------------------------------------------- read-only views
    @property
    def theta(self) -> np.ndarray:
        """Actor weights (n_features,) [m/s], read-only view."""
        return self.policy.theta

    @property
    def w(self) -> np.ndarray:
        """Critic weights (n_features,) [reward units], read-only view."""
        v = self._w.view()
        v.flags.writeable = False
        return v

    @property
    def trace(self) -> np.ndarray:
        """Eligibility trace D (n_features,) [1/(m/s)], read-only view."""
        v = self._trace.view()
        v.flags.writeable = False
        return v

    @property
    def in_episode(self) -> bool:
        """True between begin_episode() and the observe(..., done=True) that ends it."""
        return self._in_episode

    # ---------------------------------------------------------------- evaluation
    def features(self, state: np.ndarray) -> np.ndarray:
        """Features phi(state): state (2,) = (s_x [box units], t [s]) -> (n_features,)."""
        state = self._check_state(state, "state")
        return self.basis(state)

    def value(self, state: np.ndarray) -> float:
        """Critic value V(state) [reward units]; 0 when use_critic is False."""
        if not self.config.use_critic:
            return 0.0
        return float(self._w @ self.features(state))

    def mean_action(self, state: np.ndarray) -> float:
        """Deterministic (clipped) action clip(mu(state)) [m/s]; does not touch learner state."""
        return self.policy.clip(self.policy.mean(self.features(state)))

    # ---------------------------------------------------------------- stepping
    def begin_episode(self) -> None:
        """Start an episode: reset the trace D to 0 (discards any unfinished episode).

        Sets the episode's exploration std (``config.sigma_at(episode)``).
        """
        self.policy.sigma = self.config.sigma_at(self.episode)
        self._alpha_theta = self.config.alpha_theta_at(self.episode)
        self._trace[:] = 0.0
        self._in_episode = True
        self._pending = False
        self._step = 0

    def abort_episode(self) -> None:
        """Discard an unfinished episode (e.g. after a DivergenceError): D = 0, not counted.

        The parameters keep their values; state_dict() is allowed again afterwards.
        """
        self._trace[:] = 0.0
        self._in_episode = False
        self._pending = False
        self._step = 0

    def act(
        self,
        state: np.ndarray,
        rng: np.random.Generator | None = None,
        deterministic: bool = False,
    ) -> float:
        """Choose the action [m/s] at state (2,) and remember it for the next observe().

        Samples a ~ N(mu, sigma^2) (one normal draw from rng, or the learner's rng) unless
        deterministic, which uses a = mu. Returns the clipped action to execute; the update
        uses the unclipped a.
        """
        if not self._in_episode:
            raise LearnError("act() outside an episode: call begin_episode() first")
        if self._pending:
            raise LearnError(
                "act() called twice without observe(): report the reward of the previous action "
                "with observe(), or call begin_episode() to abandon the episode"
            )
        state = self._check_state(state, "state")
        phi = self.basis(state, out=self._phi)
        mu = self.policy.mean(phi)
        if not math.isfinite(mu):
            raise divergence("policy mean mu", episode=self.episode, step=self._step)
        if deterministic:
            a = mu
        else:
            gen = rng if rng is not None else self.rng
            if gen is None:
                raise LearnError(
                    "act() needs a numpy Generator: pass rng=..., or give one to ActorCritic()"
                )
            a, _ = self.policy.sample(phi, gen)
        if not math.isfinite(a):
            raise divergence("action", episode=self.episode, step=self._step)
        self._mu = mu
        self._a = a
        self._pending = True
        return self.policy.clip(a)

    def observe(self, reward: float, next_state: np.ndarray | None, done: bool) -> float:
        """Update critic and actor for the transition just taken; returns the TD error delta.

        reward [reward units]; next_state (2,) (ignored, may be None, when done); done ends the
        episode (V(x') = 0, episode counter + 1). Raises DivergenceError, leaving theta, w and D
        at their last good values, if the reward or any update is non-finite.
        """
        if not self._pending:
            raise LearnError("observe() without a preceding act(): call act(state) first")
        cfg = self.config
        ep, st = self.episode, self._step
        reward = float(reward)
        if not math.isfinite(reward):
            raise divergence(
                "reward",
                episode=ep,
                step=st,
                detail=f"r = {reward}",
                hint="the environment returned it: check the simulator / reward computation",
            )
        phi = self._phi
        with np.errstate(all="ignore"):
            if cfg.use_critic:
                v = float(self._w @ phi)
                if done:
                    v_next = 0.0
                else:
                    if next_state is None:
                        raise StateError("next_state is required when done is False")
                    nxt = self._check_state(next_state, "next state")
                    v_next = float(self._w @ self.basis(nxt))
                delta = reward + cfg.beta * v_next - v
            else:
                if not done and next_state is not None:
                    self._check_state(next_state, "next state")
                delta = reward
            if not math.isfinite(delta):
                raise divergence("TD error delta", episode=ep, step=st, detail=f"delta = {delta}")
            sigma = self.policy.sigma
            coeff = (self._a - self._mu) / (sigma * sigma)
            trace = cfg.beta * self._trace + coeff * phi
            theta = self.policy._theta + (self._alpha_theta * delta) * trace
            w = self._w + (cfg.alpha_v * delta) * phi if cfg.use_critic else self._w
        for name, arr in (("eligibility trace D", trace), ("actor weights theta", theta)):
            if not np.isfinite(arr).all():
                raise divergence(name, episode=ep, step=st)
        if cfg.use_critic and not np.isfinite(w).all():
            raise divergence(
                "critic weights w",
                episode=ep,
                step=st,
                hint="lower alpha_v (critic step) or scale the reward down",
            )
        # commit
        self._trace = trace
        self.policy._theta = theta
        self._w = w
        self._pending = False
        self._step += 1
        self.last_delta = delta
        if done:
            self._in_episode = False
            self.episode += 1
        return delta

    def run_episode(
        self,
        env: EpisodicEnv,
        rng: np.random.Generator | None = None,
        seed: int | None = None,
        deterministic: bool = False,
        max_steps: int = 100_000,
    ) -> EpisodeStats:
        """Run and learn from one episode of env; returns its stats.

        seed is passed to env.reset; by default it is drawn from rng (so runs are reproducible
        from the generator alone). deterministic executes mu (no exploration; the critic still
        learns). Raises LearnError if env never reports done within max_steps; on a
        DivergenceError the parameters keep their last good values and the episode stays open:
        call abort_episode() before checkpointing.
        """
        gen = rng if rng is not None else self.rng
        if seed is None:
            if gen is None:
                raise LearnError("run_episode() needs rng (or an explicit seed) to seed env.reset")
            seed = int(gen.integers(0, 2**31 - 1))
        index = self.episode
        self.begin_episode()
        state = env.reset(seed)
        ret = 0.0
        info: dict[str, Any] = {}
        for n in range(1, max_steps + 1):
            a = self.act(state, gen, deterministic=deterministic)
            state, reward, done, info = env.step(a)
            self.observe(reward, state, done)
            ret += float(reward)
            if done:
                return EpisodeStats(episode_return=ret, n_steps=n, info=dict(info), episode=index)
        raise LearnError(
            f"episode {index} did not end within max_steps = {max_steps}: the environment must "
            "return done=True at its last step"
        )

    def evaluate_episode(
        self, env: EpisodicEnv, seed: int, max_steps: int = 100_000
    ) -> EpisodeStats:
        """Roll out the deterministic policy clip(mu) without learning; returns its stats.

        Touches neither parameters, trace, episode counter nor any generator.
        """
        state = env.reset(seed)
        ret = 0.0
        for n in range(1, max_steps + 1):
            state, reward, done, info = env.step(self.mean_action(state))
            ret += float(reward)
            if done:
                return EpisodeStats(
                    episode_return=ret, n_steps=n, info=dict(info), episode=self.episode
                )
        raise LearnError(
            f"evaluation episode did not end within max_steps = {max_steps}: the environment "
            "must return done=True at its last step"
        )

    # ---------------------------------------------------------------- warm start
    def warm_start(self, theta: np.ndarray, w: np.ndarray) -> None:
        """Start from given actor and critic weights, e.g. another learner's after training.

        For a second learning phase with other settings (a smaller sigma, another step size):
        the weights are copied, the episode count stays 0 and the trace is empty. Only before
        the first episode (LearnError otherwise); the weights must be finite, of shape
        (n_features,) (StateError).
        """
        if self.episode != 0 or self._in_episode:
            raise LearnError(
                f"warm_start() after {self.episode} episodes: it sets the starting weights, "
                "call it on a fresh learner"
            )
        arrays = [
            self._weights(f"warm_start {name}", v, StateError)
            for name, v in (("theta", theta), ("w", w))
        ]
        self.policy.theta = arrays[0]
        self._w = arrays[1]

    # ---------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict[str, Any]:
        """Learner state between episodes: config dict, theta, w (copies), episode, rng state."""
        if self._in_episode:
            raise LearnError(
                "state_dict() during an episode: checkpoint between episodes (after done=True)"
            )
        return {
            "format": STATE_DICT_FORMAT,
            "version": STATE_DICT_VERSION,
            "config": self.config.to_dict(),
            "theta": self.policy._theta.copy(),
            "w": self._w.copy(),
            "episode": self.episode,
            "rng": None if self.rng is None else rng_state(self.rng),
        }

    def load_state_dict(self, d: dict[str, Any]) -> None:
        """Restore state_dict() output; the config must equal this learner's (CheckpointError).

        Also replaces the learner's rng by the saved one when the checkpoint has one.
        """
        if not isinstance(d, dict) or d.get("format") != STATE_DICT_FORMAT:
            raise CheckpointError("not an ActorCritic state dict (format field missing or wrong)")
        if d.get("version") != STATE_DICT_VERSION:
            raise CheckpointError(
                f"ActorCritic state dict version {d.get('version')!r}, this code reads "
                f"{STATE_DICT_VERSION}: use the matching hoapcom version"
            )
        mine = self.config.to_dict()
        theirs = d.get("config")
        if isinstance(theirs, dict):
            # Fields added since the checkpoint was written take their defaults (which keep the
            # old behaviour, e.g. sigma_final = 0: no decay), so old checkpoints stay readable.
            try:
                theirs = LearnerConfig.from_dict(theirs).to_dict()
            except LearnConfigError:
                pass  # unknown keys or bad values: reported as a difference below
        if not isinstance(theirs, dict) or theirs != mine:
            diff = (
                sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
                if isinstance(theirs, dict)
                else ["<config missing>"]
            )
            raise CheckpointError(
                f"checkpoint config differs from this learner's in {diff}: build the learner "
                "with ActorCritic.from_state_dict(d) or LearnerConfig.from_dict(d['config'])"
            )
        n = self.basis.n_features
        arrays = {
            k: self._weights(f"checkpoint '{k}'", d.get(k), CheckpointError) for k in ("theta", "w")
        }
        episode = d.get("episode")
        if isinstance(episode, bool) or not isinstance(episode, int) or episode < 0:
            raise CheckpointError(f"checkpoint 'episode' must be an int >= 0, got {episode!r}")
        rng = rng_from_state(d["rng"]) if d.get("rng") is not None else None
        # commit
        self.policy._theta = arrays["theta"]
        self._w = arrays["w"]
        self.episode = episode
        if rng is not None:
            self.rng = rng
        self._trace = np.zeros(n)
        self._in_episode = False
        self._pending = False
        self._step = 0

    @classmethod
    def from_state_dict(
        cls, d: dict[str, Any], rng: np.random.Generator | None = None
    ) -> ActorCritic:
        """Build a learner from state_dict() output, using the saved config (and rng if saved)."""
        try:
            config = LearnerConfig.from_dict(d["config"])
        except (KeyError, TypeError) as exc:
            raise CheckpointError(f"state dict has no usable 'config' ({exc!r})") from exc
        learner = cls(config, rng)
        learner.load_state_dict(d)
        return learner

    # ---------------------------------------------------------------- helpers
    def _weights(self, what: str, value: Any, error: type[Exception]) -> np.ndarray:
        """A copy of ``value`` as float64 weights for this basis, or ``error`` naming ``what``."""
        n = self.basis.n_features
        arr = np.asarray(value)
        if arr.shape != (n,) or arr.dtype.kind != "f" or not np.isfinite(arr).all():
            bad = "" if arr.shape != (n,) or arr.dtype.kind != "f" else " with non-finite entries"
            raise error(
                f"{what} must be a finite float array of shape ({n},) (this learner's basis), "
                f"got {arr.dtype} {arr.shape}{bad}"
            )
        return np.array(arr, dtype=np.float64)

    def _check_state(self, state: np.ndarray, what: str) -> np.ndarray:
        s = np.asarray(state, dtype=float)
        if s.shape != (2,):
            raise StateError(f"{what} must have shape (2,) = (s_x, t), got shape {s.shape}")
        if not np.isfinite(s).all():
            raise divergence(
                what,
                episode=self.episode,
                step=self._step,
                detail=f"{what} = {s}",
                hint="the environment returned it: check the simulator (it may have blown up)",
            )
        return s

    def __repr__(self) -> str:
        c = self.config
        kind = "actor-critic" if c.use_critic else "GPOMDP (no critic)"
        return (
            f"ActorCritic({kind}, basis={self.basis.shape}, sigma={c.sigma_at(self.episode)}, "
            f"beta={c.beta}, "
            f"alpha_v={c.alpha_v}, alpha_theta={c.alpha_theta_at(self.episode):.3g}, "
            f"episode={self.episode})"
        )
