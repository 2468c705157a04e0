"""mkdocs hook: lay out the sources the way they are installed, for the API reference.

``sim/`` installs as ``hoapcom.sim`` and ``learn/`` as ``hoapcom.learn`` (``package-dir`` in
pyproject.toml); mkdocstrings reads sources from folders, so this builds ``build/api_src/hoapcom``
from symbolic links (the package's modules, plus ``sim`` and ``learn``) before the build.
"""

from __future__ import annotations

import shutil
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
TREE = REPO / "build" / "api_src" / "hoapcom"


def on_startup(command: str, dirty: bool) -> None:
    if TREE.parent.exists():
        shutil.rmtree(TREE.parent)
    TREE.mkdir(parents=True)
    for entry in (REPO / "hoapcom").iterdir():
        if entry.name != "__pycache__":
            (TREE / entry.name).symlink_to(entry)
    for name in ("sim", "learn"):
        (TREE / name).symlink_to(REPO / name)
