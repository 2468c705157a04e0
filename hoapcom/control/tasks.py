"""Control tasks as objects: the row blocks the redundancy solver distributes over the joints.

A task (pink's style) computes, at the current kinematics, its Jacobian ``J`` (rows, n) and its
commanded velocity ``v`` (rows,): a reference velocity plus proportional feedback on its error,
``v = v_ref + K e``, both in the task's own units. :meth:`RedundancySolver.solve_tasks
<hoapcom.control.redundancy.RedundancySolver.solve_tasks>` stacks a list of *hard* tasks (level
1: ``J1 q_dot = v1`` exactly) and a list of *soft* tasks (level 2: least squares in the null
space of level 1, with PlaCo's strict priority). The paper's controller is one of each:

- :class:`ComFeetTask` (hard): the CoM relative to both soles and both soles' orientation
  relative to the torso, 12 rows (m/s, then rad/s), world-aligned: the feet stay fixed and flat;
- :class:`FramePositionTask` (soft): a frame's position in the torso frame, 3 rows (m/s),
  world-aligned: the punching fist.

Every task has ``name``, ``rows``, a ``weight`` (the soft level's relative weight of its rows:
cost per (task unit)^2, 1 by default) and a ``__repr__``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from hoapcom.errors import ConfigError
from hoapcom.kinematics import Kinematics

__all__ = ["ComFeetTask", "FramePositionTask", "Task", "stack_tasks"]


def _gain(name: str, value: float) -> float:
    if not (math.isfinite(value) and value > 0.0):
        raise ConfigError(f"{name} = {value!r} is out of range; allowed: finite, > 0 (1/s)")
    return float(value)


class Task(ABC):
    """A block of task rows: Jacobian and commanded velocity at the current kinematics."""

    name: str
    rows: int
    weight: float = 1.0

    @abstractmethod
    def compute_jacobian(self, kin: Kinematics) -> np.ndarray:
        """(rows, n) task Jacobian, world-aligned, in task units per rad."""

    @abstractmethod
    def compute_error(self, kin: Kinematics) -> np.ndarray:
        """(rows,) target minus current, in task units (m, rad)."""

    @abstractmethod
    def compute_velocity(self, kin: Kinematics) -> np.ndarray:
        """(rows,) commanded task velocity: reference velocity plus gain times error."""


class ComFeetTask(Task):
    """The paper's level 1: CoM relative to both soles plus both soles' orientation (12 rows).

    Rows: the CoM velocity relative to the left sole (3, m/s) and to the right sole (3, m/s),
    then the angular velocity of the left and of the right sole relative to the torso (3 + 3,
    rad/s), world-aligned (:meth:`hoapcom.kinematics.Kinematics.primary_task_jacobian`). With
    both soles fixed in the world the two CoM blocks command the same velocity: the reference
    ``com_velocity`` plus ``com_gain`` times the CoM error, with each sole's drift from its world
    position folded into its block; the orientation blocks hold each sole's initial orientation
    in the torso frame (``rotation_gain`` times the log of the rotation error).
    """

    name = "com_feet"
    rows = 12

    def __init__(self, feet: Sequence[str], com_gain: float, rotation_gain: float) -> None:
        """``feet``: the (left, right) sole frames; gains in 1/s."""
        if len(feet) != 2:
            raise ConfigError(f"ComFeetTask needs two sole frames (left, right), got {feet!r}")
        self.feet = (str(feet[0]), str(feet[1]))
        self.com_gain = _gain("ComFeetTask.com_gain", com_gain)
        self.rotation_gain = _gain("ComFeetTask.rotation_gain", rotation_gain)
        self._v = np.zeros(12)
        self._com_target = np.zeros(3)
        self._com_velocity = np.zeros(2)
        self._origin = np.zeros(3)
        self._feet_world: list[np.ndarray] = [np.zeros(3), np.zeros(3)]
        self._R_wt = np.eye(3)
        self._R_foot_torso: list[np.ndarray] = [np.eye(3), np.eye(3)]

    def set_references(
        self,
        *,
        com_velocity: np.ndarray,
        com_target: np.ndarray,
        origin: np.ndarray,
        feet_world: Sequence[np.ndarray],
        torso_rotation: np.ndarray,
        foot_rotations_torso: Sequence[np.ndarray],
    ) -> None:
        """This tick's references (world frame of the model).

        ``com_velocity`` (2,) m/s: the horizontal CoM velocity command (z: 0, the height held);
        ``com_target`` (3,) m: the desired CoM; ``origin`` (3,) m: the model's world offset
        (kinematic positions + origin = world); ``feet_world``: the soles' fixed world
        positions (3,) m; ``torso_rotation`` (3, 3): the torso in the world;
        ``foot_rotations_torso``: the soles' target orientations (3, 3) in the torso frame.
        """
        self._com_velocity = com_velocity
        self._com_target = com_target
        self._origin = origin
        self._feet_world = list(feet_world)
        self._R_wt = torso_rotation
        self._R_foot_torso = list(foot_rotations_torso)

    def compute_jacobian(self, kin: Kinematics) -> np.ndarray:
        return kin.primary_task_jacobian()

    def compute_error(self, kin: Kinematics) -> np.ndarray:
        e = np.empty(12)
        com = self._origin + kin.com
        for k, f in enumerate(self.feet):
            drift = (self._origin + kin.position(f)) - self._feet_world[k]
            e[3 * k : 3 * k + 3] = self._com_target - com + drift
            R_ft = self._R_wt.T @ kin.rotation(f)
            e[6 + 3 * k : 9 + 3 * k] = self._R_wt @ pin.log3(self._R_foot_torso[k] @ R_ft.T)
        return e

    def compute_velocity(self, kin: Kinematics) -> np.ndarray:
        """(12,) the level-1 velocity; a view of a buffer that the next call overwrites."""
        v1 = self._v
        kc = self.com_gain
        com = self._origin + kin.com
        vel, c_des = self._com_velocity, self._com_target
        vx = vel[0] + kc * (c_des[0] - com[0])
        vy = vel[1] + kc * (c_des[1] - com[1])
        vz = kc * (c_des[2] - com[2])
        # CoM relative to each sole: the soles are fixed in the world, so the same velocity,
        # with the feet's drift (model) folded into the position error
        for k, f in enumerate(self.feet):
            drift = (self._origin + kin.position(f)) - self._feet_world[k]
            v1[3 * k + 0] = vx + kc * drift[0]
            v1[3 * k + 1] = vy + kc * drift[1]
            v1[3 * k + 2] = vz + kc * drift[2]
            R_ft = self._R_wt.T @ kin.rotation(f)  # sole in the torso frame
            err = pin.log3(self._R_foot_torso[k] @ R_ft.T)  # torso axes
            v1[6 + 3 * k : 9 + 3 * k] = self.rotation_gain * (self._R_wt @ err)
        return v1

    def __repr__(self) -> str:
        return (
            f"ComFeetTask(feet={self.feet}, com_gain={self.com_gain} 1/s, "
            f"rotation_gain={self.rotation_gain} 1/s, rows=12: [m/s]x6, [rad/s]x6)"
        )


class FramePositionTask(Task):
    """A frame's position in the torso frame, commanded in world-aligned rows (3 rows, m/s).

    ``v = R (v_ref + gain (p_ref - p))`` with ``p`` the frame's position in the torso frame,
    ``p_ref``, ``v_ref`` the target position (m) and velocity (m/s) in the torso frame and ``R``
    the torso's world orientation. The paper's fist task (eq. 24's ``r_dot_ra``).
    """

    rows = 3

    def __init__(self, frame: str, gain: float, weight: float = 1.0) -> None:
        """``frame``: the frame name; ``gain`` 1/s; ``weight`` > 0 (the soft level's weight)."""
        self.frame = str(frame)
        self.name = f"position:{self.frame}"
        self.gain = _gain("FramePositionTask.gain", gain)
        if not (math.isfinite(weight) and weight > 0.0):
            raise ConfigError(f"FramePositionTask.weight = {weight!r}: allowed finite, > 0")
        self.weight = float(weight)
        self._target = np.zeros(3)
        self._velocity = np.zeros(3)
        self._R_wt = np.eye(3)

    def set_target(
        self, position: np.ndarray, velocity: np.ndarray, torso_rotation: np.ndarray
    ) -> None:
        """Target position (3,) m and velocity (3,) m/s in the torso frame; torso (3, 3)."""
        self._target = position
        self._velocity = velocity
        self._R_wt = torso_rotation

    def position(self, kin: Kinematics) -> np.ndarray:
        """(3,) m: the frame's position in the torso frame."""
        return self._R_wt.T @ kin.position(self.frame)

    def compute_jacobian(self, kin: Kinematics) -> np.ndarray:
        return kin.jacobian(self.frame)[:3]

    def compute_error(self, kin: Kinematics) -> np.ndarray:
        return self._R_wt @ (self._target - self.position(kin))

    def compute_velocity(self, kin: Kinematics) -> np.ndarray:
        p, ref, vel, k = self.position(kin), self._target, self._velocity, self.gain
        v_t = np.array(
            [
                vel[0] + k * (ref[0] - p[0]),
                vel[1] + k * (ref[1] - p[1]),
                vel[2] + k * (ref[2] - p[2]),
            ]
        )
        return self._R_wt @ v_t

    def __repr__(self) -> str:
        return (
            f"FramePositionTask({self.frame!r}, gain={self.gain} 1/s, weight={self.weight}, "
            "rows=3: [m/s], torso-frame targets)"
        )


def stack_tasks(kin: Kinematics, tasks: Sequence[Task]) -> tuple[np.ndarray, np.ndarray]:
    """The tasks' rows stacked: (J (sum rows, n), v (sum rows,)), each soft-weighted row block
    scaled by sqrt(weight) (a weight of 1 leaves it as the task computed it)."""
    if not tasks:
        raise ConfigError("stack_tasks needs at least one task")
    Js, vs = [], []
    for t in tasks:
        J, v = t.compute_jacobian(kin), t.compute_velocity(kin)
        if t.weight != 1.0:
            s = math.sqrt(t.weight)
            J, v = s * J, s * v
        Js.append(J)
        vs.append(v)
    if len(tasks) == 1:
        return Js[0], vs[0]
    return np.vstack(Js), np.concatenate(vs)
