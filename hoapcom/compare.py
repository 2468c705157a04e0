"""``python -m hoapcom.compare``: compare finished runs: a table and learning curves.

The command line of :mod:`hoapcom.app.compare`.
"""

from hoapcom.entry import entry_point

main = entry_point("hoapcom.app.compare", __name__)
__all__ = ["main"]
