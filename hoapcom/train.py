"""``python -m hoapcom.train``: train the CoM-velocity policy on the punch task.

The command line of :mod:`hoapcom.app.train_cli`.
"""

from hoapcom.entry import job_imports, run_job, start_job

start_job(__name__)
with job_imports(__name__):
    from hoapcom.app.train_cli import main

__all__ = ["main"]
run_job(main, __name__)
