"""URDF inertials checked before Pinocchio reads them.

Pinocchio takes a negative or NaN mass silently: a negative torso mass gives the HOAP-2 a total
of 3.7 kg and a CoM near 1e29 m, a NaN drops the torso. :func:`check_inertials` refuses such a
file with an error that names the link.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from hoapcom.errors import ModelError

__all__ = ["check_inertials"]


def check_inertials(root: ET.Element, path: Path) -> None:
    """Every ``<inertial>`` of the URDF: a finite mass >= 0 and a finite, positive semi-definite
    inertia tensor (0 is a point mass), and no inertia without mass.

    A link without ``<inertial>``, or with mass 0 and a zero tensor, is a frame. Pinocchio would
    take a negative or NaN mass silently (a wrong total mass and CoM), so the file is checked
    first; :class:`ModelError` names the link and the bad value.
    """
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        name = link.get("name", "?")
        mass_el = inertial.find("mass")
        given = None if mass_el is None else mass_el.get("value")
        try:
            mass = float(given) if given is not None else math.nan
        except ValueError:
            mass = math.nan
        if not (math.isfinite(mass) and mass >= 0.0):
            raise ModelError(
                f"link {name!r} of {path.name}: mass {given!r} must be a finite number >= 0 kg"
            )
        el = inertial.find("inertia")
        try:
            v = (
                {k: float(el.get(k, "0")) for k in keys}
                if el is not None
                else dict.fromkeys(keys, 0.0)
            )
        except ValueError as exc:
            raise ModelError(f"link {name!r} of {path.name}: inertia: {exc}") from None
        inertia = np.array(
            [
                [v["ixx"], v["ixy"], v["ixz"]],
                [v["ixy"], v["iyy"], v["iyz"]],
                [v["ixz"], v["iyz"], v["izz"]],
            ]
        )
        finite = bool(np.all(np.isfinite(inertia)))
        scale = float(np.abs(inertia).max()) if finite else 0.0
        if not finite or np.linalg.eigvalsh(inertia).min() < -1e-12 * max(scale, 1e-12):
            raise ModelError(
                f"link {name!r} of {path.name}: the inertia tensor {v} must be finite and "
                "positive semi-definite"
            )
        if mass == 0.0 and scale > 0.0:
            raise ModelError(
                f"link {name!r} of {path.name}: an inertia tensor {v} with mass 0: give the "
                "mass, or drop the tensor for a frame link"
            )
