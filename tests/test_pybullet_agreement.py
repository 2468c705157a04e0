"""The same URDF in PyBullet and in Pinocchio: masses, CoM and every link frame agree."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest

from hoapcom.kinematics import Kinematics
from hoapcom.robot import Robot


@pytest.fixture(scope="module")
def client():
    cid = pb.connect(pb.DIRECT)
    yield cid
    pb.disconnect(cid)


def _load(client: int, robot: Robot, fixed: bool, pos=(0, 0, 0), quat=(0, 0, 0, 1)) -> int:
    return pb.loadURDF(
        str(robot.urdf_path),
        pos,
        quat,
        useFixedBase=fixed,
        flags=pb.URDF_USE_INERTIA_FROM_FILE,
        physicsClientId=client,
    )


def test_total_mass_and_link_masses(client: int, hoap2: Robot) -> None:
    body = _load(client, hoap2, fixed=False)
    masses = {
        pb.getBodyInfo(body, physicsClientId=client)[0].decode(): pb.getDynamicsInfo(
            body, -1, physicsClientId=client
        )[0]
    }
    for j in range(pb.getNumJoints(body, physicsClientId=client)):
        name = pb.getJointInfo(body, j, physicsClientId=client)[12].decode()
        masses[name] = pb.getDynamicsInfo(body, j, physicsClientId=client)[0]
    assert sum(masses.values()) == pytest.approx(hoap2.mass, abs=1e-9)
    assert sum(masses.values()) == pytest.approx(7.16, abs=0.01)
    assert all(m > 0 for m in masses.values())  # no link silently defaulted or zeroed
    pb.removeBody(body, physicsClientId=client)


def test_frames_and_com_at_random_configurations(client: int, hoap2: Robot, rng) -> None:
    kin = Kinematics(hoap2)
    body = _load(client, hoap2, fixed=True)
    nj = pb.getNumJoints(body, physicsClientId=client)
    info = [pb.getJointInfo(body, j, physicsClientId=client) for j in range(nj)]
    movable = [(j, i[1].decode()) for j, i in enumerate(info) if i[2] == pb.JOINT_REVOLUTE]
    assert len(movable) == 21
    link_names = [i[12].decode() for i in info]
    masses = np.array([pb.getDynamicsInfo(body, j, physicsClientId=client)[0] for j in range(nj)])
    base_info = pb.getDynamicsInfo(body, -1, physicsClientId=client)
    base_mass = hoap2.model.inertias[1].mass  # PyBullet reports 0 for a fixed base
    for _ in range(20):
        q = hoap2.random_configuration(rng)
        pos = rng.uniform(-0.2, 0.2, 3)
        quat = pin.Quaternion(pin.exp3(rng.normal(size=3) * 0.5)).coeffs()
        # resetBase... places the inertial frame: shift so the link frame sits at `pos`.
        R = pin.Quaternion(quat).toRotationMatrix()
        pb.resetBasePositionAndOrientation(
            body, pos + R @ np.array(base_info[3]), quat, physicsClientId=client
        )
        for j, name in movable:
            pb.resetJointState(body, j, q[hoap2.joint_index(name)], physicsClientId=client)
        kin.update(q, pos, quat)
        states = pb.getLinkStates(
            body, list(range(nj)), computeForwardKinematics=True, physicsClientId=client
        )
        for name, st in zip(link_names, states, strict=True):
            np.testing.assert_allclose(st[4], kin.position(name), atol=1e-6, err_msg=name)
            R_pb = np.array(pb.getMatrixFromQuaternion(st[5])).reshape(3, 3)
            np.testing.assert_allclose(R_pb, kin.rotation(name), atol=1e-6, err_msg=name)
        base_com = np.array(pb.getBasePositionAndOrientation(body, physicsClientId=client)[0])
        coms = np.array([s[0] for s in states])
        com_pb = (masses @ coms + base_mass * base_com) / (masses.sum() + base_mass)
        np.testing.assert_allclose(com_pb, kin.com, atol=1e-6)
    pb.removeBody(body, physicsClientId=client)
