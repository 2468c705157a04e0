"""Configuration of the simulation: the world (``world.*``) and the punch task (``task.*``).

:class:`WorldConfig` is what the physics needs: time steps, the floor, the servos, the ball.
:class:`TaskConfig` is the episode: its length, the fist's punch reference, the reward, the
fall and jump rules and the stand after the episode. Every value the paper leaves open is a
field with its source; the reasons for each choice are in ``docs/sim.md``. Validation, the dict
form and the field lists come from :mod:`hoapcom.configs`.

Run folders written before the split keep one ``[sim]`` section holding both: :func:`split_sim`
turns it into the two.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any, ClassVar

from hoapcom.sim.errors import SimConfigError

from hoapcom.configs import Config, document, setting

__all__ = ["TaskConfig", "WorldConfig", "check_timing", "split_sim"]


@document
@dataclass(frozen=True)
class WorldConfig(Config):
    """The PyBullet world: steps, floor, servos, ball (SI units: m, s, kg, N, rad)."""

    _error: ClassVar[type[Exception]] = SimConfigError

    # -- time ------------------------------------------------------------------------------
    physics_dt: float = setting(0.0002, gt=0.0, le=0.002, unit="s", doc="physics step (paper)")
    control_dt: float = setting(
        0.005,
        gt=0.0,
        unit="s",
        doc="control tick, a multiple of physics_dt (choose: 5 ms gives the 1 ms episodes "
        "within 0.001 kg m/s at a fifth of the cost, docs/sim.md)",
    )
    settle_time: float = setting(
        0.3, ge=0.0, unit="s", doc="standing still before t = 0 so the contacts are at rest"
    )
    # -- floor contact (spring-damper; choose, docs/sim.md) ----------------------------------
    floor_stiffness: float = setting(
        3.0e4, gt=0.0, unit="N/m", doc="per contact point: 0.3 mm static sink at 8 points"
    )
    floor_damping: float = setting(
        300.0, gt=0.0, unit="N s/m", doc="per contact point: about critical for 7 kg on 8 points"
    )
    floor_friction: float = setting(
        1.0, gt=0.0, doc="friction coefficient: rubber soles on a mat, no slip under the punch"
    )
    # -- servos (HOAP-2 position servos; effort/velocity limits from the data sheet) ----------
    servo: str = setting(
        "pd_torque",
        choices=("position", "pd_torque"),
        doc="pd_torque: a PD at every physics step; position: PyBullet's POSITION_CONTROL "
        "motors (the same tracking, 3x slower)",
    )
    solver_iterations: int = setting(
        50, ge=1, le=1000, doc="PyBullet numSolverIterations (its default)"
    )
    merge_fixed_links: bool = setting(
        False,
        doc="PyBullet gets the robot with every fixed-joint link merged into its parent "
        "(hoapcom.sim.urdf_merge: the same mass matrix, fewer links per contact row, about 10 % "
        "less time per physics step); contact forces then differ at rounding level",
    )
    servo_position_gain: float = setting(
        0.3, gt=0.0, doc="position servos: PyBullet positionGain (Kp dt of its velocity motor)"
    )
    servo_velocity_gain: float = setting(1.0, gt=0.0, doc="position servos: velocityGain")
    pd_kp: float = setting(
        300.0, gt=0.0, unit="N m/rad", doc="servo stiffness, every joint (3 mrad at 1 N m)"
    )
    pd_damping_ratio: float = setting(
        0.7, ge=0.0, doc="kd_i = 2 zeta sqrt(kp I_i), I_i the joint's inertia"
    )
    # -- ball (docs/method.md 4: a 0.1 kg soft sphere; contact calibrated, docs/sim.md) --------
    ball_mass: float = setting(0.1, gt=0.0, unit="kg", doc="ball mass (paper: 0.1 kg)")
    ball_radius: float = setting(0.04, gt=0.0, unit="m", doc="a small soft ball (choose)")
    ball_stiffness: float = setting(
        1.0e4, gt=0.0, unit="N/m", doc="calibrated: the hold baseline gives ~0.037 kg m/s"
    )
    ball_damping: float = setting(
        0.1, ge=0.0, unit="N s/m", doc="calibrated with the stiffness (restitution)"
    )
    ball_gap: float = setting(
        0.0005, ge=0.0, unit="m", doc="fist tip to ball surface at t = 0: the hit at peak speed"
    )
    ball_gravity_compensation: bool = setting(True, doc="the ball floats (choose, docs/sim.md)")

    def _validate(self) -> None:
        ratio = self.control_dt / self.physics_dt
        if not (abs(ratio - round(ratio)) < 1e-9 and ratio >= 1):
            self._fail(
                "control_dt",
                self.control_dt,
                f"an integer multiple of physics_dt = {self.physics_dt}",
            )

    @property
    def substeps(self) -> int:
        """Physics steps per control tick."""
        return int(round(self.control_dt / self.physics_dt))


@document
@dataclass(frozen=True)
class TaskConfig(Config):
    """The episode's task and its settings: timing, fist reference, reward, fall rules, the
    stand after it."""

    _error: ClassVar[type[Exception]] = SimConfigError
    #: the settings that shape training only, with the value that switches each off: a play
    #: that is judged (the paper's rule, the from-zero target's rule) plays without them
    TRAINING_ONLY: ClassVar[dict[str, float]] = {"min_zmp_margin": 0.0}

    kind: str = setting(
        "punch",
        doc="the task played (hoapcom.sim.tasks): punch (the paper's), or a task class of your "
        "own as 'module:Class'",
    )
    learning_dt: float = setting(
        0.05, gt=0.0, unit="s", doc="the policy acts every 50 ms (paper); a multiple of control_dt"
    )
    episode_length: float = setting(
        4.5, gt=0.0, le=30.0, unit="s", doc="the ball leaves the fist by ~4.1 s (choose)"
    )
    policy_start: float = setting(
        0.5, ge=0.0, unit="s", doc="the policy acts from 0.5 s; before, the CoM is held (paper)"
    )
    punch_start: float = setting(3.5, gt=0.0, unit="s", doc="start of the punch (paper)")
    punch_amplitude: float = setting(
        -0.03, gt=-0.1, lt=0.1, unit="m", doc="the paper's p (fist x reference)"
    )
    punch_offset: float = setting(
        0.21,
        gt=0.0,
        lt=0.3,
        unit="m",
        doc="the paper's q: fist x in the torso frame (reach: 0.215 m)",
    )
    punch_frequency: float = setting(1.5, gt=0.0, unit="Hz", doc="the paper's f")
    reward_time_offset: float = setting(2.5, unit="s", doc="r = (t - 2.5) |v_ball| (paper)")
    jump_penalty: float = setting(-5.0, doc="reward when both feet leave the ground (paper)")
    fall_margin: float = setting(
        0.03,
        gt=0.0,
        unit="m",
        doc="a fall: the CoM's ground projection this far outside the polygon (choose)",
    )
    fall_height_drop: float = setting(
        0.08, gt=0.0, unit="m", doc="or the CoM this much below its initial height (choose)"
    )
    max_foot_tilt_deg: float = setting(
        0.0,
        ge=0.0,
        lt=90.0,
        unit="deg",
        doc="not in the paper (0 = off): a sole tilting more than this is a fall",
    )
    min_zmp_margin: float = setting(
        0.0,
        ge=0.0,
        le=0.03,
        unit="m",
        doc="not in the paper (0 = off): the measured ZMP nearer than this to the support "
        "polygon's edge, at any tick, is a fall (the heel stays loaded)",
    )
    recovery_time: float = setting(
        0.0,
        ge=0.0,
        le=10.0,
        unit="s",
        doc="not in the paper (0 = off): the robot stands this long after the episode, a fall "
        "there the episode's fall",
    )
    seed: int = setting(0, doc="seeds nothing in the deterministic sim; recorded for the run")

    def _validate(self) -> None:
        if not self.episode_length > self.punch_start:
            self._fail("episode_length", self.episode_length, f"> punch_start ({self.punch_start})")
        if not self.policy_start < self.punch_start:
            self._fail("policy_start", self.policy_start, f"< punch_start ({self.punch_start})")

    @property
    def n_actions(self) -> int:
        """Learning steps per episode (after policy_start)."""
        return int(round((self.episode_length - self.policy_start) / self.learning_dt))

    def fist_reference(self, t: float) -> float:
        """Right-fist x reference [m] in the torso frame at time ``t`` [s] (docs/method.md 5)."""
        if t < self.punch_start:
            return self.punch_offset
        w = 2.0 * math.pi * self.punch_frequency
        return self.punch_amplitude * math.sin(w * (t - self.punch_start)) + self.punch_offset

    def fist_reference_velocity(self, t: float) -> float:
        """Time derivative [m/s] of :meth:`fist_reference`."""
        if t < self.punch_start:
            return 0.0
        w = 2.0 * math.pi * self.punch_frequency
        return self.punch_amplitude * w * math.cos(w * (t - self.punch_start))


def check_timing(world: WorldConfig, task: TaskConfig) -> int:
    """Control ticks per learning step; SimConfigError unless learning_dt is a multiple of
    control_dt."""
    lr = task.learning_dt / world.control_dt
    if not (abs(lr - round(lr)) < 1e-9 and lr >= 1):
        raise SimConfigError(
            f"TaskConfig.learning_dt = {task.learning_dt!r} is out of range: allowed is an "
            f"integer multiple of WorldConfig.control_dt = {world.control_dt}",
            field="learning_dt",
            value=task.learning_dt,
        )
    return int(round(lr))


_WORLD = {f.name for f in fields(WorldConfig)}
_TASK = {f.name for f in fields(TaskConfig)}


def split_sim(d: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """A ``[sim]`` section of an older run folder as its (world, task) parts; unknown keys are
    a SimConfigError that lists the valid ones."""
    unknown = sorted(set(d) - _WORLD - _TASK)
    if unknown:
        raise SimConfigError(
            f"unknown field(s) {unknown} in [sim]; valid fields are {sorted(_WORLD | _TASK)} "
            "(now in [world] and [task])",
            field=unknown[0],
            value=d[unknown[0]],
        )
    return {k: v for k, v in d.items() if k in _WORLD}, {k: v for k, v in d.items() if k in _TASK}
