"""Time one tick of the whole balance controller (PID + compensation + kinematics + redundancy).

Usage: ``python bench/bench_balance.py [--n 3000] [--out bench/results/balance.json]``. Runs the
controller alone (no simulator) through the punch stroke, for the QP (default backend) and the
closed form, and reports median/p95 per tick after a warm-up.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))
import numpy as np  # noqa: E402
from common import machine, table, time_calls, write_json  # noqa: E402
from hoapcom.sim.config import SimConfig  # noqa: E402

from hoapcom.control.balance import BalanceConfig, BalanceController  # noqa: E402
from hoapcom.control.redundancy import RedundancyConfig  # noqa: E402
from hoapcom.robot import load_hoap2  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=3000)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "balance.json")
    a = ap.parse_args()
    robot = load_hoap2()
    sim = SimConfig()
    rows = []
    for solver in ("qp", "closed_form"):
        red = RedundancyConfig.from_right_arm_mask(robot.mask("right_arm"), solver=solver)
        ctl = BalanceController(robot, sim.control_dt, BalanceConfig(redundancy=red))
        ctl.reset(robot.standing, np.zeros(3))
        clock = {"t": 3.5}

        def tick(ctl=ctl, clock=clock) -> None:
            t = clock["t"]
            ctl.tick(None, sim.fist_reference(t), sim.fist_reference_velocity(t))
            clock["t"] = 3.5 + (t - 3.5 + sim.control_dt) % 0.6  # stay inside the stroke

        r: dict[str, Any] = dict(time_calls(tick, a.n, warmup=300))
        r["solver"] = solver if solver == "closed_form" else f"qp:{red.qp_backend}"
        rows.append(r)
    payload = {
        "benchmark": "balance controller tick",
        "control_dt": sim.control_dt,
        "machine": machine(),
        "results": rows,
    }
    write_json(a.out, payload)
    print(
        table(
            rows,
            [
                ("solver", "solver", ""),
                ("median [us]", "median_us", ".1f"),
                ("p95 [us]", "p95_us", ".1f"),
                ("ticks", "n", "d"),
            ],
        )
    )
    print(f"-> {a.out}")


if __name__ == "__main__":
    main()
