"""The committed results replay bit for bit: the hold baseline and a learned policy, played by
today's code, give the momentum and the trajectory their run folders recorded."""

from __future__ import annotations

import json

import pytest
from hoapcom.sim.policies import HoldPolicy

from hoapcom.app.adapters import LearnedPolicy, build_env, make_scaler
from hoapcom.app.checkpoints import read_seed_checkpoint
from hoapcom.app.rollouts import play

from ..conftest import REPO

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
    assert outcome["momentum"] == recorded["outcome"]["momentum"] == 0.03477988755109095
    assert trajectory == recorded["trajectory"]


def test_a_committed_learned_policy_replays_bit_for_bit(env_of) -> None:
    ck = read_seed_checkpoint(PAPER_RUN / "seed_0" / "checkpoint.npz")
    recorded = json.loads((PAPER_RUN / "seed_0" / "final_eval.json").read_text())
    outcome, trajectory = play(
        env_of(ck.config), LearnedPolicy(ck.policy(), make_scaler(ck.config))
    )
    assert outcome["momentum"] == recorded["outcome"]["momentum"]
    assert trajectory == recorded["trajectory"]
