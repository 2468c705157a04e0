"""Shared fixtures: the HOAP-2 and two example-robot-data humanoids.

numpy's BLAS is pinned to one thread here, before numpy is first imported, as the command
line does (``hoapcom.entry``) and every Ray worker (``hoapcom.app.ray_backend.WORKER_ENV``):
the controller's matrix products round differently with another thread count, so the tests'
in-process plays have the bits of the command line's and of Ray's.
"""

from __future__ import annotations

import os
import sys

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
if "numpy" in sys.modules:  # pragma: no cover - a plugin imported numpy first
    import warnings

    warnings.warn("numpy was imported before conftest.py pinned its BLAS threads", stacklevel=1)

from pathlib import Path  # noqa: E402

import example_robot_data as erd  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from hoapcom.robot import Robot, SoleRect, load_hoap2  # noqa: E402

REPO = Path(__file__).resolve().parents[1]

# The robots are loaded once for the whole test package (``scope="package"`` on this, the
# top-level package's conftest) and never modified by the tests.


@pytest.fixture(scope="package")
def hoap2() -> Robot:
    return load_hoap2()


def _erd_urdf(name: str) -> Path:
    return Path(erd.load(name).urdf)


@pytest.fixture(scope="package")
def talos() -> Robot:
    return Robot.from_urdf(
        _erd_urdf("talos"),
        feet=("left_sole_link", "right_sole_link"),
        hand="gripper_right_base_link",
        sole_rects=SoleRect.centred(0.20, 0.10),
    )


@pytest.fixture(scope="package")
def romeo() -> Robot:
    return Robot.from_urdf(
        _erd_urdf("romeo"),
        feet=("l_sole", "r_sole"),
        hand="r_wrist",
        sole_rects=SoleRect.centred(0.20, 0.10),
    )


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20070410)
