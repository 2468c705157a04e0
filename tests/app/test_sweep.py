"""python -m hoapcom.sweep: one run folder per point, resume, the table and figure, bad files.

The runs use the shortened task of tests/app/test_train.py (episodes of 1.6 s) with one
generation of 4 candidates per point and one seed.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hoapcom.app.sweep import SweepError, load_sweep, run_sweep
from hoapcom.app.sweep_cli import main

from .test_train import REPO

TINY = """
[sweep]
preset = "cmaes"
seeds = [0]
x = "learner.sigma"

[set]
task.punch_start = 1.0
task.episode_length = 1.6
task.reward_time_offset = 0.5
task.recovery_time = 0.5
run.snapshot_times = []
learner.t_low = 0.5
learner.t_high = 1.6
learner.population = 4
run.episodes = 4

[grid]
learner.sigma = [0.01, 0.02]
"""


def _write(tmp_path: Path, text: str, name: str = "tiny.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _sittings(folder: Path) -> list[dict]:
    return [json.loads(line) for line in (folder / "sittings.jsonl").read_text().splitlines()]


@pytest.mark.slow
def test_a_sweep_trains_its_points_and_the_same_command_resumes_it(tmp_path: Path) -> None:
    path = _write(tmp_path, TINY)
    sweep = load_sweep(path)
    names = [p.name for p in sweep.points]
    assert names == ["point_000_sigma=0.01", "point_001_sigma=0.02"]
    out = tmp_path / "out"
    calls = []

    def stop_in_the_second_point(seed: int, generation: int) -> None:
        calls.append(generation)
        if len(calls) == 2:  # point 1's generation is checkpointed, its evaluation not done
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sweep, out, progress=False, figures=False, on_episode=stop_in_the_second_point)
    first, second = out / names[0], out / names[1]
    assert (first / "summary.json").is_file()
    assert (second / "seed_0" / "checkpoint.npz").is_file()
    assert not (second / "summary.json").exists()

    args = [str(path), "--out", str(out), "--no-progress", "--no-figures", "--workers", "1"]
    assert main(args) == 0
    assert len(_sittings(first)) == 1  # finished before: skipped
    assert [s["interrupted"] for s in _sittings(second)] == [True, False]  # resumed
    cfg = json.loads((second / "config.json").read_text())
    assert cfg["learner"]["sigma"] == 0.02 and cfg["run"]["seeds"] == [0]

    lines = (out / "sweep.csv").read_text().splitlines()
    header = lines[0].split(",")
    rows = [dict(zip(header, line.split(","), strict=True)) for line in lines[1:]]
    assert [r["learner.sigma"] for r in rows] == ["0.01", "0.02"]
    assert [r["folder"] for r in rows] == names
    for r, folder in zip(rows, (first, second), strict=True):
        s = json.loads((folder / "summary.json").read_text())
        assert r["status"] == "done" and float(r["ratio_mean"]) == s["ratio"]
        assert float(r["ratio_std"]) == 0.0  # one seed
    assert json.loads((out / "sweep.json").read_text())["fields"] == ["learner.sigma"]
    from PIL import Image

    assert (out / "sweep.pdf").stat().st_size > 0
    with Image.open(out / "sweep.png") as im:
        assert round(im.info["dpi"][0]) == 300

    assert main(args) == 0  # nothing left to do: both skipped
    assert len(_sittings(second)) == 2


BAD = [
    ("[grid]\nlearner.sigmaa = [0.01]\n", "learner.sigmaa"),
    ("[grid]\nlearner.population = [1, 4]\n", "learner.population"),
    ("[grid]\nlearner.sigma = 0.01\n", "learner.sigma"),
    ("[sweep]\nx = 'learner.eta'\n[grid]\nlearner.sigma = [0.01]\n", "sweep.x"),
    ("[sweep]\nbogus = 1\n[grid]\nlearner.sigma = [0.01]\n", "sweep.bogus"),
    ("[set]\ntask.episode_lenght = 2.0\n[grid]\nlearner.sigma = [0.01]\n", "task.episode_lenght"),
    ("[sweep]\nsamples = 2\n[random]\nlearner.sigma = { normal = [0, 1] }\n", "learner.sigma"),
    ("[sweep]\nsamples = 2\n[random]\nlearner.sigma = { uniform = [2, 1] }\n", "learner.sigma"),
    ("[random]\nlearner.sigma = { uniform = [0.01, 0.02] }\n", "sweep.samples"),
    ("[grid]\nlearner.sigma = [0.01]\n[random]\nlearner.eta = { choice = [1] }\n", "grid"),
    ("[grid]\nrun.seeds = [[0], [1]]\n", "run.seeds"),
]


@pytest.mark.parametrize(("text", "field"), BAD)
def test_a_bad_sweep_file_is_a_typed_error_naming_the_field(
    tmp_path: Path, text: str, field: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(SweepError) as info:
        load_sweep(path)
    assert info.value.field == field
    out = tmp_path / "out"
    assert main([str(path), "--out", str(out)]) == 2
    assert field in capsys.readouterr().err
    assert not out.exists()  # nothing runs


def test_random_points_are_drawn_reproducibly_within_their_ranges(tmp_path: Path) -> None:
    text = (
        "[sweep]\nsamples = 5\nsample_seed = 3\n[random]\n"
        "learner.sigma = { log_uniform = [0.003, 0.03] }\n"
        "learner.population = { choice = [8, 16] }\n"
        "task.recovery_time = { uniform = [0.5, 1.5] }\n"
    )
    a, b = load_sweep(_write(tmp_path, text)), load_sweep(_write(tmp_path, text, "again.toml"))
    assert [p.values for p in a.points] == [p.values for p in b.points]
    assert len(a.points) == 5 and a.x == "task.recovery_time"
    for p in a.points:
        assert 0.003 <= p.values["learner.sigma"] <= 0.03
        assert p.config.learner.population == p.values["learner.population"] in (8, 16)
        assert p.config.task.recovery_time == p.values["task.recovery_time"]
        assert p.name.startswith(f"point_{p.index:03d}_sigma=")


def test_the_shipped_population_sigma_sweep(capsys: pytest.CaptureFixture[str]) -> None:
    path = REPO / "configs" / "sweeps" / "population_sigma.toml"
    sweep = load_sweep(path)
    assert sweep.fields == ("learner.population", "learner.sigma") and sweep.x == "learner.sigma"
    assert len(sweep.points) == 9
    for p in sweep.points:
        assert p.config.learner.kind == "cmaes" and p.config.seeds == (0, 1, 2)
        assert p.config.task.recovery_time == 1.0  # the preset's rule
    assert main([str(path), "--dry-run"]) == 0
    assert "point_004_population=16_sigma=0.01" in capsys.readouterr().out
