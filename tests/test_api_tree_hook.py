"""The site's API-tree hook (docs/hooks/api_tree.py): the links it lays out, a stale tree
rebuilt, a right one left alone, and builds side by side that all find a whole tree."""

from __future__ import annotations

import multiprocessing
import os
import runpy
from pathlib import Path
from types import SimpleNamespace

import pytest

HOOK = Path(__file__).resolve().parents[1] / "docs" / "hooks" / "api_tree.py"


def _hook() -> SimpleNamespace:
    return SimpleNamespace(**runpy.run_path(str(HOOK)))


@pytest.fixture
def repo(tmp_path: Path) -> Path:
    for d in ("hoapcom/app", "hoapcom/__pycache__", "sim", "learn"):
        (tmp_path / d).mkdir(parents=True)
    (tmp_path / "hoapcom" / "__init__.py").write_text("")
    return tmp_path


def _links(tree: Path) -> dict[str, str]:
    return {e.name: os.readlink(e) for e in tree.iterdir()}


def test_the_tree_links_the_package_and_the_two_installed_folders(repo: Path) -> None:
    hook = _hook()
    tree = repo / "build" / "api_src" / "hoapcom"
    hook.lay_out(tree, hook.expected_links(repo))
    assert _links(tree) == {
        "__init__.py": str(repo / "hoapcom" / "__init__.py"),
        "app": str(repo / "hoapcom" / "app"),
        "sim": str(repo / "sim"),
        "learn": str(repo / "learn"),
    }
    assert [p.name for p in (repo / "build").iterdir()] == ["api_src"]  # nothing left beside


def test_a_stale_tree_is_rebuilt_and_a_right_one_left_alone(repo: Path) -> None:
    hook = _hook()
    tree = repo / "build" / "api_src" / "hoapcom"
    tree.mkdir(parents=True)
    (tree / "gone.py").symlink_to(repo / "gone.py")  # a module since removed
    hook.lay_out(tree, hook.expected_links(repo))
    assert "gone.py" not in _links(tree) and "sim" in _links(tree)
    inode = tree.parent.stat().st_ino
    hook.lay_out(tree, hook.expected_links(repo))
    assert tree.parent.stat().st_ino == inode


def _lay_out_in_a_process(repo: str, start: object) -> None:
    hook = _hook()
    start.wait()  # type: ignore[attr-defined]
    tree = Path(repo) / "build" / "api_src" / "hoapcom"
    hook.lay_out(tree, hook.expected_links(Path(repo)))
    assert set(_links(tree)) == {"__init__.py", "app", "sim", "learn"}


def test_builds_side_by_side_each_find_a_whole_tree(repo: Path) -> None:
    ctx = multiprocessing.get_context("spawn")
    start = ctx.Event()
    procs = [ctx.Process(target=_lay_out_in_a_process, args=(str(repo), start)) for _ in range(6)]
    for p in procs:
        p.start()
    start.set()
    for p in procs:
        p.join(60)
    assert [p.exitcode for p in procs] == [0] * len(procs)
    assert [p.name for p in (repo / "build").iterdir()] == ["api_src"]
