"""Build the learner a :class:`hoapcom.learn.LearnerConfig` names, fresh or from a state dict."""

from __future__ import annotations

from typing import Any

import numpy as np
from hoapcom.learn.basis import GaussianBasis
from hoapcom.learn.cmaes import CMAES
from hoapcom.learn.config import LearnerConfig
from hoapcom.learn.episodic import EpisodicLearner
from hoapcom.learn.errors import CheckpointError, LearnConfigError
from hoapcom.learn.pgpe import PGPE

#: the state-dict format of each episodic learner kind
EPISODIC_FORMATS = {PGPE.kind: PGPE.format, CMAES.kind: CMAES.format}


def make_episodic_learner(
    config: LearnerConfig, rng: np.random.Generator, theta0: np.ndarray | None = None
) -> EpisodicLearner:
    """The episodic learner of ``config.kind`` over the weights of config's basis.

    ``theta0`` (n_features,) [m/s] is the initial mean (default: ``initial_mean`` everywhere,
    which is mu = initial_mean with the normalised basis).
    """
    if not config.episodic:
        raise LearnConfigError(
            f"learner.kind = {config.kind!r} is not an episodic learner: use "
            "hoapcom.learn.ActorCritic",
            field="kind",
            value=config.kind,
        )
    n = GaussianBasis.from_config(config).n_features
    if theta0 is None:
        theta0 = np.full(n, config.initial_mean)
    if config.kind == "pgpe":
        return PGPE(
            n,
            config.population,
            config.sigma,
            rng,
            theta0,
            lr_mean=config.pgpe_lr_mean,
            lr_sigma=config.pgpe_lr_sigma,
            sigma_max_change=config.pgpe_sigma_max_change,
            momentum=config.pgpe_momentum,
            shaping=config.pgpe_shaping,
        )
    return CMAES(
        n,
        config.population,
        config.sigma,
        rng,
        theta0,
        covariance=config.cmaes_covariance,
        constrained=config.tilt_constraint_deg > 0.0,
    )


def episodic_learner_from_state(config: LearnerConfig, state: dict[str, Any]) -> EpisodicLearner:
    """The learner of ``config`` restored from its :meth:`EpisodicLearner.state_dict`.

    A state dict of another kind than ``config.kind`` is a :class:`CheckpointError` that names
    both.
    """
    found = state.get("kind") if isinstance(state, dict) else None
    if found != config.kind:
        fmt = state.get("format") if isinstance(state, dict) else None
        what = found or ("actor_critic" if fmt == "learn.ActorCritic" else repr(fmt))
        raise CheckpointError(
            f"the checkpoint holds a {what} learner, but learner.kind = {config.kind!r}: "
            f"resume with learner.kind = {what!r} (the run's own config.json), or start a new "
            "run in another folder"
        )
    theta0 = np.asarray(state.get("theta0"))
    n = GaussianBasis.from_config(config).n_features
    if theta0.shape != (n,) or theta0.dtype.kind != "f" or not np.isfinite(theta0).all():
        raise CheckpointError(
            f"the checkpoint's theta0 has shape {theta0.shape}, not ({n},) of this basis: the "
            "file is corrupt or was written with other learner settings"
        )
    learner = make_episodic_learner(config, np.random.default_rng(0), theta0)
    learner.load_state_dict(state)
    return learner
