"""experiments/fit_profile.py end to end on the real sim: the checkpoint it writes plays its fit."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hoapcom.sim.episode import run_episode
from hoapcom.sim.policies import parse_policy

from hoapcom.app.adapters import LearnedPolicy, build_env, make_scaler
from hoapcom.app.checkpoints import read_seed_checkpoint

from ..conftest import REPO

SPEC = "constant:0.03@3.5-3.8"


@pytest.fixture(scope="module", params=["box", "trajectory"])
def fit_dir(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp(f"fit_{request.param}")
    subprocess.run(
        [sys.executable, "experiments/fit_profile.py", str(out), SPEC, "--rounds", "1"]
        + [
            "--seeds",
            "0",
            "--fit",
            request.param,
            "--set",
            "learner.width_scale=0.5",
            "--max-tilt",
            "90",
        ],
        cwd=REPO,
        check=True,
        capture_output=True,
        text=True,
    )
    return out


def test_the_checkpoint_replays_the_fitted_round(fit_dir: Path) -> None:
    rounds = [json.loads(line) for line in (fit_dir / "rounds.jsonl").read_text().splitlines()]
    assert [r["round"] for r in rounds] == [0, 1]
    ck = read_seed_checkpoint(fit_dir / "seed_0" / "checkpoint.npz")
    # 0 episodes learnt, no training history, the overridden basis recorded.
    assert ck.episode == 0 and ck.payload["metrics"]["rows"] == []
    assert ck.config.learner.width_scale == 0.5
    # other features than the template's: its critic weights would mean something else
    assert not ck.learner_state["w"].any()
    assert ck.payload["fitted_profile"]["spec"] == SPEC
    mode = ck.payload["fitted_profile"]["fit"]
    # Played again through the evaluation path (read checkpoint -> learner -> policy).
    env = build_env(ck.config)
    try:
        _, fitted = run_episode(env, LearnedPolicy(ck.learner(), make_scaler(ck.config)))
        _, profile = run_episode(env, parse_policy(SPEC))
    finally:
        env.close()
    assert fitted.momentum == pytest.approx(rounds[1]["momentum"], rel=1e-9)
    assert profile.momentum == pytest.approx(rounds[0]["momentum"], rel=1e-9)
    if mode == "box":
        # Fitted on the whole box, the policy depends on t alone (up to the ridge's pull).
        learner = ck.learner()
        for t in np.arange(0.0, 4.5, 0.05):
            mu = [learner.mean_action(np.array([x, t])) for x in np.linspace(-1.0, 0.0, 21)]
            assert max(mu) - min(mu) < 1e-3  # m/s, against the profile's 0.03
        # A 3 cm/s step fitted by a smooth basis loses some speed at the edges, but not its
        # character (the punch still gains over holding).
        assert 0.5 * profile.momentum < fitted.momentum < 1.5 * profile.momentum
    assert np.isfinite(ck.learner_state["theta"]).all()


def test_a_profile_that_always_falls_writes_no_checkpoint(tmp_path: Path) -> None:
    res = subprocess.run(
        [sys.executable, "experiments/fit_profile.py", str(tmp_path), "constant:0.01@3.5-3.8"]
        + ["--rounds", "1", "--seeds", "0", "--max-tilt", "-1"],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert res.returncode != 0
    assert "no checkpoint written" in res.stderr
    assert not (tmp_path / "seed_0").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--template", "no/such/run"], "no/such/run"),
        (["--seeds", "x"], "seeds"),
        (["--set", "learner.width_scale=-1"], "width_scale"),
    ],
)
def test_bad_input_is_a_clear_error(tmp_path: Path, args: list[str], message: str) -> None:
    res = subprocess.run(
        [sys.executable, "experiments/fit_profile.py", str(tmp_path / "out"), SPEC, *args],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert message in res.stderr


def test_a_bad_profile_spec_is_a_clear_error(tmp_path: Path) -> None:
    res = subprocess.run(
        [sys.executable, "experiments/fit_profile.py", str(tmp_path), "constant:0.03@3.8-3.5"],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert res.returncode == 2 and "Traceback" not in res.stderr and "t_on < t_off" in res.stderr
