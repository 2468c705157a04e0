"""The balance controller standing in PyBullet while the torso is pushed.

The HOAP-2 stands with the paper's controller (inverted-pendulum PID on the ZMP, ZMP
compensation, CoM redundancy resolution with both feet fixed); at ``--push-at`` a horizontal
force ``--force`` [N] acts on the torso for ``--push-time`` [s]. Prints the measured ZMP and CoM
(its mean over each 0.1 s) and the CoM every 0.1 s, both relative to the support-polygon
centre, and whether the robot stays up (the episode's fall rule: the CoM 3 cm outside the
support polygon or 8 cm below its start)::

    pip install -e ".[sim]"
    python examples/balance_push.py --force 8 --push-time 0.1 --duration 2.0
"""

from __future__ import annotations

import argparse

import numpy as np
from hoapcom.sim.config import TaskConfig
from hoapcom.sim.world import World

from hoapcom.control.balance import BalanceController
from hoapcom.geometry import measured_zmp, support_polygon_margin


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--force", type=float, default=8.0, help="push along +x [N]")
    p.add_argument("--push-at", type=float, default=0.3, help="start of the push [s]")
    p.add_argument("--push-time", type=float, default=0.1, help="length of the push [s]")
    p.add_argument("--duration", type=float, default=2.0, help="simulated time [s]")
    args = p.parse_args(argv)
    task = TaskConfig()
    with World() as world:
        robot, dt = world.robot, world.config.control_dt
        ctl = BalanceController(robot, dt)
        s = world.sense()
        kin = world.kin.update(s.q, s.base_position, s.base_quaternion)
        lf = robot.feet[0]
        ctl.reset(robot.standing, kin.position(lf), kin.rotation(lf))
        polygon, com0 = kin.support_polygon(), kin.com.copy()
        centre = 0.5 * (polygon.min(axis=0) + polygon.max(axis=0))  # (2,) m, world
        zmp, fell, worst, window = None, False, np.inf, []
        push = f"{args.force} N for {args.push_time} s at t = {args.push_at} s"
        print(f"push: {push}, on the torso of a {robot.mass:.2f} kg robot")
        print("  t [s]   ZMP x, y [mm]   CoM x, y [mm]   CoM margin [mm]")
        guard = ctl.arm_holds[0].copy()  # the fist in its guard position (torso frame)
        guard[0] = task.punch_offset
        fist = [(guard, np.zeros(3))]
        for k in range(int(round(args.duration / dt))):
            t = k * dt
            # hold the CoM (policy None) and the fist
            step = ctl.tick(None, fist, zmp)
            world.set_targets(step.q_target, step.q_dot)
            if args.push_at <= t < args.push_at + args.push_time:
                world.apply_force((args.force, 0.0, 0.0), link=-1)  # torso, this tick
            world.step()
            s = world.sense()
            zmp = measured_zmp(s.contact_points, s.contact_forces)
            if zmp is not None:
                window.append(zmp - centre)
            com = world.kin.update(s.q, s.base_position, s.base_quaternion).com
            margin = support_polygon_margin(com[:2], polygon)
            worst = min(worst, margin)
            if margin < -task.fall_margin or com[2] < com0[2] - task.fall_height_drop:
                fell = True
                print(f"{t + dt:7.2f}   fell: CoM {1000 * -margin:.1f} mm outside the polygon")
                break
            if (k + 1) % int(round(0.1 / dt)) == 0:
                z = 1000 * np.mean(window, axis=0) if window else (np.nan, np.nan)
                c = 1000 * (com[:2] - centre)
                row = f"{z[0]:7.1f} {z[1]:6.1f}   {c[0]:7.1f} {c[1]:6.1f}   {1000 * margin:8.1f}"
                print(f"{t + dt:7.2f}  {row}")
                window.clear()
    print(f"min CoM margin to the support-polygon edge: {1000 * worst:.1f} mm")
    print("result: fell" if fell else "result: stayed up")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
