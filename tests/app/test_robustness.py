"""python -m hoapcom.robustness end to end: learned policies on perturbed simulations."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import pytest
from hoapcom.sim.config import WorldConfig
from hoapcom.sim.episode import run_episode

from hoapcom.app.adapters import LearnedPolicy, build_env, make_scaler
from hoapcom.app.checkpoints import read_seed_checkpoint
from hoapcom.app.robustness import PERTURBATIONS, main, perturbation_overrides

from ..conftest import REPO

# The paper protocol's seed 0: its final policy ends the episode with the CoM slowing down.
CHECKPOINT = REPO / "docs" / "results" / "paper" / "seed_0" / "checkpoint.npz"


@pytest.fixture
def run(tmp_path: Path) -> Path:
    r = tmp_path / "run"
    (r / "seed_0").mkdir(parents=True)
    shutil.copy(CHECKPOINT, r / "seed_0" / "checkpoint.npz")
    return r


def test_a_line_per_seed_with_the_episode_unchanged(run: Path) -> None:
    args = [str(run), "--perturbation", "nominal", "--recovery", "0.5", "--max-tilt", "0"]
    assert main(args) == 0
    (row,) = [
        json.loads(line)
        for line in (run / "robustness" / "nominal_checkpoint.jsonl").read_text().splitlines()
    ]
    # the same policy in the paper's episode, played here without the tool
    ckpt = read_seed_checkpoint(CHECKPOINT)
    env = build_env(ckpt.config)
    try:
        transitions, plain = run_episode(
            env, LearnedPolicy(ckpt.policy(), make_scaler(ckpt.config))
        )
        x_end = float(env.state()[0])
    finally:
        env.close()
    assert row["seed"] == 0 and row["episode"] == ckpt.episode and row["recovery_time"] == 0.5
    assert row["momentum"] == plain.momentum  # the stand comes after the ball speed is read
    assert row["com_x_end_m"] == x_end
    v = (x_end - transitions[-1].com_x) / ckpt.config.task.learning_dt
    assert row["com_vx_end_m_s"] == pytest.approx(v)
    assert row["capture_point_end_m"] == pytest.approx(x_end + v / math.sqrt(9.81 / env.com0[2]))
    assert row["stands"] and not row["fell_in_recovery"] and not row["fell_in_episode"]
    assert row["end_seconds"] == pytest.approx(ckpt.config.task.episode_length + 0.5)
    assert row["capture_point_end_m"] < row["toe_edge_m"]


def test_a_perturbation_changes_the_world_it_plays_in(run: Path) -> None:
    assert main([str(run), "--perturbation", "ball1.2x", "--recovery", "0.5"]) == 0
    (row,) = [
        json.loads(x)
        for x in (run / "robustness" / "ball1.2x_checkpoint.jsonl").read_text().splitlines()
    ]
    assert "world.ball_mass=0.12" in row["overrides"] and row["max_foot_tilt_deg_rule"] == 2.0
    assert row["momentum"] != pytest.approx(0.0)
    # the factor scales the world played in: here the user's 0.2 kg ball
    args = [str(run), "--perturbation", "ball1.2x", "--recovery", "0.5"]
    assert main([*args, "--set", "world.ball_mass=0.2"]) == 0
    text = (run / "robustness" / "ball1.2x_checkpoint.jsonl").read_text()
    (heavy,) = [json.loads(x) for x in text.splitlines()]
    assert heavy["overrides"][-2:] == ["world.ball_mass=0.2", "world.ball_mass=0.24"]
    assert heavy["momentum"] != row["momentum"]
    assert set(PERTURBATIONS) == {
        "nominal", "stand2s", "friction0.7", "floor2e4", "kp250", "ball1.2x"
    }  # fmt: skip


def test_the_heavier_target_is_a_factor_on_the_runs_own_mass() -> None:
    # the punch's ball: the 0.12 kg of the committed runs, to the bit; the bag's: 0.6 kg
    assert perturbation_overrides("ball1.2x", WorldConfig()) == ["world.ball_mass=0.12"]
    bag = WorldConfig.from_dict({"ball_mass": 0.5, "ball_radius": 0.06})
    assert perturbation_overrides("ball1.2x", bag) == ["world.ball_mass=0.6"]
    assert perturbation_overrides("kp250", bag) == ["world.pd_kp=250.0"]
    # the user's --set may change a fixed value; a factor scales the world as the user set it
    user = ["world.pd_kp=280.0", "world.ball_mass=0.2"]
    assert perturbation_overrides("kp250", bag, user) == ["world.pd_kp=250.0", *user]
    heavier = WorldConfig.from_dict({"ball_mass": 0.2})
    assert perturbation_overrides("ball1.2x", heavier, user)[-1] == "world.ball_mass=0.24"


def test_a_factor_scales_each_seeds_own_world(tmp_path: Path, monkeypatch) -> None:
    """Seeds of one folder with other worlds (a punch's seed and a bag's): each plays its own
    ball 1.2x heavier, in the seeds' order."""
    from hoapcom.app import robustness

    run = tmp_path / "run"
    for seed, source in ((0, CHECKPOINT), (1, REPO / "docs/results/bag/seed_0/checkpoint.npz")):
        (run / f"seed_{seed}").mkdir(parents=True)
        shutil.copy(source, run / f"seed_{seed}" / "checkpoint.npz")
    calls = []

    def fake(plays, config_path=None):
        calls.append([(p.parent.name, overrides[-1]) for p, overrides in plays])
        return [{"seed": p.parent.name, "overrides": o, "momentum": 0.0, "stands": True}
                for p, o in plays]  # fmt: skip

    monkeypatch.setattr(robustness, "play_seed_rows", fake)
    rows = robustness.check_run(run, perturbations=["ball1.2x", "kp250"])
    assert calls[0] == [("seed_0", "world.ball_mass=0.12"), ("seed_1", "world.ball_mass=0.6")]
    assert [r["seed"] for r in rows["ball1.2x"]] == ["seed_0", "seed_1"]
    assert calls[1] == [("seed_0", "world.pd_kp=250.0"), ("seed_1", "world.pd_kp=250.0")]


def test_plays_under_their_own_overrides_are_each_the_play_alone() -> None:
    """One call with a seed file twice, under two worlds: each row is the row of that play
    alone (an env of its own per configuration, no state carried from one to the other)."""
    from hoapcom.app.policy_plays import play_row, play_seed_rows

    soft = ["task.recovery_time=1.0", "world.pd_kp=250.0"]
    nominal = ["task.recovery_time=1.0"]
    both = play_seed_rows([(CHECKPOINT, soft), (CHECKPOINT, nominal), (CHECKPOINT, soft)])
    alone = [play_row(CHECKPOINT, soft), play_row(CHECKPOINT, nominal)]
    for row in (*both, *alone):
        row.pop("wall_seconds")
    assert both == [alone[0], alone[1], alone[0]]
    assert both[0]["momentum"] != both[1]["momentum"]  # the two worlds are two plays


@pytest.mark.parametrize(
    "args, message",
    [
        (["--recovery", "0"], "--recovery"),
        (["--set", "learner.eta=1"], "learner"),
        (["--set", "world.nope=1"], "nope"),
        (["--checkpoint", "best.npz"], "no seed_N/best.npz"),
    ],
)
def test_bad_input_is_a_clear_error(
    run: Path, args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) if args[0] == "--recovery" else _no_raise():
        code = main([str(run), "--perturbation", "nominal", *args])
        assert code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (run / "robustness").exists()


class _no_raise:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> bool:
        return False
