"""The small interface through which the learner sees an episodic environment.

The simulator (``hoapcom.sim``) never imports ``hoapcom.learn``; the composition root adapts it to
:class:`EpisodicEnv`. States are ``(2,)`` arrays ``(s_x, t)`` in basis units (box units, s);
actions are floats (target CoM x velocity, m/s); rewards are floats.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class EpisodicEnv(Protocol):
    """An episodic environment driven one learning step (50 ms in the paper) at a time."""

    def reset(self, seed: int) -> np.ndarray:
        """Start an episode; return the first state (2,) = (s_x [box units], t [s])."""
        ...

    def step(self, action: float) -> tuple[np.ndarray, float, bool, dict[str, Any]]:
        """Apply action [m/s] for one step; return (next state (2,), reward, done, info)."""
        ...


@dataclass
class EpisodeStats:
    """Summary of one episode: undiscounted return, step count, last step's info, index."""

    episode_return: float
    n_steps: int
    info: dict[str, Any] = field(default_factory=dict)
    episode: int = -1  # index of the episode (0-based count of episodes before it)
