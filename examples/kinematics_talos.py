"""Another humanoid through hoapcom's kinematics and redundancy solver: PAL's Talos.

Shows how to wire your own robot: ``Robot.from_urdf`` with its sole and hand frame names, a sole
rectangle and a right-arm joint group; then one QP step of the paper's level-1 task
(``ComFeetTask``: the CoM relative to both soles, soles kept flat) that moves the CoM forward
with both feet fixed, the hand held in the null space. Talos's URDF and its half-sitting
posture come from ``example-robot-data`` (installed offline with the package)::

    pip install -e ".[examples]"
    python examples/kinematics_talos.py --velocity 0.05 --dt 0.1
"""

from __future__ import annotations

import argparse
from pathlib import Path

import example_robot_data as erd
import numpy as np

from hoapcom.control.redundancy import RedundancyConfig, RedundancySolver, velocity_bounds
from hoapcom.control.tasks import ComFeetTask, FramePositionTask
from hoapcom.kinematics import Kinematics
from hoapcom.robot import Robot, SoleRect


def load_talos() -> Robot:
    """Talos with its frames, its right arm as a joint group and the SRDF's half-sitting."""
    wrapper = erd.load("talos")  # Pinocchio RobotWrapper; q0 = half-sitting, free-flyer first
    names = wrapper.model.names[2:]  # joint order below the free-flyer, as Robot.from_urdf's
    return Robot.from_urdf(
        Path(wrapper.urdf),
        feet=("left_sole_link", "right_sole_link"),  # (left, right) sole frames
        hand="gripper_right_base_link",  # the hand frame (the soft task)
        sole_rects=SoleRect.centred(0.20, 0.10),  # sole plate [m] in the sole frames
        groups={"right_arm": [f"arm_right_{i}_joint" for i in range(1, 8)]},
        standing=dict(zip(names, wrapper.q0[7:], strict=True)),
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--velocity", type=float, default=0.05, help="CoM x velocity [m/s]")
    p.add_argument("--dt", type=float, default=0.1, help="length of the step [s]")
    args = p.parse_args(argv)
    robot = load_talos()
    print(robot)
    kin = Kinematics(robot).update(robot.standing)  # root at the origin: torso-frame results
    lf, rf = robot.feet
    feet = [kin.position(f) for f in robot.feet]
    com0 = kin.com - feet[0]  # CoM relative to the left sole: the world, feet fixed
    com_task = ComFeetTask(robot.feet, com_gain=20.0, rotation_gain=20.0)
    com_task.set_references(
        com_velocity=np.array([args.velocity, 0.0]),
        com_target=kin.com,  # no position error: the velocity alone moves it
        origin=np.zeros(3),
        feet_world=feet,
        torso_rotation=np.eye(3),
        foot_rotations_torso=[kin.rotation(f) for f in robot.feet],
    )
    hand_task = FramePositionTask(robot.hand, gain=20.0)  # hold the hand in the torso frame
    hand_task.set_target(kin.position(robot.hand), np.zeros(3), np.eye(3))
    solver = RedundancySolver(RedundancyConfig.paper(robot))  # the paper's weights, QP (daqp)
    lb, ub = velocity_bounds(robot.standing, robot.q_min, robot.q_max, args.dt, robot.v_max)
    q_dot = solver.solve_tasks(kin, [com_task], [hand_task], lb=lb, ub=ub)
    print(solver.dump_status())
    kin.update(robot.standing + args.dt * q_dot)
    com1 = kin.com - kin.position(lf)
    sole_gap = np.linalg.norm((kin.position(rf) - kin.position(lf)) - (feet[1] - feet[0]))
    print(f"CoM before [m, left-sole frame]: {np.round(com0, 4)}")
    print(f"CoM after  [m, left-sole frame]: {np.round(com1, 4)}")
    moved, asked = 1000 * (com1[0] - com0[0]), 1000 * args.velocity * args.dt
    print(f"CoM moved {moved:.2f} mm forward (commanded {asked:.2f} mm)")
    print(f"feet moved {1000 * sole_gap:.3f} mm relative to each other")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
