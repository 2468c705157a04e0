"""hoapcom.run_folder: checkpointed tables read into the current CSV columns."""

from __future__ import annotations

import pytest

from hoapcom.app.run_folder import EVAL_COLUMNS, table_rows

# evals.csv in its first format: what the oldest checkpoints hold
FIRST_EVAL_COLUMNS = ("seed", "episode", "return", "momentum", "fell", "jumped", "wall_seconds")


def test_table_rows_reorders_and_leaves_missing_columns_empty() -> None:
    table = {"columns": ["b", "a"], "rows": [[2, 1], [4, 3]]}
    assert table_rows(table, ("a", "c", "b")) == [[1, None, 2], [3, None, 4]]
    assert table_rows({"columns": ["a"], "rows": []}, ("a", "b")) == []


def test_table_rows_refuses_unknown_columns_and_ragged_rows() -> None:
    with pytest.raises(ValueError, match=r"unknown columns \['z'\]"):
        table_rows({"columns": ["a", "z"], "rows": []}, ("a",))
    with pytest.raises(ValueError, match="a row has 1 cells for 2 columns"):
        table_rows({"columns": ["a", "b"], "rows": [[1]]}, ("a", "b"))


def test_eval_columns_keep_the_first_version_as_a_subset() -> None:
    """Checkpoints of the first eval format must stay readable."""
    first = FIRST_EVAL_COLUMNS
    assert set(first) <= set(EVAL_COLUMNS)
    (row,) = table_rows({"columns": list(first), "rows": [list(first)]}, EVAL_COLUMNS)
    assert row == [c if c in first else None for c in EVAL_COLUMNS]


def test_play_records_of_both_layouts_are_recognised() -> None:
    """Records store the world and the task apart; older run folders kept them merged as
    ``sim``, and stay readable (resume, replays) without being rewritten."""
    from hoapcom.app.config import RunConfig
    from hoapcom.app.run_folder import same_play_settings

    c = RunConfig()
    new = {"episode": 3, **c.play_settings()}
    old = {"episode": 3, "sim": {**c.world.to_dict(), **c.task.to_dict()}}
    assert same_play_settings(new, c.play_settings())
    assert same_play_settings(old, c.play_settings())
    other = c.replace(task=c.task.replace(recovery_time=0.5)).play_settings()
    assert not same_play_settings(new, other) and not same_play_settings(old, other)


def test_baseline_is_current_only_for_the_settings_it_was_played_with(tmp_path) -> None:
    """baseline.json is replayed when the world, the task or the balance controller changed;
    a missing or unreadable file is not current."""
    import json

    from hoapcom.app.config import RunConfig
    from hoapcom.app.run_folder import RunFolder

    c = RunConfig()
    folder = RunFolder(tmp_path)
    assert not folder.baseline_current(c.baseline_settings())
    folder.baseline_json.write_text("{not json")
    assert not folder.baseline_current(c.baseline_settings())
    folder.baseline_json.write_text(json.dumps({"outcome": {}, **c.baseline_settings()}))
    assert folder.baseline_current(c.baseline_settings())
    gains = c.replace(balance=c.balance.replace(k_hand=c.balance.k_hand * 2))
    assert not folder.baseline_current(gains.baseline_settings())
    floor = c.replace(world=c.world.replace(floor_stiffness=c.world.floor_stiffness / 2))
    assert not folder.baseline_current(floor.baseline_settings())


def test_a_play_record_from_before_tasks_had_a_kind_is_the_punchs() -> None:
    from hoapcom.app.config import RunConfig
    from hoapcom.app.run_folder import same_play_settings

    c = RunConfig()
    old = c.play_settings()
    del old["task"]["kind"]
    assert same_play_settings(old, c.play_settings())
    other = c.replace(task=c.task.replace(kind="tests.sim.test_task:Reach")).play_settings()
    assert not same_play_settings(old, other)
