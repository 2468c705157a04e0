"""Checkpoints: atomic npz round trip, RNG state, interrupted run == uninterrupted run, errors."""

from __future__ import annotations

import io
import json
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hoapcom.learn import (
    ActorCritic,
    CheckpointError,
    DivergenceError,
    LearnerConfig,
    LearnError,
    load_checkpoint,
    rng_from_state,
    rng_state,
    save_checkpoint,
)

from tests.learn import LinearQuadraticEnv

CFG = LearnerConfig(n_basis_x=4, n_basis_t=8, sigma=0.1, eta=1.0, alpha_v=0.3)


def _learner(seed: int) -> ActorCritic:
    return ActorCritic(CFG, np.random.default_rng(seed))


def _run(ac: ActorCritic, episodes: int) -> list[float]:
    env = LinearQuadraticEnv()
    return [ac.run_episode(env).episode_return for _ in range(episodes)]


def test_payload_round_trip(tmp_path: Path) -> None:
    payload = {
        "learner": {"theta": np.arange(5.0), "nested": {"k": np.eye(2, dtype=np.float32)}},
        "ints": np.arange(3, dtype=np.int64),
        "name": "run-1",
        "episode": 7,
        "scalar": np.float64(0.25),
        "flags": [True, None, 1.5, (1, 2)],
    }
    path = save_checkpoint(tmp_path / "ck.npz", payload)
    assert path == tmp_path / "ck.npz"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ck.npz"]  # no temp file left
    back = load_checkpoint(path)
    np.testing.assert_array_equal(back["learner"]["theta"], np.arange(5.0))
    assert back["learner"]["nested"]["k"].dtype == np.float32
    assert back["ints"].dtype == np.int64
    assert back["name"] == "run-1" and back["episode"] == 7 and back["scalar"] == 0.25
    assert back["flags"] == [True, None, 1.5, [1, 2]]
    with np.load(path, allow_pickle=False) as npz:  # plain npz, readable without pickle
        assert "__meta__" in npz.files


def test_learner_and_rng_round_trip_bit_identical(tmp_path: Path) -> None:
    ac = _learner(21)
    _run(ac, 30)
    save_checkpoint(tmp_path / "ck.npz", {"learner": ac.state_dict()})
    back = ActorCritic.from_state_dict(load_checkpoint(tmp_path / "ck.npz")["learner"])
    assert back.config == ac.config and back.episode == 30
    np.testing.assert_array_equal(back.theta, ac.theta)
    np.testing.assert_array_equal(back.w, ac.w)
    assert back.rng is not None and ac.rng is not None
    assert back.rng.bit_generator.state == ac.rng.bit_generator.state
    np.testing.assert_array_equal(back.rng.random(10), ac.rng.random(10))


@pytest.mark.parametrize("bit_generator", ["PCG64", "Philox", "SFC64", "MT19937"])
def test_generator_state_survives_json(tmp_path: Path, bit_generator: str) -> None:
    rng = np.random.Generator(getattr(np.random, bit_generator)(99))
    rng.normal(size=7)
    save_checkpoint(tmp_path / "r.npz", {"rng": rng_state(rng)})
    back = rng_from_state(load_checkpoint(tmp_path / "r.npz")["rng"])
    np.testing.assert_array_equal(back.normal(size=20), rng.normal(size=20))


def test_interrupted_run_equals_uninterrupted_run(tmp_path: Path) -> None:
    k, n = 40, 100
    whole = _learner(22)
    returns_whole = _run(whole, n)

    first = _learner(22)
    returns_a = _run(first, k)
    save_checkpoint(tmp_path / "ck.npz", {"learner": first.state_dict()})
    del first
    resumed = _learner(0)  # a fresh learner with another generator: the checkpoint's wins
    resumed.load_state_dict(load_checkpoint(tmp_path / "ck.npz")["learner"])
    returns_b = _run(resumed, n - k)

    assert returns_a + returns_b == returns_whole
    np.testing.assert_array_equal(resumed.theta, whole.theta)
    np.testing.assert_array_equal(resumed.w, whole.w)
    assert resumed.episode == whole.episode == n
    assert resumed.rng.bit_generator.state == whole.rng.bit_generator.state  # type: ignore[union-attr]


def test_non_finite_arrays_or_numbers_are_not_written(tmp_path: Path) -> None:
    good = tmp_path / "ck.npz"
    save_checkpoint(good, {"theta": np.zeros(3)})
    before = good.read_bytes()
    with pytest.raises(DivergenceError, match="theta"):
        save_checkpoint(good, {"theta": np.array([0.0, np.nan, 1.0])})
    with pytest.raises(DivergenceError, match="ret"):
        save_checkpoint(good, {"stats": {"ret": math.inf}})
    assert good.read_bytes() == before  # the previous checkpoint is intact
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ck.npz"]


def test_unstorable_values_are_refused(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="object"):
        save_checkpoint(tmp_path / "a.npz", {"x": np.array([{}, 1], dtype=object)})
    with pytest.raises(CheckpointError, match="set"):
        save_checkpoint(tmp_path / "a.npz", {"x": {1, 2}})
    with pytest.raises(CheckpointError, match="does not exist"):
        save_checkpoint(tmp_path / "nope" / "a.npz", {})
    assert not any(tmp_path.iterdir())


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_checkpoint(tmp_path / "missing.npz")


def test_truncated_and_garbage_files(tmp_path: Path) -> None:
    path = tmp_path / "ck.npz"
    save_checkpoint(path, {"learner": _learner(23).state_dict()})
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(path)
    path.write_bytes(b"not a zip file at all")
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(path)


def _rewrite_meta(path: Path, change: dict) -> None:
    with np.load(path, allow_pickle=False) as npz:
        members = {k: npz[k] for k in npz.files}
    meta = json.loads(str(members["__meta__"][()]))
    meta.update(change)
    members["__meta__"] = np.array(json.dumps(meta))
    np.savez(path, **members)


def test_wrong_format_or_version(tmp_path: Path) -> None:
    path = tmp_path / "ck.npz"
    np.savez(path, theta=np.zeros(3))  # a plain npz, not ours
    with pytest.raises(CheckpointError, match="not a learn checkpoint"):
        load_checkpoint(path)
    save_checkpoint(path, {"a": 1})
    _rewrite_meta(path, {"version": 999})
    with pytest.raises(CheckpointError, match="version 999"):
        load_checkpoint(path)
    save_checkpoint(path, {"a": 1})
    _rewrite_meta(path, {"format": "something.else"})
    with pytest.raises(CheckpointError, match="not a"):
        load_checkpoint(path)
    save_checkpoint(path, {"a": 1})
    buf = io.BytesIO()
    np.save(buf, np.array([{"x": 1}], dtype=object), allow_pickle=True)
    with zipfile.ZipFile(path, "a") as z:  # a pickled member must not be unpickled
        z.writestr("evil.npy", buf.getvalue())
    with pytest.raises(CheckpointError, match="corrupt") as err:
        load_checkpoint(path)
    assert "pickle" in str(err.value.__cause__)


def test_incompatible_state_dict_is_refused() -> None:
    d = _learner(24).state_dict()
    other = ActorCritic(CFG.replace(sigma=0.2))
    with pytest.raises(CheckpointError, match="sigma"):
        other.load_state_dict(d)
    ac = _learner(25)
    snap = ac.theta.copy()
    for bad in (
        {**d, "theta": np.zeros(5)},
        {**d, "w": np.full(32, np.nan)},
        {**d, "episode": -1},
        {**d, "version": 2},
        {**d, "format": "x"},
        {**d, "rng": {"bit_generator": "NoSuchBitGen"}},
    ):
        with pytest.raises(CheckpointError):
            ac.load_state_dict(bad)
        np.testing.assert_array_equal(ac.theta, snap)


def test_state_dict_mid_episode_is_refused() -> None:
    ac = _learner(26)
    ac.begin_episode()
    with pytest.raises(LearnError, match="between episodes"):
        ac.state_dict()


def test_a_checkpoint_written_before_a_field_existed_still_loads() -> None:
    # Checkpoints of earlier versions lack later LearnerConfig fields (e.g. sigma_final); their
    # defaults keep the old behaviour, so the state dict must still load into the same config.
    from hoapcom.learn import ActorCritic, LearnerConfig

    ac = ActorCritic(LearnerConfig(n_basis_x=3, n_basis_t=3), np.random.default_rng(0))
    d = ac.state_dict()
    for new_field in ("sigma_final", "sigma_decay_episodes", "step_follows_sigma"):
        del d["config"][new_field]
    back = ActorCritic.from_state_dict(d)
    assert back.config == ac.config
    ActorCritic(ac.config).load_state_dict(d)  # and into a learner built from today's config
