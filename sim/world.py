"""The PyBullet world: floor, HOAP-2 and the task's objects (the punch's ball), stepped at 0.2 ms.

One :class:`World` owns one PyBullet client (``DIRECT`` by default, ``GUI`` on request). It is built
once; :meth:`World.reset` restores a saved, settled standing state without reloading anything, so
every episode starts from the same state bit for bit.

Only the links that can touch something have a collision shape: the soles (against the floor)
and the links the task's objects name (the punch: the right forearm and hand, against the
ball). The robot's URDF is loaded with every other
link's ``<collision>`` removed, so Bullet neither updates their bounding boxes nor tests them in
the broadphase; the mass properties come from the URDF's ``<inertial>``, so the dynamics are the
same to the last bit. A fall is detected from the CoM (``hoapcom.sim.episode``), not from
contacts, so no other pair is needed. Collision groups then pick the pairs among the shapes that
remain: soles-floor, and those links against an object while the object lets them
(:meth:`World.set_object_mask`; the ball once it is released).

A task's objects are :class:`WorldObject` s (the punch's :class:`hoapcom.sim.ball.FloatingBall`):
the world builds them after the robot and before the settle, calls them at every physics step,
and keeps their state in every snapshot.

Bullet keeps a few engine settings in process-global variables, shared by every PyBullet client
of the process (:data:`PROCESS_GLOBALS`); each world sets them at construction and again at
every :meth:`World.restore`, so what another client of the process set cannot change its
episodes.

Longer than 400 lines: the one class that makes every PyBullet call of the project
(set-up, stepping, sensing, snapshots).
"""

from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pinocchio as pin
import pybullet as pb
from hoapcom.sim.config import WorldConfig
from hoapcom.sim.urdf_merge import FrameMap, merge_fixed_links

from hoapcom.kinematics import Kinematics
from hoapcom.robot import GRAVITY, Robot, load_hoap2

# collision groups (bit masks): the floor, the soles, the robot links that touch objects, objects
_FLOOR, _SOLE, _TOOL, _OBJECT = 1, 2, 4, 8

#: Bullet's engine settings that live in process-global variables rather than in a client's
#: world, with the values every World uses (Bullet's defaults). ``contactBreakingThreshold``
#: [m] (``gContactBreakingThreshold``) widens every bounding box and decides when a contact
#: point is dropped; the punch is sensitive to it (0.001 instead of 0.02 gives a hold momentum
#: 34 % higher). ``enableFileCaching`` only caches mesh files (this model has none). Every other
#: ``setPhysicsEngineParameter`` option is stored per client (``maxNumCmdPer1ms`` is ignored), so
#: a new client starts from Bullet's defaults whatever other clients set.
PROCESS_GLOBALS: dict[str, float | int] = {"contactBreakingThreshold": 0.02, "enableFileCaching": 1}
#: ``setInternalSimFlags`` is process-global too (experimental GUI and deformable flags): 0.
INTERNAL_SIM_FLAGS = 0


def set_process_globals(client: int) -> None:
    """Set Bullet's process-global engine settings (:data:`PROCESS_GLOBALS`) through ``client``.

    They are shared by every client of the process, so this also sets them for the others.
    """
    pb.setPhysicsEngineParameter(**PROCESS_GLOBALS, physicsClientId=client)
    pb.setInternalSimFlags(INTERNAL_SIM_FLAGS, physicsClientId=client)


def contact_only_urdf(
    urdf_path: Path, keep: tuple[str, ...], merge: bool = False
) -> tuple[str, FrameMap]:
    """The URDF text of ``urdf_path`` with every ``<collision>`` removed except those of the
    links named in ``keep``, relative mesh file names made absolute, and the frame map (every
    original link -> the link that carries it, at a fixed offset).

    ``merge``: every fixed joint's child merged into its parent
    (:func:`hoapcom.sim.urdf_merge.merge_fixed_links`); otherwise the map is the identity.
    """
    root = ET.parse(urdf_path).getroot()
    names = {link.get("name") for link in root.iter("link")}
    missing = sorted(set(keep) - names)
    if missing:
        raise RuntimeError(f"{urdf_path.name} has no link named {missing}")
    for link in root.iter("link"):
        if link.get("name") not in keep:
            for col in link.findall("collision"):
                link.remove(col)
    for mesh in root.iter("mesh"):
        fn = mesh.get("filename")
        if fn and "://" not in fn and not os.path.isabs(fn):
            mesh.set("filename", str((urdf_path.parent / fn).resolve()))
    if merge:
        root, frames = merge_fixed_links(root)
    else:
        frames = {n: (n, np.eye(4)) for n in names if n is not None}
    return ET.tostring(root, encoding="unicode"), frames


@dataclass
class Sensors:
    """What the controller may read each control tick (world frame, SI units)."""

    t: float
    q: np.ndarray  # (n,) rad, joint angles in Robot.joint_names order
    q_dot: np.ndarray  # (n,) rad/s
    base_position: np.ndarray  # (3,) m, torso link frame origin
    base_quaternion: np.ndarray  # (4,) x y z w, torso link frame
    contact_points: np.ndarray  # (N, 3) m, sole-floor contact points on the floor
    contact_forces: np.ndarray  # (N,) N, normal forces
    left_contact: bool
    right_contact: bool


class WorldObject(Protocol):
    """A body a task puts into the world (the punch's ball, :mod:`hoapcom.sim.ball`)."""

    #: the robot links that can touch it: they get a collision shape (group ``_TOOL``)
    contact_links: tuple[str, ...]

    def build(self, world: World) -> None:
        """Create its bodies: after the robot, before the world settles."""

    def on_physics_step(self) -> None:
        """Before every physics step (forces it applies)."""

    def save(self) -> Any:
        """What of its state a PyBullet ``saveState`` does not keep (None: nothing)."""

    def restore(self, state: Any) -> None:
        """After PyBullet restored a snapshot: put back what :meth:`save` returned."""


class World:
    """PyBullet world: the robot on a spring-damper floor, and the objects of its task.

    ``objects``: the task's :class:`WorldObject` s (the punch's ball), built in this order.
    """

    def __init__(
        self,
        config: WorldConfig | None = None,
        robot: Robot | None = None,
        gui: bool = False,
        objects: Sequence[WorldObject] = (),
    ) -> None:
        self.config = cfg = config or WorldConfig()
        self.robot = robot or load_hoap2()
        self.client = pb.connect(pb.GUI if gui else pb.DIRECT)
        c = self.client
        pb.resetSimulation(physicsClientId=c)
        pb.setGravity(0, 0, -GRAVITY, physicsClientId=c)
        # "position": PyBullet's position servos; one stepSimulation per control tick, split into
        # `substeps` physics steps inside Bullet. "pd_torque": our PD evaluated at every physics
        # step from Python, so stepSimulation advances one physics step.
        self._inner = 1 if cfg.servo == "position" else cfg.substeps
        bullet_sub = cfg.substeps if cfg.servo == "position" else 1
        pb.setTimeStep(cfg.physics_dt * bullet_sub, physicsClientId=c)
        # collisionFilterMode 0: a pair collides only if each side's group is in the other's mask
        # (PyBullet's default 1 is OR, which would let a mask of 0 still collide)
        pb.setPhysicsEngineParameter(
            numSubSteps=bullet_sub,
            numSolverIterations=cfg.solver_iterations,
            deterministicOverlappingPairs=1,
            collisionFilterMode=0,
            physicsClientId=c,
        )
        set_process_globals(c)
        self._force_scale = float(bullet_sub)  # contact forces are reported / numSubSteps
        # floor
        plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
        self.floor = pb.createMultiBody(0, plane, physicsClientId=c)
        pb.changeDynamics(
            self.floor,
            -1,
            contactStiffness=cfg.floor_stiffness,
            contactDamping=cfg.floor_damping,
            lateralFriction=cfg.floor_friction,
            physicsClientId=c,
        )
        pb.setCollisionFilterGroupMask(self.floor, -1, _FLOOR, _SOLE, physicsClientId=c)
        # robot, standing on the floor
        self.kin = Kinematics(self.robot)
        q0 = self.robot.standing
        self.kin.update(q0)
        sole_z = self.kin.position(self.robot.feet[0])[2]
        self.objects = tuple(objects)
        self._intangible: set[int] = set()  # object bodies that cannot touch the robot now
        tools = tuple(dict.fromkeys(n for o in self.objects for n in o.contact_links))
        self.contact_links = (*self.robot.feet, *tools)
        #: the torso's position in the standing posture, soles on the floor
        self.base_position0 = np.array([0.0, 0.0, -sole_z])
        self.body = self._load_robot([0.0, 0.0, -sole_z])
        self._index_joints()
        for j, i in zip(self.joint_ids, self.joint_order, strict=True):
            pb.resetJointState(self.body, j, q0[i], physicsClientId=c)
        # in link order (the order Bullet's broadphase re-adds them in)
        soles = {self.carrier(n) for n in self.robot.feet}
        for link in sorted(soles | {self.carrier(n) for n in tools}):
            if link in soles:
                group, mask = _SOLE, _FLOOR
                pb.changeDynamics(
                    self.body, link, lateralFriction=cfg.floor_friction, physicsClientId=c
                )
            else:
                group, mask = _TOOL, _OBJECT
            pb.setCollisionFilterGroupMask(self.body, link, group, mask, physicsClientId=c)
        self._sole_links = (self.carrier(self.robot.feet[0]), self.carrier(self.robot.feet[1]))
        #: the links that can touch the objects (PyBullet link indices)
        self.tool_links = tuple(sorted({self.carrier(n) for n in tools}))
        base = pb.getDynamicsInfo(self.body, -1, physicsClientId=c)
        self._base_inertial_pos = np.array(base[3])
        self._base_inertial_quat = np.array(base[4])
        self._n_movable = len(self.joint_ids)
        self._forces = [float(f) for f in self.robot.effort_max[self.joint_order]]
        self._pushes: list[tuple[int, list[float]]] = []
        self._targets = np.zeros(self._n_movable)
        self._target_vel = np.zeros(self._n_movable)
        self._effort_pb = self.robot.effort_max[self.joint_order].copy()
        self._kd_pb = self.pd_damping()[self.joint_order]
        # the task's objects (the punch's ball, floating before the fist at its height)
        for obj in self.objects:
            obj.build(self)
        self._physics_hooks = tuple(obj.on_physics_step for obj in self.objects)
        # settle: hold the standing posture (the objects as they hold themselves), then snapshot
        self.set_targets(q0)
        self.t = 0.0
        settle_ticks = int(round(cfg.settle_time / cfg.control_dt))
        for _ in range(settle_ticks):
            self.step()
        self.t = 0.0
        self._snapshot = pb.saveState(physicsClientId=c)
        self._object_states = tuple(obj.save() for obj in self.objects)

    # -- set-up helpers -------------------------------------------------------------------------
    def _load_robot(self, position: list[float]) -> int:
        """Load the robot's URDF with collision shapes on :attr:`contact_links` only (and its
        fixed links merged if ``config.merge_fixed_links``); sets :attr:`frames`."""
        text, self.frames = contact_only_urdf(
            Path(self.robot.urdf_path), self.contact_links, merge=self.config.merge_fixed_links
        )
        fd, tmp = tempfile.mkstemp(prefix="hoap2_contact_", suffix=".urdf")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(text)
            return pb.loadURDF(
                tmp,
                position,
                [0, 0, 0, 1],
                flags=pb.URDF_USE_INERTIA_FROM_FILE,
                physicsClientId=self.client,
            )
        finally:
            os.unlink(tmp)

    def carrier(self, frame: str) -> int:
        """The PyBullet link index that carries the robot's link ``frame`` (itself, or with
        ``merge_fixed_links`` the link it was merged into, at offset ``frames[frame][1]``)."""
        return self.link_index[self.frames[frame][0]]

    def pd_damping(self) -> np.ndarray:
        """Per-joint servo damping (n,) N m s/rad: ``2 zeta sqrt(kp I_i)``.

        ``I_i`` is the diagonal of the joint-space mass matrix at the standing posture (the
        inertia the joint alone drives). Explicit damping at the physics step is stable while
        ``kd dt / I < 2``; with the defaults the worst joint has 0.45.
        """
        m = self.robot.model
        q = np.concatenate([[0, 0, 0, 0, 0, 0, 1.0], self.robot.standing])
        inertia = np.diag(pin.crba(m, m.createData(), q))[6:].copy()
        self.joint_inertia = inertia
        return 2.0 * self.config.pd_damping_ratio * np.sqrt(self.config.pd_kp * inertia)

    def _index_joints(self) -> None:
        c = self.client
        nj = pb.getNumJoints(self.body, physicsClientId=c)
        self.link_names: dict[int, str] = {
            -1: pb.getBodyInfo(self.body, physicsClientId=c)[0].decode()
        }
        ids, order = [], []
        for j in range(nj):
            info = pb.getJointInfo(self.body, j, physicsClientId=c)
            self.link_names[j] = info[12].decode()
            if info[2] in (pb.JOINT_REVOLUTE, pb.JOINT_PRISMATIC):
                ids.append(j)
                order.append(self.robot.joint_index(info[1].decode()))
        self.link_index = {v: k for k, v in self.link_names.items()}
        self.joint_ids = ids  # PyBullet joint indices of the movable joints
        self.joint_order = np.array(order)  # their index in Robot joint vectors
        # PyBullet order -> robot order: q_robot[joint_order] = q_pybullet
        self._to_pb = np.argsort(self.joint_order)  # robot order -> PyBullet order (inverse)
        if sorted(order) != list(range(self.robot.n)):
            raise RuntimeError("PyBullet and Pinocchio disagree on the movable joints")
        if self.robot.mass <= 0:  # pragma: no cover
            raise RuntimeError("robot has no mass")

    def apply_force(self, force: tuple[float, float, float], link: int = -1) -> None:
        """Push the robot with ``force`` [N] (link frame, at its origin) during the next tick.

        PyBullet clears external forces after every physics step; this one is re-applied at each
        of the tick's physics steps. Call it every tick (e.g. from ``PunchEnv(disturbance=...)``)
        for a longer push.
        """
        self._pushes.append((link, list(force)))

    def _apply_pushes(self) -> None:
        for link, f in self._pushes:
            pb.applyExternalForce(
                self.body, link, f, [0.0, 0.0, 0.0], pb.LINK_FRAME, physicsClientId=self.client
            )

    def set_object_mask(self, body: int, touches_robot: bool) -> None:
        """Let the object ``body`` collide with the robot's tool links, or with nothing."""
        mask = _TOOL if touches_robot else 0
        pb.setCollisionFilterGroupMask(body, -1, _OBJECT, mask, physicsClientId=self.client)
        if touches_robot:
            self._intangible.discard(body)
        else:
            self._intangible.add(body)

    def touches_robot(self, body: int) -> bool:
        """Whether the object ``body`` can collide with the robot now (an object no
        :meth:`set_object_mask` closed can)."""
        return body not in self._intangible

    # -- episode interface ----------------------------------------------------------------------
    def save(self) -> tuple[int, float, tuple[Any, ...]]:
        """Snapshot of the physics state (PyBullet ``saveState``), the clock and what the
        objects keep of themselves (:meth:`WorldObject.save`)."""
        states = tuple(obj.save() for obj in self.objects)
        return (pb.saveState(physicsClientId=self.client), self.t, states)

    def restore(self, snapshot: tuple[int, float, tuple[Any, ...]]) -> None:
        """Return to a :meth:`save` snapshot, the objects' own state too; sets the
        process-global engine settings again (:data:`PROCESS_GLOBALS`)."""
        sid, t, states = snapshot
        set_process_globals(self.client)  # another client of the process may have changed them
        pb.restoreState(sid, physicsClientId=self.client)
        for obj, state in zip(self.objects, states, strict=True):
            obj.restore(state)
        self.t = t

    def reset(self) -> None:
        """Restore the settled standing state (robot, objects, contacts); t = 0."""
        self.restore((self._snapshot, 0.0, self._object_states))
        self.set_targets(self.robot.standing)
        self.t = 0.0

    def set_targets(self, q_target: np.ndarray, q_dot_target: np.ndarray | None = None) -> None:
        """Send joint targets (n,) rad (robot order) to the servos."""
        cfg = self.config
        c = self.client
        tgt_pb = np.asarray(q_target)[self.joint_order]
        if cfg.servo == "position":
            kw = {}
            if q_dot_target is not None:
                kw["targetVelocities"] = np.asarray(q_dot_target)[self.joint_order]
            pb.setJointMotorControlArray(
                self.body,
                self.joint_ids,
                pb.POSITION_CONTROL,
                targetPositions=tgt_pb,
                forces=self._forces,
                positionGains=[cfg.servo_position_gain] * self._n_movable,
                velocityGains=[cfg.servo_velocity_gain] * self._n_movable,
                physicsClientId=c,
                **kw,
            )
        else:
            self._targets[:] = tgt_pb
            if q_dot_target is not None:
                self._target_vel[:] = np.asarray(q_dot_target)[self.joint_order]
            if not getattr(self, "_motors_off", False):
                pb.setJointMotorControlArray(
                    self.body,
                    self.joint_ids,
                    pb.VELOCITY_CONTROL,
                    forces=[0.0] * self._n_movable,
                    physicsClientId=c,
                )
                self._motors_off = True

    def step(self) -> None:
        """Advance one control tick (``substeps`` physics steps of ``physics_dt``)."""
        c = self.client
        if self._inner == 1:
            for hook in self._physics_hooks:
                hook()
            self._apply_pushes()
            pb.stepSimulation(physicsClientId=c)
        else:
            # The PD servo at every physics step, in plain Python floats over per-joint tuples:
            # one read and one write per step, and the same IEEE operations in the same order
            # as the numpy form tau = kp (q_t + s v_t - q) + kd (v_t - v), clipped to the
            # effort limit, so the torques are identical to the last bit (without numpy's
            # per-call overhead on 21-element arrays).
            cfg = self.config
            body, ids = self.body, self.joint_ids
            kp, dt = cfg.pd_kp, cfg.physics_dt
            servo = tuple(
                zip(
                    self._targets.tolist(),
                    self._target_vel.tolist(),
                    self._kd_pb.tolist(),
                    self._effort_pb.tolist(),
                    strict=True,
                )
            )
            get_states, set_motors = pb.getJointStates, pb.setJointMotorControlArray
            torque, step = pb.TORQUE_CONTROL, pb.stepSimulation
            hooks, pushes = self._physics_hooks, self._pushes
            for k in range(self._inner):
                s = k * dt  # targets move with the commanded velocity inside the tick
                st = get_states(body, ids, physicsClientId=c)
                # the clip as two comparisons: min(max(x, -e), e) for every finite x
                tau = [
                    e
                    if (x := kp * (qt + s * vt - js[0]) + kd * (vt - js[1])) > e
                    else (-e if x < -e else x)
                    for (qt, vt, kd, e), js in zip(servo, st, strict=False)
                ]
                set_motors(body, ids, torque, forces=tau, physicsClientId=c)
                for hook in hooks:
                    hook()
                if pushes:
                    self._apply_pushes()
                step(physicsClientId=c)
        self._pushes.clear()
        self.t += self.config.control_dt

    def sense(self, contacts: bool = True) -> Sensors:
        """Read joint states, base pose and sole contacts (one PyBullet pass).

        ``contacts=False`` skips both contact queries (the episode reads the sole contacts every
        tick itself): the contact fields are then empty and False, not measured.
        """
        c, body = self.client, self.body
        st = pb.getJointStates(body, self.joint_ids, physicsClientId=c)
        n = self._n_movable
        q = np.empty(n)
        qd = np.empty(n)
        q[self.joint_order] = np.fromiter((s[0] for s in st), float, n)
        qd[self.joint_order] = np.fromiter((s[1] for s in st), float, n)
        pos, quat = self.base_link_pose()
        cps = pb.getContactPoints(body, self.floor, physicsClientId=c) if contacts else ()
        if cps:
            pts = np.array([cp[6] for cp in cps])
            fz = np.array([cp[9] for cp in cps]) * self._force_scale
            links = [cp[3] for cp in cps]
        else:
            pts = np.zeros((0, 3))
            fz = np.zeros(0)
            links = []
        return Sensors(
            t=self.t,
            q=q,
            q_dot=qd,
            base_position=pos,
            base_quaternion=quat,
            contact_points=pts,
            contact_forces=fz,
            left_contact=self._sole_links[0] in links,
            right_contact=self._sole_links[1] in links,
        )

    def base_link_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Torso link-frame pose (position (3,), quaternion xyzw (4,)); PyBullet reports the
        inertial frame."""
        c = self.client
        p_in, q_in = pb.getBasePositionAndOrientation(self.body, physicsClientId=c)
        inv_p, inv_q = pb.invertTransform(self._base_inertial_pos, self._base_inertial_quat)
        p, q = pb.multiplyTransforms(p_in, q_in, inv_p, inv_q)
        return np.array(p), np.array(q)

    def close(self) -> None:
        """Disconnect the PyBullet client."""
        if self.client is not None and pb.isConnected(self.client):
            pb.disconnect(self.client)
        self.client = None  # type: ignore[assignment]

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
