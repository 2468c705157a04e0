"""The application: the training and evaluation jobs built on the library, ``sim`` and ``learn``.

The composition root of the project: the only package that imports both the simulator
(:mod:`hoapcom.sim`) and the learners (:mod:`hoapcom.learn`). The library (``hoapcom.robot``,
``hoapcom.kinematics``, ``hoapcom.geometry``, ``hoapcom.control``) never imports it. The
command lines are ``python -m hoapcom.train``, ``python -m hoapcom.evaluate``,
``python -m hoapcom.figures`` and ``python -m hoapcom.compare``.
"""
