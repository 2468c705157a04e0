"""The ``[rl]`` extra (Stable-Baselines3 and torch) that ``learner.kind = ppo | sac`` needs."""

from __future__ import annotations

from typing import Any

from hoapcom.app.errors import MissingExtraError

__all__ = ["INSTALL", "require"]

INSTALL = (
    'pip install "hoapcom[rl]" (Stable-Baselines3 and torch; on Linux install the CPU build of '
    "torch first: pip install torch --index-url https://download.pytorch.org/whl/cpu)"
)


def require() -> Any:
    """The stable_baselines3 module, or a MissingExtraError with the pip command."""
    try:
        import gymnasium  # noqa: F401
        import stable_baselines3
    except ImportError as exc:
        raise MissingExtraError(
            f"learner.kind = ppo or sac needs Stable-Baselines3, torch and gymnasium ({exc}): "
            f"{INSTALL}"
        ) from None
    return stable_baselines3
