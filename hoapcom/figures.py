"""``python -m hoapcom.figures``: rebuild a run folder's figures.

The command line of :mod:`hoapcom.app.figures`.
"""

from hoapcom.entry import job_imports, run_job, start_job

start_job(__name__)
with job_imports(__name__):
    from hoapcom.app.figures import main

__all__ = ["main"]
run_job(main, __name__)
