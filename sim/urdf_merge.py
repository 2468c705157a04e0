"""A URDF with every fixed joint's child link merged into its parent, for PyBullet.

Bullet sets up its contact rows with a pass over every link of a body, so frame-only links
(the soles, the hands and the fist tips of HOAP-2, attached by fixed joints) cost time at every
physics step without moving anything. :func:`merge_fixed_links` removes them: the child's
inertial is added to its parent's (mass, centre of mass and the full inertia tensor about the
combined centre of mass, with the parallel-axis terms), its visual and collision elements and
the joints that hang from it move to the parent with their origins composed, and the fixed
joint goes. The whole body keeps its mass matrix, centre of mass and every frame to rounding
(``tests/sim/test_urdf_merge.py`` checks them with Pinocchio at random configurations).

PyBullet's own ``URDF_MERGE_FIXED_LINKS`` flag is not used: in PyBullet 3.2.7 it drops the
merged child's inertial origin (the hold momentum moves by 2.3 %).

Pinocchio keeps the original URDF with every frame; the returned :data:`FrameMap` says, for
every link of the original, which link of the merged model carries it and at which fixed
offset, so a caller reads a merged-away frame as its carrier's pose times that offset.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

#: original link name -> (the merged model's link that carries it, 4x4 pose of the original
#: link's frame in the carrier's frame)
FrameMap = dict[str, tuple[str, np.ndarray]]


def _floats(text: str | None, n: int, default: float = 0.0) -> np.ndarray:
    if text is None:
        return np.full(n, default)
    v = np.array([float(x) for x in text.split()], dtype=float)
    if v.shape != (n,):
        raise ValueError(f"expected {n} numbers, got {text!r}")
    return v


def origin_pose(elem: ET.Element | None) -> pin.SE3:
    """The pose of an ``<origin xyz rpy>`` child of ``elem`` (identity if absent)."""
    o = None if elem is None else elem.find("origin")
    if o is None:
        return pin.SE3.Identity()
    xyz = _floats(o.get("xyz"), 3)
    rpy = _floats(o.get("rpy"), 3)
    return pin.SE3(pin.rpy.rpyToMatrix(*rpy), xyz)


def _set_origin(elem: ET.Element, pose: pin.SE3) -> None:
    o = elem.find("origin")
    if o is None:
        o = ET.Element("origin")
        elem.insert(0, o)
    o.set("xyz", " ".join(repr(float(x)) for x in pose.translation))
    o.set("rpy", " ".join(repr(float(x)) for x in pin.rpy.matrixToRpy(pose.rotation)))


def read_inertia(link: ET.Element) -> pin.Inertia:
    """The link's ``<inertial>`` as a Pinocchio inertia in the link frame (zero if absent)."""
    inertial = link.find("inertial")
    if inertial is None:
        return pin.Inertia.Zero()
    m = inertial.find("mass")
    mass = float(m.get("value", "0")) if m is not None else 0.0
    t = inertial.find("inertia")
    names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    ixx, ixy, ixz, iyy, iyz, izz = (float(t.get(k, "0")) if t is not None else 0.0 for k in names)
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    pose = origin_pose(inertial)
    # the tensor is given about the centre of mass in the inertial frame's axes
    return pose.act(pin.Inertia(mass, np.zeros(3), tensor))


def _write_inertia(link: ET.Element, inertia: pin.Inertia) -> None:
    for old in link.findall("inertial"):
        link.remove(old)
    inertial = ET.Element("inertial")
    ET.SubElement(
        inertial,
        "origin",
        xyz=" ".join(repr(float(x)) for x in inertia.lever),
        rpy="0 0 0",
    )
    ET.SubElement(inertial, "mass", value=repr(float(inertia.mass)))
    i = inertia.inertia  # about the centre of mass, link axes
    ET.SubElement(
        inertial,
        "inertia",
        ixx=repr(float(i[0, 0])),
        ixy=repr(float(i[0, 1])),
        ixz=repr(float(i[0, 2])),
        iyy=repr(float(i[1, 1])),
        iyz=repr(float(i[1, 2])),
        izz=repr(float(i[2, 2])),
    )
    link.insert(0, inertial)


def merge_fixed_links(root: ET.Element) -> tuple[ET.Element, FrameMap]:
    """A copy of the URDF tree ``root`` with every fixed joint merged away, and its frame map.

    Raises ValueError when a fixed joint names a link the file does not have.
    """
    root = ET.fromstring(ET.tostring(root))
    links = {str(link.get("name")): link for link in root.findall("link")}
    frames: dict[str, tuple[str, pin.SE3]] = {n: (n, pin.SE3.Identity()) for n in links}
    while True:
        fixed = [j for j in root.findall("joint") if j.get("type") == "fixed"]
        if not fixed:
            break
        joint = fixed[0]
        parent_el, child_el = joint.find("parent"), joint.find("child")
        parent = parent_el.get("link") if parent_el is not None else None
        child = child_el.get("link") if child_el is not None else None
        if parent is None or child is None or parent not in links or child not in links:
            raise ValueError(
                f"fixed joint {joint.get('name')!r} joins {parent!r} to {child!r}: the URDF has "
                "no such link"
            )
        p_link, c_link = links[parent], links.pop(child)
        t_pc = origin_pose(joint)
        combined = read_inertia(p_link) + t_pc.act(read_inertia(c_link))
        _write_inertia(p_link, combined)
        for tag in ("visual", "collision"):
            for el in c_link.findall(tag):
                _set_origin(el, t_pc * origin_pose(el))
                p_link.append(el)
        for j in root.findall("joint"):
            pe = j.find("parent")
            if j is not joint and pe is not None and pe.get("link") == child:
                pe.set("link", parent)
                _set_origin(j, t_pc * origin_pose(j))
        for name, (carrier, pose) in list(frames.items()):
            if carrier == child:
                frames[name] = (parent, t_pc * pose)
        root.remove(joint)
        root.remove(c_link)
    return root, {n: (c, pose.homogeneous.copy()) for n, (c, pose) in frames.items()}
