"""The jobs' entry points: a missing optional dependency names the extra to install."""

from __future__ import annotations

import sys

import pytest

from hoapcom.app.errors import MissingExtraError
from hoapcom.entry import entry_point
from hoapcom.errors import HoapcomError


@pytest.fixture
def app_module(tmp_path, monkeypatch):
    """A throwaway job module that imports tqdm, with tqdm made unimportable."""
    (tmp_path / "fake_job_cli.py").write_text("import tqdm\n\ndef main():\n    return 0\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(sys.modules, "tqdm", None)
    monkeypatch.delitem(sys.modules, "fake_job_cli", raising=False)
    return "fake_job_cli"


def test_imported_it_raises_a_typed_error_with_the_pip_command(app_module) -> None:
    with pytest.raises(MissingExtraError, match=r'pip install -e "\.\[train\]"') as err:
        entry_point(app_module, "hoapcom.train")
    assert isinstance(err.value, HoapcomError) and isinstance(err.value, ImportError)
    assert "python -m hoapcom.train needs tqdm" in str(err.value)


def test_run_as_a_script_it_exits_2_with_the_message(app_module, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        entry_point(app_module, "__main__")
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "needs tqdm, which is not installed" in err and "hoapcom[train]" in err


def test_an_unknown_missing_module_is_not_hidden(tmp_path, monkeypatch) -> None:
    (tmp_path / "broken_job_cli.py").write_text("import no_such_module_here\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ModuleNotFoundError, match="no_such_module_here"):
        entry_point("broken_job_cli", "hoapcom.train")


def test_a_dependency_imported_when_the_job_runs_is_named_too(tmp_path, monkeypatch, capsys):
    (tmp_path / "lazy_job_cli.py").write_text("def main():\n    import tqdm\n    return 0\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(sys.modules, "tqdm", None)
    with pytest.raises(SystemExit) as stop:
        entry_point("lazy_job_cli", "__main__")
    assert stop.value.code == 2
    assert 'pip install -e ".[train]"' in capsys.readouterr().err


def test_a_job_checks_the_train_extra_before_it_starts(monkeypatch, capsys, tmp_path) -> None:
    """Nothing is written: the check runs before the job is imported."""
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "cma" else real(name, *a)
    )
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as stop:
        entry_point("no_such_job_module_would_be_imported", "__main__")
    assert stop.value.code == 2
    assert "needs cma, which is not installed" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
