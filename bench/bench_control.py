"""Time one redundancy-resolution tick: the closed form and the QP with every installed backend.

Representative problem of the HOAP-2 stack (docs/method.md 3.4): n = 21 joints, a 12-row
CoM/feet task (position rows ~0.1 m/rad, foot-orientation rows ~1 rad/rad, as the robot's links
are ~0.1 m), a 3-row fist task, joint velocity bounds. Two cases: bounds inactive (the usual
tick) and bounds active (the closed form's answer exceeds them on a few joints, the QP must
saturate them).
Random matrices with a fixed seed: the script does not need the robot model.

Each timing is one full call of ``RedundancySolver.solve`` (input checks, build, solve, output
checks), after a warm-up; median and p95 over ``--calls`` calls, in microseconds.

    python bench/bench_control.py [--out bench/results/control.json] [--calls 2000]
    python bench/bench_control.py --damping-sweep  # the table behind damping_secondary
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import qpsolvers

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import time_calls  # noqa: E402

from hoapcom.control.redundancy import (  # noqa: E402
    RedundancyConfig,
    RedundancySolver,
    TaskData,
    velocity_bounds,
)

N, M, K = 21, 12, 3
RIGHT_ARM = np.zeros(N, dtype=bool)
RIGHT_ARM[17:21] = True  # any 4 columns: the problem is random


def representative_problem(seed: int = 2007) -> dict[str, np.ndarray]:
    """Robot-scaled random tasks and bounds (fixed seed)."""
    rng = np.random.default_rng(seed)
    J1 = rng.standard_normal((M, N))
    J1[:6] *= 0.1  # m/rad, CoM minus foot position rows
    J2 = 0.1 * rng.standard_normal((K, N))  # m/rad, fist position
    v1 = np.concatenate([0.05 * rng.standard_normal(6), np.zeros(6)])  # m/s, rad/s
    v2 = 0.1 * rng.standard_normal(K)  # m/s
    q = rng.uniform(-0.5, 0.5, N)
    lb, ub = velocity_bounds(q, np.full(N, -1.5), np.full(N, 1.5), 1e-3, 5.0)
    return {"J1": J1, "v1": v1, "J2": J2, "v2": v2, "lb": lb, "ub": ub}


def _time(fn, calls: int, warmup: int) -> tuple[float, float]:
    """Median and p95 [us] of ``fn()`` (bench/common.py's timing loop)."""
    r = time_calls(fn, calls, warmup)
    return r["median_us"], r["p95_us"]


def run(calls: int, warmup: int) -> dict:
    p = representative_problem()
    closed = RedundancySolver(RedundancyConfig.from_right_arm_mask(RIGHT_ARM, solver="closed_form"))
    q_cf = closed.solve(TaskData(p["J1"], p["v1"], p["J2"], p["v2"]))
    # active case: bounds at 60 % of the closed form's largest joint speed
    cap = 0.6 * float(np.max(np.abs(q_cf)))
    active = dict(p, lb=np.full(N, -cap), ub=np.full(N, cap))
    rows = []

    def add(name: str, solver: RedundancySolver, prob: dict, case: str) -> None:
        def call() -> None:
            solver.solve(
                TaskData(
                    prob["J1"], prob["v1"], prob["J2"], prob["v2"], lb=prob["lb"], ub=prob["ub"]
                )
            )

        def build() -> None:
            solver.build_problem(
                TaskData(
                    prob["J1"], prob["v1"], prob["J2"], prob["v2"], lb=prob["lb"], ub=prob["ub"]
                )
            )

        call()
        st = solver.status()
        assert st is not None
        n_calls = calls if "osqp" not in name else max(calls // 4, 50)
        med, p95 = _time(call, n_calls, warmup)
        build_med = _time(build, n_calls, warmup)[0] if name != "closed_form" else 0.0
        q = solver.solve(
            TaskData(prob["J1"], prob["v1"], prob["J2"], prob["v2"], lb=prob["lb"], ub=prob["ub"])
        )
        rows.append(
            {
                "solver": name,
                "case": case,
                "median_us": round(med, 2),
                "p95_us": round(p95, 2),
                "build_median_us": round(build_med, 2),
                "calls": n_calls,
                "active_bounds": len(st.at_lower) + len(st.at_upper),
                "max_abs_diff_closed_form": float(np.max(np.abs(q - q_cf))),
                "level1_residual": st.primary_residual,
            }
        )

    add("closed_form", closed, p, "bounds inactive")
    for backend in qpsolvers.available_solvers:
        s = RedundancySolver(RedundancyConfig.from_right_arm_mask(RIGHT_ARM, qp_backend=backend))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            add(f"qp:{backend}", s, p, "bounds inactive")
            add(f"qp:{backend}", s, active, "bounds active")
    if "osqp" in qpsolvers.available_solvers:  # qpsolvers' fresh OSQP setup at every call
        s = RedundancySolver(
            RedundancyConfig.from_right_arm_mask(
                RIGHT_ARM, qp_backend="osqp", osqp_persistent=False
            )
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            add("qp:osqp fresh setup per call", s, p, "bounds inactive")
            add("qp:osqp fresh setup per call", s, active, "bounds active")
        rows += drifting_ticks(calls, warmup)
    if "osqp" in qpsolvers.available_solvers:  # what OSQP costs at its own default accuracy
        loose = {"eps_abs": 1e-3, "eps_rel": 1e-3, "polishing": False, "delta": 1e-6}
        s = RedundancySolver(
            RedundancyConfig.from_right_arm_mask(
                RIGHT_ARM, qp_backend="osqp", qp_options=loose, feasibility_tolerance=1e-2
            )
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            add("qp:osqp eps 1e-3", s, p, "bounds inactive")
    return {
        "benchmark": "redundancy resolution, one tick (RedundancySolver.solve)",
        "problem": {"n": N, "m": M, "k": K, "seed": 2007, "damping_secondary": 1e-2},
        "warmup": warmup,
        "machine": {
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "numpy": np.__version__,
            "qpsolvers": qpsolvers.__version__,
        },
        "results": rows,
    }


def _active(s: RedundancySolver) -> int:
    st = s.status()
    return 0 if st is None else len(st.at_lower) + len(st.at_upper)


def drifting_ticks(calls: int, warmup: int) -> list[dict]:
    """A control-like sequence: the representative problem perturbed by 1 % per tick.

    Solving the same problem again flatters a warm-started solver (it starts at the answer);
    here each call gets the next of ``calls + warmup`` drifted problems, as a controller does.
    """
    rng = np.random.default_rng(2008)
    p = representative_problem()
    seq = []
    for _ in range(calls + warmup):
        seq.append(dict(p))
        p = dict(p)
        for key, scale in (("J1", 0.1), ("J2", 0.1), ("v1", 0.05), ("v2", 0.1)):
            p[key] = p[key] + 0.01 * scale * rng.standard_normal(p[key].shape)
    closed = RedundancySolver(RedundancyConfig.from_right_arm_mask(RIGHT_ARM, solver="closed_form"))
    cases: list[tuple[str, dict[str, Any]]] = []
    if "daqp" in qpsolvers.available_solvers:
        cases.append(("qp:daqp", {"qp_backend": "daqp"}))
    cases += [
        ("qp:osqp persistent", {"qp_backend": "osqp"}),
        ("qp:osqp fresh setup per call", {"qp_backend": "osqp", "osqp_persistent": False}),
    ]
    rows = []
    for name, kw in cases:
        s = RedundancySolver(RedundancyConfig.from_right_arm_mask(RIGHT_ARM, **kw))
        n_calls = calls if "fresh" not in name else max(calls // 4, 50)
        times, worst = [], 0.0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for i, pr in enumerate(seq[: n_calls + warmup]):
                args = (pr["J1"], pr["v1"], pr["J2"], pr["v2"])
                t0 = time.perf_counter_ns()
                q = s.solve(TaskData(*args, lb=pr["lb"], ub=pr["ub"]))
                dt = (time.perf_counter_ns() - t0) * 1e-3
                if i >= warmup:
                    times.append(dt)
                    worst = max(
                        worst, float(np.max(np.abs(q - closed.closed_form(TaskData(*args)))))
                    )
        rows.append(
            {
                "solver": name,
                "case": "drifting ticks",
                "median_us": round(float(np.median(times)), 2),
                "p95_us": round(float(np.percentile(times, 95)), 2),
                "build_median_us": 0.0,
                "calls": n_calls,
                "active_bounds": _active(s),
                "max_abs_diff_closed_form": worst,
                "level1_residual": None,
                "setups": getattr(s._osqp, "setups", None),
            }
        )
    return rows


def table(res: dict) -> str:
    lines = [
        "| solver | case | median us | p95 us | of which build us | active bounds "
        "| max diff vs closed form rad/s |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for r in res["results"]:
        lines.append(
            f"| {r['solver']} | {r['case']} | {r['median_us']:.1f} | {r['p95_us']:.1f} | "
            f"{r['build_median_us']:.1f} | {r['active_bounds']} | "
            f"{r['max_abs_diff_closed_form']:.1e} |"
        )
    return "\n".join(lines)


# ---------------------------------------------------------------- damping sweep (docs section 5)
# m, urdf/hoap2_params.json: elbow 0.101 m from the shoulder, fist tip 0.249 m ahead of it
_UPPER_ARM, _FOREARM_TO_FIST = 0.101, 0.148
_AXES = np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0], [0, 1, 0]], dtype=float)  # pitch roll yaw elbow


def _rot(axis: np.ndarray, t: float) -> np.ndarray:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(t) * k + (1 - np.cos(t)) * k @ k


def arm_jacobian(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """HOAP-2 right-arm fist position (3,) m and Jacobian (3, 4) m/rad, shoulder frame."""
    R = np.eye(3)
    frames = []
    for i in range(3):
        frames.append(R @ _AXES[i])
        R = R @ _rot(_AXES[i], q[i])
    elbow = R @ np.array([_UPPER_ARM, 0.0, 0.0])
    frames.append(R @ _AXES[3])
    fist = elbow + R @ _rot(_AXES[3], q[3]) @ np.array([_FOREARM_TO_FIST, 0.0, 0.0])
    J = np.column_stack([np.cross(frames[i], fist) for i in range(3)])
    J = np.column_stack([J, np.cross(frames[3], fist - elbow)])
    return fist, J


def damping_sweep(speed: float = 0.283) -> str:
    """Arm alone (worst case: no body help), fist pushed radially at the punch's peak speed."""
    lams = (0.003, 0.01, 0.02, 0.03, 0.05)
    bends = (60.0, 23.5, 10.0, 3.0, 1.0, 0.0)
    lines = [
        "| elbow bend deg | reach m | sigma_min m/rad | "
        + " | ".join(f"lam={lam}: max qdot rad/s, tracking" for lam in lams)
        + " |",
        "|---:|---:|---:|" + "---|" * len(lams),
    ]
    for bend in bends:
        fist, J = arm_jacobian(np.array([0.0, 0.0, 0.0, -np.radians(bend)]))
        d = fist / np.linalg.norm(fist)
        smin = np.linalg.svd(J, compute_uv=False)[-1]
        cells = []
        for lam in lams:
            qd = J.T @ np.linalg.solve(J @ J.T + lam**2 * np.eye(3), speed * d)
            cells.append(f"{np.max(np.abs(qd)):.1f}, {np.dot(J @ qd, d) / speed:.2f}")
        lines.append(
            f"| {bend:.1f} | {np.linalg.norm(fist):.4f} | {smin:.4f} | " + " | ".join(cells) + " |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("bench/results/control.json"))
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--damping-sweep", action="store_true", help="print the damping table only")
    args = ap.parse_args(argv)
    if args.damping_sweep:
        print(damping_sweep())
        return 0
    res = run(args.calls, args.warmup)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=2) + "\n")
    print(table(res))
    print(f"\nwritten: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
