"""Policy-gradient learner of the CoM velocity: basis features, Gaussian policy, actor-critic.

Depends on numpy alone; it sees the simulator only through :class:`EpisodicEnv`.
"""

from learn.actor_critic import ActorCritic
from learn.basis import AffineStateScaler, GaussianBasis
from learn.checkpoint import load_checkpoint, rng_from_state, rng_state, save_checkpoint
from learn.config import LearnerConfig
from learn.errors import (
    CheckpointError,
    DivergenceError,
    LearnConfigError,
    LearnError,
    StateError,
)
from learn.fit import fit_weights
from learn.interface import EpisodeStats, EpisodicEnv
from learn.policy import GaussianPolicy

__all__ = [
    "ActorCritic",
    "AffineStateScaler",
    "CheckpointError",
    "DivergenceError",
    "EpisodeStats",
    "EpisodicEnv",
    "GaussianBasis",
    "GaussianPolicy",
    "LearnConfigError",
    "LearnError",
    "LearnerConfig",
    "StateError",
    "fit_weights",
    "load_checkpoint",
    "rng_from_state",
    "rng_state",
    "save_checkpoint",
]
