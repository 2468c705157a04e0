"""Shared fixtures: the HOAP-2 and two example-robot-data humanoids."""

from __future__ import annotations

from pathlib import Path

import example_robot_data as erd
import numpy as np
import pytest

from hoapcom.robot import Robot, SoleRect, load_hoap2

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
