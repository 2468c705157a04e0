"""Atomic, pickle-free checkpoints in ``.npz`` format, and numpy Generator state helpers.

A payload is a (nested) dict whose leaves are numpy arrays or JSON values (str, int, float, bool,
None, lists). Arrays are stored as ``.npy`` members; everything else is one JSON string member
``__meta__`` that also records the format name and version. Loading uses
``np.load(allow_pickle=False)``. Tuples come back as lists; numpy scalars as Python numbers.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from hoapcom.learn.errors import CheckpointError, divergence

FORMAT_NAME = "hoapcom.learn.checkpoint"
FORMAT_VERSION = 1
_META_KEY = "__meta__"
_ARRAY_TAG = "__ndarray__"


def rng_state(rng: np.random.Generator) -> dict[str, Any]:
    """JSON-serialisable state of a Generator's bit generator (for bit-identical resume)."""
    state = rng.bit_generator.state
    return json.loads(json.dumps(state, default=_json_default))


def rng_from_state(state: dict[str, Any]) -> np.random.Generator:
    """Rebuild a Generator from :func:`rng_state` output; raises CheckpointError if malformed."""
    try:
        name = state["bit_generator"]
        bit_gen_cls = getattr(np.random, name)
        bit_gen = bit_gen_cls()
        bit_gen.state = state
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise CheckpointError(
            f"cannot restore the random generator state ({exc!r}); the checkpoint is corrupt or "
            "from another numpy: start a fresh run or use a checkpoint written by this version"
        ) from exc
    return np.random.Generator(bit_gen)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def _encode(obj: Any, path: str, arrays: dict[str, np.ndarray]) -> Any:
    """Replace arrays by tags (collected in arrays) and check every number is finite."""
    if isinstance(obj, np.ndarray):
        if obj.dtype.hasobject:
            raise CheckpointError(f"{path}: object arrays cannot be stored (no pickle)")
        if obj.dtype.kind in "fc" and not np.isfinite(obj).all():
            raise divergence(
                f"array '{path}' in the checkpoint payload",
                hint="refusing to write it; resume from the previous checkpoint with a lower "
                "step size",
            )
        key = f"arr_{len(arrays)}"
        arrays[key] = obj
        return {_ARRAY_TAG: key}
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            if not isinstance(k, str):
                raise CheckpointError(f"{path}: dict keys must be str, got {k!r}")
            if k == _ARRAY_TAG:
                raise CheckpointError(f"{path}: the key {_ARRAY_TAG!r} is reserved")
            out[k] = _encode(v, f"{path}/{k}", arrays)
        return out
    if isinstance(obj, list | tuple):
        return [_encode(v, f"{path}[{i}]", arrays) for i, v in enumerate(obj)]
    if isinstance(obj, float) and not math.isfinite(obj):
        raise divergence(
            f"value '{path}' in the checkpoint payload",
            hint="refusing to write it; resume from the previous checkpoint with a lower step size",
        )
    if obj is None or isinstance(obj, str | int | float | bool):
        return obj
    raise CheckpointError(
        f"{path}: cannot store a {type(obj).__name__}; use numpy arrays or JSON values"
    )


def _decode(obj: Any, arrays: dict[str, np.ndarray]) -> Any:
    if isinstance(obj, dict):
        if set(obj) == {_ARRAY_TAG}:
            try:
                return arrays[obj[_ARRAY_TAG]]
            except KeyError as exc:
                raise CheckpointError(f"checkpoint references missing array {exc}") from exc
        return {k: _decode(v, arrays) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_decode(v, arrays) for v in obj]
    return obj


def save_checkpoint(path: str | os.PathLike[str], payload: dict[str, Any]) -> Path:
    """Write payload to path atomically (temp file in the same dir, fsync, os.replace), zipped.

    Its own atomic writer, not the run folder's: the learn package does not import the jobs.

    Raises DivergenceError (nothing written) if any float array or number is non-finite, and
    CheckpointError if a value cannot be stored without pickle. Returns the path written.
    """
    path = Path(path)
    arrays: dict[str, np.ndarray] = {}
    tree = _encode(payload, "", arrays)
    meta = json.dumps({"format": FORMAT_NAME, "version": FORMAT_VERSION, "payload": tree})
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise CheckpointError(f"cannot write {path}: directory {directory} does not exist")
    members: dict[str, Any] = {_META_KEY: np.array(meta), **arrays}  # object dtypes refused above
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(f, **members)  # the JSON member is UTF-32: compresses ~10x
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp creates 0600; a checkpoint is an ordinary output file
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    try:  # make the rename durable; best effort (not possible on every platform)
        dir_fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return path
    try:
        os.fsync(dir_fd)
    except OSError:
        pass
    finally:
        os.close(dir_fd)
    return path


def load_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a checkpoint written by :func:`save_checkpoint`; returns the payload dict.

    Raises CheckpointError if the file is missing, corrupt, not a learn checkpoint, or of
    another format version.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(
            f"no checkpoint at {path}: check the run folder, or start a fresh run without resume"
        )
    try:
        with np.load(path, allow_pickle=False) as npz:
            if _META_KEY not in npz.files:
                raise CheckpointError(
                    f"{path} is an .npz file but not a learn checkpoint (no {_META_KEY} member): "
                    "point the resume option at a file written by save_checkpoint"
                )
            meta = json.loads(str(npz[_META_KEY][()]))
            arrays = {k: npz[k] for k in npz.files if k != _META_KEY}
    except CheckpointError:
        raise
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise CheckpointError(
            f"checkpoint {path} is corrupt or unreadable ({exc!r}): delete it and resume from an "
            "earlier checkpoint, or start a fresh run"
        ) from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
        raise CheckpointError(
            f"{path} is not a learn checkpoint (format is not {FORMAT_NAME!r}): point the resume "
            "option at a file written by save_checkpoint"
        )
    if meta.get("version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path} has checkpoint format version {meta.get('version')!r}, this code reads "
            f"version {FORMAT_VERSION}: use the matching hoapcom version or start a fresh run"
        )
    return _decode(meta.get("payload"), arrays)
