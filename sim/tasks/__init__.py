"""The whole-body tasks the episode can play (:class:`hoapcom.sim.task.Task`)."""

from hoapcom.sim.tasks.punch import PunchOutcome, PunchTask

__all__ = ["PunchOutcome", "PunchTask"]
