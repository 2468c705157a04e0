"""The ``python -m hoapcom.<job>`` entry points, in one place.

Each job's module (``hoapcom.train``, ``hoapcom.evaluate``, ...) is two lines that call
:func:`entry_point`. Run as a script, it pins numpy's BLAS to one thread (the cores belong to
PyBullet and to the rollout workers) *before* numpy is imported, then runs the job and exits with
its code; imported, it only hands back the job's ``main``.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable

BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def entry_point(app_module: str, caller: str) -> Callable[..., int]:
    """Return ``app_module.main``; when ``caller == "__main__"`` run it and exit instead."""
    if caller == "__main__":
        for var in BLAS_THREAD_VARS:
            os.environ.setdefault(var, "1")
    main: Callable[..., int] = importlib.import_module(app_module).main
    if caller == "__main__":
        sys.exit(main())
    return main
