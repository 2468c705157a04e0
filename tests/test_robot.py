"""The HOAP-2 URDF against its data sheet ``urdf/hoap2_params.json`` (docs/robot.md)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from hoapcom.kinematics import Kinematics
from hoapcom.robot import HOAP2_GROUPS, Robot

from .conftest import REPO

PARAMS = REPO / "urdf" / "hoap2_params.json"


def test_counts_and_mass(hoap2: Robot) -> None:
    assert hoap2.n == 21
    assert abs(hoap2.mass - 7.16) < 0.01
    assert len(hoap2.group("legs")) == 12 and len(hoap2.group("arms")) == 8
    assert len(hoap2.group("waist")) == 1
    # every joint belongs to exactly one of legs/arms/waist
    allj = np.concatenate([hoap2.group(g) for g in ("legs", "arms", "waist")])
    assert sorted(allj.tolist()) == list(range(21))


def test_zero_pose_com_height(hoap2: Robot) -> None:
    kin = Kinematics(hoap2).update(np.zeros(21))
    sole_z = kin.position("l_sole")[2]
    assert abs(kin.position("r_sole")[2] - sole_z) < 1e-12
    assert abs((kin.com[2] - sole_z) - 0.290) < 0.003
    # the sheet's derived.poses.zero: CoM in the root frame (-0.0162, 0.0004, -0.0051), root
    # 0.2955 m above the sole
    np.testing.assert_allclose(kin.com, [-0.01618, 0.00036, -0.00511], atol=2e-4)
    assert abs(-sole_z - 0.2955) < 1e-9


def test_arms_down_com_height(hoap2: Robot) -> None:
    q = np.zeros(21)
    q[hoap2.joint_index("l_shoulder_pitch")] = math.pi / 2
    q[hoap2.joint_index("r_shoulder_pitch")] = math.pi / 2
    kin = Kinematics(hoap2).update(q)
    assert abs(kin.com[2] - kin.position("l_sole")[2] - 0.2765) < 0.002


def test_limits_match_sheet(hoap2: Robot) -> None:
    sheet = {j["name"]: j for j in json.loads(PARAMS.read_text())["joints"]}
    for i, name in enumerate(hoap2.joint_names):
        j = sheet[name]
        assert j["actuated_in_21dof"]
        assert hoap2.q_min[i] == pytest.approx(j["lower"], abs=1e-9), name
        assert hoap2.q_max[i] == pytest.approx(j["upper"], abs=1e-9), name
        assert hoap2.v_max[i] == pytest.approx(j["velocity"]), name
        assert hoap2.effort_max[i] == pytest.approx(j["effort"]), name
    actuated = {n for n, j in sheet.items() if j["actuated_in_21dof"]}
    assert actuated == set(hoap2.joint_names)


def test_committed_urdf_is_generator_output(tmp_path) -> None:
    """The generator with its default sheet (the repository's own) writes the committed URDF."""
    out = tmp_path / "hoap2.urdf"
    subprocess.run(
        [sys.executable, str(REPO / "tools" / "make_hoap2_urdf.py"), "--out", str(out)],
        check=True,
        capture_output=True,
        cwd=tmp_path,  # the default path does not depend on the working directory
    )
    assert out.read_text() == (REPO / "urdf" / "hoap2.urdf").read_text()


def test_generator_reads_another_sheet(tmp_path) -> None:
    """``--params`` points the generator at another copy of the sheet."""
    sheet = tmp_path / "sheet.json"
    sheet.write_text(PARAMS.read_text())
    out = tmp_path / "hoap2.urdf"
    subprocess.run(
        [
            sys.executable,
            str(REPO / "tools" / "make_hoap2_urdf.py"),
            "--params",
            str(sheet),
            "--out",
            str(out),
        ],
        check=True,
        capture_output=True,
    )
    assert out.read_text() == (REPO / "urdf" / "hoap2.urdf").read_text()


def test_every_link_has_inertial() -> None:
    import xml.etree.ElementTree as ET

    root = ET.parse(REPO / "urdf" / "hoap2.urdf").getroot()
    links = root.findall("link")
    assert len(links) >= 27
    for ln in links:
        inertial = ln.find("inertial")
        assert inertial is not None, ln.get("name")
        assert float(inertial.find("mass").get("value")) > 0


def test_standing_posture(hoap2: Robot) -> None:
    kin = Kinematics(hoap2).update(hoap2.standing)
    lf, rf = kin.position("l_sole"), kin.position("r_sole")
    # feet flat and parallel, at the same height
    for f in ("l_sole", "r_sole"):
        np.testing.assert_allclose(kin.rotation(f), np.eye(3), atol=1e-12)
    assert abs(lf[2] - rf[2]) < 1e-12
    # knees bent (real robot's stance): root lower than in the zero pose
    assert -lf[2] < 0.2955 - 0.005
    # fist at x = q = 0.21 m in the torso frame, at the shoulder height
    fist = kin.position("r_fist")
    assert fist[0] == pytest.approx(0.21, abs=1e-9)
    assert fist[2] == pytest.approx(0.09, abs=1e-9)
    # CoM above the support polygon, near its centre
    mid = 0.5 * (lf + rf)
    assert abs(kin.com[0] - mid[0]) < 0.01 and abs(kin.com[1] - mid[1]) < 0.005
    # left arm hangs down
    assert kin.position("l_fist")[2] < 0.09 - 0.2
    assert np.all(hoap2.standing >= hoap2.q_min) and np.all(hoap2.standing <= hoap2.q_max)


def test_hip_order_is_yaw_roll_pitch(hoap2: Robot) -> None:
    m = hoap2.model
    for s in "lr":
        yaw, roll, pitch = (m.getJointId(f"{s}_hip_{a}") for a in ("yaw", "roll", "pitch"))
        assert m.parents[roll] == yaw and m.parents[pitch] == roll


def test_groups_cover_sheet_names() -> None:
    assert HOAP2_GROUPS["right_arm"] == (
        "r_shoulder_pitch",
        "r_shoulder_roll",
        "r_upper_arm_yaw",
        "r_elbow",
    )


def test_mass_matches_pinocchio_data(hoap2: Robot) -> None:
    d = hoap2.model.createData()
    pin.centerOfMass(hoap2.model, d, pin.neutral(hoap2.model))
    assert d.mass[0] == pytest.approx(hoap2.mass, abs=1e-12)
