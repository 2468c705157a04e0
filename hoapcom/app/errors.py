"""Errors of the jobs that are not about a run's configuration or folder."""

from __future__ import annotations

from hoapcom.errors import HoapcomError

__all__ = ["MissingExtraError"]


class MissingExtraError(HoapcomError, ImportError):
    """A job needs an optional dependency that is not installed; the message gives the pip
    command of the extra that brings it."""
