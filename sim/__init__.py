"""PyBullet simulation of the HOAP-2 ball punch: world, sensors, episode, policies.

Depends on :mod:`hoapcom` and PyBullet. ``hoapcom.sim.gym_env`` (optional extra ``hoapcom[gym]``)
registers the Gymnasium id ``hoapcom/Punch-v0`` when gymnasium is installed.
"""

try:  # optional extra hoapcom[gym]: registers the Gymnasium id "hoapcom/Punch-v0"
    import gymnasium  # noqa: F401
except ImportError:
    pass
else:
    from hoapcom.sim.gym_env import register as _register_gym

    _register_gym()
