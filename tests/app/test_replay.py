"""The committed results replay: the hold baseline and the learned policies of each learner,
played by today's code, give the momentum and the trajectory their run folders recorded, bit for
bit on the kind of CPU they were made on and within 1e-9 relative on another (whose SIMD paths
in numpy and the compiled libraries round differently in the last bit; an AVX-512 machine: 3e-14
in momentum)."""

from __future__ import annotations

import json

import pytest
from hoapcom.sim.policies import HoldPolicy

from hoapcom.app.adapters import LearnedPolicy, build_env, make_scaler
from hoapcom.app.checkpoints import read_seed_checkpoint
from hoapcom.app.rollouts import play

from ..conftest import REPO


def _same_play(got: float, want: float, trajectory: dict, recorded: dict) -> None:
    """Bit for bit, or (another CPU) every number within 1e-9 relative."""
    if got == want and trajectory == recorded:
        return
    assert got == pytest.approx(want, rel=1e-9)
    assert trajectory.keys() == recorded.keys()
    for k, v in recorded.items():
        _close(trajectory[k], v, k)


def _close(got: object, want: object, where: str) -> None:
    if isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), where
        for g, w in zip(got, want, strict=True):
            _close(g, w, where)
    elif isinstance(want, float):
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12), where
    else:
        assert got == want, where


PAPER_RUN = REPO / "docs" / "results" / "paper"


@pytest.fixture(scope="module")
def env_of():
    envs = {}

    def get(config):
        key = json.dumps(config.to_dict(), sort_keys=True)
        if key not in envs:
            envs[key] = build_env(config)
        return envs[key]

    yield get
    for e in envs.values():
        e.close()


def test_the_hold_baseline_replays_bit_for_bit(env_of) -> None:
    ck = read_seed_checkpoint(PAPER_RUN / "seed_0" / "checkpoint.npz")
    recorded = json.loads((PAPER_RUN / "baseline.json").read_text())
    outcome, trajectory = play(env_of(ck.config), HoldPolicy())
    assert recorded["outcome"]["momentum"] == 0.03477988755109095
    _same_play(outcome["momentum"], 0.03477988755109095, trajectory, recorded["trajectory"])


@pytest.mark.parametrize(
    "run",
    [
        "paper",  # the full model, the per-step actor-critic
        "pgpe",  # the full model, a window basis played from the start
        "repro",  # the merged model, a compact basis played from the shared start
        "repro_fresh",  # the same default on the fresh seeds (5-9)
        "bag",  # the second task: the hanging bag, its world from the run's config
    ],
)
def test_a_committed_learned_policy_replays_bit_for_bit(env_of, run: str) -> None:
    folder = sorted((REPO / "docs" / "results" / run).glob("seed_*"))[0]
    ck = read_seed_checkpoint(folder / "checkpoint.npz")
    recorded = json.loads((folder / "final_eval.json").read_text())
    outcome, trajectory = play(
        env_of(ck.config), LearnedPolicy(ck.policy(), make_scaler(ck.config))
    )
    _same_play(
        outcome["momentum"], recorded["outcome"]["momentum"], trajectory, recorded["trajectory"]
    )


def test_the_default_runs_best_play_replays_as_recorded_in_training(env_of) -> None:
    """best.npz is a candidate played inside the training's pool: played again alone, it gives
    the numbers the training recorded for it."""
    folder = REPO / "docs" / "results" / "repro" / "seed_0"
    ck = read_seed_checkpoint(folder / "best.npz")
    recorded = json.loads((folder / "best_eval.json").read_text())["evaluation"]
    outcome, _ = play(env_of(ck.config), LearnedPolicy(ck.policy(), make_scaler(ck.config)))
    for key in ("momentum", "zmp_margin_min", "foot_tilt_max_deg", "foot_slip_max_m"):
        assert outcome[key] == pytest.approx(recorded[key], rel=1e-9, abs=1e-15), key
    assert not (outcome["fell"] or outcome["jumped"])
