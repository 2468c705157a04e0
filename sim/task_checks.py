"""A task's checks when its env is built: its arm references stay within the arms' reach, and
its objects that can touch the robot at t = 0 do not overlap it
(:class:`hoapcom.sim.episode.PunchEnv` calls :func:`check_task`).

The reach of an arm is measured on the robot's model: from the first joint of the frame's
chain below the floating base (the shoulder) through every joint to the frame, the sum of
the segments, the longest the chain can stretch. A reference may aim past it (the punch's
peaks 2.5 cm beyond the outstretched fist, at 1.1 times the reach from the shoulder, so that
the arm strikes fully extended); one farther than :data:`REACH_SLACK` times the reach is a
mistake of units or frames, not a strike, and the env refuses it with the frame, the time and
the distances.

An object that cannot touch the robot at t = 0 may overlap it: the ball is intangible until
the fist is clear of it (:meth:`hoapcom.sim.ball.FloatingBall.hold_or_release`), and at a gap
of 0 (within the ``[uncertainty]`` range) the forearm's box reaches 0.4 mm into it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pybullet as pb
from hoapcom.sim.errors import SimConfigError

if TYPE_CHECKING:
    from hoapcom.sim.task import Task
    from hoapcom.sim.world import World

    from hoapcom.control.balance import BalanceController

__all__ = ["REACH_SLACK", "arm_reach", "check_task"]

#: a reference farther from its arm's root than this times the arm's reach is refused
REACH_SLACK = 1.2


def arm_reach(controller: BalanceController, frame: str) -> tuple[int, float]:
    """The frame's arm on the model: its root joint (the first below the floating base) and
    the reach [m], the sum of the segments from that joint to the frame."""
    model = controller.kin.model
    f = model.frames[model.getFrameId(frame)]
    reach = float(np.linalg.norm(f.placement.translation))
    base = 1 if model.njoints > 1 and model.joints[1].nq == 7 else 0  # a free flyer's joint
    j = f.parentJoint
    while model.parents[j] > base:
        reach += float(np.linalg.norm(model.jointPlacements[j].translation))
        j = model.parents[j]
    return j, reach


def _check_reach(task: Task, controller: BalanceController, dt: float) -> None:
    frames = controller.arms
    holds = controller.arm_holds
    rotation = controller.torso_rotation
    arms = [arm_reach(controller, f) for f in frames]
    roots = [rotation.T @ controller.kin.data.oMi[j].translation for j, _ in arms]
    end = task.config.episode_length
    for t in np.arange(0.0, end + 0.5 * dt, dt):
        targets = task.arm_targets(float(t), holds)
        if len(targets) != len(frames):
            raise SimConfigError(
                f"{type(task).__name__}.arm_targets gives {len(targets)} targets for its "
                f"{len(frames)} arm frames {list(frames)}: give one (position, velocity) each",
                field="arm_targets",
                value=len(targets),
            )
        for frame, (position, velocity), root, (_, reach) in zip(
            frames, targets, roots, arms, strict=True
        ):
            p, v = np.asarray(position, dtype=float), np.asarray(velocity, dtype=float)
            if (
                p.shape != (3,)
                or v.shape != (3,)
                or not (np.isfinite(p).all() and np.isfinite(v).all())
            ):
                raise SimConfigError(
                    f"{type(task).__name__}: the target of {frame!r} at t = {t:.3f} s is "
                    f"position {p.tolist()}, velocity {v.tolist()}: give each as 3 finite "
                    "numbers (m, m/s, torso frame)",
                    field="arm_targets",
                    value=p.tolist(),
                )
            d = float(np.linalg.norm(p - root))
            if not d <= REACH_SLACK * reach:
                raise SimConfigError(
                    f"{type(task).__name__}: the target of {frame!r} at t = {t:.3f} s is "
                    f"{d:.3f} m from its arm's root, out of reach: allowed is up to "
                    f"{REACH_SLACK} x the arm's reach of {reach:.3f} m (targets are in the "
                    "torso frame, in m)",
                    field="arm_targets",
                    value=d,
                )


def _check_objects(task: Task, world: World) -> None:
    c = world.client
    for i in range(pb.getNumBodies(physicsClientId=c)):
        body = pb.getBodyUniqueId(i, physicsClientId=c)
        if body in (world.body, world.floor) or not world.touches_robot(body):
            continue  # an object that cannot touch the robot yet (the ball) may overlap it
        for cp in pb.getClosestPoints(body, world.body, 0.0, physicsClientId=c):
            if cp[8] < 0.0:
                link = (
                    pb.getBodyInfo(world.body, physicsClientId=c)[0].decode()  # the base
                    if cp[4] < 0
                    else pb.getJointInfo(world.body, cp[4], physicsClientId=c)[12].decode()
                )
                raise SimConfigError(
                    f"{type(task).__name__}: its object (body {body}) overlaps the robot's "
                    f"link {link!r} by {-cp[8] * 1000:.1f} mm at t = 0: place it clear of the "
                    "robot's standing pose",
                    field="world_objects",
                    value=body,
                )


def check_task(task: Task, controller: BalanceController, world: World, dt: float) -> None:
    """SimConfigError if an arm reference of the task, at any control tick of the episode,
    leaves its arm's reach (module docstring), or if one of its objects that can touch the
    robot overlaps it at t = 0. ``controller`` has been reset at the standing start."""
    _check_objects(task, world)
    _check_reach(task, controller, dt)
