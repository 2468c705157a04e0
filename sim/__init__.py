"""PyBullet simulation of the HOAP-2: the world, the balanced episode, the tasks it plays as
plug-ins (:mod:`hoapcom.sim.task`; the paper's ball punch), policies.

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
