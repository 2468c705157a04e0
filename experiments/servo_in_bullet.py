"""Can the servo's PD run inside PyBullet, one Python call per 5 ms control tick?

The world's servo is ``tau = kp (q_t + s v_t - q) + kd (v_t - v)``, clipped to the effort limit,
evaluated from Python at every 0.2 ms physics step (one joint-state read, one torque write and
one ``stepSimulation`` per step, 25 per tick). This script plays the same joint-target sequence
(a smooth 0.5 Hz sway of every joint around the standing posture, from the settled world) four
ways and compares the joint states after each number of ticks with the first:

- ``python``: the world's PD at every physics step, from Python, the target held over the tick
  (``s = 0``, the form PyBullet's PD can carry);
- ``pd_control_per_step``: PyBullet's ``PD_CONTROL`` (its pdControlPlugin computes the same
  law in a pre-tick callback), set once per tick, ``stepSimulation`` once per physics step;
- ``pd_control_substeps``: the same, but one ``stepSimulation`` per tick split into 25
  physics steps inside Bullet (``numSubSteps``): one Python call per tick;
- ``held_torque_substeps``: the PD evaluated once per tick from Python and held over the tick's
  25 substeps (a torque set before ``stepSimulation`` acts in every substep of that call).

Run (about a minute)::

    python experiments/servo_in_bullet.py [--ticks 1 5 20 100] [--json OUT.json]

Measured here (PyBullet 3.2.7): ``pd_control_per_step`` equals ``python`` bit for bit, but it
still steps from Python at every physics step. With ``numSubSteps`` the forces and torques
applied to a multibody are cleared only at the end of ``stepSimulation``, so the plugin's torque
of every substep is added to those of the substeps before it: ``pd_control_substeps`` is 1.6
mrad off after one tick and runs into the 100 rad/s velocity clamp within 5 ticks. Holding
the torque over a tick is an explicit PD at 5 ms, unstable for these gains (``kd dt / I`` about
11 for the worst joint, stable below 2): ``held_torque_substeps`` diverges as fast.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp

import numpy as np
import pybullet as pb
from hoapcom.sim.ball import FloatingBall
from hoapcom.sim.config import WorldConfig
from hoapcom.sim.world import World

MODES = ("python", "pd_control_per_step", "pd_control_substeps", "held_torque_substeps")


def _targets(w: World, ticks: int) -> tuple[list[list[float]], list[list[float]]]:
    q0 = np.asarray(w.robot.standing)
    pattern = np.cos(np.arange(w.robot.n))
    f, a, dt = 0.5, 0.02, w.config.control_dt
    qs = [(q0 + a * math.sin(2 * math.pi * f * k * dt) * pattern) for k in range(ticks)]
    w_t = 2 * math.pi * f
    vs = [(a * w_t * math.cos(w_t * k * dt) * pattern) for k in range(ticks)]
    order = w.joint_order
    return [q[order].tolist() for q in qs], [v[order].tolist() for v in vs]


def play(mode: str, ticks: int) -> list[float]:
    """The joint angles (PyBullet order) after ``ticks`` ticks of ``mode``, from the settled
    world (a fresh process per mode: PD_CONTROL's plugin keeps its controllers)."""
    ball = FloatingBall()  # the punch's world, ball included
    w = World(WorldConfig(), objects=(ball,))
    c, body, ids, n = w.client, w.body, w.joint_ids, len(w.joint_ids)
    kp, kd, eff = w.config.pd_kp, w._kd_pb.tolist(), w._effort_pb.tolist()
    targets, vels = _targets(w, ticks)
    sub = w.config.substeps
    if mode.endswith("substeps"):
        pb.setTimeStep(w.config.control_dt, physicsClientId=c)
        pb.setPhysicsEngineParameter(numSubSteps=sub, physicsClientId=c)
    for tgt, vt in zip(targets, vels, strict=True):
        if mode in ("python", "held_torque_substeps"):
            for _ in range(sub if mode == "python" else 1):
                st = pb.getJointStates(body, ids, physicsClientId=c)
                tau = [
                    min(max(kp * (a - js[0]) + d * (b - js[1]), -e), e)
                    for a, b, d, e, js in zip(tgt, vt, kd, eff, st, strict=True)
                ]
                pb.setJointMotorControlArray(
                    body, ids, pb.TORQUE_CONTROL, forces=tau, physicsClientId=c
                )
                ball.on_physics_step()
                pb.stepSimulation(physicsClientId=c)
        else:
            pb.setJointMotorControlArray(
                body,
                ids,
                pb.PD_CONTROL,
                targetPositions=tgt,
                targetVelocities=vt,
                positionGains=[kp] * n,
                velocityGains=kd,
                forces=eff,
                physicsClientId=c,
            )
            for _ in range(sub if mode == "pd_control_per_step" else 1):
                ball.on_physics_step()
                pb.stepSimulation(physicsClientId=c)
    st = pb.getJointStates(body, ids, physicsClientId=c)
    w.close()
    return [s[0] for s in st] + [s[1] for s in st]


def _job(args: tuple[str, int]) -> list[float]:
    return play(*args)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--ticks", type=int, nargs="+", default=[1, 5, 20, 100])
    p.add_argument("--json", help="write the table as JSON here")
    args = p.parse_args(argv)
    ctx = mp.get_context("spawn")
    rows = []
    with ctx.Pool(1, maxtasksperchild=1) as pool:
        for ticks in args.ticks:
            got = {m: np.array(pool.map(_job, [(m, ticks)])[0]) for m in MODES}
            ref = got["python"]
            n = ref.size // 2
            for m in MODES[1:]:
                dq = float(np.abs(got[m][:n] - ref[:n]).max())
                dv = float(np.abs(got[m][n:] - ref[n:]).max())
                rows.append({"ticks": ticks, "mode": m, "max_dq_rad": dq, "max_dv_rad_s": dv})
                print(f"{ticks:4d} ticks  {m:22s} |dq| {dq:.3g} rad  |dv| {dv:.3g} rad/s")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"reference": "python", "rows": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
