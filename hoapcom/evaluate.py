"""``python -m hoapcom.evaluate``: play one deterministic punch episode with a policy.

The command line of :mod:`hoapcom.app.evaluate_cli`.
"""

from hoapcom.entry import job_imports, run_job, start_job

start_job(__name__)
with job_imports(__name__):
    from hoapcom.app.evaluate_cli import main

__all__ = ["main"]
run_job(main, __name__)
