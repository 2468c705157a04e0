"""Memory of a long-lived ``PunchEnv``: resident set size after each of many short episodes.

    OPENBLAS_NUM_THREADS=1 python bench/bench_soak.py [--episodes 1000] [--cases shipped,old]
        [--out bench/results/soak.json] [--figure bench/results/soak.png]

One environment per case plays ``--episodes`` short hold episodes (``punch_start`` 1.0 s,
``episode_length`` 1.6 s, ``reward_time_offset`` 0.5 s: 220 control ticks from the 0.5 s start
snapshot, the ball still struck) one after the other, as a training seed does; the process's
resident set size (RSS) is read after every episode. The slope of a least-squares line through
RSS vs episode (the first tenth left out: the allocator first reuses memory freed before) is the
growth per episode, in kB; the target is below 5 kB per episode.

Cases (``--cases``, comma-separated, played in the order given, leak-free ones first):

- ``shipped``: the controller as it is;
- ``old``: the controller's per-tick kinematics update with the torso quaternion made by
  ``pinocchio.Quaternion`` from the row-major (C-order) rotation matrix, as before the fix.
  eigenpy copies such a matrix into a column-major temporary for Eigen and never frees it: 80
  bytes per call, one call per control tick, ~64 kB per full-length training episode;
- ``fixed``: the same update with the column-major matrix (what the fix does), installed by the
  benchmark itself; the same as ``shipped`` once the controller carries the fix.

Every case must give the same first episode bit for bit (momentum and transitions): the fix does
not change a result. Between cases the previous environment is closed and ``malloc_trim`` hands
freed memory back, so each case starts from a trimmed heap. Results: JSON (``--out``) and a
figure of RSS vs episode (``--figure``, PNG and PDF).
"""

from __future__ import annotations

import argparse
import ctypes
import gc
import hashlib
import os
import sys
import time
import types
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine, table, write_json  # noqa: E402
from hoapcom.sim.config import TaskConfig  # noqa: E402
from hoapcom.sim.episode import PunchEnv, run_episode  # noqa: E402
from hoapcom.sim.policies import HoldPolicy  # noqa: E402

from hoapcom.app.plotting import save_figure  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
SHORT = {"punch_start": 1.0, "episode_length": 1.6, "reward_time_offset": 0.5}
TARGET_KB_PER_EPISODE = 5.0
FULL_LENGTH_TICKS = 801  # a 4.5 s training episode: 800 ticks from the 0.5 s snapshot + restore


def rss_kb() -> float:
    """Resident set size of this process [kB] (psutil if installed, else /proc/self/statm)."""
    try:
        import psutil
    except ImportError:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1024.0
    return psutil.Process().memory_info().rss / 1024.0


def trim_heap() -> None:
    """Collect garbage and return the heap's free pages to the system (glibc ``malloc_trim``)."""
    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):  # not glibc: RSS then starts higher, slopes unchanged
        pass


def _update_kin_row_major(self) -> None:
    """The controller's kinematics update before the fix: Quaternion from the C-order matrix."""
    self._quat[:] = pin.Quaternion(np.ascontiguousarray(self._R_wt)).coeffs()
    self.kin.update(self._q, None, self._quat)


def _update_kin_column_major(self) -> None:
    """The same update from the column-major matrix (no temporary copy in eigenpy)."""
    self._quat[:] = pin.Quaternion(np.asfortranarray(self._R_wt)).coeffs()
    self.kin.update(self._q, None, self._quat)


VARIANTS = {"shipped": None, "old": _update_kin_row_major, "fixed": _update_kin_column_major}


def _digest(transitions: list) -> str:
    h = hashlib.sha256()
    for tr in transitions:
        h.update(repr((tr.t, tr.com_x, tr.action, tr.reward, tr.done)).encode())
    return h.hexdigest()[:16]


def slope_kb(rss: np.ndarray) -> float:
    """Least-squares growth [kB per episode] of RSS, the first tenth of the episodes left out."""
    k = len(rss) // 10
    y = rss[k:]
    if len(y) < 2:
        return float("nan")
    return float(np.polyfit(np.arange(k, len(rss)), y, 1)[0])


def run_case(case: str, episodes: int, task: TaskConfig) -> dict:
    env = PunchEnv(task)
    try:
        variant = VARIANTS[case]
        if variant is not None:
            env.controller._update_kin = types.MethodType(variant, env.controller)
        policy = HoldPolicy()
        transitions, out = run_episode(env, policy)  # builds the start snapshot
        first = {"momentum": out.momentum, "transitions_sha256": _digest(transitions)}
        ticks = len(transitions) * env.ticks_per_action  # a hold episode runs to its end
        trim_heap()
        rss0 = rss_kb()
        rss = np.empty(episodes)
        t0 = time.perf_counter()
        for i in range(episodes):
            run_episode(env, policy)
            rss[i] = rss_kb()
        wall = time.perf_counter() - t0
    finally:
        env.close()
    s = slope_kb(rss)
    return {
        "case": case,
        "episodes": episodes,
        "ticks_per_episode": int(ticks),
        "rss_start_kb": rss0,
        "rss_end_kb": float(rss[-1]),
        "growth_kb": float(rss[-1] - rss0),
        "slope_kb_per_episode": s,
        "bytes_per_tick": s * 1024.0 / ticks,
        "full_length_3000_episodes_mb": s * 1024.0 / ticks * FULL_LENGTH_TICKS * 3000 / 1e6,
        "below_target": bool(s < TARGET_KB_PER_EPISODE),
        "wall_s_per_episode": wall / episodes,
        "first_episode": first,
        "rss_kb": [round(float(v), 1) for v in rss],
    }


def figure(rows: list[dict], path: Path) -> tuple[Path, Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.8), constrained_layout=True)
    for r in rows:
        y = (np.asarray(r["rss_kb"]) - r["rss_start_kb"]) / 1024.0
        x = np.arange(1, len(y) + 1)
        (line,) = ax.plot(
            x, y, lw=1.2, label=f"{r['case']}: {r['slope_kb_per_episode']:.1f} kB/episode"
        )
        k = len(y) // 10
        if len(y) - k >= 2:
            b = np.polyfit(x[k:], y[k:], 1)
            ax.plot(x[k:], np.polyval(b, x[k:]), ls="--", lw=0.8, color=line.get_color())
    ax.set_xlabel("episode")
    ax.set_ylabel("RSS growth [MB]")
    ax.set_title(f"long-lived PunchEnv, short hold episodes ({rows[0]['ticks_per_episode']} ticks)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left")
    paths = save_figure(fig, path)
    plt.close(fig)
    return paths


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=1000, help="episodes per case")
    ap.add_argument("--cases", default="shipped,old", help=f"comma-separated, of {list(VARIANTS)}")
    ap.add_argument("--out", type=Path, default=RESULTS / "soak.json")
    ap.add_argument("--figure", type=Path, default=RESULTS / "soak.png", help="PNG (+ PDF)")
    a = ap.parse_args()
    cases = [c.strip() for c in a.cases.split(",") if c.strip()]
    unknown = sorted(set(cases) - set(VARIANTS))
    if unknown or a.episodes < 2:
        ap.error(f"unknown cases {unknown}" if unknown else "--episodes must be >= 2")
    task = TaskConfig(**SHORT)
    rows = [run_case(c, a.episodes, task) for c in cases]
    identical = len({(r["first_episode"]["momentum"], r["first_episode"]["transitions_sha256"])
                     for r in rows}) == 1  # fmt: skip
    payload = {
        "benchmark": "RSS of a long-lived PunchEnv over short episodes (bench/bench_soak.py)",
        "machine": machine(),
        "task": SHORT,
        "policy": "hold",
        "target_kb_per_episode": TARGET_KB_PER_EPISODE,
        "first_episode_identical_across_cases": identical,
        "cases": rows,
    }
    write_json(a.out, payload)
    png, pdf = figure(rows, a.figure)
    print(
        table(
            rows,
            [
                ("case", "case", ""),
                ("episodes", "episodes", ""),
                ("growth [kB]", "growth_kb", ".0f"),
                ("slope [kB/episode]", "slope_kb_per_episode", ".2f"),
                ("B/tick", "bytes_per_tick", ".1f"),
                ("3000 full-length episodes [MB]", "full_length_3000_episodes_mb", ".1f"),
                ("s/episode", "wall_s_per_episode", ".2f"),
            ],
        )
    )
    print(f"first episode identical across cases: {identical}")
    print(f"wrote {a.out}, {png}, {pdf}")


if __name__ == "__main__":
    main()
