"""``python -m hoapcom.sweep SWEEP.toml``: train one run folder per point of a sweep.

The command line of :mod:`hoapcom.app.sweep_cli`.
"""

from hoapcom.entry import job_imports, run_job, start_job

start_job(__name__)
with job_imports(__name__):
    from hoapcom.app.sweep_cli import main

__all__ = ["main"]
run_job(main, __name__)
