"""``python -m hoapcom.evaluate``: play one deterministic punch episode with a policy.

The command line of :mod:`hoapcom.app.evaluate`.
"""

from hoapcom.entry import entry_point

main = entry_point("hoapcom.app.evaluate", __name__)
__all__ = ["main"]
