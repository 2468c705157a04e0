"""Exception hierarchy of the ``hoapcom`` package.

Every error raised on bad input derives from :class:`HoapcomError`, so a caller can catch
the whole family at once, and each message says what went wrong and what to do.
"""

from __future__ import annotations


class HoapcomError(Exception):
    """Base class of every error raised by ``hoapcom``."""


class ModelError(HoapcomError):
    """A robot description could not be loaded (missing file, malformed URDF)."""


class FrameNotFound(HoapcomError, KeyError):
    """A frame name is not in the robot model."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class JointNotFound(HoapcomError, KeyError):
    """A joint name is not in the robot model."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class ConfigurationError(HoapcomError, ValueError):
    """A joint configuration has the wrong size or non-finite entries."""


class ConfigError(HoapcomError, ValueError):
    """A configuration (dataclass) field is out of its allowed range.

    ``field`` and ``value`` name the offending field and the value given, when known.
    """

    def __init__(self, message: str, *, field: str | None = None, value: object = None) -> None:
        super().__init__(message)
        self.field = field
        self.value = value


class SolverError(HoapcomError, RuntimeError):
    """Base class of redundancy-resolution failures."""


class NoSolutionFound(SolverError):
    """The QP solver failed or declared the problem infeasible.

    ``backend`` names the solver that failed ("pre-check" for bounds refused before any
    solver ran) and ``reason`` says why, both "" when not known.
    """

    def __init__(self, message: str, *, backend: str = "", reason: str = "") -> None:
        super().__init__(message)
        self.backend = backend
        self.reason = reason


class SingularTaskError(SolverError):
    """A task matrix is rank deficient and no damping was allowed."""
