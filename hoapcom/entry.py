"""The ``python -m hoapcom.<job>`` entry points, in one place.

Each job's module (``hoapcom.train``, ``hoapcom.evaluate``, ...) is two lines that call
:func:`entry_point`. Run as a script, it pins numpy's BLAS to one thread (the cores belong to
PyBullet and to the rollout workers) *before* numpy is imported, then runs the job and exits with
its code; imported, it only hands back the job's ``main``. A job whose optional dependencies
are not installed (a core-only ``pip install -e .``) stops with a
:class:`~hoapcom.app.errors.MissingExtraError` that names the extra to install, exit code 2.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from collections.abc import Callable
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


def entry_point(app_module: str, caller: str) -> Callable[..., int]:
    """Return ``app_module.main``; when ``caller == "__main__"`` run it and exit instead."""
    if caller == "__main__":
        for var in BLAS_THREAD_VARS:
            os.environ.setdefault(var, "1")
        for module in JOB_NEEDS:
            if importlib.util.find_spec(module) is None:
                _missing_extra(ModuleNotFoundError(name=module), app_module, caller)
    try:
        main: Callable[..., int] = importlib.import_module(app_module).main
    except ModuleNotFoundError as exc:
        _missing_extra(exc, app_module, caller)
    if caller == "__main__":
        try:
            code = main()
        except ModuleNotFoundError as exc:  # a dependency the job imports when it needs it
            _missing_extra(exc, app_module, caller)
        sys.exit(code)
    return main


def _missing_extra(exc: ModuleNotFoundError, app_module: str, caller: str) -> NoReturn:
    """Re-raise ``exc`` as a MissingExtraError naming the extra (script: print it, exit 2);
    a module no extra brings is not hidden."""
    missing = (exc.name or "").split(".")[0]
    extra = EXTRA_OF_MODULE.get(missing)
    if extra is None:
        raise exc
    job = _job_name(app_module, caller)
    err = MissingExtraError(
        f"python -m {job} needs {missing}, which is not installed: "
        f'pip install "hoapcom[{extra}]" (in a checkout: pip install -e ".[{extra}]")'
    )
    if caller != "__main__":
        raise err from exc
    print(f"{job}: error: {err}", file=sys.stderr)
    sys.exit(EXIT_USAGE)


def _job_name(app_module: str, caller: str) -> str:
    """``hoapcom.train`` for the module run as ``python -m hoapcom.train`` (or imported)."""
    if caller == "__main__":
        spec = getattr(sys.modules.get("__main__"), "__spec__", None)
        if spec is not None and spec.name:
            return str(spec.name)
    return caller if caller.startswith("hoapcom.") else app_module
