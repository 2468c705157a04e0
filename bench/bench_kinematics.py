"""Time one control tick of kinematics: hoapcom.kinematics vs. the same raw Pinocchio calls.

Usage: ``python bench/bench_kinematics.py [--n 20000] [--out bench/results/kinematics.json]``.
A tick = forward kinematics + joint Jacobians, frame placements, CoM and CoM Jacobian, both sole
Jacobians and the fist Jacobian (what the redundancy resolution needs), at the standing posture.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine, table, time_calls, write_json  # noqa: E402

from hoapcom.kinematics import Kinematics, load_hoap2  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument(
        "--out", type=Path, default=Path(__file__).parent / "results" / "kinematics.json"
    )
    a = ap.parse_args()

    robot = load_hoap2()
    kin = Kinematics(robot)
    q = robot.standing.copy()
    base_p = np.array([0.0, 0.0, 0.28])
    base_q = np.array([0.0, 0.0, 0.0, 1.0])

    def wrapped() -> None:
        kin.update(q, base_p, base_q)
        kin.primary_task_jacobian()
        kin.hand_jacobian()
        kin.com  # noqa: B018

    m = robot.model
    d = m.createData()
    qf = np.concatenate([base_p, base_q, q])
    ids = [m.getFrameId(f) for f in ("l_sole", "r_sole", "r_fist")]
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def raw() -> None:
        pin.computeJointJacobians(m, d, qf)
        pin.updateFramePlacements(m, d)
        pin.jacobianCenterOfMass(m, d, False)
        Jc = d.Jcom[:, 6:]
        Jl = pin.getFrameJacobian(m, d, ids[0], lwa)[:, 6:]
        Jr = pin.getFrameJacobian(m, d, ids[1], lwa)[:, 6:]
        pin.getFrameJacobian(m, d, ids[2], lwa)
        np.vstack((Jc - Jl[:3], Jc - Jr[:3], Jl[3:], Jr[3:]))

    rows = []
    for name, fn in (("raw pinocchio", raw), ("hoapcom.kinematics", wrapped)):
        r: dict[str, Any] = dict(time_calls(fn, a.n))
        r["variant"] = name
        rows.append(r)
    ratio = rows[1]["median_us"] / rows[0]["median_us"]
    payload = {
        "benchmark": "kinematics tick",
        "machine": machine(),
        "results": rows,
        "ratio_median": ratio,
    }
    write_json(a.out, payload)
    print(
        table(
            rows,
            [
                ("variant", "variant", ""),
                ("median [us]", "median_us", ".1f"),
                ("p95 [us]", "p95_us", ".1f"),
                ("calls", "n", "d"),
            ],
        )
    )
    print(f"\nwrapper / raw (median): {ratio:.2f}x   -> {a.out}")


if __name__ == "__main__":
    main()
