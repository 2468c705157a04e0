"""``python -m hoapcom.compare``: compare finished runs: a table and learning curves.

The command line of :mod:`hoapcom.app.compare_cli`.
"""

from hoapcom.entry import job_imports, run_job, start_job

start_job(__name__)
with job_imports(__name__):
    from hoapcom.app.compare_cli import main

__all__ = ["main"]
run_job(main, __name__)
