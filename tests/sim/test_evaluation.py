"""evaluate_policy: one episode with no run folder, the same as the evaluation's play."""

from __future__ import annotations

import json

import pytest
from hoapcom.sim.evaluation import evaluate_policy
from hoapcom.sim.outcome import Outcome

from hoapcom.app.adapters import LearnedPolicy, make_scaler
from hoapcom.app.checkpoints import read_seed_checkpoint

from ..conftest import REPO

SEED_0 = REPO / "docs" / "results" / "repro" / "seed_0"


def test_a_committed_final_policy_gives_its_recorded_outcome() -> None:
    """The default's seed-0 final policy, played by the library call with the run's world, task
    and balance settings, gives the final evaluation the training wrote."""
    ck = read_seed_checkpoint(SEED_0 / "checkpoint.npz")
    cfg = ck.config
    policy = LearnedPolicy(ck.policy(), make_scaler(cfg))
    outcome = evaluate_policy(policy, world=cfg.world, task=cfg.task, balance=cfg.balance)
    recorded = json.loads((SEED_0 / "final_eval.json").read_text())["outcome"]
    assert isinstance(outcome, Outcome)
    for key in ("momentum", "zmp_margin_min", "foot_tilt_max_deg"):
        assert getattr(outcome, key) == pytest.approx(recorded[key], rel=1e-9, abs=1e-15), key
    assert outcome.fell == recorded["fell"] and outcome.hit == recorded["hit"]


def test_a_spec_string_is_a_policy_and_anything_else_is_refused() -> None:
    hold = evaluate_policy("hold")
    assert hold.hit and not hold.fell and 0.02 < hold.momentum < 0.05
    with pytest.raises(TypeError, match="spec string such as 'hold'"):
        evaluate_policy(0.02)  # type: ignore[arg-type]
