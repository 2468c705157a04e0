"""hoapcom.kinematics: Jacobians against central finite differences, errors, support polygon."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from hoapcom.errors import (
    ConfigurationError,
    FrameNotFound,
    HoapcomError,
    JointNotFound,
    ModelError,
)
from hoapcom.kinematics import Kinematics, measured_zmp
from hoapcom.robot import Robot, SoleRect, load_hoap2

H = 1e-6  # central-difference step [rad]
N_CONFIGS = 20


def _fd(fun, q: np.ndarray) -> np.ndarray:
    """Central finite differences of fun(q) -> (k,) along each joint: (k, n)."""
    cols = []
    for i in range(q.size):
        e = np.zeros_like(q)
        e[i] = H
        cols.append((fun(q + e) - fun(q - e)) / (2 * H))
    return np.stack(cols, axis=1)


def _fd_rot(kin: Kinematics, frame: str, q: np.ndarray, base) -> np.ndarray:
    """Finite-difference angular Jacobian (world axes) of frame: log3(R+ R-^T) / 2h."""
    cols = []
    for i in range(q.size):
        e = np.zeros_like(q)
        e[i] = H
        Rp = kin.update(q + e, *base).rotation(frame)
        Rm = kin.update(q - e, *base).rotation(frame)
        cols.append(pin.log3(Rp @ Rm.T) / (2 * H))
    return np.stack(cols, axis=1)


def _check_jacobians(robot: Robot, rng: np.random.Generator, n_configs: int) -> None:
    kin = Kinematics(robot)
    frames = (*robot.feet, robot.hand)
    for _ in range(n_configs):
        q = robot.random_configuration(rng, scale=0.8)
        quat = pin.Quaternion(pin.exp3(rng.normal(size=3) * 0.3)).coeffs()
        base = (rng.normal(size=3) * 0.1, quat)
        kin.update(q, *base)
        J_com = kin.J_com.copy()
        J = {f: kin.jacobian(f).copy() for f in frames}
        J_rel = {f: kin.J_com_rel(f).copy() for f in robot.feet}
        primary = kin.primary_task_jacobian().copy()
        J_hand = kin.hand_jacobian().copy()

        fd_com = _fd(lambda x, b=base: kin.update(x, *b).com, q)
        np.testing.assert_allclose(J_com, fd_com, atol=1e-6)
        for f in frames:
            fd_lin = _fd(lambda x, f=f, b=base: kin.update(x, *b).position(f), q)
            np.testing.assert_allclose(J[f][:3], fd_lin, atol=1e-6, err_msg=f)
            np.testing.assert_allclose(J[f][3:], _fd_rot(kin, f, q, base), atol=1e-6, err_msg=f)
        for f in robot.feet:
            fd_rel = _fd(
                lambda x, f=f, b=base: (lambda k: k.com - k.position(f))(kin.update(x, *b)), q
            )
            np.testing.assert_allclose(J_rel[f], fd_rel, atol=1e-6, err_msg=f)
        left, right = robot.feet
        np.testing.assert_allclose(
            primary, np.vstack((J_rel[left], J_rel[right], J[left][3:], J[right][3:])), atol=0
        )
        np.testing.assert_allclose(J_hand, J[robot.hand][:3], atol=0)


def test_jacobians_hoap2(hoap2: Robot, rng) -> None:
    _check_jacobians(hoap2, rng, N_CONFIGS)


def test_jacobians_talos(talos: Robot, rng) -> None:
    _check_jacobians(talos, rng, N_CONFIGS)


def test_jacobians_romeo(romeo: Robot, rng) -> None:
    _check_jacobians(romeo, rng, 5)


def test_floating_base_jacobian_matches_integrate(hoap2: Robot, rng) -> None:
    """With floating=True the first six columns are the root twist (Pinocchio's local frame)."""
    kin = Kinematics(hoap2, floating=True)
    m = hoap2.model
    for _ in range(3):
        q = hoap2.random_configuration(rng, 0.5)
        quat = pin.Quaternion(pin.exp3(rng.normal(size=3) * 0.3)).coeffs()
        pos = rng.normal(size=3) * 0.1
        kin.update(q, pos, quat)
        J = kin.J_com.copy()
        assert J.shape == (3, 27)
        qf = np.concatenate([pos, quat, q])
        d = m.createData()
        for i in range(27):
            v = np.zeros(27)
            v[i] = H
            cp = pin.centerOfMass(m, d, pin.integrate(m, qf, v)).copy()
            cm = pin.centerOfMass(m, d, pin.integrate(m, qf, -v)).copy()
            np.testing.assert_allclose(J[:, i], (cp - cm) / (2 * H), atol=1e-6)


def test_fixed_base_com_includes_root_mass(hoap2: Robot) -> None:
    """A plain fixed-base Pinocchio model drops the root's 2.46 kg; ours must not."""
    kin = Kinematics(hoap2).update(np.zeros(hoap2.n))
    fixed = pin.buildModelFromUrdf(str(hoap2.urdf_path))
    d = fixed.createData()
    pin.centerOfMass(fixed, d, pin.neutral(fixed))
    assert d.mass[0] < hoap2.mass - 2.4  # documents the Pinocchio behaviour we work around
    torso = hoap2.model.inertias[1]
    manual = (d.mass[0] * d.com[0] + torso.mass * torso.lever) / (d.mass[0] + torso.mass)
    np.testing.assert_allclose(kin.com, manual, atol=1e-12)


def test_q_read_only_and_results_stable(hoap2: Robot) -> None:
    kin = Kinematics(hoap2).update(hoap2.standing)
    J = kin.J_com
    with pytest.raises(ValueError):
        kin.q[0] = 1.0
    old = J.copy()
    kin.update(hoap2.standing + 0.1)
    np.testing.assert_array_equal(J, old)  # earlier results are not overwritten by an update


def test_support_polygon_standing(hoap2: Robot) -> None:
    kin = Kinematics(hoap2).update(hoap2.standing)
    poly = kin.support_polygon()
    xs, ys = poly[:, 0], poly[:, 1]
    sole_x = kin.position("l_sole")[0]
    assert xs.min() == pytest.approx(sole_x - 0.047) and xs.max() == pytest.approx(sole_x + 0.047)
    assert ys.min() == pytest.approx(-0.039 - 0.031) and ys.max() == pytest.approx(0.039 + 0.031)
    assert len(poly) == 4  # two aligned rectangles: the hull is one rectangle


def test_measured_zmp_reexport() -> None:
    pts = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.1, 0.2, 0.0]])
    f = np.array([1.0, 1.0, 2.0])
    np.testing.assert_allclose(measured_zmp(pts, f), [0.075, 0.1])
    assert measured_zmp(pts, np.zeros(3)) is None


# -- bad input ------------------------------------------------------------------------------
def test_missing_urdf(tmp_path) -> None:
    with pytest.raises(ModelError, match="not found"):
        load_hoap2(tmp_path / "nope.urdf")


def test_malformed_urdf(tmp_path) -> None:
    p = tmp_path / "bad.urdf"
    p.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ModelError, match="malformed"):
        load_hoap2(p)
    p.write_text(
        "<robot name='x'><joint name='j' type='revolute'><parent link='a'/></joint></robot>"
    )
    with pytest.raises(ModelError):
        load_hoap2(p)


def _torso_inertial(urdf: str, mass: str | None = None, ixx: str | None = None) -> str:
    """The HOAP-2 URDF with the torso's mass or ixx replaced."""
    import re as _re

    head, rest = urdf.split('<link name="torso">', 1)
    body, tail = rest.split("</link>", 1)
    if mass is not None:
        body = _re.sub(r'<mass value="[^"]*"', f'<mass value="{mass}"', body, count=1)
    if ixx is not None:
        body = _re.sub(r'ixx="[^"]*"', f'ixx="{ixx}"', body, count=1)
    return head + '<link name="torso">' + body + "</link>" + tail


@pytest.mark.parametrize(
    "change",
    [{"mass": "-1.0"}, {"mass": "nan"}, {"mass": "0"}, {"ixx": "nan"}, {"ixx": "-0.1"}],
)
def test_invalid_inertials_are_refused_naming_the_link(hoap2: Robot, tmp_path, change) -> None:
    """Pinocchio alone would load these: -1 kg gives 3.7 kg in total, NaN drops the torso."""
    p = tmp_path / "hoap2.urdf"
    p.write_text(_torso_inertial(hoap2.urdf_path.read_text(), **change))
    assert p.read_text() != hoap2.urdf_path.read_text()
    with pytest.raises(ModelError, match="link 'torso'"):
        load_hoap2(p)


def test_feet_and_soles_are_checked(hoap2: Robot) -> None:
    rect = SoleRect.centred(0.1, 0.06)
    for feet in (("l_sole", "l_sole"), ("l_sole", "r_sole", "r_sole")):
        with pytest.raises(ModelError, match="feet="):
            Robot.from_urdf(hoap2.urdf_path, feet=feet, hand="r_fist", sole_rects=rect)
    with pytest.raises(ModelError, match="sole_rects="):
        Robot.from_urdf(hoap2.urdf_path, feet=("l_sole", "r_sole"), hand="r_fist", sole_rects=None)


@pytest.mark.parametrize(
    "q, what",
    [
        (0.3, "shape"),  # a scalar would be copied to every joint
        ("complex", "complex"),
        ("huge", r"1e\+06 rad or more"),  # was blamed on base_quaternion
        ("huge_negative", r"1e\+06 rad or more"),
    ],
)
def test_bad_joint_vectors_name_the_problem(hoap2: Robot, q, what: str) -> None:
    n = hoap2.n
    q = {
        "complex": hoap2.standing + 0.1j,
        "huge": np.full(n, 1e300),
        "huge_negative": np.full(n, -1e7),
    }.get(q, q)
    with np.errstate(over="ignore"), pytest.raises(ConfigurationError, match=what):
        Kinematics(hoap2).update(q)


def test_a_frame_index_out_of_range_is_refused(hoap2: Robot) -> None:
    kin = Kinematics(hoap2).update(hoap2.standing)
    last = hoap2.model.nframes - 1
    assert np.array_equal(kin.position(last), kin.data.oMf[last].translation)
    for bad in (10**6, -1, hoap2.model.nframes):
        with pytest.raises(FrameNotFound, match="out of range"):
            kin.position(bad)


def test_unknown_frame_and_joint(hoap2: Robot) -> None:
    with pytest.raises(FrameNotFound, match="l_foot_tip"):
        Robot.from_urdf(
            hoap2.urdf_path,
            feet=("l_foot_tip", "r_sole"),
            hand="r_fist",
            sole_rects=SoleRect.centred(0.1, 0.06),
        )
    with pytest.raises(JointNotFound, match="elbow_x"):
        hoap2.joint_index("elbow_x")
    with pytest.raises(JointNotFound):
        hoap2.group("tail")
    with pytest.raises(JointNotFound, match="knee_z"):
        Robot.from_urdf(
            hoap2.urdf_path,
            feet=("l_sole", "r_sole"),
            hand="r_fist",
            sole_rects=SoleRect.centred(0.1, 0.06),
            standing={"knee_z": 0.1},
        )
    kin = Kinematics(hoap2).update(hoap2.standing)
    with pytest.raises(FrameNotFound):
        kin.position("no_such_frame")
    assert issubclass(FrameNotFound, HoapcomError)


def test_bad_configuration(hoap2: Robot) -> None:
    kin = Kinematics(hoap2)
    with pytest.raises(ConfigurationError, match="before"):
        _ = kin.com
    with pytest.raises(ConfigurationError, match="shape"):
        kin.update(np.zeros(20))
    q = hoap2.standing.copy()
    q[3] = np.nan
    with pytest.raises(ConfigurationError, match="non-finite"):
        kin.update(q)
    with pytest.raises(ConfigurationError, match="quaternion"):
        kin.update(hoap2.standing, np.zeros(3), np.array([0.0, 0.0, 0.0, 2.0]))
    with pytest.raises(ConfigurationError, match="base_position"):
        kin.update(hoap2.standing, np.array([0.0, np.inf, 0.0]))


def test_import_does_not_pull_pybullet() -> None:
    code = (
        "import sys, hoapcom.kinematics; print('pybullet' in sys.modules, 'learn' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
