"""The jobs' entry points: a missing optional dependency names the extra to install."""

from __future__ import annotations

import ast
import importlib
import sys

import pytest

from hoapcom.app.errors import MissingExtraError
from hoapcom.entry import job_imports, run_job, start_job
from hoapcom.errors import HoapcomError

from .conftest import REPO

JOBS = ("train", "evaluate", "compare", "figures", "robustness", "sweep")


@pytest.fixture
def fake_job(tmp_path, monkeypatch):
    """A throwaway job module that imports tqdm, with tqdm made unimportable."""
    (tmp_path / "fake_job_cli.py").write_text("import tqdm\n\ndef main():\n    return 0\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(sys.modules, "tqdm", None)
    monkeypatch.delitem(sys.modules, "fake_job_cli", raising=False)
    return "fake_job_cli"


def test_imported_it_raises_a_typed_error_with_the_pip_command(fake_job) -> None:
    with pytest.raises(MissingExtraError, match=r'pip install -e "\.\[train\]"') as err:
        with job_imports("hoapcom.train"):
            importlib.import_module(fake_job)
    assert isinstance(err.value, HoapcomError) and isinstance(err.value, ImportError)
    assert "python -m hoapcom.train needs tqdm" in str(err.value)


def test_run_as_a_script_it_exits_2_with_the_message(fake_job, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        with job_imports("__main__"):
            importlib.import_module(fake_job)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "needs tqdm, which is not installed" in err and "hoapcom[train]" in err


def test_an_unknown_missing_module_is_not_hidden(tmp_path, monkeypatch) -> None:
    (tmp_path / "broken_job_cli.py").write_text("import no_such_module_here\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ModuleNotFoundError, match="no_such_module_here"):
        with job_imports("hoapcom.train"):
            importlib.import_module("broken_job_cli")


def test_a_dependency_imported_when_the_job_runs_is_named_too(monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "tqdm", None)

    def main() -> int:
        import tqdm  # noqa: F401

        return 0

    with pytest.raises(SystemExit) as stop:
        run_job(main, "__main__")
    assert stop.value.code == 2
    assert 'pip install -e ".[train]"' in capsys.readouterr().err
    run_job(main, "hoapcom.train")  # imported: nothing runs


def test_a_job_checks_the_train_extra_before_it_starts(monkeypatch, capsys, tmp_path) -> None:
    """Nothing is written: the check runs before the job's command line is imported."""
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "cma" else real(name, *a)
    )
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as stop:
        start_job("__main__")
    assert stop.value.code == 2
    assert "needs cma, which is not installed" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
    start_job("hoapcom.train")  # imported: no check, no exit


@pytest.mark.parametrize("job", JOBS)
def test_each_job_imports_its_command_line_statically(job: str) -> None:
    """Tools that follow imports see the job's command line: a plain ``from ... import main``."""
    tree = ast.parse((REPO / "hoapcom" / f"{job}.py").read_text())
    found = [
        node.module
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom) and any(a.name == "main" for a in node.names)
    ]
    assert len(found) == 1 and found[0].startswith("hoapcom.app."), found
    main = importlib.import_module(f"hoapcom.{job}").main
    assert main is importlib.import_module(found[0]).main
