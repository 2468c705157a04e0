"""The ZMP and the support polygon, as the controller uses them (docs/method.md, 3.1).

The implementations live in :mod:`hoapcom.geometry` (the kinematics builds the support polygon
with them and must not import the controller); this module names them for the control stack.
"""

from hoapcom.geometry import (
    DEFAULT_MIN_FORCE,
    SupportRegion,
    box_polygon,
    clamp_to_polygon,
    convex_hull_2d,
    measured_zmp,
    readonly_view,
    support_polygon_margin,
)

__all__ = [
    "DEFAULT_MIN_FORCE",
    "SupportRegion",
    "box_polygon",
    "clamp_to_polygon",
    "convex_hull_2d",
    "measured_zmp",
    "readonly_view",
    "support_polygon_margin",
]
