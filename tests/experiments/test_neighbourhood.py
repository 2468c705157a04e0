"""experiments/neighbourhood.py: the fall-cause count against a hand count, and its refusals."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

from ..conftest import REPO

SCRIPT = REPO / "experiments" / "neighbourhood.py"


def _module():
    spec = importlib.util.spec_from_file_location("neighbourhood", SCRIPT)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_fall_causes_counts_the_last_generations(tmp_path: Path) -> None:
    d = tmp_path / "seed_0"
    d.mkdir()
    # generation 0 (dropped by tail=2), then two generations of 3: (fell, jumped, tilt)
    rows = [(1, 0, 9.0), (1, 0, 9.0), (1, 0, 9.0)]
    rows += [(0, 0, 1.0), (1, 0, 2.5), (1, 0, 0.5), (0, 1, 3.0), (0, 0, 2.5), (0, 0, 0.1)]
    text = "seed,episode,fell,jumped,foot_tilt_max_deg\n" + "".join(
        f"0,{i},{f},{j},{t}\n" for i, (f, j, t) in enumerate(rows)
    )
    (d / "metrics.csv").write_text(text)
    got = _module().fall_causes(tmp_path, 0, population=3, tail=2, tilt_limit=2.0)
    assert got["candidates"] == 6
    assert got["fell_share"] == pytest.approx(3 / 6)  # episodes 4, 5, 6
    assert got["heel_rule_share_of_falls"] == pytest.approx(2 / 3)  # 2.5 and 3.0 deg


def test_refuses_a_folder_that_is_not_a_finished_run(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), str(tmp_path)], capture_output=True, text=True, cwd=REPO
    )
    assert proc.returncode == 2
    assert "no config.json" in proc.stderr


def test_refuses_bad_scales(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), str(tmp_path), "--scales", "a,b"],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert proc.returncode == 2
    assert "--scales" in proc.stderr
