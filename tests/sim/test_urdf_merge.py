"""hoapcom.sim.urdf_merge and ``WorldConfig.merge_fixed_links``: the merged model is the same
rigid body system (Pinocchio on both URDFs, and PyBullet's view of the merged one), its frames
are read through the frame map, and the world on it holds the ball like the full model."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest
from hoapcom.sim.ball import FloatingBall
from hoapcom.sim.config import WorldConfig
from hoapcom.sim.episode import PunchEnv, run_episode
from hoapcom.sim.policies import HoldPolicy
from hoapcom.sim.urdf_merge import merge_fixed_links
from hoapcom.sim.world import World

from hoapcom.robot import load_hoap2

MERGED_AWAY = {
    "l_sole": "l_foot",
    "r_sole": "r_foot",
    "l_hand": "l_forearm",
    "l_fist": "l_forearm",
    "r_hand": "r_forearm",
    "r_fist": "r_forearm",
}


@pytest.fixture(scope="module")
def models():
    path = load_hoap2().urdf_path
    root = ET.parse(path).getroot()
    merged, frames = merge_fixed_links(root)
    full = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    text = ET.tostring(merged, encoding="unicode")
    small = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
    return root, merged, frames, full, small


def test_every_fixed_link_is_merged_into_its_parent(models) -> None:
    root, merged, frames, _, _ = models
    assert len(root.findall("link")) == 28 and len(merged.findall("link")) == 22
    assert not [j for j in merged.findall("joint") if j.get("type") == "fixed"]
    assert {n: c for n, (c, _) in frames.items() if c != n} == MERGED_AWAY
    # the fist tip rides 0.1 + 0.048 m down the forearm's x axis
    assert np.allclose(frames["r_fist"][1][:3, 3], [0.148, 0.0, 0.0], atol=1e-15)
    # the root URDF tree is untouched
    assert len([j for j in root.findall("joint") if j.get("type") == "fixed"]) == 6


def test_mass_matrix_com_and_frames_agree_at_random_configurations(models) -> None:
    _, _, frames, full, small = models
    assert list(full.names) == list(small.names)  # the same joints in the same order
    da, db = full.createData(), small.createData()
    assert pin.computeTotalMass(small) == pytest.approx(pin.computeTotalMass(full), abs=1e-12)
    rng = np.random.default_rng(7)
    lo, hi = full.lowerPositionLimit[7:], full.upperPositionLimit[7:]
    for _ in range(25):
        quat = rng.standard_normal(4)
        q = np.concatenate(
            [rng.uniform(-1, 1, 3), quat / np.linalg.norm(quat), rng.uniform(lo, hi)]
        )
        ma, mb = pin.crba(full, da, q), pin.crba(small, db, q)
        assert np.abs(np.triu(ma) - np.triu(mb)).max() < 1e-9
        ca, cb = pin.centerOfMass(full, da, q), pin.centerOfMass(small, db, q)
        assert np.abs(ca - cb).max() < 1e-9
        pin.framesForwardKinematics(full, da, q)
        pin.framesForwardKinematics(small, db, q)
        for name, (carrier, pose) in frames.items():
            want = da.oMf[full.getFrameId(name)].homogeneous
            got = db.oMf[small.getFrameId(carrier)].homogeneous @ pose
            assert np.abs(want - got).max() < 1e-9, name


def test_pybullet_reads_the_merged_inertials(models) -> None:
    """The independent check against the other engine: PyBullet's masses and CoM of the merged
    model (its inertial frames) against Pinocchio's on the full model, at the standing pose."""
    robot = load_hoap2()
    ball = FloatingBall()
    w = World(WorldConfig(merge_fixed_links=True), robot, objects=(ball,))
    try:
        c = w.client
        assert pb.getNumJoints(w.body, physicsClientId=c) == 21
        masses, coms = [], []
        for link in range(-1, 21):
            masses.append(pb.getDynamicsInfo(w.body, link, physicsClientId=c)[0])
            pos = (
                pb.getBasePositionAndOrientation(w.body, physicsClientId=c)[0]
                if link == -1
                else pb.getLinkState(w.body, link, physicsClientId=c)[0]
            )
            coms.append(pos)
        com_pb = np.average(np.array(coms), axis=0, weights=masses)
        s = w.sense(contacts=False)
        w.kin.update(s.q, s.base_position, s.base_quaternion)
        assert sum(masses) == pytest.approx(robot.mass, abs=1e-9)
        assert np.abs(com_pb - w.kin.com).max() < 1e-6
        # the fist tip read through the frame map: the carrier's pose times the fixed offset
        st = pb.getLinkState(w.body, ball._fist_link, physicsClientId=c)
        tip = pb.multiplyTransforms(st[4], st[5], ball._fist_offset, [0, 0, 0, 1])[0]
        assert np.abs(np.array(tip) - w.kin.position(robot.hand)).max() < 1e-6
        assert {w.link_names[i] for i in w._sole_links} == {"l_foot", "r_foot"}
        assert {w.link_names[i] for i in w.tool_links} == {"r_forearm"}
    finally:
        w.close()


def test_the_merged_world_holds_like_the_full_one() -> None:
    """Same physics to 1e-4 relative (contact rows are set up in another order, so the last
    digits change): the hold episode's momentum, with both soles down all along."""
    out = {}
    for merge in (False, True):
        env = PunchEnv(world=WorldConfig(merge_fixed_links=merge))
        try:
            _, o = run_episode(env, HoldPolicy())
        finally:
            env.close()
        assert not (o.fell or o.jumped) and o.hit
        out[merge] = o.momentum
    assert out[True] == pytest.approx(out[False], rel=1e-4)


def test_a_fixed_joint_to_a_missing_link_is_refused() -> None:
    root = ET.fromstring(
        '<robot name="r"><link name="a"/><joint name="j" type="fixed">'
        '<parent link="a"/><child link="b"/></joint></robot>'
    )
    with pytest.raises(ValueError, match="no such link"):
        merge_fixed_links(root)


def test_a_merged_child_keeps_its_inertia_about_the_combined_com() -> None:
    """Two point-free boxes on a fixed joint: the closed form of the parallel-axis sum."""
    root = ET.fromstring(
        '<robot name="r">'
        '<link name="a"><inertial><origin xyz="0 0 0"/><mass value="2"/>'
        '<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        '<link name="b"><inertial><origin xyz="0 0 0"/><mass value="1"/>'
        '<inertia ixx="0.5" iyy="0.5" izz="0.5" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        '<joint name="j" type="fixed"><parent link="a"/><child link="b"/>'
        '<origin xyz="0.3 0 0" rpy="0 0 0"/></joint></robot>'
    )
    merged, _ = merge_fixed_links(root)
    inertial = merged.find("link").find("inertial")
    assert float(inertial.find("mass").get("value")) == pytest.approx(3.0)
    com = [float(x) for x in inertial.find("origin").get("xyz").split()]
    assert com == pytest.approx([0.1, 0.0, 0.0])  # (2 * 0 + 1 * 0.3) / 3
    i = inertial.find("inertia")
    # about the combined CoM: ixx has no lever; iyy, izz gain 2 * 0.1^2 + 1 * 0.2^2 = 0.06
    assert float(i.get("ixx")) == pytest.approx(1.5)
    assert float(i.get("iyy")) == pytest.approx(1.56)
    assert float(i.get("izz")) == pytest.approx(1.56)
