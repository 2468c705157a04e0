"""The whole-body balance-and-punch controller of the paper (docs/method.md 3), one tick at a time.

Chain per control tick (period ``dt``):

1. Inverted-pendulum PID (eq. 7-11): target CoM velocity ``v_ref`` (x from the policy, or the
   outer loop ``K_C`` that holds the CoM; y always the outer loop) -> objective ZMP ``p_obj``,
   clamped to the support polygon.
2. ZMP compensation (eq. 3-6): ``p_obj`` -> CoM offset ``dr`` and CoM velocity command.
3. Redundancy resolution (eq. 12-15, 24; the QP of docs/method.md 3.5 by default): CoM velocity
   relative to both feet plus feet kept flat (level 1), the arms' frame positions in the null
   space (level 2: the paper's right-fist punch, or the frames a task names in ``arms``).
4. Integrate ``q_dot`` into joint targets for the position servos (docs/method.md 3.6).

The controller runs on its *reference model*: the joint targets it integrates, with both feet
fixed at their initial world poses. CoM position and velocity fed to the PID are the model's
(noise-free, exactly what the servos are asked to follow); the physical robot follows through its
position servos, and the ZMP compensation makes the model's motion dynamically consistent with
``p_obj``. Measured quantities (ZMP) are used only for the optional measured-ZMP correction of the
compensation and for monitoring. This module imports no simulator.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pinocchio as pin

from hoapcom.configs import Config, document, setting
from hoapcom.control.compensation import ZmpCompensationConfig, ZmpCompensator
from hoapcom.control.pendulum import InvertedPendulumPid, PendulumPidConfig
from hoapcom.control.redundancy import RedundancyConfig, RedundancySolver, velocity_bounds
from hoapcom.control.tasks import ComFeetTask, FramePositionTask
from hoapcom.errors import ConfigError
from hoapcom.geometry import SupportRegion
from hoapcom.kinematics import Kinematics
from hoapcom.robot import GRAVITY, Robot

__all__ = ["BalanceConfig", "BalanceController", "TickOutput"]


def _numbers(obj: object) -> dict:
    """Copies of the owned arrays and the scalars among ``obj``'s attributes."""
    out: dict = {}
    for k, v in vars(obj).items():
        if isinstance(v, np.ndarray):
            if v.base is None:
                out[k] = v.copy()
        elif isinstance(v, (bool, int, float)):
            out[k] = v
        elif isinstance(v, list) and all(isinstance(a, np.ndarray) for a in v):
            out[k] = [a.copy() for a in v]
    return out


def _load_numbers(obj: object, numbers: dict) -> None:
    d = vars(obj)
    for k, v in numbers.items():
        cur = d.get(k)
        if isinstance(v, np.ndarray) and isinstance(cur, np.ndarray) and cur.shape == v.shape:
            cur.flags.writeable = True
            cur[...] = v
        elif isinstance(v, list):
            d[k] = [a.copy() for a in v]
        elif isinstance(v, np.ndarray):
            d[k] = v.copy()
        else:
            d[k] = v


G = GRAVITY  # m/s^2


@document
@dataclass(frozen=True)
class BalanceConfig(Config):
    """Gains of the balance controller (``balance.*``). Feedback gains are 1/s (error ->
    velocity)."""

    _error: ClassVar[type[Exception]] = ConfigError

    pid: PendulumPidConfig = setting(
        default_factory=PendulumPidConfig, doc="the inverted-pendulum PID (balance.pid.*)"
    )
    compensation: ZmpCompensationConfig = setting(
        default_factory=ZmpCompensationConfig,
        doc="the ZMP compensation (balance.compensation.*)",
    )
    redundancy: RedundancyConfig | None = setting(
        None, doc="the redundancy solver; None: the paper's weights for this robot"
    )
    k_com: float = setting(
        20.0,
        gt=0.0,
        unit="1/s",
        doc="CoM position (model) feedback: 50 ms time constant (choose, docs/method.md 3.4)",
    )
    k_foot_rot: float = setting(
        20.0, gt=0.0, unit="1/s", doc="sole orientation relative to the torso (choose)"
    )
    k_hand: float = setting(20.0, gt=0.0, unit="1/s", doc="fist position, torso frame (K_ra)")
    joint_limit_margin: float = setting(
        0.01, ge=0.0, lt=0.2, unit="rad", doc="targets stay this far inside the joint limits"
    )
    velocity_limit_scale: float = setting(
        5.0,
        gt=0.0,
        doc="QP velocity bounds = this x the data sheet's 5 rad/s, a Webots placeholder (at 1 "
        "the elbow cannot follow the punch near full stretch, docs/control.md)",
    )


@dataclass
class TickOutput:
    """What one tick produced (views into controller buffers; copy to keep)."""

    q_target: np.ndarray  # (n,) rad
    q_dot: np.ndarray  # (n,) rad/s
    p_obj: np.ndarray  # (2,) m, world
    com: np.ndarray  # (3,) m, world, reference model
    com_vel_cmd: np.ndarray  # (2,) m/s, world
    arm_positions: list[np.ndarray]  # (3,) m each: the arms' frames in the torso frame (model)


class BalanceController:
    """Inverted-pendulum PID + ZMP compensation + redundancy resolution for one robot.

    ``reset(q0, feet_world)`` starts from joint angles ``q0`` with the left sole at ``lfoot``
    (position (3,) m, rotation (3, 3)) in the world; ``tick(v_ref_x, arm_targets)`` advances
    one period and returns the joint targets.

    ``arms`` are the frames whose positions, in the torso frame, the null space tracks (gain
    ``k_hand``): by default the robot's punching hand (``robot.hand``). :attr:`arm_holds` are
    their positions at :meth:`reset`; a tick's ``arm_targets`` gives each a target position and
    velocity (None: every arm held where it was).
    """

    def __init__(
        self,
        robot: Robot,
        dt: float,
        config: BalanceConfig | None = None,
        arms: Sequence[str] | None = None,
    ) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ConfigError(f"dt = {dt!r} s is out of range; allowed: finite, > 0 s")
        self.arms = (robot.hand,) if arms is None else tuple(arms)
        for frame in self.arms:
            robot.frame_id(frame)  # an unknown frame: ConfigError with the known ones
        if len(set(self.arms)) != len(self.arms):
            raise ConfigError(f"arms = {self.arms!r}: each frame once")
        if set(self.arms) & set(robot.feet):
            raise ConfigError(
                f"arms = {self.arms!r}: the soles {robot.feet} are held by the balance task"
            )
        self.robot = robot
        self.dt = float(dt)
        self.config = cfg = config or BalanceConfig()
        self.solver = RedundancySolver(cfg.redundancy or RedundancyConfig.paper(robot))
        self.com_task = ComFeetTask(robot.feet, cfg.k_com, cfg.k_foot_rot)
        self.arm_tasks = [FramePositionTask(f, cfg.k_hand) for f in self.arms]
        self.pid = InvertedPendulumPid(cfg.pid, dt)
        self.comp = ZmpCompensator(cfg.compensation, dt, robot.mass)
        self.kin = Kinematics(robot)
        m = cfg.joint_limit_margin
        self._q_lo = robot.q_min + m
        self._q_hi = robot.q_max - m
        self._v_max = robot.v_max * cfg.velocity_limit_scale
        self._q = robot.standing.copy()
        self._q_dot = np.zeros(robot.n)
        self.arm_holds: list[np.ndarray] = [np.zeros(3) for _ in self.arms]
        self._still = np.zeros(3)
        self._com_target = np.zeros(3)
        self._v_ref = np.zeros(2)
        self._com_vel = np.zeros(2)
        self._R_wt = np.eye(3)  # torso orientation in the world (model), previous tick
        self._quat = np.array([0.0, 0.0, 0.0, 1.0])
        self.region: SupportRegion | None = None
        self.ticks = 0

    # ------------------------------------------------------------------------------------------
    def reset(
        self, q0: np.ndarray, lfoot_position: np.ndarray, lfoot_rotation: np.ndarray | None = None
    ) -> None:
        """Start at joint angles ``q0`` (n,) rad with the left sole at the given world pose."""
        robot = self.robot
        self._q[:] = robot.check_q(q0)
        self._q_dot[:] = 0.0
        R_lf = np.eye(3) if lfoot_rotation is None else np.asarray(lfoot_rotation, float)
        kin = self.kin.update(self._q)
        lf, rf = robot.feet
        # torso orientation such that the left sole has its world orientation
        self._R_wt = R_lf @ kin.rotation(lf).T
        self._update_kin()
        self._origin = np.asarray(lfoot_position, float) - self.kin.position(lf)
        self.feet_world = [self._origin + self.kin.position(f) for f in (lf, rf)]
        self._R_foot_torso0 = [self._R_wt.T @ self.kin.rotation(f) for f in (lf, rf)]
        com = self._origin + self.kin.com
        self.com_nominal = com.copy()
        self.z_floor = float(self.feet_world[0][2])
        self.region = SupportRegion(
            self.kin.support_polygon() + self._origin[:2], self.config.pid.zmp_margin
        )
        self.pid.reset(com[:2], com[:2])
        self.comp.reset()
        self._com_vel[:] = 0.0
        self.arm_holds = [self._R_wt.T @ self.kin.position(f) for f in self.arms]
        self.ticks = 0

    def _update_kin(self) -> None:
        # A column-major copy: eigenpy converts a C-order 3x3 argument of pin.Quaternion into a
        # column-major temporary that it never frees (80 bytes a call, one call a control tick:
        # ~200 MB per 3000-episode seed). The same nine numbers: the quaternion is bit-identical.
        R = np.asfortranarray(self._R_wt)
        self._quat[:] = pin.Quaternion(R).coeffs()
        self.kin.update(self._q, None, self._quat)

    @property
    def q_target(self) -> np.ndarray:
        """(n,) rad, current joint targets (read-only copy)."""
        return self._q.copy()

    def com_model(self) -> np.ndarray:
        """(3,) m, world: CoM of the reference model at the current targets."""
        return self.feet_world[0] - self.kin.position(self.robot.feet[0]) + self.kin.com

    @property
    def torso_rotation(self) -> np.ndarray:
        """(3, 3): the torso's world orientation the arms' torso frame has (set at reset)."""
        return self._R_wt.copy()

    # ------------------------------------------------------------------------------------------
    def tick(
        self,
        v_ref_x: float | None,
        arm_targets: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
        p_meas: np.ndarray | None = None,
    ) -> TickOutput:
        """One control period.

        ``v_ref_x``: target CoM x velocity [m/s] (None: hold the initial CoM x, outer loop);
        ``arm_targets``: per frame of :attr:`arms`, its target position (3,) m and velocity
        (3,) m/s in the torso frame (None: each held at :attr:`arm_holds`);
        ``p_meas``: measured ZMP (2,) m world, for the optional compensation correction.
        """
        if arm_targets is None:
            arm_targets = [(hold, self._still) for hold in self.arm_holds]
        elif len(arm_targets) != len(self.arm_tasks):
            raise ConfigError(
                f"{len(arm_targets)} arm targets for the {len(self.arm_tasks)} arms "
                f"{self.arms}: give one (position, velocity) per arm"
            )
        robot = self.robot
        kin = self.kin
        lf = robot.feet[0]
        # The model's world frame is anchored at the left sole (fixed in the world by definition)
        self._origin = self.feet_world[0] - kin.position(lf)
        com = self._origin + kin.com
        # 1. inverted-pendulum PID on the model CoM
        self.pid.outer_loop(self.pid.hold_reference, com[:2], out=self._v_ref)
        if v_ref_x is not None:
            self._v_ref[0] = v_ref_x
        p_obj = self.pid.step(self._com_vel, self._v_ref, self.region)
        # 2. ZMP compensation: CoM offset whose cart-table ZMP is p_obj
        h = float(com[2] - self.z_floor)
        vel = self.comp.step(self.com_nominal[:2], p_obj, robot.mass * G, h, p_meas)
        self._com_vel[:] = vel
        # desired CoM = nominal + offset (x, y), nominal height; P feedback on the model error
        c_des_xy = self.com_nominal[:2] + self.comp.offset
        self._com_target[:2] = c_des_xy
        self._com_target[2] = self.com_nominal[2]
        self.com_task.set_references(
            com_velocity=vel,
            com_target=self._com_target,
            origin=self._origin,
            feet_world=self.feet_world,
            torso_rotation=self._R_wt,
            foot_rotations_torso=self._R_foot_torso0,
        )
        # 3. the arms in the torso frame, in the null space
        for task, (position, velocity) in zip(self.arm_tasks, arm_targets, strict=True):
            task.set_target(position, velocity, self._R_wt)
        arms = [task.position(kin) for task in self.arm_tasks]
        lb, ub = velocity_bounds(self._q, self._q_lo, self._q_hi, self.dt, self._v_max)
        q_dot = self.solver.solve_tasks(kin, [self.com_task], self.arm_tasks, lb=lb, ub=ub)
        # 4. integrate into joint targets
        self._q_dot[:] = q_dot
        self._q += q_dot * self.dt
        np.clip(self._q, self._q_lo, self._q_hi, out=self._q)
        # The foot-orientation rows hold each sole's orientation relative to the torso, and the
        # soles are fixed in the world, so the torso keeps its initial world orientation R_wt.
        self._update_kin()
        self.ticks += 1
        return TickOutput(self._q, self._q_dot, np.array(p_obj), com, self._com_vel, arms)

    # -- state snapshots ------------------------------------------------------------------------
    _STATEFUL = ("pid", "comp")

    def get_state(self) -> dict:
        """Copy of every number that evolves (controller, PID, compensator) for :meth:`set_state`.

        Arrays are restored in place, so the read-only views the PID and the compensator hand
        out stay attached to their buffers (``copy.deepcopy`` would detach them).
        """
        return {"self": _numbers(self), **{k: _numbers(getattr(self, k)) for k in self._STATEFUL}}

    def set_state(self, state: dict) -> None:
        """Restore a :meth:`get_state` snapshot and recompute the model kinematics."""
        _load_numbers(self, state["self"])
        for k in self._STATEFUL:
            _load_numbers(getattr(self, k), state[k])
        self._update_kin()

    def dump_status(self) -> str:
        """PID, compensation and solver status as text."""
        return "\n".join(
            [
                self.pid.dump_status(),
                str(self.comp.status()),
                self.solver.dump_status(),
            ]
        )
