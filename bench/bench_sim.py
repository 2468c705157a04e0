"""Wall time of one punch episode vs. the bare physics of the same world, in one run.

    OPENBLAS_NUM_THREADS=1 python bench/bench_sim.py [--reps 5] [--ab-rounds 6] [--out FILE]

Per repetition, over the same simulated time (one episode runs from the t = 0.5 s snapshot to
``episode_length``, i.e. 4.0 s and 4000 control ticks with the defaults):

- **episode**: ``run_episode(env, HoldPolicy())`` (restore, controller, servos, physics,
  contacts, monitoring, reward);
- **bare physics, pd_torque**: the same ``World`` (same robot, contacts, ball, 0.2 ms step)
  reset to the standing state, ``World.step()`` once per tick, the servos holding the standing
  posture, no controller. With ``servo="pd_torque"`` (the default) ``World.step`` includes our
  PD torques evaluated in Python at every physics step;
- **bare physics, position**: a second world with ``servo="position"`` (PyBullet's
  ``POSITION_CONTROL`` motors, one ``stepSimulation`` of 5 Bullet substeps per tick);
- **controller alone**: ``BalanceController.tick`` replayed from the episode's start state over
  the same ticks with the inputs recorded in an episode (commanded velocity, fist reference,
  measured ZMP): exactly the episode's controller work, without the world.

Medians over ``--reps``; then one instrumented episode splits its wall time into physics
(``World.step``), controller tick, monitoring (``PunchEnv._monitor``) and the rest (per-tick
contact query and ZMP, reward, Python loop). Real-time factor = simulated s / wall s.

Then, in the same run:

- **collision shapes, before/after** (``--ab-rounds``): the hold episode's CPU time
  (``time.process_time``) on a world with every collision shape of the URDF loaded (the links
  that cannot touch anything in a group nothing collides with: what ``World`` did before) and on
  today's ``World`` (collision shapes on the soles and the striker links only), and on
  today's ``World`` with ``merge_fixed_links`` (the fixed-joint links merged into their
  parents), in alternating order from round to round; medians, their ratios, whether the first
  two give the same momentum and trajectory bit for bit, and the merged world's change of the
  hold momentum. Each round also times a **yardstick**: a fixed bare-PyBullet
  scene (``r2d2.urdf`` of ``pybullet_data`` on a plane, 5000 steps of 0.2 ms after 1000 of
  settling) that no change of this project touches; the episode times are also given in
  yardsticks, which takes out most of what the machine's load does to the absolute times;
- **cost split of a physics step**: ``World.step`` (``pd_torque``) over the same ticks from
  the standing state (``--split-ticks``), once as it is and once with
  ``pybullet.stepSimulation`` timed alone (wrapped); the Python part (the PD from the joint
  states, torques out, ball holder) is the difference. For the three worlds, alternating, as many
  rounds as ``--ab-rounds``; medians.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pybullet as pb
import pybullet_data

sys.path.insert(0, str(Path(__file__).resolve().parent))
import hoapcom.sim.episode as episode_module  # noqa: E402
from common import machine, table, write_json  # noqa: E402
from hoapcom.sim.config import TaskConfig, WorldConfig  # noqa: E402
from hoapcom.sim.episode import PunchEnv, run_episode  # noqa: E402
from hoapcom.sim.policies import HoldPolicy  # noqa: E402
from hoapcom.sim.world import World  # noqa: E402

_NO_PAIR_GROUP = 16  # the group the links that cannot touch had before: nothing collides with it


class AllShapesWorld(World):
    """The world as it was before the collision pruning: every ``<collision>`` of the URDF
    loaded, the links that cannot touch anything in a group with mask 0 (filtered in the
    broadphase, but their bounding boxes still updated at every step)."""

    def _load_robot(self, position: list[float]) -> int:
        c = self.client
        self.frames = {f.name: (f.name, np.eye(4)) for f in self.robot.model.frames}  # unmerged
        body = pb.loadURDF(
            str(self.robot.urdf_path),
            position,
            [0, 0, 0, 1],
            flags=pb.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=c,
        )
        for link in range(-1, pb.getNumJoints(body, physicsClientId=c)):
            if link == -1:
                name = pb.getBodyInfo(body, physicsClientId=c)[0].decode()
            else:
                name = pb.getJointInfo(body, link, physicsClientId=c)[12].decode()
            if name not in self.contact_links:
                pb.setCollisionFilterGroupMask(body, link, _NO_PAIR_GROUP, 0, physicsClientId=c)
        return body


def _env_with(world_class: type[World]) -> PunchEnv:
    """A default PunchEnv whose world is a ``world_class``."""
    saved = episode_module.World
    episode_module.World = world_class  # type: ignore[misc]
    try:
        return PunchEnv()
    finally:
        episode_module.World = saved  # type: ignore[misc]


def _yardstick(steps: int = 5000, settle: int = 1000) -> float:
    """CPU seconds of ``steps`` 0.2 ms steps of a fixed bare-PyBullet scene (r2d2 on a plane,
    PyBullet's defaults otherwise), in a fresh client."""
    c = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setTimeStep(0.0002, physicsClientId=c)
        plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
        pb.createMultiBody(0, plane, physicsClientId=c)
        urdf = str(Path(pybullet_data.getDataPath()) / "r2d2.urdf")
        pb.loadURDF(urdf, [0, 0, 0.5], physicsClientId=c)
        for _ in range(settle):
            pb.stepSimulation(physicsClientId=c)
        step = pb.stepSimulation
        t0 = time.process_time()
        for _ in range(steps):
            step(physicsClientId=c)
        return time.process_time() - t0
    finally:
        pb.disconnect(c)


def _hold_cpu(env: PunchEnv) -> tuple[float, float, tuple]:
    """CPU and wall seconds of one hold episode, and (momentum, trajectory) to compare."""
    c0, w0 = time.process_time(), time.perf_counter()
    tr, out = run_episode(env, HoldPolicy())
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    return cpu, wall, (out.momentum, [(t.t, t.com_x, t.action, t.reward) for t in tr])


def _clock_pair_s() -> float:
    """What one ``process_time() ... process_time()`` pair adds to a measured interval [s]."""
    clock, n = time.process_time, 20000
    t0 = clock()
    for _ in range(n):
        clock()
    return (clock() - t0) / n


def _step_pass(world: World, n_ticks: int, wrapped: bool) -> float:
    """CPU seconds of ``n_ticks`` ``World.step`` from the standing state; with ``wrapped``,
    only the time spent inside ``pybullet.stepSimulation`` (timed by a wrapper)."""
    world.reset()
    if not wrapped:
        t0 = time.process_time()
        for _ in range(n_ticks):
            world.step()
        return time.process_time() - t0
    acc = [0.0]
    original, clock = pb.stepSimulation, time.process_time

    def timed_step(physicsClientId: int = 0) -> None:
        t = clock()
        original(physicsClientId=physicsClientId)
        acc[0] += clock() - t

    pb.stepSimulation = timed_step
    try:
        for _ in range(n_ticks):
            world.step()
    finally:
        pb.stepSimulation = original
    return acc[0]


def _step_split(worlds: dict[str, World], n_ticks: int, rounds: int) -> dict[str, dict]:
    """Per physics step [us], for each world: ``World.step`` in all, ``stepSimulation`` alone,
    the Python part (their difference), medians over ``rounds`` alternating rounds.

    Each round plays the same ticks from the standing state (the same trajectory) twice per
    world: as it is, and with ``pybullet.stepSimulation`` wrapped by a timer (the wrapper's own
    call falls outside what it measures; one clock pair per step is subtracted)."""
    pair = _clock_pair_s()
    n_steps = n_ticks * next(iter(worlds.values())).config.substeps
    total: dict[str, list[float]] = {k: [] for k in worlds}
    bullet: dict[str, list[float]] = {k: [] for k in worlds}
    names = list(worlds)
    for r in range(rounds):
        for k in names if r % 2 == 0 else names[::-1]:
            total[k].append(_step_pass(worlds[k], n_ticks, False) / n_steps * 1e6)
            bullet[k].append((_step_pass(worlds[k], n_ticks, True) / n_steps - pair) * 1e6)
    out = {}
    for k in names:
        t, b = float(np.median(total[k])), float(np.median(bullet[k]))
        out[k] = {
            "per_step_us": t,
            "step_simulation_us": b,
            "python_us": t - b,
            "python_share": (t - b) / t,
            "per_step_us_rounds": total[k],
            "step_simulation_us_rounds": bullet[k],
        }
    out["n_steps_per_pass"] = n_steps  # type: ignore[assignment]
    out["rounds"] = rounds  # type: ignore[assignment]
    out["timer_pair_us"] = pair * 1e6  # type: ignore[assignment]
    return out


def run_collision_ab(rounds: int, split_ticks: int) -> dict:
    """The hold episode before (all collision shapes), after (soles and strikers only) and
    merged (also ``merge_fixed_links``), in alternating order, with the yardstick in every
    round; and the step split of the three worlds."""
    envs = {
        "before": _env_with(AllShapesWorld),
        "after": PunchEnv(),
        "merged": PunchEnv(world=WorldConfig(merge_fixed_links=True)),
    }
    played = {k: _hold_cpu(e)[2] for k, e in envs.items()}  # warm-up and the replay check
    identical = played["before"] == played["after"]
    cpu: dict[str, list[float]] = {k: [] for k in (*envs, "yardstick")}
    wall: dict[str, list[float]] = {k: [] for k in envs}
    _yardstick()  # warm-up
    for r in range(rounds):
        order = list(envs) if r % 2 == 0 else list(envs)[::-1]
        cpu["yardstick"].append(_yardstick())
        for k in order:
            c, w, res = _hold_cpu(envs[k])
            if res != played[k]:
                raise RuntimeError(f"the {k} hold episode did not replay bit for bit")
            cpu[k].append(c)
            wall[k].append(w)
    split = _step_split({k: e.world for k, e in envs.items()}, split_ticks, rounds)
    for e in envs.values():
        e.close()
    med = {k: float(np.median(v)) for k, v in cpu.items()}
    # per round: the episode in yardsticks of the same round
    in_yard = {k: [a / y for a, y in zip(cpu[k], cpu["yardstick"], strict=True)] for k in wall}
    return {
        "rounds": rounds,
        "bit_identical": identical,
        "hold_momentum": played["after"][0],
        "cpu_s": {k: [float(x) for x in v] for k, v in cpu.items()},
        "wall_s": {k: [float(x) for x in v] for k, v in wall.items()},
        "cpu_median_s": med,
        "wall_median_s": {k: float(np.median(v)) for k, v in wall.items()},
        "after_over_before_cpu": med["after"] / med["before"],
        "in_yardsticks_median": {k: float(np.median(v)) for k, v in in_yard.items()},
        "after_over_before_in_yardsticks": float(np.median(in_yard["after"]))
        / float(np.median(in_yard["before"])),
        "after_over_before_per_round": [
            a / b for a, b in zip(cpu["after"], cpu["before"], strict=True)
        ],
        "yardstick": "r2d2.urdf (pybullet_data) on a plane, 5000 steps of 0.2 ms, CPU s",
        "step_split_us": split,
        "step_split_ticks": split_ticks,
        "step_simulation_after_over_before": split["after"]["step_simulation_us"]
        / split["before"]["step_simulation_us"],
        "merged_over_before_cpu": med["merged"] / med["before"],
        "merged_over_before_in_yardsticks": float(np.median(in_yard["merged"]))
        / float(np.median(in_yard["before"])),
        "merged_over_after_cpu": med["merged"] / med["after"],
        "merged_hold_momentum": played["merged"][0],
        "merged_momentum_relative_change": played["merged"][0] / played["after"][0] - 1.0,
        "step_simulation_merged_over_after": split["merged"]["step_simulation_us"]
        / split["after"]["step_simulation_us"],
    }


def _bare(world: World, n_ticks: int) -> float:
    """Wall seconds of ``n_ticks`` control ticks of the world alone, from the standing state."""
    world.reset()
    step = world.step
    t0 = time.perf_counter()
    for _ in range(n_ticks):
        step()
    return time.perf_counter() - t0


def _record_controller_inputs(env: PunchEnv) -> tuple[dict, list[tuple], np.ndarray]:
    """Play one hold episode; return the controller's start state, every tick's arguments and
    the final joint targets."""
    env.reset()
    start = env.controller.get_state()
    calls: list[tuple] = []
    tick = env.controller.tick

    def recording(v_ref_x, fist_x, fist_x_dot, p_meas=None):  # type: ignore[no-untyped-def]
        calls.append((v_ref_x, fist_x, fist_x_dot, None if p_meas is None else p_meas.copy()))
        return tick(v_ref_x, fist_x, fist_x_dot, p_meas)

    env.controller.tick = recording  # type: ignore[method-assign]
    try:
        run_episode(env, HoldPolicy())
    finally:
        del env.controller.tick
    return start, calls, env.controller.q_target


def _controller_alone(env: PunchEnv, start_state: dict, calls: list[tuple]) -> float:
    """Wall seconds of the episode's controller ticks replayed alone with the recorded inputs
    (commanded velocity, fist reference, measured ZMP): the same work the episode did."""
    ctl = env.controller
    ctl.set_state(start_state)
    tick = ctl.tick
    w0 = time.perf_counter()
    for args in calls:
        tick(*args)
    return time.perf_counter() - w0


def _timed(fn: Callable, acc: list[float]) -> Callable:
    clock = time.perf_counter

    def wrapper(*a, **k):  # type: ignore[no-untyped-def]
        t0 = clock()
        r = fn(*a, **k)
        acc[0] += clock() - t0
        return r

    return wrapper


def _split(env: PunchEnv) -> dict[str, float]:
    """One episode with timers on World.step, BalanceController.tick and PunchEnv._monitor."""
    acc = {k: [0.0] for k in ("physics", "controller", "monitor")}
    env.world.step = _timed(env.world.step, acc["physics"])  # type: ignore[method-assign]
    env.controller.tick = _timed(env.controller.tick, acc["controller"])  # type: ignore[method-assign]
    has_monitor = hasattr(env, "_monitor")
    if has_monitor:
        env._monitor = _timed(env._monitor, acc["monitor"])  # type: ignore[method-assign]
    try:
        t0 = time.perf_counter()
        run_episode(env, HoldPolicy())
        total = time.perf_counter() - t0
    finally:
        del env.world.step, env.controller.tick
        if has_monitor:
            del env._monitor
    out = {k: v[0] for k, v in acc.items()}
    out["rest"] = total - sum(out.values())
    out["total"] = total
    return out


def run(reps: int, position_episode: bool) -> dict:
    cfg, task = WorldConfig(), TaskConfig()
    w0 = time.perf_counter()
    env = PunchEnv(task, world=cfg)
    build_s = time.perf_counter() - w0
    w0 = time.perf_counter()
    env.reset()  # first reset: simulates the 0.5 s hold once and snapshots it
    first_reset_s = time.perf_counter() - w0
    start_state, calls, q_end = _record_controller_inputs(env)  # also the warm-up
    _controller_alone(env, start_state, calls)
    replay_exact = bool(np.array_equal(env.controller.q_target, q_end))
    out = env.outcome
    n_ticks = len(calls)
    sim_s = n_ticks * cfg.control_dt
    if out.fell or out.jumped:
        raise RuntimeError(f"the hold episode did not stand: {out.to_dict()}")
    world_pos = World(WorldConfig(servo="position"))
    env_pos = PunchEnv(task, world=WorldConfig(servo="position")) if position_episode else None
    if env_pos is not None:
        _, out_pos = run_episode(env_pos, HoldPolicy())  # warm-up
    times: dict[str, list[float]] = {
        "episode": [],
        "bare_pd_torque": [],
        "bare_position": [],
        "controller_alone": [],
    }
    if env_pos is not None:
        times["episode_position"] = []
    for _ in range(reps):
        w0 = time.perf_counter()
        _, o = run_episode(env, HoldPolicy())
        times["episode"].append(time.perf_counter() - w0)
        times["bare_pd_torque"].append(_bare(env.world, n_ticks))
        times["controller_alone"].append(_controller_alone(env, start_state, calls))
        times["bare_position"].append(_bare(world_pos, n_ticks))
        if env_pos is not None:
            w0 = time.perf_counter()
            run_episode(env_pos, HoldPolicy())
            times["episode_position"].append(time.perf_counter() - w0)
    split = _split(env)
    world_pos.close()
    med = {k: float(np.median(v)) for k, v in times.items()}
    bare = med["bare_pd_torque"]
    labels = {
        "episode": "episode (hold), pd_torque servos",
        "episode_position": "episode (hold), position servos",
        "bare_pd_torque": "bare physics, pd_torque servos",
        "bare_position": "bare physics, position servos",
        "controller_alone": "controller tick alone",
    }
    rows = []
    for k, v in times.items():
        rows.append(
            {
                "case": labels[k],
                "key": k,
                "sim_s": sim_s,
                "wall_median_s": med[k],
                "wall_min_s": float(np.min(v)),
                "per_tick_us": med[k] / n_ticks * 1e6,
                "real_time_factor": sim_s / med[k],
                "vs_bare_pd_torque": med[k] / bare,
                "walls_s": [float(x) for x in v],
            }
        )
    return {
        "benchmark": "punch episode vs. bare physics of the same world (bench/bench_sim.py)",
        "machine": machine(),
        "config": {
            "physics_dt": cfg.physics_dt,
            "control_dt": cfg.control_dt,
            "episode_length": task.episode_length,
            "policy_start": task.policy_start,
            "solver_iterations": cfg.solver_iterations,
            "redundancy": type(env.controller.solver).__name__,
        },
        "reps": reps,
        "n_ticks": n_ticks,
        "sim_seconds": sim_s,
        "world_build_s": build_s,
        "first_reset_s": first_reset_s,
        "episode_momentum": out.momentum,
        "episode_position_momentum": out_pos.momentum if env_pos is not None else None,
        "episode_position_fell": (out_pos.fell or out_pos.jumped) if env_pos is not None else None,
        "controller_replay_bit_identical": replay_exact,
        "rows": rows,
        "episode_over_bare": med["episode"] / bare,
        "real_time_factor_episode": sim_s / med["episode"],
        "split_one_episode_s": split,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "sim.json")
    ap.add_argument(
        "--no-position-episode",
        action="store_true",
        help="skip the full episode with position servos",
    )
    ap.add_argument(
        "--ab-rounds", type=int, default=6, help="before/after collision rounds (alternating)"
    )
    ap.add_argument(
        "--split-ticks", type=int, default=200, help="control ticks of each step-split pass"
    )
    a = ap.parse_args(argv)
    res = run(a.reps, not a.no_position_episode)
    res["collision_shapes"] = run_collision_ab(a.ab_rounds, a.split_ticks)
    write_json(a.out, res)
    cols = [
        ("case", "case", ""),
        ("sim s", "sim_s", ".2f"),
        ("wall median s", "wall_median_s", ".3f"),
        ("wall min s", "wall_min_s", ".3f"),
        ("us / control tick", "per_tick_us", ".0f"),
        ("real-time factor", "real_time_factor", ".2f"),
        ("x bare pd_torque", "vs_bare_pd_torque", ".2f"),
    ]
    print(table(res["rows"], cols))
    sp = res["split_one_episode_s"]
    print(
        "\nsplit of one episode: "
        + ", ".join(
            f"{k} {sp[k]:.3f} s ({100 * sp[k] / sp['total']:.0f} %)"
            for k in ("physics", "controller", "monitor", "rest")
        )
        + f"; total {sp['total']:.3f} s"
    )
    print(
        f"episode / bare physics = {res['episode_over_bare']:.2f}x; "
        f"real-time factor {res['real_time_factor_episode']:.2f}; "
        f"world build {res['world_build_s']:.2f} s, first reset (0.5 s hold, once) "
        f"{res['first_reset_s']:.2f} s; {res['reps']} reps, {res['n_ticks']} ticks"
    )
    ab = res["collision_shapes"]
    med = ab["cpu_median_s"]
    print(
        f"\nhold episode CPU, {ab['rounds']} alternating rounds: all collision shapes "
        f"{med['before']:.3f} s, soles and strikers only {med['after']:.3f} s: "
        f"{ab['after_over_before_cpu']:.3f}x ({ab['after_over_before_in_yardsticks']:.3f}x in "
        f"yardsticks of {med['yardstick']:.3f} s); bit-identical: {ab['bit_identical']}"
    )
    print(
        f"fixed links merged too: {med['merged']:.3f} s, {ab['merged_over_before_cpu']:.3f}x of "
        f"all shapes ({ab['merged_over_before_in_yardsticks']:.3f}x in yardsticks), "
        f"{ab['merged_over_after_cpu']:.3f}x of soles and strikers only; hold momentum "
        f"{ab['merged_hold_momentum']:.10f} kg m/s "
        f"({ab['merged_momentum_relative_change']:+.1e} relative)"
    )
    for k in ("before", "after", "merged"):
        sp = ab["step_split_us"][k]
        print(
            f"step split ({k}): {sp['per_step_us']:.1f} us per physics step = stepSimulation "
            f"{sp['step_simulation_us']:.1f} us + Python {sp['python_us']:.1f} us "
            f"({100 * sp['python_share']:.0f} %)"
        )
    print(f"written: {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
