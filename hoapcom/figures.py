"""``python -m hoapcom.figures``: rebuild a run folder's figures.

The command line of :mod:`hoapcom.app.figures`.
"""

from hoapcom.entry import entry_point

main = entry_point("hoapcom.app.figures", __name__)
__all__ = ["main"]
