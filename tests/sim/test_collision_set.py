"""hoapcom.sim.world: only the soles and the links the task's objects name (the punch's ball:
the right forearm and hand) have collision shapes; any other link lets a body pass through it
without a contact."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest
from hoapcom.sim.ball import FloatingBall
from hoapcom.sim.world import World, contact_only_urdf

from hoapcom.robot import load_hoap2


@pytest.fixture(scope="module")
def world():
    w = World(objects=(FloatingBall(),))
    yield w
    w.close()


def _links(w: World) -> range:
    return range(-1, pb.getNumJoints(w.body, physicsClientId=w.client))


def test_only_the_soles_and_the_striker_links_have_collision_shapes(world: World) -> None:
    w = world
    with_shape = {
        w.link_names[link]
        for link in _links(w)
        if pb.getCollisionShapeData(w.body, link, physicsClientId=w.client)
    }
    assert with_shape == {"l_sole", "r_sole", "r_forearm", "r_hand"}
    assert set(w.contact_links) == {*w.robot.feet, "r_forearm", "r_hand"}
    assert {w.link_names[link] for link in w.tool_links} == {"r_forearm", "r_hand"}
    # the visual model is whole: every link that has a visual keeps it
    with_visual = {
        w.link_names[v[1]] for v in pb.getVisualShapeData(w.body, physicsClientId=w.client)
    }
    assert {"torso", "l_thigh", "r_thigh", "l_upper_arm", "l_foot"} <= with_visual


def test_the_urdf_keeps_the_collision_shapes_of_the_kept_links_only() -> None:
    robot = load_hoap2()
    text, frames = contact_only_urdf(robot.urdf_path, ("l_sole", "r_forearm"))
    assert text.count("<collision") == 3  # l_sole_0, r_forearm_0, r_forearm_1
    assert all(
        carrier == name and (pose == np.eye(4)).all() for name, (carrier, pose) in frames.items()
    )
    assert text.count("<inertial") == robot.urdf_path.read_text().count("<inertial")
    with pytest.raises(RuntimeError, match="no link named"):
        contact_only_urdf(robot.urdf_path, ("l_sole", "head"))


def _contacts_with_probe(w: World, link: int) -> list:
    """Place a static sphere at ``link``'s centre of mass, with the collision filters of both
    opened to every group (so that only a missing shape can keep them apart), run one physics
    step and return the sphere's contact points with the robot."""
    c = w.client
    w.reset()
    if link == -1:
        centre = pb.getBasePositionAndOrientation(w.body, physicsClientId=c)[0]
    else:
        centre = pb.getLinkState(w.body, link, physicsClientId=c)[0]
    shape = pb.createCollisionShape(pb.GEOM_SPHERE, radius=0.03, physicsClientId=c)
    probe = pb.createMultiBody(0.0, shape, basePosition=centre, physicsClientId=c)
    pb.setCollisionFilterGroupMask(probe, -1, 0xFFFF, 0xFFFF, physicsClientId=c)
    pb.setCollisionFilterGroupMask(w.body, link, 0xFFFF, 0xFFFF, physicsClientId=c)
    pb.stepSimulation(physicsClientId=c)
    return list(pb.getContactPoints(probe, w.body, physicsClientId=c))


@pytest.mark.parametrize("name", ["l_thigh", "torso", "l_upper_arm"])
def test_a_body_placed_on_a_link_without_collision_makes_no_contact(name: str) -> None:
    with World() as w:
        assert _contacts_with_probe(w, w.link_index[name]) == []


def test_the_same_body_on_a_striker_link_makes_contact() -> None:
    # the check of the test above: the probe does collide where a shape is
    with World(objects=(FloatingBall(),)) as w:
        forearm = w.link_index["r_forearm"]
        cps = _contacts_with_probe(w, forearm)
        assert cps and {cp[4] for cp in cps} <= {forearm, w.link_index["r_hand"]}
