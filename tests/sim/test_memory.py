"""A long-lived PunchEnv does not grow: no PyBullet object piles up across episodes, and the
process's native memory stays flat over short episodes.

The leak this guards against was in the balance controller, not in the world: the torso
quaternion made by ``pinocchio.Quaternion`` from a row-major (C-order) rotation matrix at every
control tick, for which eigenpy makes a column-major copy of the matrix and never frees it (80
bytes per tick, ~64 kB per full-length episode, ~200 MB per 3000-episode seed). Python-level
allocations were flat, so only the resident set size (RSS) shows it. RSS is measured after
``malloc_trim`` (freed memory handed back first, so growth shows at once); each bound is a
quarter to a third of what the leak gave and ten times what the fixed code gives or more
(bench/bench_soak.py measures the growth per episode over a long run).
"""

from __future__ import annotations

import ctypes
import gc
import os
import subprocess
import sys

import pybullet as pb
import pytest
from hoapcom.sim.config import TaskConfig
from hoapcom.sim.episode import PunchEnv, run_episode
from hoapcom.sim.policies import HoldPolicy

from ..conftest import REPO

# 220 control ticks from the 0.5 s start snapshot; the ball is still struck
SHORT = TaskConfig(punch_start=1.0, episode_length=1.6, reward_time_offset=0.5)


def _rss_kb() -> float:
    try:
        import psutil
    except ImportError:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1024.0
    return psutil.Process().memory_info().rss / 1024.0


def _trimmed_rss_kb() -> float:
    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):  # not glibc: growth shows later, the bounds still hold
        pass
    return _rss_kb()


pytestmark = pytest.mark.skipif(
    not os.path.exists("/proc/self/statm"), reason="RSS read from /proc (Linux)"
)


@pytest.fixture(scope="module")
def env():
    e = PunchEnv(SHORT)
    for _ in range(2):  # the start snapshot, then one episode as every later one
        run_episode(e, HoldPolicy())
    yield e
    e.close()


def _next_state_id(client: int) -> int:
    """The id PyBullet gives the next saved state (removed again): it grows if states leak."""
    sid = pb.saveState(physicsClientId=client)
    pb.removeState(sid, physicsClientId=client)
    return sid


def test_episodes_leave_no_saved_state_body_or_constraint_behind(env) -> None:
    c = env.world.client

    def counts() -> tuple[int, int, int]:
        return (
            _next_state_id(c),
            pb.getNumBodies(physicsClientId=c),
            pb.getNumConstraints(physicsClientId=c),
        )

    before = counts()
    for _ in range(3):
        run_episode(env, HoldPolicy())
    assert counts() == before
    assert before[1:] == (3, 0)  # floor, robot, ball; no constraint


def _growth_kb(what: str) -> float:
    """RSS growth [kB] of one measurement, made in this process (see the two tests below)."""
    e = PunchEnv(SHORT)
    try:
        for _ in range(2):  # the start snapshot, then one episode as every later one
            run_episode(e, HoldPolicy())
        if what == "restore":
            ctl = e.controller
            state = ctl.get_state()
            for _ in range(500):
                ctl.set_state(state)
            r0 = _trimmed_rss_kb()
            for _ in range(20_000):
                ctl.set_state(state)
        else:
            r0 = _trimmed_rss_kb()
            for _ in range(30):
                _, out = run_episode(e, HoldPolicy())
            assert out.hit and not (out.fell or out.jumped)
        return _rss_kb() - r0
    finally:
        e.close()


def _growth_in_a_fresh_process(what: str) -> float:
    """Measured in a new interpreter: in the test process, other tests' worlds and buffers move
    the resident set size by more than the bounds."""
    code = f"from tests.sim.test_memory import _growth_kb; print(_growth_kb({what!r}))"
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=REPO,
        env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return float(proc.stdout.strip().splitlines()[-1])


def test_the_controller_state_restore_does_not_grow_native_memory() -> None:
    """``set_state`` runs the per-tick kinematics update once: 20 000 calls leaked ~1.5 MB, the
    fixed code grows by 0 kB."""
    growth = _growth_in_a_fresh_process("restore")
    assert growth < 400.0, f"RSS grew by {growth:.0f} kB over 20 000 controller restores"


def test_a_long_lived_env_does_not_grow_native_memory() -> None:
    """30 short episodes: the leak gave ~580 kB of RSS growth, the fixed code ~5-15 kB."""
    growth = _growth_in_a_fresh_process("episodes")
    assert growth < 160.0, f"RSS grew by {growth:.0f} kB over 30 short episodes"
