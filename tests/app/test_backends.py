"""Where the workers run: backends as objects, named by --backend."""

from __future__ import annotations

import os

import pytest

from hoapcom.app.backends import BACKENDS, LocalBackend, RayBackend, backend_named
from hoapcom.app.config import RunConfig, RunConfigError
from hoapcom.app.rollouts import InProcessExecutor


def test_names_resolve_to_backends_and_unknown_ones_list_the_known() -> None:
    assert isinstance(backend_named("local"), LocalBackend)
    assert isinstance(backend_named("ray"), RayBackend)
    b = LocalBackend()
    assert backend_named(b) is b
    assert list(BACKENDS) == ["local", "ray"]
    with pytest.raises(RunConfigError, match="must be one of local, ray"):
        backend_named("slurm")


def test_the_local_backend_counts_this_machine_and_builds_the_local_pool() -> None:
    b = LocalBackend()
    assert b.cpus() == (os.cpu_count() or 1) and b.describe() == ""
    b.connect(None)  # nothing to reach
    ex = b.executor(RunConfig(), 1, None)
    try:
        assert isinstance(ex, InProcessExecutor) and ex.workers == 1
    finally:
        ex.close()
    assert RayBackend().describe() == " on Ray"


def test_the_local_backend_runs_no_jobs_without_workers() -> None:
    assert LocalBackend().run_jobs([], 2, lambda msg: None) == []
