"""experiments/servo_in_bullet.py: PyBullet's PD_CONTROL equals the world's PD when Bullet
advances one physics step per call, and runs away with Bullet's substeps (why the servo stays
in Python)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from ..conftest import REPO

SCRIPT = REPO / "experiments" / "servo_in_bullet.py"


def test_pd_control_is_exact_per_physics_step_and_runs_away_with_substeps(
    tmp_path: Path,
) -> None:
    out = tmp_path / "servo.json"
    subprocess.run(
        [sys.executable, str(SCRIPT), "--ticks", "1", "5", "--json", str(out)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    rows = {(r["ticks"], r["mode"]): r for r in json.loads(out.read_text())["rows"]}
    for ticks in (1, 5):
        same = rows[(ticks, "pd_control_per_step")]
        assert same["max_dq_rad"] == 0.0 and same["max_dv_rad_s"] == 0.0  # bit for bit
    assert rows[(1, "pd_control_substeps")]["max_dq_rad"] > 1e-4  # off after one tick
    for mode in ("pd_control_substeps", "held_torque_substeps"):
        assert rows[(5, mode)]["max_dv_rad_s"] > 50.0  # at PyBullet's velocity clamp
