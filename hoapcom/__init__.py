"""hoapcom: whole-body humanoid CoM control and learning (Matsubara et al., ICRA 2007).

Subpackages and modules: :mod:`hoapcom.robot` (models), :mod:`hoapcom.kinematics` (per-tick
kinematics), :mod:`hoapcom.control` (ZMP, inverted-pendulum PID, ZMP compensation, redundancy
resolution), ``hoapcom.train`` / ``hoapcom.evaluate`` (command-line jobs). Importing ``hoapcom``
imports neither PyBullet nor the learner.
"""

from hoapcom.errors import HoapcomError

__version__ = "0.1.0"
__all__ = ["HoapcomError", "__version__"]
