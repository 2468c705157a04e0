"""The ``python -m hoapcom.<job>`` entry points, in one place.

Each job's module (``hoapcom.train``, ``hoapcom.evaluate``, ...) imports its command line
statically (tools can follow it) between two calls: :func:`start_job` first, which, run as a
script, pins numpy's BLAS to one thread (the cores belong to PyBullet and to the rollout
workers) *before* numpy is imported; :func:`run_job` last, which, run as a script, runs the job
and exits with its code. Imported, the module only holds the job's ``main``. A job whose
optional dependencies are not installed (a core-only ``pip install -e .``) stops with a
:class:`~hoapcom.app.errors.MissingExtraError` that names the extra to install, exit code 2.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import NoReturn

from hoapcom.app.errors import MissingExtraError

BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
#: optional top-level modules the jobs import, and the extra that installs each; the jobs
#: (train, evaluate, robustness, compare, figures, sweep) all come with [train]
EXTRA_OF_MODULE = {
    "pybullet": "train",
    "matplotlib": "train",
    "tqdm": "train",
    "cma": "train",
    "tomli": "train",
    "gymnasium": "gym",
    "ray": "ray",
    "imageio": "video",
    "imageio_ffmpeg": "video",
    "meshcat": "viewer",
}
#: what every job needs, checked before it starts (and writes anything): the [train] extra
JOB_NEEDS = ("pybullet", "matplotlib", "tqdm", "cma")
EXIT_USAGE = 2


def start_job(caller: str) -> None:
    """Called first by a job's module: run as a script (``caller == "__main__"``), pin numpy's
    BLAS to one thread and check the [train] extra, before anything imports numpy or writes."""
    if caller != "__main__":
        return
    for var in BLAS_THREAD_VARS:
        os.environ.setdefault(var, "1")
    for module in JOB_NEEDS:
        if importlib.util.find_spec(module) is None:
            _missing_extra(ModuleNotFoundError(name=module), caller)


@contextmanager
def job_imports(caller: str) -> Iterator[None]:
    """Around a job module's (static) import of its command line: a missing optional module
    becomes a :class:`MissingExtraError` that names the extra (as a script: printed, exit 2)."""
    try:
        yield
    except ModuleNotFoundError as exc:
        _missing_extra(exc, caller)


def run_job(main: Callable[[], int], caller: str) -> None:
    """As a script, run the job and exit with its code; imported, do nothing. A dependency the
    job imports only when it needs it is named like the others."""
    if caller != "__main__":
        return
    with job_imports(caller):
        code = main()
    sys.exit(code)


def _missing_extra(exc: ModuleNotFoundError, caller: str) -> NoReturn:
    """Re-raise ``exc`` as a MissingExtraError naming the extra (script: print it, exit 2);
    a module no extra brings is not hidden."""
    missing = (exc.name or "").split(".")[0]
    extra = EXTRA_OF_MODULE.get(missing)
    if extra is None:
        raise exc
    job = _job_name(caller)
    err = MissingExtraError(
        f"python -m {job} needs {missing}, which is not installed: "
        f'pip install "hoapcom[{extra}]" (in a checkout: pip install -e ".[{extra}]")'
    )
    if caller != "__main__":
        raise err from exc
    print(f"{job}: error: {err}", file=sys.stderr)
    sys.exit(EXIT_USAGE)


def _job_name(caller: str) -> str:
    """``hoapcom.train`` for the module run as ``python -m hoapcom.train`` (or imported)."""
    if caller == "__main__":
        spec = getattr(sys.modules.get("__main__"), "__spec__", None)
        if spec is not None and spec.name:
            return str(spec.name)
    return caller
