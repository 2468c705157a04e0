"""hoapcom.app.config: defaults, TOML and JSON files, --set overrides, unknown keys, validation."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hoapcom.learn import LearnerConfig
from hoapcom.sim.config import TaskConfig, WorldConfig

from hoapcom.app.config import RunConfig, RunConfigError
from hoapcom.app.sources import load_run_config, parse_override, parse_seeds
from hoapcom.control.balance import BalanceConfig


def test_defaults_are_the_papers() -> None:
    c = RunConfig()
    assert c.episodes == 3000 and c.seeds == (0, 1, 2, 3, 4)
    assert c.state_x_range_m == (-0.047, 0.047)
    assert c.moving_average_window == 50
    assert c.learner == LearnerConfig() and c.balance == BalanceConfig()
    assert c.world == WorldConfig() and c.task == TaskConfig()
    assert c.snapshot_times == (1.832, 2.868, 3.492, 3.705, 3.858)


def test_toml_file_sets_every_section(tmp_path: Path) -> None:
    f = tmp_path / "run.toml"
    f.write_text(
        "[run]\nepisodes = 10\nseeds = [3, 1]\ncheckpoint_every = 5\n"
        "state_x_range_m = [-0.04, 0.05]\n"
        "[learner]\neta = 0.1\nuse_critic = false\n"
        "[task]\nepisode_length = 4.0\n[world]\nservo = 'position'\n"
        "[balance]\nk_com = 10.0\n[balance.pid]\nk_c = 1.5\n"
    )
    c = load_run_config(f)
    assert c.episodes == 10 and c.seeds == (3, 1) and c.checkpoint_every == 5
    assert c.state_x_range_m == (-0.04, 0.05)
    assert c.learner.eta == 0.1 and c.learner.use_critic is False
    assert c.learner.sigma == LearnerConfig().sigma  # untouched fields keep their defaults
    assert c.task.episode_length == 4.0 and c.world.servo == "position"
    assert c.balance.k_com == 10.0 and c.balance.pid.k_c == 1.5
    assert c.balance.pid.k_p == BalanceConfig().pid.k_p


def test_set_overrides_win_over_the_file_and_parse_toml_values(tmp_path: Path) -> None:
    f = tmp_path / "run.toml"
    f.write_text("[learner]\neta = 0.1\n[run]\nepisodes = 10\n")
    c = load_run_config(
        f,
        [
            "learner.eta=0.02",
            "run.seeds=[7]",
            "world.servo=position",  # a bare word is a string
            "balance.pid.k_p = 3.0",
            "run.snapshot_times=[]",
        ],
    )
    assert c.learner.eta == 0.02 and c.episodes == 10 and c.seeds == (7,)
    assert c.world.servo == "position" and c.balance.pid.k_p == 3.0 and c.snapshot_times == ()
    assert parse_override("learner.use_critic=false") == {"learner": {"use_critic": False}}


@pytest.mark.parametrize(
    ("override", "names"),
    [
        ("learner.etaa=0.1", ["'etaa'", "[learner]", "eta", "sigma", "use_critic"]),
        ("task.episode_len=3", ["'episode_len'", "[task]", "episode_length"]),
        ("sim.episode_len=3", ["'episode_len'", "[sim]", "episode_length", "[world]"]),
        ("run.episode=3", ["'episode'", "[run]", "episodes", "checkpoint_every"]),
        ("balance.pid.kp=1", ["'kp'", "[balance.pid]", "k_p"]),
        ("train.episodes=3", ["[train]", "[run]", "[learner]", "[world]", "[task]"]),
    ],
)
def test_unknown_keys_are_named_with_the_valid_ones(override: str, names: list[str]) -> None:
    with pytest.raises(RunConfigError) as ei:
        load_run_config(None, [override])
    msg = str(ei.value)
    for n in names:
        assert n in msg, (n, msg)
    assert "--set" in msg


def test_unknown_field_in_a_file_names_the_file(tmp_path: Path) -> None:
    f = tmp_path / "bad.toml"
    f.write_text("[learner]\nsgima = 0.1\n")
    with pytest.raises(RunConfigError, match=r"bad\.toml.*unknown field 'sgima' in \[learner\]"):
        load_run_config(f)


@pytest.mark.parametrize(
    ("override", "pattern"),
    [
        ("run.episodes=0", r"RunConfig\.episodes = 0 is out of range"),
        ("run.episodes='ten'", r"episodes = 'ten'"),
        ("run.seeds=[1, 1]", r"seeds = \(1, 1\).*distinct"),
        ("run.seeds=[]", r"seeds"),
        ("run.checkpoint_every=0", r"checkpoint_every = 0"),
        ("run.state_x_range_m=[0.05, -0.05]", r"state_x_range_m.*low < high"),
        ("run.converge_fraction=1.5", r"converge_fraction"),
        ("learner.beta=1.5", r"\[learner\] LearnerConfig\.beta = 1\.5 .*>= 0 and < 1"),
        ("learner.sigma=-0.02", r"\[learner\] LearnerConfig\.sigma"),
        ("task.episode_length=3.0", r"\[task\] TaskConfig\.episode_length = 3\.0.*punch_start"),
        ("world.control_dt=0.004", r"learning_dt.*multiple of WorldConfig\.control_dt"),
        ("balance.k_com=-1", r"\[balance\] BalanceConfig\.k_com"),
    ],
)
def test_out_of_range_values_name_field_value_and_range(override: str, pattern: str) -> None:
    with pytest.raises(RunConfigError, match=pattern):
        load_run_config(None, [override])


def test_section_given_a_value_or_a_field_given_a_table_is_refused(tmp_path: Path) -> None:
    with pytest.raises(RunConfigError, match="is a field, not a section"):
        RunConfig.from_dict({"run": {"episodes": {"x": 1}}})
    with pytest.raises(RunConfigError, match=r"\[learner\] must be a table"):
        RunConfig.from_dict({"learner": 3})
    f = tmp_path / "syntax.toml"
    f.write_text("[run\nepisodes = 3\n")
    with pytest.raises(RunConfigError, match=r"cannot read config file .*syntax\.toml"):
        load_run_config(f)
    with pytest.raises(RunConfigError, match="does not exist"):
        load_run_config(tmp_path / "nope.toml")
    with pytest.raises(RunConfigError, match="section.field=value"):
        parse_override("learner.eta")
    with pytest.raises(RunConfigError, match="section.field"):
        parse_override("eta=0.1")


def test_to_dict_round_trips_through_json_and_a_config_json_file(tmp_path: Path) -> None:
    c = load_run_config(None, ["learner.eta=0.07", "task.episode_length=4.2", "run.seeds=[2,5]"])
    d = json.loads(json.dumps(c.to_dict()))
    assert set(d) == {"run", "learner", "world", "task", "balance", "uncertainty"}
    assert RunConfig.from_dict(d) == c
    (tmp_path / "config.json").write_text(json.dumps(d))
    assert load_run_config(tmp_path / "config.json") == c
    assert RunConfig.from_dict({}) == RunConfig()


def test_result_differences_flag_only_what_changes_learning() -> None:
    a = RunConfig()
    neutral = a.replace(episodes=10, seeds=(1,), checkpoint_every=7, eval_every=3)
    assert a.result_differences(neutral) == []
    b = load_run_config(None, ["learner.eta=0.1", "world.ball_mass=0.2", "balance.pid.k_c=1"])
    assert a.result_differences(b) == ["learner.eta", "world.ball_mass", "balance.pid.k_c"]
    c = a.replace(state_x_range_m=(-0.05, 0.05))
    assert a.result_differences(c) == ["run.state_x_range_m"]


def test_feature_differences_name_the_basis_and_scaling_fields_only() -> None:
    a = RunConfig()
    # what learning does with the features does not change what they are
    same = load_run_config(None, ["learner.eta=0.1", "learner.sigma=0.01", "run.episodes=5"])
    assert a.feature_differences(same) == []
    b = load_run_config(None, ["learner.n_basis_t=20", "learner.width_scale=0.5"])
    assert a.feature_differences(b) == ["learner.n_basis_t", "learner.width_scale"]
    c = a.replace(state_x_range_m=(-0.05, 0.05))
    assert c.feature_differences(a) == ["run.state_x_range_m"]


def test_parse_seeds() -> None:
    assert parse_seeds("0-4") == (0, 1, 2, 3, 4)
    assert parse_seeds("0,2, 5") == (0, 2, 5)
    assert parse_seeds("0-1,7") == (0, 1, 7)
    for bad in ("a", "3-1", "1,,2"):
        with pytest.raises(RunConfigError, match="--seeds"):
            parse_seeds(bad)


def test_a_run_from_zero_names_no_source_run_in_its_config() -> None:
    from hoapcom.app.config import RunConfig
    from hoapcom.app.sources import load_run_config

    d = RunConfig().to_dict()
    assert "init_from" not in d["run"] and "init_policy" not in d["run"]
    assert RunConfig.from_dict(d) == RunConfig()
    phase2 = load_run_config(None, ['run.init_from="runs/a"', 'run.init_policy="best.npz"'])
    d2 = phase2.to_dict()
    assert d2["run"]["init_from"] == "runs/a" and d2["run"]["init_policy"] == "best.npz"
    assert RunConfig.from_dict(d2) == phase2
    assert RunConfig().result_differences(phase2) == ["run.init_from", "run.init_policy"]


def test_an_older_run_folders_sim_section_reads_as_world_and_task(tmp_path: Path) -> None:
    f = tmp_path / "config.json"
    f.write_text(json.dumps({"sim": {"recovery_time": 1.0, "pd_kp": 250.0}}))
    c = load_run_config(f)
    assert c.task.recovery_time == 1.0 and c.world.pd_kp == 250.0
    assert load_run_config(None, ["sim.max_foot_tilt_deg=2"]).task.max_foot_tilt_deg == 2.0
    assert c.play_settings() == {"world": c.world.to_dict(), "task": c.task.to_dict()}


def test_every_field_is_documented() -> None:
    from hoapcom.configs import field_docs

    for cls in (RunConfig, LearnerConfig, WorldConfig, TaskConfig, BalanceConfig):
        docs = field_docs(cls)
        assert docs and all(d.doc for d in docs), cls
        assert "Fields:" in (cls.__doc__ or "")
    sigma = next(d for d in field_docs(LearnerConfig) if d.name == "sigma")
    assert sigma.unit == "m/s" and sigma.default == 0.02 and sigma.allowed == "> 0"


def test_a_huge_seed_range_is_refused_before_it_is_built() -> None:
    from hoapcom.app.sources import parse_seeds

    with pytest.raises(RunConfigError, match="at most 1000") as err:
        parse_seeds("0-100000000000000")
    assert err.value.field == "run.seeds"
    assert len(parse_seeds("0-999")) == 1000


def test_the_presets_are_the_files_of_the_presets_folder_each_with_its_help_line() -> None:
    from importlib.resources import files

    from hoapcom.app.sources import PRESETS, preset_config

    folder = files("hoapcom.app").joinpath("presets")
    names = sorted(e.name[: -len(".toml")] for e in folder.iterdir() if e.name.endswith(".toml"))
    assert sorted(PRESETS) == names and "cmaes" in names
    for name, what in PRESETS.items():
        first = folder.joinpath(f"{name}.toml").read_text(encoding="utf-8").splitlines()[0]
        assert first == f"#: {what}" and len(what) > 20
        preset_config(name)  # each loads
