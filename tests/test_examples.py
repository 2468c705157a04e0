"""The scripts of examples/ run as documented (each in a subprocess, in its short form)."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import REPO

EXAMPLES = REPO / "examples"


def _run(script: str, *args: str, timeout: float = 120.0) -> str:
    """Run ``examples/<script>`` with ``args``; its stdout (the test fails on exit code != 0)."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / script), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=REPO,
        env=env,
    )
    assert proc.returncode == 0, f"{script} exited {proc.returncode}:\n{proc.stderr[-3000:]}"
    return proc.stdout


def _number(pattern: str, text: str) -> float:
    m = re.search(pattern, text)
    assert m, f"{pattern!r} not in the output:\n{text}"
    return float(m.group(1))


def test_every_example_has_a_docstring_and_a_readme_line() -> None:
    readme = (EXAMPLES / "README.md").read_text()
    scripts = sorted(p.name for p in EXAMPLES.glob("*.py"))
    assert scripts == [
        "balance_push.py",
        "gym_random.py",
        "kinematics_talos.py",
        "own_task.py",
        "punch_constant_policy.py",
    ]
    for name in scripts:
        text = (EXAMPLES / name).read_text()
        assert text.startswith('"""') and "python examples/" + name in text, name
        assert f"]({name})" in readme, name
        assert len(text.splitlines()) <= 100, name


def test_kinematics_talos_moves_the_com_forward_with_the_feet_fixed() -> None:
    out = _run("kinematics_talos.py", "--velocity", "0.05", "--dt", "0.1")
    assert "Robot(talos_reduced.urdf, n=32" in out
    moved = _number(r"CoM moved (-?[\d.]+) mm forward", out)
    assert moved == pytest.approx(5.0, abs=0.2)  # 0.05 m/s for 0.1 s, first order
    assert _number(r"feet moved ([\d.]+) mm", out) < 0.05  # second order only


def test_balance_push_small_push_stays_up_and_a_big_one_falls() -> None:
    out = _run("balance_push.py", "--force", "8", "--duration", "1.0")
    assert "ZMP x, y [mm]" in out and out.strip().endswith("result: stayed up")
    assert _number(r"min CoM margin to the support-polygon edge: (-?[\d.]+) mm", out) > 20.0
    out = _run("balance_push.py", "--force", "60", "--push-time", "0.2", "--duration", "1.0")
    assert "fell: CoM" in out and out.strip().endswith("result: fell")


def test_punch_constant_policy_quick_prints_momentum_and_writes_figures(tmp_path: Path) -> None:
    out = _run("punch_constant_policy.py", "--quick", "--out", str(tmp_path))
    momentum = _number(r"ball momentum: ([\d.]+) kg m/s", out)
    hold = _number(r"\(hold: ([\d.]+) kg m/s", out)
    assert momentum > hold > 0.0  # driving the CoM into the stroke beats holding it
    assert "fell: False" in out
    png, pdf = tmp_path / "trajectory.png", tmp_path / "trajectory.pdf"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and pdf.read_bytes()[:5] == b"%PDF-"
    assert f"wrote {png}" in out and f"wrote {pdf}" in out


@pytest.mark.slow
def test_punch_constant_policy_full_episode_with_snapshots(tmp_path: Path) -> None:
    out = _run("punch_constant_policy.py", "--out", str(tmp_path), timeout=300.0)
    assert _number(r"ball momentum: ([\d.]+) kg m/s", out) > 0.04
    assert (tmp_path / "snapshots.png").is_file()


def test_gym_random_quick_plays_one_episode() -> None:
    out = _run("gym_random.py", "--quick", "--seed", "0")
    assert "action space Box(-1.0, 1.0, (1,)" in out
    assert re.search(r"random agent: return -?[\d.]+ over \d+ steps, end: (fell|jumped|end)", out)
    assert re.search(r"random agent: ball momentum [\d.]+ kg m/s", out)


def test_gym_random_ppo_without_stable_baselines3_says_so() -> None:
    if importlib.util.find_spec("stable_baselines3") is not None:
        pytest.skip("stable-baselines3 is installed: the slow test below trains PPO")
    out = _run("gym_random.py", "--quick", "--ppo")
    assert "stable-baselines3 is not installed" in out


@pytest.mark.slow
def test_gym_random_ppo_trains_a_few_thousand_steps() -> None:
    pytest.importorskip("stable_baselines3")
    out = _run("gym_random.py", "--ppo", "--ppo-steps", "2048", timeout=1800.0)
    assert re.search(r"PPO after 2048 steps: ball momentum [\d.]+ kg m/s", out)


def test_own_task_plays_the_jab_and_trains_on_it() -> None:
    out = _run("own_task.py", "--quick", timeout=300.0)
    # the CoM held: the fist tip follows 1.5 cm (1 - cos w t), whose fastest forward speed is
    # 1.5 cm x w = 0.141 m/s at the punch's 1.5 Hz (first-order tracking, 1 ms lag)
    held = _number(r"CoM held: left fist at ([\d.]+) m/s, fell: False", out)
    assert held == pytest.approx(0.015 * 2 * 3.141592653589793 * 1.5, rel=0.05)
    learned = _number(r"learned: ([\d.]+) m/s", out)
    ratio = _number(r"\(([\d.]+)x the held CoM's\)", out)
    assert learned == pytest.approx(ratio * held, rel=0.01)  # the run's baseline is the held play
