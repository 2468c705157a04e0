"""Support-polygon geometry and the measured ZMP (centre of pressure), plain numpy.

The library's geometry, used by the kinematics (the support polygon of the soles) and the
controller (the objective ZMP kept inside it); it imports nothing of the project but its
errors. Everything here is generic: a polygon is a ``(K, 2)`` array of counter-clockwise
(ccw) vertices in metres, in the world frame's horizontal (x forward, y left) plane, without the
closing vertex repeated. :func:`convex_hull_2d` turns any point set (for example the corners of the
soles in contact) into such a polygon.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from hoapcom.errors import ConfigError

__all__ = [
    "DEFAULT_MIN_FORCE",
    "PolygonMargin",
    "SupportRegion",
    "box_polygon",
    "clamp_to_polygon",
    "convex_hull_2d",
    "measured_zmp",
    "readonly_view",
    "support_polygon_margin",
]

#: Default total normal force (N) below which :func:`measured_zmp` reports "no ZMP".
#: Choose (docs/method.md 3.1 gives no value): 1 N is about 1.4 % of the HOAP-2's weight
#: (7.16 kg * 9.81 m/s^2 = 70.2 N); a centre of pressure of smaller forces is numerical noise.
DEFAULT_MIN_FORCE = 1.0

# Geometric tolerance (m) for "on the boundary" decisions; far below any physical length here.
_GEOM_TOL = 1e-12


def measured_zmp(
    points: np.ndarray,
    normal_forces: np.ndarray,
    min_force: float = DEFAULT_MIN_FORCE,
    out: np.ndarray | None = None,
) -> np.ndarray | None:
    """Centre of pressure of contact normal forces on flat ground, the measured ZMP (method 3.1).

    ``p = sum_i f_z,i c_i / sum_i f_z,i``; the contact heights (z) are ignored (flat floor).

    Args:
        points: (N, 3) or (N, 2) m, world frame: contact points c_i (PyBullet ``positionOnB``).
        normal_forces: (N,) N: normal force of each contact (PyBullet reports them >= 0); used as
            given.
        min_force: N, >= 0: when the total normal force is ``<= min_force`` (or not finite) the
            ZMP is undefined and ``None`` is returned; the function never divides by zero.
        out: optional (2,) float array to write the result into (no allocation per call).

    Returns:
        (2,) m, world frame, xy of the ZMP; or ``None`` when no (or too little) force acts.
    """
    if not min_force >= 0.0:
        raise ConfigError(f"min_force = {min_force!r} N is not allowed; use a value >= 0 N")
    pts = np.asarray(points, dtype=float)
    f = np.asarray(normal_forces, dtype=float)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3) or f.shape != (pts.shape[0],):
        raise ConfigError(
            f"points must be (N, 3) or (N, 2) and normal_forces (N,); got shapes {pts.shape} "
            f"and {f.shape}"
        )
    total = float(f.sum()) if f.size else 0.0
    if not total > min_force:  # also catches NaN
        return None
    res = np.empty(2) if out is None else out
    res[0] = float(f @ pts[:, 0]) / total
    res[1] = float(f @ pts[:, 1]) / total
    return res


def box_polygon(lo_xy: ArrayLike, hi_xy: ArrayLike) -> np.ndarray:
    """Axis-aligned rectangle as a ccw polygon.

    Args:
        lo_xy: (2,) m, world frame: lower x and y bounds.
        hi_xy: (2,) m, world frame: upper x and y bounds (> lower).

    Returns:
        (4, 2) m, world frame, ccw vertices starting at (lo_x, lo_y).
    """
    lo = np.asarray(lo_xy, dtype=float)
    hi = np.asarray(hi_xy, dtype=float)
    if lo.shape != (2,) or hi.shape != (2,) or not np.all(hi > lo):
        raise ConfigError(f"box_polygon needs (2,) bounds with hi > lo; got lo={lo}, hi={hi}")
    return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def convex_hull_2d(points: np.ndarray) -> np.ndarray:
    """Convex hull of planar points by Andrew's monotone chain.

    Args:
        points: (N, 2) or (N, 3) m (z ignored), any frame; N >= 1, finite.

    Returns:
        (K, 2) m, same frame: hull vertices, counter-clockwise, starting at the lowest-x
        (then lowest-y) point, no repeated closing vertex and no collinear vertices. Degenerate
        input gives K = 1 (all points equal) or K = 2 (all points on a segment: its end points).
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[0] < 1 or pts.shape[1] not in (2, 3):
        raise ConfigError(f"points must be (N, 2) or (N, 3) with N >= 1; got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ConfigError("points must be finite; got NaN or inf")
    p = np.unique(pts[:, :2], axis=0)  # sorted lexicographically by (x, y), duplicates removed
    if p.shape[0] <= 2:
        return p.copy()
    lower: list[np.ndarray] = []
    for q in p:
        while len(lower) >= 2 and _cross(lower[-2], lower[-1], q) <= 0.0:
            lower.pop()
        lower.append(q)
    upper: list[np.ndarray] = []
    for q in p[::-1]:
        while len(upper) >= 2 and _cross(upper[-2], upper[-1], q) <= 0.0:
            upper.pop()
        upper.append(q)
    hull = np.array(lower[:-1] + upper[:-1])
    return hull


def _check_polygon(polygon_xy: np.ndarray) -> np.ndarray:
    poly = np.asarray(polygon_xy, dtype=float)
    if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3:
        raise ConfigError(
            f"polygon must be (K, 2) ccw vertices with K >= 3; got shape {poly.shape}; "
            "build one with convex_hull_2d"
        )
    if not np.all(np.isfinite(poly)):
        raise ConfigError("polygon vertices must be finite; got NaN or inf")
    edges = np.roll(poly, -1, axis=0) - poly
    turn = (
        edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1]
        - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
    )
    scale = float(np.max(np.abs(edges))) ** 2
    if np.any(turn < -1e-9 * scale) or float(turn.sum()) <= 0.0:
        raise ConfigError(
            "polygon must be convex with counter-clockwise vertices; pass it through "
            "convex_hull_2d first"
        )
    return poly


def _edge_normals(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit outward normals (K, 2) and offsets (K,) so that inside means ``n_k . p <= b_k``."""
    edges = np.roll(poly, -1, axis=0) - poly
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    keep = lengths > _GEOM_TOL
    normals = np.column_stack([edges[keep, 1], -edges[keep, 0]]) / lengths[keep, None]
    offsets = np.einsum("ij,ij->i", normals, poly[keep])
    return normals, offsets


def _segments_distance(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    len2 = np.maximum(np.einsum("ij,ij->i", ab, ab), _GEOM_TOL**2)
    t = np.clip(((point - a) * ab).sum(axis=1) / len2, 0.0, 1.0)
    d = a + t[:, None] * ab - point
    return float(np.sqrt(np.min(np.einsum("ij,ij->i", d, d))))


def support_polygon_margin(point_xy: np.ndarray, polygon_xy: np.ndarray) -> float:
    """Signed distance of a point to the boundary of a convex polygon: > 0 inside, < 0 outside.

    Args:
        point_xy: (2,) m, world frame.
        polygon_xy: (K, 2) m, world frame, convex, ccw vertices (K >= 3).

    Returns:
        m: the Euclidean distance to the nearest edge, positive when the point is inside, negative
        when outside (outside a corner it is the distance to that corner), 0 on the boundary.
    """
    poly = _check_polygon(polygon_xy)
    p = np.asarray(point_xy, dtype=float)
    normals, offsets = _edge_normals(poly)
    slack = offsets - normals @ p
    inside_dist = float(np.min(slack))
    if inside_dist >= 0.0:
        return inside_dist
    return -_segments_distance(p, poly, np.roll(poly, -1, axis=0))


class PolygonMargin:
    """:func:`support_polygon_margin` for one fixed polygon, its edges precomputed once.

    ``margin(point_xy)`` gives the same number, to the last bit, as
    ``support_polygon_margin(point_xy, polygon_xy)`` (the same arrays, the same operations),
    without validating the polygon and building its normals at every call: for a polygon that
    stays fixed while many points are checked (an episode's support polygon).

    Args:
        polygon_xy: (K, 2) m, world frame, convex, ccw vertices (K >= 3).
    """

    def __init__(self, polygon_xy: np.ndarray) -> None:
        self.polygon = _check_polygon(polygon_xy).copy()
        self.polygon.flags.writeable = False
        self._normals, self._offsets = _edge_normals(self.polygon)
        self._next = np.roll(self.polygon, -1, axis=0)

    def __call__(self, point_xy: np.ndarray) -> float:
        """Signed distance [m] of ``point_xy`` (2,) m to the boundary: > 0 inside."""
        p = np.asarray(point_xy, dtype=float)
        inside_dist = float(np.min(self._offsets - self._normals @ p))
        if inside_dist >= 0.0:
            return inside_dist
        return -_segments_distance(p, self.polygon, self._next)

    def __repr__(self) -> str:
        return f"PolygonMargin({self.polygon.shape[0]} vertices)"


class SupportRegion:
    """A convex polygon shrunk inward by a margin, precomputed once for per-tick clamping.

    The shrunk region is ``{p : n_k . p <= b_k - margin for every edge k}``; its vertices are
    found at construction (all pairwise intersections of the offset edge lines that satisfy every
    constraint, then their hull), so :meth:`clamp` only projects onto a handful of edges.
    If the margin is larger than the polygon's inradius the shrunk region is empty; :meth:`clamp`
    then returns the vertex mean of the original polygon (and reports it as clamped).

    Args:
        polygon_xy: (K, 2) m, world frame, convex, ccw vertices (K >= 3).
        margin: m, >= 0: inward offset of every edge.
    """

    def __init__(self, polygon_xy: np.ndarray, margin: float) -> None:
        if not (np.isfinite(margin) and margin >= 0.0):
            raise ConfigError(f"margin = {margin!r} m is not allowed; use a finite value >= 0 m")
        self.polygon = _check_polygon(polygon_xy).copy()
        self.polygon.flags.writeable = False
        self.margin = float(margin)
        normals, offsets = _edge_normals(self.polygon)
        self._normals = normals
        self._offsets = offsets - self.margin
        self.vertices = self._shrunk_vertices()
        self.vertices.flags.writeable = False
        self.empty = self.vertices.shape[0] == 0
        self._a = self.vertices
        self._ab = np.roll(self.vertices, -1, axis=0) - self.vertices
        self._len2 = np.maximum(np.einsum("ij,ij->i", self._ab, self._ab), _GEOM_TOL**2)
        m = max(self.vertices.shape[0], 1)
        self._slack = np.empty(self._normals.shape[0])
        self._t = np.empty(m)
        self._d = np.empty((m, 2))
        self._fallback = self.polygon.mean(axis=0)

    def _shrunk_vertices(self) -> np.ndarray:
        n, b = self._normals, self._offsets
        k = n.shape[0]
        i, j = np.triu_indices(k, 1)
        det = n[i, 0] * n[j, 1] - n[i, 1] * n[j, 0]
        ok = np.abs(det) > 1e-12
        i, j, det = i[ok], j[ok], det[ok]
        x = (b[i] * n[j, 1] - b[j] * n[i, 1]) / det
        y = (n[i, 0] * b[j] - n[j, 0] * b[i]) / det
        cand = np.column_stack([x, y])
        scale = max(1.0, float(np.max(np.abs(self.polygon))))
        feasible = np.all(cand @ n.T <= b + 1e-9 * scale, axis=1)
        cand = cand[feasible]
        if cand.shape[0] == 0:
            return np.empty((0, 2))
        return convex_hull_2d(cand)

    def contains(self, point_xy: np.ndarray) -> bool:
        """Whether a point lies in the shrunk region (boundary included).

        Args:
            point_xy: (2,) m, world frame.
        """
        if self.empty:
            return False
        np.matmul(self._normals, point_xy, out=self._slack)
        np.subtract(self._offsets, self._slack, out=self._slack)
        return bool(self._slack.min() >= -_GEOM_TOL)

    def clamp(self, point_xy: np.ndarray, out: np.ndarray | None = None) -> bool:
        """Project a point onto the shrunk region (nearest point); return whether it moved.

        Args:
            point_xy: (2,) m, world frame: the point to clamp.
            out: (2,) array for the result, m, world frame; may be ``point_xy`` itself (in place).
                When None, ``point_xy`` is clamped in place (it must then be a float array).

        Returns:
            True when the point was outside and has been moved onto the boundary.
        """
        res = point_xy if out is None else out
        if self.empty:
            res[...] = self._fallback
            return True
        if self.contains(point_xy):
            if res is not point_xy:
                res[...] = point_xy
            return False
        px, py = float(point_xy[0]), float(point_xy[1])
        t, d = self._t, self._d
        # t = clip(((p - a) . ab) / |ab|^2, 0, 1); nearest point a + t ab on every edge
        np.subtract(point_xy, self._a, out=d)
        np.einsum("ij,ij->i", d, self._ab, out=t)
        np.divide(t, self._len2, out=t)
        np.clip(t, 0.0, 1.0, out=t)
        np.multiply(t[:, None], self._ab, out=d)
        np.add(d, self._a, out=d)
        k = int(np.argmin((d[:, 0] - px) ** 2 + (d[:, 1] - py) ** 2))
        res[0] = d[k, 0]
        res[1] = d[k, 1]
        return True

    def __repr__(self) -> str:
        return (
            f"SupportRegion(K={self.polygon.shape[0]}, margin={self.margin:.4f} m, "
            f"shrunk vertices={self.vertices.shape[0]})"
        )


def clamp_to_polygon(
    point_xy: np.ndarray, polygon_xy: np.ndarray, margin: float = 0.0
) -> tuple[np.ndarray, bool]:
    """Nearest point of a convex polygon shrunk by a margin (convenience, allocates per call).

    For a per-tick loop build a :class:`SupportRegion` once and call its ``clamp``.

    Args:
        point_xy: (2,) m, world frame.
        polygon_xy: (K, 2) m, world frame, convex, ccw vertices (K >= 3).
        margin: m, >= 0: inward offset of every edge.

    Returns:
        ``(clamped_point, was_clamped)``: (2,) m, world frame, a new array; and whether the point
        was outside the shrunk polygon.
    """
    p = np.array(point_xy, dtype=float)
    if p.shape != (2,):
        raise ConfigError(f"point_xy must be (2,); got shape {p.shape}")
    was = SupportRegion(polygon_xy, margin).clamp(p)
    return p, was


def readonly_view(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (the per-tick results the control classes hand out)."""
    v = a.view()
    v.flags.writeable = False
    return v
