"""``python -m hoapcom.compare``: compare finished runs: a table and learning curves.

The command line of :mod:`hoapcom.app.compare`.
"""

import os
import sys

if __name__ == "__main__":  # one thread for numpy's BLAS: the cores are PyBullet's
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")

from hoapcom.app.compare import main  # noqa: E402

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
