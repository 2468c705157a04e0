"""``python -m hoapcom.train``: train the CoM-velocity policy on the punch task.

The command line of :mod:`hoapcom.app.train_cli`.
"""

from hoapcom.entry import entry_point

main = entry_point("hoapcom.app.train_cli", __name__)
__all__ = ["main"]
