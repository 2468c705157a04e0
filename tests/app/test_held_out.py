"""python -m hoapcom.robustness --test-worlds / --sweep: held-out worlds and one-at-a-time sweeps,
the same with any worker count, the summary an independent count of the plays."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from hoapcom.sim.errors import SimConfigError
from hoapcom.sim.uncertainty import PARAMETERS

from hoapcom.app import held_out, policy_plays
from hoapcom.app.robustness import main

from ..conftest import REPO

SEEDS = REPO / "docs" / "results" / "repro"
# a short episode (the punch at 2 s, the policies acting from 1.64 s) keeps the plays cheap;
# the seeds and the worlds still differ
SHORT = [
    "--set", "task.episode_length=2.6", "--set", "task.punch_start=2.0",
    "--set", "task.reward_time_offset=1.5", "--recovery", "0.2",
]  # fmt: skip


@pytest.fixture
def run(tmp_path: Path) -> Path:
    r = tmp_path / "run"
    for s in (0, 1):
        (r / f"seed_{s}").mkdir(parents=True)
        shutil.copy(SEEDS / f"seed_{s}" / "checkpoint.npz", r / f"seed_{s}" / "checkpoint.npz")
    shutil.copy(SEEDS / "baseline.json", r / "baseline.json")
    return r


def _lines(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines() if x]


def test_held_out_worlds_are_the_same_with_one_and_two_workers(run: Path, tmp_path: Path) -> None:
    other = tmp_path / "other"
    shutil.copytree(run, other)
    assert main([str(run), "--test-worlds", "2", "--workers", "1", *SHORT]) == 0
    assert main([str(other), "--test-worlds", "2", "--workers", "2", *SHORT]) == 0
    a = _lines(run / "robustness" / "held_out" / "checkpoint.jsonl")
    b = _lines(other / "robustness" / "held_out" / "checkpoint.jsonl")
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_seconds"} for r in rows]  # noqa: E731
    assert strip(a) == strip(b)
    assert [(r["seed"], r["world"]) for r in a] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    assert a[0]["point"] == a[2]["point"] != a[1]["point"]  # every seed meets the same worlds
    assert a[0]["momentum"] != a[2]["momentum"]  # and the seeds differ
    assert a[0]["momentum"] != a[1]["momentum"]  # and the worlds differ
    assert not (run / "robustness" / "nominal_checkpoint.jsonl").exists()  # no perturbations

    summary = json.loads((run / "robustness" / "held_out" / "checkpoint.json").read_text())
    m = np.array([r["momentum"] for r in a])
    hold = json.loads((run / "baseline.json").read_text())["outcome"]["momentum"]
    assert summary["plays"] == 4 and summary["worlds"] == 2 and summary["seeds"] == [0, 1]
    assert summary["standing"] == sum(r["stands"] for r in a)
    assert summary["momentum_mean"] == pytest.approx(m.mean())
    assert summary["momentum_min"] == m.min() and summary["ratio_min"] == pytest.approx(
        m.min() / hold
    )
    assert summary["momentum_p10"] == pytest.approx(np.percentile(m, 10))
    assert summary["ranges"]["floor_stiffness"] == [0.5, 2.0]


def test_a_drawn_world_is_played_with_its_parameters(run: Path) -> None:
    assert main([str(run), "--test-worlds", "1", "--workers", "1", *SHORT]) == 0
    row = _lines(run / "robustness" / "held_out" / "checkpoint.jsonl")[0]
    kp = 300.0 * row["point"]["servo_stiffness"]
    assert f"world.pd_kp={kp!r}" in row["overrides"]
    assert f"world.floor_friction={row['point']['floor_friction']!r}" in row["overrides"]


def test_a_sweep_stops_each_seed_at_its_first_fall(run: Path, monkeypatch) -> None:
    """The sweep's bookkeeping, with plays that fall below a servo stiffness of 270 N m/rad
    for seed 0 and 250 for seed 1 (the physics is tested above)."""

    def fake(paths, overrides, config_path=None):
        kp = float(next(o for o in overrides if o.startswith("world.pd_kp="))[12:])
        seeds = [int(p.parent.name[5:]) for p in paths]
        return [{"seed": s, "stands": kp >= (270.0, 250.0)[s], "momentum": kp} for s in seeds]

    monkeypatch.setattr(policy_plays, "play_rows", fake)
    paths = [run / "seed_0" / "checkpoint.npz", run / "seed_1" / "checkpoint.npz"]
    out = held_out.play_sweep(run, paths, [], 4, parameters=["servo_stiffness"], workers=1)
    low = out["parameters"]["servo_stiffness"]["low"]
    values = [p["value"] for p in low["points"]]
    assert values == pytest.approx([0.8 ** (j / 4) for j in (1, 2, 3, 4)])
    # 0.8**0.5 * 300 = 268.3 < 270: seed 0 falls at the 2nd point, seed 1 (250) at the 4th
    assert low["first_fall"] == values[1] and low["seeds_standing_at_edge"] == 0
    assert [p["seeds_played"] for p in low["points"]] == [[0, 1], [0, 1], [1], [1]]
    high = out["parameters"]["servo_stiffness"]["high"]
    assert high["first_fall"] is None and high["seeds_standing_at_edge"] == 2
    assert json.loads((run / "robustness" / "sweep" / "checkpoint.json").read_text()) == out


def test_bad_counts_and_unknown_parameters_are_refused(run: Path, capsys) -> None:
    for args, message in (
        (["--test-worlds", "0"], "--test-worlds 0"),
        (["--sweep", "0"], "--sweep 0"),
        (["--test-worlds", "--workers", "0"], "--workers 0"),
    ):
        with pytest.raises(SystemExit):
            main([str(run), *args])
        assert message in capsys.readouterr().err
    assert main([str(run), "--test-worlds", "--set", "uncertainty.ball_mass=[1.2, 0.8]"]) == 2
    assert "low <= high" in capsys.readouterr().err
    with pytest.raises(SimConfigError, match="floor_friction"):
        held_out.play_sweep(run, [run / "seed_0" / "checkpoint.npz"], [], 1, parameters=["mu"])
    assert set(PARAMETERS) >= {"servo_stiffness", "floor_friction", "ball_gap"}


def test_seeds_sharing_one_world_play_as_each_alone(run: Path) -> None:
    """play_rows builds one PunchEnv for the seeds of a run: each play equals a fresh one."""
    paths = [run / "seed_0" / "checkpoint.npz", run / "seed_1" / "checkpoint.npz"]
    overrides = [o for o in SHORT if "=" in o] + ["task.recovery_time=0.2"]
    together = policy_plays.play_rows(paths, overrides)
    alone = [policy_plays.play_row(p, overrides) for p in paths]
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_seconds"} for r in rows]  # noqa: E731
    assert strip(together) == strip(alone) and together[0]["momentum"] != together[1]["momentum"]
