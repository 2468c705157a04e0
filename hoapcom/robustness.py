"""``python -m hoapcom.robustness``: play trained policies on perturbed simulations.

The command line of :mod:`hoapcom.app.robustness`.
"""

from hoapcom.entry import entry_point

main = entry_point("hoapcom.app.robustness", __name__)
__all__ = ["main"]
