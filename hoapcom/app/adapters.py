"""The wiring between the simulator and the learners: state scaling, policies, the env.

The simulator (:class:`hoapcom.sim.episode.PunchEnv`) speaks metres and seconds, the learners
(:mod:`hoapcom.learn`) box units and seconds; these adapters translate, and nothing else
imports both sides.
"""

from __future__ import annotations

import math
from typing import Any

from hoapcom.app.config import RunConfig
from hoapcom.learn import ActorCritic, AffineStateScaler, DeterministicPolicy


def make_scaler(config: RunConfig) -> AffineStateScaler:
    """CoM x [m] (relative to the support-polygon centre) -> the learner's box (x_low, x_high)."""
    return AffineStateScaler(
        x_range_m=config.state_x_range_m, box=(config.learner.x_low, config.learner.x_high)
    )


class LearnedPolicy:
    """A trained learner's deterministic policy clip(mu) as a ``hoapcom.sim.policies.Policy``.

    Called with CoM x [m] (relative to the support-polygon centre) and t [s]; returns the
    target CoM x velocity [m/s]. ``learner`` is anything with ``mean_action(state)`` (an
    :class:`hoapcom.learn.ActorCritic`, a :class:`hoapcom.learn.DeterministicPolicy`). Touches
    no learner state and no random generator.
    """

    def __init__(
        self, learner: ActorCritic | DeterministicPolicy, scaler: AffineStateScaler
    ) -> None:
        self.learner = learner
        self.scaler = scaler

    def __call__(self, com_x: float, t: float) -> float:
        return self.learner.mean_action(self.scaler.state(com_x, t))

    @property
    def zero_until(self) -> float:
        """Time [s] before which the action is exactly 0.0 m/s whatever the state (a basis
        with a compact time support), -inf if there is none: the episodes of such policies
        share their start (:func:`hoapcom.sim.episode.run_episode`)."""
        return float(getattr(self.learner, "zero_until", -math.inf))

    def __repr__(self) -> str:
        return f"LearnedPolicy(episode={self.learner.episode}, {self.scaler!r})"


class ExploringPolicy:
    """The actor-critic's exploring policy and its online update, for one training episode.

    As a ``hoapcom.sim.policies.Policy`` it draws the action from the learner (one normal draw
    from the learner's generator per step); :meth:`observe` passes the step's reward and next
    state on to the learner's update. Give both to :func:`hoapcom.sim.episode.run_episode`.
    """

    def __init__(self, learner: ActorCritic, scaler: AffineStateScaler) -> None:
        self.learner = learner
        self.scaler = scaler
        self.episode_return = 0.0

    def __call__(self, com_x: float, t: float) -> float:
        return self.learner.act(self.scaler.state(com_x, t))

    def observe(self, reward: float, next_state: Any, done: bool) -> None:
        self.learner.observe(reward, self.scaler.state(next_state[0], next_state[1]), done)
        self.episode_return += float(reward)


def build_env(config: RunConfig, gui: bool = False) -> Any:
    """A fresh :class:`hoapcom.sim.episode.PunchEnv` for config's sim and balance settings."""
    from hoapcom.sim.episode import PunchEnv

    return PunchEnv(config.task, config.balance, config.world, gui=gui)
