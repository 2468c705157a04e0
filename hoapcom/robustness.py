"""``python -m hoapcom.robustness``: play trained policies on perturbed simulations.

The command line of :mod:`hoapcom.app.robustness`.
"""

from hoapcom.entry import job_imports, run_job, start_job

start_job(__name__)
with job_imports(__name__):
    from hoapcom.app.robustness import main

__all__ = ["main"]
run_job(main, __name__)
