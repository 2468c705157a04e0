"""Learners of the CoM velocity: basis features, policies, the actor-critic and episodic search.

The paper's per-step actor-critic (:class:`ActorCritic`) sees the simulator through
:class:`EpisodicEnv`; the episodic learners (:class:`PGPE`, :class:`CMAES`, behind
:class:`EpisodicLearner`'s ask/tell) see only the returns of the candidates they propose.
Depends on numpy, and on ``cma`` for CMA-ES.
"""

from hoapcom.learn.actor_critic import ActorCritic
from hoapcom.learn.basis import AffineStateScaler, GaussianBasis
from hoapcom.learn.checkpoint import load_checkpoint, rng_from_state, rng_state, save_checkpoint
from hoapcom.learn.cmaes import CMAES
from hoapcom.learn.config import EPISODIC_KINDS, LEARNER_KINDS, LearnerConfig
from hoapcom.learn.episodic import EpisodicLearner, centered_ranks
from hoapcom.learn.errors import (
    CheckpointError,
    DivergenceError,
    LearnConfigError,
    LearnError,
    StateError,
)
from hoapcom.learn.fit import fit_weights
from hoapcom.learn.interface import EpisodeStats, EpisodicEnv
from hoapcom.learn.learners import episodic_learner_from_state, make_episodic_learner
from hoapcom.learn.pgpe import PGPE
from hoapcom.learn.policy import DeterministicPolicy, GaussianPolicy

__all__ = [
    "CMAES",
    "EPISODIC_KINDS",
    "LEARNER_KINDS",
    "PGPE",
    "ActorCritic",
    "AffineStateScaler",
    "CheckpointError",
    "DeterministicPolicy",
    "DivergenceError",
    "EpisodeStats",
    "EpisodicEnv",
    "EpisodicLearner",
    "GaussianBasis",
    "GaussianPolicy",
    "LearnConfigError",
    "LearnError",
    "LearnerConfig",
    "StateError",
    "centered_ranks",
    "episodic_learner_from_state",
    "fit_weights",
    "make_episodic_learner",
    "load_checkpoint",
    "rng_from_state",
    "rng_state",
    "save_checkpoint",
]
