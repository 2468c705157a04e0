"""hoapcom.train with the episodic learners (learner.kind = pgpe | cmaes) on the real simulation.

The runs use the shortened task of tests/app/test_train.py (the punch at 1.0 s, episodes of 1.6 s)
with a 0.5 s stand after the episode and the heel rule on, and generations of 4 candidates.
"""

from __future__ import annotations

import json
import shutil
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hoapcom.learn import CheckpointError, load_checkpoint
from hoapcom.sim.episode import PunchEnv

from hoapcom.app import episodic_seed, train, train_cli
from hoapcom.app.checkpoints import read_seed_checkpoint
from hoapcom.app.config import RunConfig, RunConfigError
from hoapcom.app.evaluate_cli import main as evaluate_main
from hoapcom.app.events import BaselinePlayed, GenerationDone
from hoapcom.app.policy_plays import stand_rule
from hoapcom.app.progress import Progress
from hoapcom.app.sources import DEFAULT_PRESET, load_run_config, preset_config

from .test_train import SHORT, _rows, _spawn_train

POP = 4
GENS = 2
EPISODIC = [
    *SHORT,
    "task.recovery_time=0.5",
    "task.max_foot_tilt_deg=2.0",
    f"learner.population={POP}",
    "learner.n_basis_t=20",
    f"run.episodes={POP * GENS}",
    "run.seeds=[0]",
]


def _config(kind: str, *extra: str) -> RunConfig:
    return load_run_config(None, [*EPISODIC, f"learner.kind={kind!r}", *extra])


def _state(out: Path, seed: int = 0) -> dict[str, Any]:
    return load_checkpoint(out / f"seed_{seed}" / "checkpoint.npz")["learner"]


def _assert_same_run(a: Path, b: Path) -> None:
    sa, sb = _state(a), _state(b)
    assert sa["generation"] == sb["generation"] == GENS
    assert sa["theta"].tobytes() == sb["theta"].tobytes()  # bit for bit
    for k, v in sa["state"].items():
        if isinstance(v, np.ndarray):
            assert v.tobytes() == sb["state"][k].tobytes(), k
        else:
            assert v == sb["state"][k], k
    for name in ("metrics.csv", "seed_0/evals.csv"):
        ra, rb = _rows(a / name), _rows(b / name)
        assert len(ra) == len(rb) and [x.keys() for x in ra] == [y.keys() for y in rb], name
        # every logged number too (the tests pin numpy's BLAS to one thread, like the command
        # line and the Ray workers: tests/conftest.py)
        assert ra == rb, name


#: the learners run end to end: the kind and its extra settings (cmaes-tilt: the sole tilt as
#: a constraint, tight enough that some candidates violate it)
VARIANTS = {
    "cmaes": ("cmaes",),
    "pgpe": ("pgpe",),
    "cmaes-tilt": ("cmaes", "learner.tilt_constraint_deg=0.05"),
    "cmaes-restart": ("cmaes", f"learner.restart_episodes={POP}"),
}


#: the tilt constraint (not in any preset) runs with the slow tests, to keep the suite short
SLOW_VARIANTS = ("cmaes-tilt",)


@pytest.fixture(
    scope="module",
    params=[
        pytest.param(v, marks=pytest.mark.slow) if v in SLOW_VARIANTS else v
        for v in sorted(VARIANTS)
    ],
)
def run_1w(request: pytest.FixtureRequest, trained: Callable[[str], Path]) -> Path:
    return trained(request.param)


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], Path]:
    """The run of a variant (1 worker), trained once per module and only read by the tests."""
    runs: dict[str, Path] = {}

    def get(variant: str) -> Path:
        if variant not in runs:
            out = tmp_path_factory.mktemp(f"episodic_{variant}") / "one"
            cfg = _config(*VARIANTS[variant])
            train.run_training(cfg, out, progress=False, workers=1, figures=False)
            runs[variant] = out
        return runs[variant]

    return get


def _learner_only(run: Path) -> None:
    """The tests of what does not depend on the learner's options run for the plain learners
    only (the option variants cover training, resume and the reported plays)."""
    if run.parent.name.startswith(("episodic_cmaes-",)):
        pytest.skip("covered by the plain learners")


def _config_of(run: Path) -> RunConfig:
    """The configuration run was trained with (from its config.json)."""
    return RunConfig.from_dict(json.loads((run / "config.json").read_text()))


def _kind(run: Path) -> str:
    return json.loads((run / "config.json").read_text())["learner"]["kind"]


def test_run_folder_of_an_episodic_learner(run_1w: Path) -> None:
    kind = _kind(run_1w)
    rows = _rows(run_1w / "metrics.csv", drop=())
    assert [int(r["episode"]) for r in rows] == list(range(POP * GENS))
    # the candidates differ (a candidate whose fist does not reach the ball returns 0)
    assert len({r["return"] for r in rows}) > POP
    evals = _rows(run_1w / "seed_0" / "evals.csv", drop=())
    assert [int(r["episode"]) for r in evals] == [0, POP]  # the mean before each generation
    ck = read_seed_checkpoint(run_1w / "seed_0" / "checkpoint.npz")
    assert ck.episode == POP * GENS and ck.learner_state["kind"] == kind
    assert np.abs(ck.learner_state["theta"]).max() > 0.0  # the mean moved
    final = json.loads((run_1w / "seed_0" / "final_eval.json").read_text())
    assert final["episode"] == POP * GENS
    assert final["task"]["recovery_time"] == 0.5 and "sim" not in final
    # the paper's rule: no stand, no heel rule; the momentum is the episode's either way
    assert "paper_rule" in final
    paper = final["paper_rule"]
    assert paper["task_changes"] == {
        "recovery_time": 0.0,
        "max_foot_tilt_deg": 0.0,
        "min_zmp_margin": 0.0,
    }
    if not final["outcome"]["fell"]:
        assert paper["outcome"]["momentum"] == final["outcome"]["momentum"]
    s = json.loads((run_1w / "summary.json").read_text())
    assert s["learner"] == kind
    assert s["learned_momentum_mean"] == final["outcome"]["momentum"]
    assert s["training_episodes_total"] == POP * GENS and s["evaluation_episodes"] == GENS + 1
    assert s["final_policy_paper_rule"]["momentum_mean"] == paper["outcome"]["momentum"]
    assert set(s["episodes_to_ratio"]) == {"2.0", "2.3"}
    assert s["final_policy_rule"] == {
        "recovery_time": 0.5,
        "max_foot_tilt_deg": 2.0,
        "min_zmp_margin": 0.0,
    }


def test_the_paper_rule_and_the_judged_rule_switch_the_zmp_rule_off() -> None:
    # a run trained under the ZMP rule alone still has a paper-rule play, without it
    cfg = _config("cmaes", "task.recovery_time=0", "task.max_foot_tilt_deg=0")
    assert episodic_seed.paper_rule_config(cfg) is None
    zmp = cfg.replace(task=cfg.task.replace(min_zmp_margin=0.005))
    paper = episodic_seed.paper_rule_config(zmp)
    assert paper is not None and paper.task.min_zmp_margin == 0.0
    judged = load_run_config(None, stand_rule(0.5, 2.0), base=zmp)
    assert judged.task.min_zmp_margin == 0.0 and judged.task.max_foot_tilt_deg == 2.0


def test_two_workers_give_the_same_bits(run_1w: Path, tmp_path: Path) -> None:
    out = tmp_path / "two"
    train.run_training(_config_of(run_1w), out, progress=False, workers=2, figures=False)
    _assert_same_run(out, run_1w)
    a = json.loads((out / "summary.json").read_text())
    b = json.loads((run_1w / "summary.json").read_text())
    assert a["learned_momentum_per_seed"] == b["learned_momentum_per_seed"]


class _Interrupting(PunchEnv):
    """A PunchEnv that raises KeyboardInterrupt at its n-th reset: a kill mid-generation."""

    resets_left = 0

    def reset(self, seed: int | None = None) -> np.ndarray:
        type(self).resets_left -= 1
        if type(self).resets_left == 0:
            raise KeyboardInterrupt
        return super().reset(seed)


def _interrupting_env(config: RunConfig) -> PunchEnv:
    return _Interrupting(config.task, config.balance, config.world)


def test_interrupted_in_a_generation_then_resumed_gives_the_same_bits(
    run_1w: Path, tmp_path: Path
) -> None:
    out = tmp_path / "int"
    cfg = _config_of(run_1w)
    # the hold baseline, then generation 1 (1 mean + 4 candidates), then 2 plays into gen 2
    _Interrupting.resets_left = 1 + (1 + POP) + 3
    with pytest.raises(KeyboardInterrupt):
        train.run_training(cfg, out, progress=False, env_factory=_interrupting_env)
    assert _state(out)["generation"] == 1  # the checkpoint of generation 1
    assert len(_rows(out / "seed_0" / "metrics.csv")) == POP
    train.run_training(cfg, out, resume=True, progress=False, figures=False)
    _assert_same_run(out, run_1w)


@pytest.mark.slow
def test_killed_cli_run_resumes_to_the_same_bits(run_1w: Path, tmp_path: Path) -> None:
    out = tmp_path / "kill"
    kind = _kind(run_1w)
    # the preset whose fields are the defaults, which _config() builds on
    args = [
        "--preset",
        "paper",
        "--out",
        str(out),
        "--no-progress",
        "--workers",
        "2",
        "--no-figures",
    ]
    for s in [*EPISODIC, f"learner.kind={kind!r}"]:
        args += ["--set", s]
    learner = _config_of(run_1w).learner
    args += ["--set", f"learner.tilt_constraint_deg={learner.tilt_constraint_deg!r}"]
    args += ["--set", f"learner.restart_episodes={learner.restart_episodes!r}"]
    proc = _spawn_train(args)
    log = out / "seed_0" / "metrics.csv"
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and proc.poll() is None:
        if log.is_file() and len(log.read_text().splitlines()) > POP:  # generation 1 is done
            break
        time.sleep(0.05)
    time.sleep(1.0)  # into generation 2
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert train_cli.main(["--resume", str(out), "--no-progress", "--workers", "1"]) == 0
    _assert_same_run(out, run_1w)


def test_a_run_of_one_kind_resumed_as_another_is_refused(run_1w: Path, tmp_path: Path) -> None:
    _learner_only(run_1w)
    other = "pgpe" if _kind(run_1w) == "cmaes" else "cmaes"
    with pytest.raises(RunConfigError, match="learner.kind"):
        train.run_training(
            _config_of(run_1w),
            run_1w,
            resume=True,
            resume_overrides=lambda c: c.replace(
                learner=c.learner.replace(kind=other, tilt_constraint_deg=0.0, restart_episodes=0)
            ),
            progress=False,
        )
    # a checkpoint file of one kind under a config of the other: a typed error naming both
    ck = read_seed_checkpoint(run_1w / "seed_0" / "checkpoint.npz")
    ck.config = ck.config.replace(
        learner=ck.config.learner.replace(kind=other, tilt_constraint_deg=0.0, restart_episodes=0)
    )
    with pytest.raises(CheckpointError, match=f"learner.kind = '{other}'"):
        ck.learner()


def test_evaluate_plays_an_episodic_checkpoint_like_the_final_evaluation(
    run_1w: Path, tmp_path: Path
) -> None:
    _learner_only(run_1w)
    code = evaluate_main(
        ["--policy", str(run_1w / "seed_0" / "checkpoint.npz"), "--out", str(tmp_path / "e")]
    )
    assert code == 0
    s = json.loads((tmp_path / "e" / "summary.json").read_text())
    final = json.loads((run_1w / "seed_0" / "final_eval.json").read_text())
    assert s["momentum"] == final["outcome"]["momentum"]
    assert s["trajectory"] == final["trajectory"]


def test_extending_a_finished_run_continues_its_generations(run_1w: Path, tmp_path: Path) -> None:
    _learner_only(run_1w)
    import shutil

    out = tmp_path / "ext"
    shutil.copytree(run_1w, out)
    cfg = _config_of(run_1w)
    train.run_training(
        cfg,
        out,
        resume=True,
        resume_overrides=lambda c: c.replace(episodes=POP * (GENS + 1)),
        progress=False,
        figures=False,
    )
    assert _state(out)["generation"] == GENS + 1
    assert _rows(out / "metrics.csv")[: POP * GENS] == _rows(run_1w / "metrics.csv")


def test_episodes_round_up_to_whole_generations() -> None:
    cfg = _config("cmaes", f"run.episodes={POP * GENS - 1}")
    assert cfg.generations == GENS and cfg.episodes_to_train == POP * GENS


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ("learner.population=1", "learner.population"),
        ("learner.sigma=0.0", "learner.sigma"),
        ("learner.sigma=nan", "learner.sigma"),
        ("learner.kind='dqn'", "learner.kind"),
        ("run.eval_every=10", "run.eval_every"),
    ],
)
def test_bad_episodic_settings_are_typed_errors(override: str, field: str) -> None:
    with pytest.raises(RunConfigError) as info:
        load_run_config(None, [*EPISODIC, "learner.kind='cmaes'", override])
    assert info.value.field == field


def test_the_progress_bar_counts_episodes_and_shows_the_mean_policy() -> None:
    bar = Progress(total=40, initial=8, enabled=True, window=50)
    try:
        bar.handle(BaselinePlayed(0.035))
        mean = {"momentum": 0.07, "fell": False, "jumped": False}
        bar.handle(GenerationDone(0, 3, 24, 16, mean, 2))
        assert bar.bar.n == 24  # 8 done before, a generation of 16
        post = bar.bar.postfix
        assert "0.0700 kg m/s (2.00x)" in post and "fall/jump=2" in post and "gen=3" in post
        bar.handle(GenerationDone(0, 4, 40, 16, {"momentum": 0.05, "fell": True}, 1))
        assert bar.bar.n == 40 and "falls" in bar.bar.postfix and "fall/jump=3" in bar.bar.postfix
    finally:
        bar.close()


def test_best_npz_replays_the_best_standing_play_bit_for_bit(run_1w: Path, tmp_path: Path) -> None:
    best = json.loads((run_1w / "seed_0" / "best_eval.json").read_text())
    assert best["play"] in ("candidate", "mean") and "largest ball momentum" in best["selection"]
    plays = _rows(run_1w / "metrics.csv", drop=()) + _rows(run_1w / "seed_0" / "evals.csv", drop=())
    standing = [float(r["momentum"]) for r in plays if r["fell"] == "0" and r["jumped"] == "0"]
    assert best["evaluation"]["momentum"] == max(standing)
    code = evaluate_main(
        ["--policy", str(run_1w / "seed_0" / "best.npz"), "--out", str(tmp_path / "b")]
    )
    assert code == 0
    s = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert s["momentum"] == best["evaluation"]["momentum"]  # deterministic: the same play
    summary = json.loads((run_1w / "summary.json").read_text())
    assert summary["best_evaluated_policy"]["per_seed"]["0"]["momentum"] == s["momentum"]


def test_presets() -> None:
    from hoapcom.app.config import RunConfig

    assert DEFAULT_PRESET == "cmaes"
    assert preset_config("paper") == RunConfig()  # the paper's protocol: the defaults
    cma, pgpe = preset_config("cmaes"), preset_config("pgpe")
    assert cma.learner.kind == "cmaes" and pgpe.learner.kind == "pgpe"
    assert cma.task == pgpe.task  # the same rule ...
    assert cma.task.recovery_time == 1.0 and cma.task.max_foot_tilt_deg == 2.0
    # ... in the same world, the default's robot with its fixed links merged
    assert cma.world == pgpe.world.replace(merge_fixed_links=True)
    # ... seeds; the default: 30 generations of global search, the restart, 20 of local search
    assert cma.run_dict() == {**pgpe.run_dict(), "episodes": 800}
    assert cma.learner.restart_episodes == 30 * cma.learner.population
    assert cma.episodes_to_train == 800 == (30 + 20) * cma.learner.population
    assert pgpe.episodes_to_train == 1008  # PGPE's: the earlier default's global search
    differ = {k for k, v in cma.learner.to_dict().items() if pgpe.learner.to_dict()[k] != v}
    # ... and the basis, cut in time for the default
    assert differ == {"kind", "cmaes_covariance", "restart_episodes", "t_support"}
    assert cma.learner.t_support == 2.0
    assert not cma.init_from and "init_from" not in cma.to_dict()["run"]
    # the robust preset: the default, with every local-phase candidate on 3 drawn worlds
    rob = preset_config("robust")
    assert rob.replace(uncertainty=cma.uncertainty) == cma
    u = rob.uncertainty
    assert (u.worlds, u.aggregate, u.from_episodes) == (3, "mean", cma.learner.restart_episodes)


def test_the_cli_names_the_presets_and_refuses_one_on_resume(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit):
        train_cli.main(["--help"])
    out = capsys.readouterr().out
    for name in ("cmaes", "pgpe", "robust", "paper"):
        assert name in out
    assert "(default: cmaes)" in " ".join(out.split())
    code = train_cli.main(["--resume", str(tmp_path), "--preset", "paper"])
    assert code == 2 and "a preset only starts new runs" in capsys.readouterr().err


def test_compare_gives_the_final_and_the_best_standing_play_a_row(
    run_1w: Path, tmp_path: Path
) -> None:
    """The comparison table: the run's summary numbers, and robustness counted per policy file."""
    _learner_only(run_1w)
    from hoapcom.app import compare

    run = tmp_path / "run"
    shutil.copytree(run_1w, run)
    (run / "robustness").mkdir()
    lines = [{"seed": 0, "stands": True}, {"seed": 1, "stands": False}]
    text = "\n".join(json.dumps(x) for x in lines) + "\n"
    (run / "robustness" / "nominal_checkpoint.jsonl").write_text(text)
    (run / "robustness" / "nominal_best.jsonl").write_text(text.replace("false", "true"))
    (run / "robustness" / "held_out").mkdir()
    held = {"worlds": 2, "test_seed": 7, "plays": 4, "standing": 3, "ratio_mean": 2.2}
    (run / "robustness" / "held_out" / "checkpoint.json").write_text(json.dumps(held))
    row = compare.run_row(run)
    summary = json.loads((run / "summary.json").read_text())
    assert row["ratio_mean"] == pytest.approx(summary["ratio"])
    assert (
        row["robustness"]["standing"] == 1
        and row["best_standing_play"]["robustness"]["standing"] == 2
    )
    best = summary["best_evaluated_policy"]
    assert row["best_standing_play"]["ratio_mean"] == pytest.approx(best["ratio"])
    table = compare.table([row])
    final_line, best_line = table.splitlines()[2:4]
    assert final_line.startswith(f"| {_kind(run)}, final policy |") and "| 1/2 |" in final_line
    assert final_line.endswith("| 3/4, 2.20x |") and best_line.endswith("| n/a |")
    assert best_line.startswith(f"| {_kind(run)}, best standing play |")
    assert f"{best['ratio']:.2f}x" in best_line and "| 2/2 |" in best_line


def test_a_tilt_constrained_run_plays_its_candidates_without_the_heel_rule() -> None:
    from hoapcom.app.episodic_seed import judged, training_config
    from hoapcom.app.rollouts import Play

    plain = _config("cmaes")
    assert training_config(plain) is plain
    cons = _config("cmaes", "learner.tilt_constraint_deg=1.5")
    play_cfg = training_config(cons)
    assert play_cfg.task.max_foot_tilt_deg == 0.0 and cons.task.max_foot_tilt_deg == 2.0
    assert play_cfg.replace(task=cons.task) == cons  # nothing else changes
    assert "sole tilt <= 1.5 deg a constraint" in cons.describe()

    def play(tilt: float) -> Play:
        outcome = {"fell": False, "jumped": False, "momentum": 0.05, "foot_tilt_max_deg": tilt}
        return Play(outcome, {"t": [], "com_x_m": [], "action": [], "reward": []}, 0.0)

    # the run's heel rule (2 deg) judges what was played without it
    assert judged(cons, play(2.5)).outcome["fell"] is True
    assert judged(cons, play(2.5)).outcome["momentum"] == 0.05
    assert judged(cons, play(1.9)).outcome["fell"] is False
    assert judged(plain, play(2.5)).outcome["fell"] is False  # played by the rule already


def test_a_restart_leaves_the_generations_before_it_alone_and_starts_at_the_best_play(
    tmp_path: Path, trained: Callable[[str], Path]
) -> None:
    """cmaes with learner.restart_episodes = POP: generation 0 is the plain run's bit for bit;
    the mean played at generation 1 is the best standing play of generation 0."""
    plain, restarted = trained("cmaes"), trained("cmaes-restart")
    cfg = _config(*VARIANTS["cmaes-restart"])
    assert _config_of(restarted) == cfg and _config_of(plain) == _config("cmaes")
    a, b = _rows(plain / "metrics.csv"), _rows(restarted / "metrics.csv")
    assert a[:POP] == b[:POP] and a[POP:] != b[POP:]
    ck = read_seed_checkpoint(restarted / "seed_0" / "checkpoint.npz")
    learner = ck.learner()
    assert learner.restarts == [1]
    start = ck.learner_state["state"]["restart_thetas"][0]
    evals = _rows(restarted / "seed_0" / "evals.csv", drop=())
    stood = [
        r for r in _rows(restarted / "seed_0" / "metrics.csv", drop=())[:POP] if r["fell"] == "0"
    ]
    stood += [evals[0]] if evals[0]["fell"] == "0" else []
    best = max(stood, key=lambda r: float(r["momentum"]))
    # the mean of generation 1 is the restart point, and it plays like that best play
    assert float(evals[1]["momentum"]) == float(best["momentum"])
    assert start.shape == (learner.n,)

    # a finished run without the restart, resumed with the restart and the longer budget, is
    # the run with the restart from zero bit for bit (a global search continued by its local
    # phase: python -m hoapcom.train --resume RUN --set learner.restart_episodes=N --episodes M)
    migrated = tmp_path / "migrated"
    train.run_training(
        _config("cmaes", f"run.episodes={POP}"), migrated, progress=False, figures=False
    )

    def with_restart(stored: RunConfig, at: int = POP) -> RunConfig:
        assert stored.learner.restart_episodes == 0 and stored.episodes == POP
        extra = [f"learner.restart_episodes={at}", f"run.episodes={POP * GENS}"]
        return load_run_config(None, extra, base=stored)

    train.run_training(
        cfg, migrated, resume=True, resume_overrides=with_restart, progress=False, figures=False
    )
    _assert_same_run(restarted, migrated)
    assert read_seed_checkpoint(migrated / "seed_0" / "checkpoint.npz").learner().restarts == [1]
    for name, key in (("final_eval.json", "outcome"), ("best_eval.json", "evaluation")):
        a = json.loads((restarted / "seed_0" / name).read_text())
        b = json.loads((migrated / "seed_0" / name).read_text())
        a, b = a[key].get("outcome", a[key]), b[key].get("outcome", b[key])
        a.pop("wall_seconds", None), b.pop("wall_seconds", None)
        assert a == b, name
    # refused: another restart for a seed that has restarted, a restart before its episodes
    with pytest.raises(CheckpointError, match="already restarted at generation 1"):
        train.run_training(
            cfg,
            migrated,
            resume=True,
            resume_overrides=lambda c: c.replace(learner=c.learner.replace(restart_episodes=0)),
            progress=False,
            figures=False,
        )
    with pytest.raises(RunConfigError, match=r"configuration \(learner.sigma\)"):
        train.run_training(
            cfg,
            migrated,
            resume=True,
            resume_overrides=lambda c: c.replace(learner=c.learner.replace(sigma=0.5)),
            progress=False,
            figures=False,
        )
    late = tmp_path / "late"
    shutil.copytree(plain, late)  # 2 generations, no restart
    with pytest.raises(CheckpointError, match="lies before the 8 episodes"):
        train.run_training(
            cfg,
            late,
            resume=True,
            resume_overrides=lambda c: c.replace(learner=c.learner.replace(restart_episodes=POP)),
            progress=False,
            figures=False,
        )


def test_compare_tells_runs_of_one_learner_apart_by_their_seeds() -> None:
    from hoapcom.app.compare import _name

    row = {"learner": "cmaes", "seeds": [5, 6, 7, 8, 9]}
    assert _name(row, shared=False) == "cmaes"
    assert _name(row, shared=True) == "cmaes (seeds 5-9)"
    assert _name({"learner": "pgpe", "seeds": [0, 2]}, shared=True) == "pgpe (seeds 0, 2)"
    robust = {"learner": "cmaes", "seeds": [0, 1], "worlds": 3, "aggregate": "cvar"}
    assert _name(robust, shared=False) == "cmaes on 3 drawn worlds (cvar)"
    robust.update(cvar_fraction=0.5, worlds_from_episode=480)
    assert (
        _name(robust, shared=False)
        == "cmaes on 3 drawn worlds (cvar of the worst 0.5) from episode 480"
    )
    # one world per candidate has no aggregate to name
    one = {
        "learner": "cmaes",
        "seeds": [0],
        "worlds": 1,
        "aggregate": "min",
        "training_draw": "corners",
    }
    assert _name(one, shared=False) == "cmaes on 1 drawn corner world"
    # a training heel rule other than the judged 2 deg is named; the judged one and none are not
    for tilt, words in ((1.0, "cmaes, heel rule 1 deg"), (2.0, "cmaes"), (0.0, "cmaes")):
        row = {"learner": "cmaes", "seeds": [0], "rule": {"max_foot_tilt_deg": tilt}}
        assert _name(row, shared=False) == words
    # a training ZMP rule is named in millimetres; none (0, or a row written before it) is not
    for zmp, words in ((0.005, "cmaes, ZMP rule 5 mm"), (0.0, "cmaes")):
        row = {"learner": "cmaes", "seeds": [0], "rule": {"min_zmp_margin": zmp}}
        assert _name(row, shared=False) == words
    both = {"max_foot_tilt_deg": 1.0, "min_zmp_margin": 0.0125}
    assert _name({"learner": "cmaes", "seeds": [0], "rule": both}, shared=False) == (
        "cmaes, heel rule 1 deg, ZMP rule 12.5 mm"
    )


def test_a_run_with_another_balance_controller_says_so_in_its_line_and_its_name() -> None:
    from hoapcom.app.compare import _name

    plain = _config("cmaes")
    assert plain.controller_changes() == {}
    assert "balance." not in plain.describe()
    cfg = _config(
        "cmaes",
        "balance.compensation.measured_zmp_gain=0.5",
        "balance.pid.derivative_on_measurement=false",
    )
    changes = cfg.controller_changes()
    assert changes == {
        "balance.compensation.measured_zmp_gain": 0.5,
        "balance.pid.derivative_on_measurement": False,
    }
    assert "balance.compensation.measured_zmp_gain = 0.5" in cfg.describe()
    assert "balance.pid.derivative_on_measurement = False" in cfg.describe()
    row = {"learner": "cmaes", "seeds": [0], "controller": changes}
    assert _name(row, shared=False) == (
        "cmaes, balance.compensation.measured_zmp_gain = 0.5, "
        "balance.pid.derivative_on_measurement = False"
    )
    # a row written before the controller was recorded reads as the default controller
    assert _name({"learner": "cmaes", "seeds": [0]}, shared=False) == "cmaes"
