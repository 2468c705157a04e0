"""Exceptions of the ``hoapcom.sim`` package."""

from __future__ import annotations

from hoapcom.errors import ConfigError, HoapcomError


class SimError(HoapcomError):
    """Base class of simulation errors."""


class SimConfigError(SimError, ConfigError):
    """A simulation configuration field is out of range."""


class PolicyError(SimError, ValueError):
    """A policy returned a non-finite action or could not be built from its description."""


__all__ = ["PolicyError", "SimConfigError", "SimError"]
