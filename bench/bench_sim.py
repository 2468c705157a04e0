"""Wall time of one punch episode vs. the bare physics of the same world, in one run.

    OPENBLAS_NUM_THREADS=1 python bench/bench_sim.py [--reps 5] [--out bench/results/sim.json]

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
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine, table, write_json  # noqa: E402
from hoapcom.sim.config import SimConfig  # noqa: E402
from hoapcom.sim.episode import PunchEnv, run_episode  # noqa: E402
from hoapcom.sim.policies import HoldPolicy  # noqa: E402
from hoapcom.sim.world import World  # noqa: E402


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
    cfg = SimConfig()
    w0 = time.perf_counter()
    env = PunchEnv(cfg)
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
    world_pos = World(SimConfig(servo="position"))
    env_pos = PunchEnv(SimConfig(servo="position")) if position_episode else None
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
            "episode_length": cfg.episode_length,
            "policy_start": cfg.policy_start,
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
    a = ap.parse_args(argv)
    res = run(a.reps, not a.no_position_episode)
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
    print(f"written: {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
