"""What an episode records: one :class:`Transition` per 50 ms learning step and its
:class:`Outcome` (``hoapcom.sim.episode``)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

__all__ = ["Outcome", "Transition"]


@dataclass
class Transition:
    """One 50 ms learning step."""

    t: float  # s, time at the start of the step
    com_x: float  # m, state: CoM x relative to the support-polygon centre (measured)
    action: float | None  # m/s, target CoM x velocity (None: hold)
    reward: float
    done: bool


@dataclass
class Outcome:
    """Summary of one episode (all SI units): the task's score and the balance fields.

    A task reports its own fields in a subclass (:meth:`hoapcom.sim.task.Task.new_outcome`;
    the punch's :class:`~hoapcom.sim.tasks.punch.PunchOutcome` adds the ball's speed).
    """

    momentum: float = 0.0  # kg m/s, the task's target's momentum at the end of the episode
    hit: bool = False  # the robot touched the task's target
    hit_time: float = math.nan  # s, first contact with the target
    fell: bool = False
    jumped: bool = False  # both feet off the ground
    fell_in_recovery: bool = False  # the fall or jump came in the stand after the episode
    zmp_margin_min: float = math.inf  # m, min signed distance of the measured ZMP to the edge
    foot_tilt_max_deg: float = 0.0  # deg, max sole tilt from flat
    foot_slip_max_m: float = 0.0  # m, max horizontal sole displacement
    com_x_max: float = -math.inf  # m, max CoM x relative to the start (measured)
    com_x_min: float = math.inf
    com_x_end: float = math.nan  # m, state CoM x (rel. to the polygon centre) at episode_length
    solver_fallbacks: int = 0
    sim_seconds: float = 0.0
    wall_seconds: float = 0.0
    episode_return: float = 0.0

    def to_dict(self) -> dict:
        d = asdict(self)
        return {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()
        }
