"""The balanced episode (docs/method.md 4-5): world + balance controller + a CoM-velocity policy
+ a whole-body task (:class:`hoapcom.sim.task.Task`; the paper's punch by default).

:class:`PunchEnv` is the environment the learner trains in. Its interface is the small one that
``hoapcom.learn.EpisodicEnv`` describes (``reset(seed) -> state``, ``step(action) -> (state,
reward, done, info)``), with the state in metres and seconds: ``(CoM x relative to the
support-polygon centre [m], t [s])``. One step is one learning period (50 ms).
:func:`run_episode` plays a whole episode with a :class:`~hoapcom.sim.policies.Policy` and
returns the transitions and an :class:`Outcome`.

**The shared start.** A policy that declares ``zero_until`` [s] acts with exactly 0.0 m/s at
every learning step that starts before that time, whatever the state (a learned policy on a
basis with a compact time support, ``learner.t_support``). All such episodes are the same until
then, so :meth:`PunchEnv.reset_shared` simulates that part once per env, snapshots the world,
the controller and the episode's own records there, and restores the snapshot for every later
episode; :func:`run_episode` uses it whenever it can. Where it cannot be exact (a
``disturbance`` hook, a warm-started QP solver, a start that ends the episode), the episode is
played from the start, with the same numbers, and a :class:`SharedStartWarning` says so once.

Longer than 400 lines: the tick, the monitoring, the shared start, the stand after the episode
and the recorders' feed are one state machine over the same world, controller and outcome.
"""

from __future__ import annotations

import copy
import math
import time
import warnings
from collections.abc import Callable

import numpy as np
import pybullet as pb
from hoapcom.sim.config import TaskConfig, WorldConfig, check_timing
from hoapcom.sim.errors import PolicyError, SimConfigError
from hoapcom.sim.outcome import Outcome, Transition
from hoapcom.sim.policies import Policy
from hoapcom.sim.records import MonitorRecord, Recorder, TickRecord
from hoapcom.sim.task import Task
from hoapcom.sim.task_checks import check_task
from hoapcom.sim.tasks import make_task
from hoapcom.sim.world import World

from hoapcom.control.balance import BalanceConfig, BalanceController, TickOutput
from hoapcom.errors import SolverError
from hoapcom.geometry import PolygonMargin, measured_zmp

__all__ = ["Outcome", "PunchEnv", "SharedStartWarning", "Transition", "run_episode"]

#: shared starts kept per env (one per distinct ``zero_until``; a run has one)
SHARED_STARTS_KEPT = 4


class SharedStartWarning(UserWarning):
    """An episode that could share its start was played from the start (same numbers)."""


class PunchEnv:
    """A whole-body task as an episodic environment, stepped every ``learning_dt``: the paper's
    punch, or any :class:`~hoapcom.sim.task.Task` given as ``task``.

    The world is built once; :meth:`reset` restores the settled standing state (nothing is
    reloaded), so the same actions give the same episode bit for bit. The first ``policy_start``
    seconds (the CoM held still) are identical in every episode, so they are simulated once and
    the episode resumes from a snapshot taken there.
    """

    def __init__(
        self,
        task: Task | TaskConfig | None = None,
        balance: BalanceConfig | None = None,
        world: WorldConfig | None = None,
        gui: bool = False,
        monitor_every: int = 2,
        disturbance: Callable[[float, World], None] | None = None,
    ) -> None:
        """The task (a Task, or the ``task.kind`` of these settings; default the paper's
        punch), the balance controller's gains, the world (default: the task's
        ``world_settings`` on the defaults)."""
        self.task = task if isinstance(task, Task) else make_task(task or TaskConfig())
        if world is None:
            try:
                world = WorldConfig.from_dict(self.task.world_settings)
            except SimConfigError as exc:
                raise SimConfigError(
                    f"{type(self.task).__name__}.world_settings: {exc}",
                    field=exc.field,
                    value=exc.value,
                ) from None
        self.world_config = world
        self.ticks_per_action = check_timing(self.world_config, self.task.config)
        self.control_dt = self.world_config.control_dt
        self.balance_config = balance or BalanceConfig()
        self.world = World(self.world_config, gui=gui, objects=self.task.world_objects())
        self.robot = self.world.robot
        self.controller = BalanceController(
            self.robot, self.control_dt, self.balance_config, self.task.arm_frames(self.robot)
        )
        self.monitor_every = int(monitor_every)
        # called before every control tick with (t, world): pushes, perturbations, tests
        self.disturbance = disturbance
        # read-only observers of every tick (hoapcom.sim.records.Recorder): traces, video frames
        self.recorders: tuple[Recorder, ...] = ()
        self._start_snapshot: tuple | None = None
        # zero_until -> (snapshot, transitions, state, solver fallbacks) of the shared start
        self._shared: dict[float, tuple[tuple, list[Transition], np.ndarray, int]] = {}
        self.outcome: Outcome = self.task.new_outcome()
        self.t = 0.0
        self.done = True
        self.done_reason: str | None = None
        self.episodes = 0
        # the task fits the robot: its references within reach, its objects clear (refused if not)
        self._begin()
        check_task(self.task, self.controller, self.world, self.control_dt)

    # ------------------------------------------------------------------------------------------
    def _begin(self) -> None:
        """Reset the world and controller to t = 0 and record the initial measurements."""
        w, ctl = self.world, self.controller
        w.reset()
        s = w.sense()
        kin = w.kin.update(s.q, s.base_position, s.base_quaternion)
        lf = self.robot.feet[0]
        ctl.reset(self.robot.standing, kin.position(lf), kin.rotation(lf))
        self.com0 = kin.com.copy()
        self.polygon = kin.support_polygon()
        self._margin = PolygonMargin(self.polygon)  # support_polygon_margin, edges built once
        self.poly_centre_x = float(0.5 * (self.polygon[:, 0].min() + self.polygon[:, 0].max()))
        self._zmp_last: np.ndarray | None = None
        self.feet0 = [kin.position(f)[:2].copy() for f in self.robot.feet]
        self.t = 0.0

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Start an episode; returns the state (CoM x [m] rel. to the polygon centre, t [s]).

        The simulation is deterministic: ``seed`` is accepted for the interface and recorded.
        """
        del seed
        if self._start_snapshot is None:  # the standing start, not shown to recorders
            recorders, self.recorders = self.recorders, ()
            try:
                self._hold_start()
            finally:
                self.recorders = recorders
        assert self._start_snapshot is not None  # _hold_start set it
        self._restore(self._start_snapshot)
        self.outcome = self.task.new_outcome()
        self.outcome.solver_fallbacks = 0
        self._fallback0 = self.controller.solver.fallback_count
        self._wall0 = time.perf_counter()
        self.done = False
        self.done_reason = None
        self.episodes += 1
        return self.state()

    def _hold_start(self) -> None:
        """Simulate the first ``policy_start`` seconds (the CoM held) once and snapshot there."""
        self._begin()
        self.outcome = self.task.new_outcome()
        self._wall0 = time.perf_counter()
        n_hold = int(round(self.task.config.policy_start / self.control_dt))
        for _ in range(n_hold):
            self._tick(None)
            if self.done_reason is not None:
                raise RuntimeError(
                    f"the robot {self.done_reason} while standing still: "
                    "check the contact and servo parameters"
                )
        self._start_snapshot = self._save()

    def shared_start_blocker(self) -> str | None:
        """Why :meth:`reset_shared` cannot restore a start exactly here, or None if it can."""
        if self.disturbance is not None:
            return "a disturbance hook may act differently in each episode"
        if self.controller.solver.warm_started:
            return "the QP solver warm-starts from its previous tick (qp_backend osqp)"
        return None

    def reset_shared(self, zero_until: float) -> tuple[np.ndarray, list[Transition]] | None:
        """Start an episode at the first learning step at or after ``zero_until`` [s], every
        step before it played with exactly 0.0 m/s; returns (state, the transitions before it).

        That start is simulated once per env and ``zero_until`` and restored from a snapshot
        (world, controller, the episode's records) afterwards; the first episode is restored
        from it too, so every episode with this start has the same bits. Returns None, and
        warns once (:class:`SharedStartWarning`), when the start cannot be restored exactly
        (:meth:`shared_start_blocker`) or the robot falls in it: then call :meth:`reset` and
        play from the start.
        """
        why = self.shared_start_blocker()
        if why is not None:
            warnings.warn(
                f"PunchEnv: episodes are played from the start, not from a shared start: {why}",
                SharedStartWarning,
                stacklevel=2,
            )
            return None
        key = float(zero_until)
        cached = self._shared.get(key)
        if cached is None:
            cached = self._make_shared(key)
            if cached is None:
                warnings.warn(
                    f"PunchEnv: the episode ended before t = {key:.3f} s with zero actions; "
                    "episodes are played from the start",
                    SharedStartWarning,
                    stacklevel=2,
                )
                return None
        snap, transitions, state, fallbacks = cached
        self.reset()
        self._restore(snap)
        self._fallback0 = self.controller.solver.fallback_count - fallbacks
        self._wall0 = time.perf_counter()
        return state.copy(), list(transitions)

    def _make_shared(self, key: float) -> tuple[tuple, list[Transition], np.ndarray, int] | None:
        """Play the zero-action steps before ``key`` and snapshot there (None: it ended)."""
        state = self.reset()
        transitions: list[Transition] = []
        while state[1] < key:
            t, com_x = float(state[1]), float(state[0])
            state, reward, done, _ = self.step(0.0)
            transitions.append(Transition(t, com_x, 0.0, reward, done))
            if done:
                return None
        if len(self._shared) >= SHARED_STARTS_KEPT:
            old = self._shared.pop(next(iter(self._shared)))
            pb.removeState(old[0][0][0], physicsClientId=self.world.client)
        fallbacks = self.controller.solver.fallback_count - self._fallback0
        entry = (self._save(), transitions, state.copy(), fallbacks)
        self._shared[key] = entry
        return entry

    def _save(self) -> tuple:
        return (
            self.world.save(),
            self.controller.get_state(),
            self.t,
            copy.deepcopy(self.outcome),
            self._zmp_last,
        )

    def _restore(self, snap: tuple) -> None:
        world_snap, ctl_state, t, outcome, zmp = snap
        self._zmp_last = None if zmp is None else zmp.copy()
        w = self.world
        w.restore(world_snap)
        self.controller.set_state(ctl_state)
        w.set_targets(self.controller.q_target, np.zeros(self.robot.n))
        self.t = t
        self.outcome = copy.deepcopy(outcome)

    # ------------------------------------------------------------------------------------------
    def state(self) -> np.ndarray:
        """(2,) the policy's state: measured CoM x relative to the support-polygon centre [m], t."""
        s = self.world.sense()
        com = self.world.kin.update(s.q, s.base_position, s.base_quaternion).com
        return np.array([com[0] - self.poly_centre_x, self.t])

    def _tick(self, v_ref_x: float | None) -> None:
        """One control tick: controller, servos, physics, monitoring."""
        task = self.task
        end = task.config.episode_length
        w, ctl, out = self.world, self.controller, self.outcome
        t = self.t
        if t < end:
            arms = task.arm_targets(t, ctl.arm_holds)
        else:  # the recovery stand: the arms stay where the episode left them
            arms = [(p, np.zeros(3)) for p, _ in task.arm_targets(end, ctl.arm_holds)]
        step = ctl.tick(v_ref_x, arms, self._zmp_last)
        w.set_targets(step.q_target, step.q_dot)
        if self.disturbance is not None:
            self.disturbance(t, w)
        task.before_physics(t, w)
        w.step()
        self.t = t + self.control_dt
        self.done_reason = None
        zmp_margin = math.nan  # m, the measured ZMP's margin this tick (none: no contact force)
        # contacts every tick: jump detection and the ZMP margin
        cps = pb.getContactPoints(w.body, w.floor, physicsClientId=w.client)
        links = {cp[3] for cp in cps}
        left = w._sole_links[0] in links
        right = w._sole_links[1] in links
        if not left and not right:
            self._zmp_last = None
            out.jumped = True
            self.done_reason = "jumped"
        else:
            pts = np.array([cp[6] for cp in cps])
            fz = np.array([cp[9] for cp in cps])
            zmp = measured_zmp(pts, fz, min_force=1e-3)
            self._zmp_last = zmp
            if zmp is not None:
                zmp_margin = self._margin(zmp)
                out.zmp_margin_min = min(out.zmp_margin_min, zmp_margin)
                rule = task.config.min_zmp_margin  # opt-in (0 = off): the heel unloading
                if rule > 0.0 and zmp_margin < rule:
                    out.fell = True
                    self.done_reason = "fell"
        if self.recorders:
            self._record_tick(v_ref_x, step, zmp_margin)
        task.after_tick(self.t, w, out)
        ticks = ctl.ticks
        if ticks % self.monitor_every == 0:
            self._monitor()

    def _monitor(self) -> None:
        """Measured CoM (fall), sole tilt and slip, the task's monitor: every ``monitor_every``
        ticks."""
        cfg = self.task.config
        w, out = self.world, self.outcome
        s = w.sense(contacts=False)  # the tick already read the soles
        kin = w.kin.update(s.q, s.base_position, s.base_quaternion)
        com = kin.com
        dx = float(com[0] - self.com0[0])
        out.com_x_max = max(out.com_x_max, dx)
        out.com_x_min = min(out.com_x_min, dx)
        tilt_now = 0.0
        tilts = []
        for k, f in enumerate(self.robot.feet):
            R = kin.rotation(f)
            tilt = math.degrees(math.acos(max(-1.0, min(1.0, float(R[2, 2])))))
            tilts.append(tilt)
            tilt_now = max(tilt_now, tilt)
            slip = float(np.linalg.norm(kin.position(f)[:2] - self.feet0[k]))
            out.foot_slip_max_m = max(out.foot_slip_max_m, slip)
        out.foot_tilt_max_deg = max(out.foot_tilt_max_deg, tilt_now)
        margin = self._margin(com[:2])
        if (
            margin < -cfg.fall_margin
            or com[2] < self.com0[2] - cfg.fall_height_drop
            or 0.0 < cfg.max_foot_tilt_deg < tilt_now  # opt-in: a sole on its edge is a fall
        ):
            out.fell = True
            self.done_reason = "fell"
        self.task.on_monitor(s, out)
        if self.recorders:
            target = self.task.target()
            ball, ball_v = (np.full(3, math.nan),) * 2 if target is None else target
            rec = MonitorRecord(
                t=self.t,
                com=com.copy(),
                com_margin=float(margin),
                tilt_deg=np.array(tilts),
                fist=kin.position(self.robot.hand).copy(),
                ball=np.array(ball, dtype=float),
                ball_velocity=np.array(ball_v, dtype=float),
                q=np.array(s.q, dtype=float),
                base_position=np.array(s.base_position, dtype=float),
                base_quaternion=np.array(s.base_quaternion, dtype=float),
            )
            for r in self.recorders:
                r.on_monitor(self, rec)

    def _record_tick(self, v_ref_x: float | None, step: TickOutput, zmp_margin: float) -> None:
        """Hand the tick's own numbers, its ZMP margin as the tick computed it, to the
        recorders (they only read them)."""
        zmp = self._zmp_last
        rec = TickRecord(
            t=self.t,
            v_ref_x=math.nan if v_ref_x is None else float(v_ref_x),
            com_vel_cmd=np.array(step.com_vel_cmd, dtype=float),
            p_obj=np.array(step.p_obj, dtype=float),
            zmp=np.full(2, math.nan) if zmp is None else np.array(zmp[:2], dtype=float),
            zmp_margin=float(zmp_margin),
        )
        for r in self.recorders:
            r.on_tick(self, rec)

    # ------------------------------------------------------------------------------------------
    def step(self, action: float | None) -> tuple[np.ndarray, float, bool, dict]:
        """Run one learning period with target CoM x velocity ``action`` [m/s] (None: hold)."""
        if self.done:
            raise RuntimeError("step() after the episode ended: call reset() first")
        if action is not None:
            action = float(action)
            if not math.isfinite(action):
                raise PolicyError(f"non-finite action {action!r} at t = {self.t:.3f} s")
        task, cfg = self.task, self.task.config
        for _ in range(self.ticks_per_action):
            try:
                self._tick(action)
            except SolverError:  # the stack can no longer hold the robot: a fall
                self.outcome.fell = True
                self.done_reason = "fell"
            if self.done_reason is not None:
                break
        if self.done_reason is None and self.controller.ticks % self.monitor_every != 0:
            self._monitor()
        out = self.outcome
        if self.done_reason is not None:
            reward = cfg.jump_penalty
            done = True
            task.finish(self.world, out)
        else:
            reward = task.reward(self.t, self.world)
            done = self.t >= cfg.episode_length - 1e-9
            if done:
                out.com_x_end = float(self.state()[0])
                task.finish(self.world, out)  # the episode's score, before the stand
                if cfg.recovery_time > 0.0 and self._recover():
                    reward = cfg.jump_penalty
        out.episode_return += reward
        if done:
            self.done = True
            out.sim_seconds = self.t
            out.wall_seconds = time.perf_counter() - self._wall0
            out.solver_fallbacks = self.controller.solver.fallback_count - self._fallback0
        info = {"reason": self.done_reason, "outcome": out if done else None}
        return self.state(), reward, done, info

    def _recover(self) -> bool:
        """Stand ``recovery_time`` after the episode (CoM held, fist still); True if it fell.

        Nothing here enters the momentum or the state: only whether the robot stays up. A
        balance QP without a solution (a sole rolled far onto its edge) is a fall, here as in
        the episode (:meth:`step`): the stack can no longer hold the robot.
        """
        cfg = self.task.config
        end = cfg.episode_length + cfg.recovery_time - 1e-9
        while self.t < end:
            try:
                self._tick(None)
            except SolverError:
                self.outcome.fell = True
                self.done_reason = "fell"
            if self.done_reason is not None:
                self.outcome.fell_in_recovery = True
                return True
        return False

    def close(self) -> None:
        self.world.close()


def run_episode(
    env: PunchEnv,
    policy: Policy,
    observe: Callable[[float, np.ndarray, bool], object] | None = None,
) -> tuple[list[Transition], Outcome]:
    """Play one episode with ``policy`` (called every 50 ms with CoM x [m] and t [s]).

    The one episode loop of the project: training (both kinds of learner), evaluation, the
    tools and the benchmarks play their episodes through it. ``observe(reward, next_state,
    done)``, if given, is called after every step (a learner that updates online, such as the
    actor-critic, learns there; ``next_state`` as ``PunchEnv.step`` returns it).

    A policy with a ``zero_until`` [s] (its action exactly 0.0 m/s before that time) starts
    from the env's shared start (:meth:`PunchEnv.reset_shared`) when there is no ``observe``:
    the same transitions and outcome as played from the start, with less simulation. An env with
    recorders (``env.recorders``, :mod:`hoapcom.sim.trace`) plays from the start: they see
    every tick.
    """
    until = float(getattr(policy, "zero_until", -math.inf))
    shared = None
    recorded = bool(getattr(env, "recorders", ()))
    if observe is None and not recorded and until > -math.inf and hasattr(env, "reset_shared"):
        shared = env.reset_shared(until)
    if shared is None:
        state = env.reset()
        transitions: list[Transition] = []
    else:
        state, transitions = shared
    done = False
    while not done:
        a = policy(float(state[0]), float(state[1]))
        t = float(state[1])
        nxt, r, done, _ = env.step(a)
        if observe is not None:
            observe(r, nxt, done)
        transitions.append(Transition(t, float(state[0]), a, r, done))
        state = nxt
    return transitions, env.outcome
