"""Writing an output file whole or not at all: :func:`atomic_path`, the one atomic writer of the
project (the run folder's tables and checkpoints, the videos, the replays). The learn package
keeps its own few lines so that it imports nothing of hoapcom."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_path"]


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary file beside ``path`` to write to (it ends in ``path``'s suffix, so a writer
    that picks the format by the name picks the right one); when the block ends without an
    error it is flushed to disk and replaces ``path``. An error (a full disk, a folder in the
    way) leaves no file under the final name, keeps the old file if there was one, and removes
    the temporary one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.is_dir():
        raise IsADirectoryError(21, "a folder is in the way of the file", str(path))
    fd, name = tempfile.mkstemp(
        prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent
    )
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        with tmp.open("rb+") as f:
            os.fsync(f.fileno())
        tmp.chmod(0o644)  # mkstemp creates 0600; these are ordinary output files
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise
