"""mkdocs hook: lay out the sources the way they are installed, for the API reference.

``sim/`` installs as ``hoapcom.sim`` and ``learn/`` as ``hoapcom.learn`` (``package-dir`` in
pyproject.toml); mkdocstrings reads sources from folders, so this builds ``build/api_src/hoapcom``
from symbolic links (the package's modules, plus ``sim`` and ``learn``) before the build.

Builds may run side by side (the site test and the screenshot test, each in its own process):
a tree that already holds the right links is left as it is, and a new one is laid out under a
name of this process' own and renamed into place, so no build reads a half-made tree.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
TREE = REPO / "build" / "api_src" / "hoapcom"


def expected_links(repo: Path = REPO) -> dict[str, Path]:
    """name -> target of every link the tree holds."""
    links = {e.name: e for e in (repo / "hoapcom").iterdir() if e.name != "__pycache__"}
    links.update({name: repo / name for name in ("sim", "learn")})
    return links


def _holds(tree: Path, links: dict[str, Path]) -> bool:
    try:
        entries = {e.name: e for e in tree.iterdir()}
    except FileNotFoundError:
        return False
    return set(entries) == set(links) and all(
        e.is_symlink() and Path(os.readlink(e)) == links[name] for name, e in entries.items()
    )


def lay_out(tree: Path = TREE, links: dict[str, Path] | None = None) -> None:
    """Make ``tree`` hold exactly ``links`` (default: the repository's), safe beside another
    process doing the same."""
    links = expected_links() if links is None else links
    if _holds(tree, links):
        return
    root = tree.parent  # build/api_src, renamed as a whole
    mine = root.with_name(f"{root.name}.{os.getpid()}")
    shutil.rmtree(mine, ignore_errors=True)
    (mine / tree.name).mkdir(parents=True)
    for name, target in links.items():
        (mine / tree.name / name).symlink_to(target)
    stale = root.with_name(f"{root.name}.stale.{os.getpid()}")
    if root.exists() and not _holds(tree, links):
        try:
            os.rename(root, stale)
        except FileNotFoundError:  # another build moved it first
            pass
    try:
        os.rename(mine, root)
    except OSError:  # another build put its tree in place first
        shutil.rmtree(mine, ignore_errors=True)
        if not _holds(tree, links):
            raise
    shutil.rmtree(stale, ignore_errors=True)


def on_startup(command: str, dirty: bool) -> None:
    lay_out()
