"""Exception hierarchy of the ``hoapcom.learn`` package.

Every error raised by the learner derives from :class:`LearnError`, so a caller can catch the
whole family at once; each message says what went wrong and what to do.
"""

from __future__ import annotations


class LearnError(Exception):
    """Base class of every error raised by ``hoapcom.learn``."""


class LearnConfigError(LearnError, ValueError):
    """A configuration field is out of its allowed range (or unknown).

    ``field`` and ``value`` name the offending field and the value given, when known.
    """

    def __init__(self, message: str, *, field: str | None = None, value: object = None) -> None:
        super().__init__(message)
        self.field = field
        self.value = value


class StateError(LearnError, ValueError):
    """A state or feature vector has the wrong shape or type (a caller bug, not a divergence)."""


class DivergenceError(LearnError, FloatingPointError):
    """A NaN or inf appeared in the parameters, the TD error, the state, the action or the reward.

    The learner raises it *before* committing the bad values, so its parameters keep their last
    good values. ``quantity``, ``episode`` and ``step`` say where it happened, when known.
    """

    def __init__(
        self,
        message: str,
        *,
        quantity: str | None = None,
        episode: int | None = None,
        step: int | None = None,
    ) -> None:
        super().__init__(message)
        self.quantity = quantity
        self.episode = episode
        self.step = step


class CheckpointError(LearnError):
    """A checkpoint is missing, corrupt, of another format version, or does not fit the learner."""


def divergence(
    quantity: str,
    *,
    episode: int | None = None,
    step: int | None = None,
    detail: str = "",
    hint: str = (
        "lower the actor step (eta, alpha_theta = eta * sigma**2) or the critic step alpha_v, "
        "check the reward scale, or resume from the last good checkpoint"
    ),
) -> DivergenceError:
    """Build a :class:`DivergenceError` with a uniform message naming quantity, episode, step."""
    where = []
    if episode is not None:
        where.append(f"episode {episode}")
    if step is not None:
        where.append(f"step {step}")
    loc = f" ({', '.join(where)})" if where else ""
    extra = f": {detail}" if detail else ""
    msg = f"non-finite {quantity}{loc}{extra}; the update was not applied. What to do: {hint}."
    return DivergenceError(msg, quantity=quantity, episode=episode, step=step)
