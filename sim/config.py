"""Configuration of the PyBullet world and the punch episode (METHOD.md sections 3.6, 4 and 5).

Every value the paper leaves open is a field here with a comment naming its source; the reasons
for each choice are in ``docs/sim.md``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

from hoapcom.sim.errors import SimConfigError


def _check(name: str, value: object, ok: bool, allowed: str) -> None:
    if not ok or (isinstance(value, float) and not math.isfinite(value)):
        raise SimConfigError(f"SimConfig.{name} = {value!r} is out of range: must be {allowed}")


@dataclass(frozen=True)
class SimConfig:
    """World, servo, ball and task parameters. Units: SI (m, s, kg, N, rad)."""

    # -- time ------------------------------------------------------------------------------
    physics_dt: float = 0.0002  # paper: 0.2 ms physics step
    # choose (docs/sim.md): METHOD 3 suggests 1 ms; 5 ms (200 Hz) gives the same episodes (hold
    # 0.0348 vs 0.0358 kg m/s at 1 ms, the constant-velocity table within 0.0005) and brings the
    # whole pipeline near the bare physics' cost. An integer multiple of physics_dt.
    control_dt: float = 0.005
    learning_dt: float = 0.05  # paper: policy acts every 50 ms
    episode_length: float = 4.5  # choose: ball leaves the fist by ~4.1 s (METHOD.md 5)
    policy_start: float = 0.5  # paper: the policy acts from t = 0.5 s; before, the CoM is held
    settle_time: float = 0.3  # choose: standing still before t = 0 so contacts are at rest
    # -- floor contact (spring-damper; choose, docs/sim.md) ----------------------------------
    floor_stiffness: float = 3.0e4  # N/m per contact point: 0.3 mm static sink at 8 points
    floor_damping: float = 300.0  # N s/m per contact point: about critical for 7 kg on 8 points
    floor_friction: float = 1.0  # choose: rubber soles on a mat, no slip under the punch
    # -- servos (HOAP-2 position servos; effort/velocity limits from the data sheet) ----------
    servo: str = "pd_torque"  # "pd_torque" (PD at every physics step) or "position" (PyBullet
    #                           POSITION_CONTROL motors): same tracking, 3x slower (docs/sim.md)
    solver_iterations: int = 50  # PyBullet numSolverIterations (its default); choose by bench
    servo_position_gain: float = 0.3  # PyBullet positionGain (Kp * dt of its velocity motor)
    servo_velocity_gain: float = 1.0  # PyBullet velocityGain
    pd_kp: float = 300.0  # N m/rad, servo stiffness, every joint (choose: 3 mrad error at 1 N m)
    pd_damping_ratio: float = 0.7  # choose: kd_i = 2 zeta sqrt(kp I_i), I_i the joint's inertia
    # -- ball (METHOD.md 4: 0.1 kg soft sphere; contact constants calibrated, docs/sim.md) -----
    ball_mass: float = 0.1  # paper: 0.1 kg
    ball_radius: float = 0.04  # choose: a small soft ball
    ball_stiffness: float = 1.0e4  # N/m: calibrated so the hold baseline gives ~0.037 kg m/s
    ball_damping: float = 0.1  # N s/m: calibrated with the stiffness (restitution)
    ball_gap: float = 0.0005  # m between fist tip and ball surface at t = 0: hit at peak speed
    ball_gravity_compensation: bool = True  # choose: the ball floats (see docs/sim.md)
    # -- task (METHOD.md 5) -----------------------------------------------------------------
    punch_start: float = 3.5  # paper
    punch_amplitude: float = -0.03  # m, paper's p
    punch_offset: float = 0.21  # m, paper's q (fist x in the torso frame)
    punch_frequency: float = 1.5  # Hz, paper's f
    reward_time_offset: float = 2.5  # paper: r = (t - 2.5) |v_ball|
    jump_penalty: float = -5.0  # paper: both feet off the ground
    fall_margin: float = 0.03  # choose: fall = CoM ground projection this far outside the polygon
    fall_height_drop: float = 0.08  # choose: or the CoM this much below its initial height
    # Not in the paper (0 = off): a sole tilting more than this [deg] also counts as a fall (the
    # foot rolls on an edge, the flat-foot balance model no longer holds); docs/reproduction.md
    max_foot_tilt_deg: float = 0.0
    # Not in the paper (0 = off): after episode_length the robot stands this long [s] with the
    # CoM brought back to its start (the policy's hold) and the fist still; a fall or jump there
    # is the episode's fall, its penalty replacing the last step's reward (docs/sim.md)
    recovery_time: float = 0.0
    seed: int = 0  # seeds nothing in the deterministic sim; recorded for the run

    def __post_init__(self) -> None:
        pos = "a positive finite number"
        for name in (
            "physics_dt",
            "control_dt",
            "learning_dt",
            "episode_length",
            "floor_stiffness",
            "floor_damping",
            "floor_friction",
            "servo_position_gain",
            "servo_velocity_gain",
            "pd_kp",
            "ball_mass",
            "ball_radius",
            "ball_stiffness",
            "punch_frequency",
            "fall_margin",
            "fall_height_drop",
        ):
            v = getattr(self, name)
            _check(name, v, isinstance(v, (int, float)) and v > 0, pos)
        _check(
            "solver_iterations",
            self.solver_iterations,
            isinstance(self.solver_iterations, int) and 1 <= self.solver_iterations <= 1000,
            "an integer in [1, 1000]",
        )
        _check(
            "max_foot_tilt_deg",
            self.max_foot_tilt_deg,
            isinstance(self.max_foot_tilt_deg, (int, float)) and 0 <= self.max_foot_tilt_deg < 90,
            "a number of degrees in [0, 90) (0 = off)",
        )
        _check(
            "recovery_time",
            self.recovery_time,
            isinstance(self.recovery_time, (int, float))
            and not isinstance(self.recovery_time, bool)
            and 0 <= self.recovery_time <= 10.0,
            "a number of seconds in [0, 10] (0 = off)",
        )
        for name in ("pd_damping_ratio", "ball_damping", "ball_gap", "settle_time", "policy_start"):
            v = getattr(self, name)
            _check(name, v, isinstance(v, (int, float)) and v >= 0, "a finite number >= 0")
        ratio = self.control_dt / self.physics_dt
        _check(
            "control_dt",
            self.control_dt,
            abs(ratio - round(ratio)) < 1e-9 and ratio >= 1,
            f"an integer multiple of physics_dt = {self.physics_dt}",
        )
        lr = self.learning_dt / self.control_dt
        _check(
            "learning_dt",
            self.learning_dt,
            abs(lr - round(lr)) < 1e-9 and lr >= 1,
            f"an integer multiple of control_dt = {self.control_dt}",
        )
        _check("physics_dt", self.physics_dt, self.physics_dt <= 0.002, "<= 2 ms")
        _check(
            "servo",
            self.servo,
            self.servo in ("position", "pd_torque"),
            "'position' or 'pd_torque'",
        )
        _check(
            "episode_length",
            self.episode_length,
            self.episode_length > self.punch_start and self.episode_length <= 30.0,
            f"> punch_start ({self.punch_start}) and <= 30 s",
        )
        _check(
            "policy_start",
            self.policy_start,
            self.policy_start < self.punch_start,
            f"< punch_start ({self.punch_start})",
        )
        _check(
            "punch_offset",
            self.punch_offset,
            0.0 < self.punch_offset < 0.3,
            "in (0, 0.3) m (the fist's reach is 0.215 m in the torso frame)",
        )
        _check(
            "punch_amplitude",
            self.punch_amplitude,
            abs(self.punch_amplitude) < 0.1,
            "in (-0.1, 0.1) m",
        )

    @property
    def substeps(self) -> int:
        """Physics steps per control tick."""
        return int(round(self.control_dt / self.physics_dt))

    @property
    def ticks_per_action(self) -> int:
        """Control ticks per learning step."""
        return int(round(self.learning_dt / self.control_dt))

    @property
    def n_actions(self) -> int:
        """Learning steps per episode (after policy_start)."""
        return int(round((self.episode_length - self.policy_start) / self.learning_dt))

    def fist_reference(self, t: float) -> float:
        """Right-fist x reference [m] in the torso frame at time ``t`` [s] (METHOD.md 5)."""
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

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SimConfig:
        """Build from a mapping; unknown keys raise :class:`SimConfigError` listing valid ones."""
        valid = {f.name for f in fields(cls)}
        unknown = set(d) - valid
        if unknown:
            raise SimConfigError(
                f"unknown SimConfig field(s) {sorted(unknown)}; valid fields: {sorted(valid)}"
            )
        return cls(**d)
