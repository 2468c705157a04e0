"""``python -m hoapcom.sweep SWEEP.toml``: train one run folder per point of a sweep.

The command line of :mod:`hoapcom.app.sweep`.
"""

from hoapcom.entry import entry_point

main = entry_point("hoapcom.app.sweep", __name__)
__all__ = ["main"]
